//! The closed loop's analytic Jacobian (`ClosedLoop::jacobian_into`) against the forward-difference
//! Jacobian it replaces (`integrate::bdf::fd_jacobian`: 26 RHS evaluations) and one RHS, side by
//! side in one run: ns per call at 64 states of a `default` run (interleaved rounds; median of the
//! rounds' means), and the largest difference between the two Jacobians relative to each row's
//! largest entry.
//!
//!   nice -n 10 cargo run --release -p avservo-bench --example jacobian_cost [rounds]

use avservo::integrate::{bdf::fd_jacobian, OdeSystem};
use avservo::{simulate, ClosedLoop, Config, State, N_STATE};
use nalgebra::SMatrix;
use std::hint::black_box;

fn cpu_s() -> f64 {
    let mut ts = libc::timespec { tv_sec: 0, tv_nsec: 0 };
    unsafe { libc::clock_gettime(libc::CLOCK_THREAD_CPUTIME_ID, &mut ts) };
    ts.tv_sec as f64 + ts.tv_nsec as f64 * 1e-9
}

type Jac = SMatrix<f64, N_STATE, N_STATE>;

fn main() {
    let rounds: usize = std::env::args().nth(1).and_then(|a| a.parse().ok()).unwrap_or(9);
    let mut cfg = Config::preset("default").unwrap();
    cfg.solver.output_dt = 100.0 / 63.0;
    let traj = simulate(&cfg, &mut |_| true).expect("default run");
    let sys = ClosedLoop::new(&cfg).unwrap();
    let states: Vec<(f64, State)> = traj.t.iter().zip(&traj.states).map(|(t, x)| (*t, State::from_column_slice(x))).collect();
    let f0: Vec<State> = states.iter().map(|(t, x)| sys.eval(*t, x).dx).collect();
    let inner = 200;
    let per_call = |f: &mut dyn FnMut(usize)| {
        let t0 = cpu_s();
        for _ in 0..inner {
            for k in 0..states.len() {
                f(k);
            }
        }
        (cpu_s() - t0) * 1e9 / (inner * states.len()) as f64
    };
    let mut jac = Jac::zeros();
    let mut dx = State::zeros();
    let (mut an, mut fd, mut rhs) = (Vec::new(), Vec::new(), Vec::new());
    for _ in 0..rounds {
        an.push(per_call(&mut |k| {
            sys.jacobian_into(states[k].0, black_box(&states[k].1), &mut jac);
            black_box(&jac);
        }));
        fd.push(per_call(&mut |k| {
            fd_jacobian(&sys, states[k].0, black_box(&states[k].1), &f0[k], &mut jac);
            black_box(&jac);
        }));
        rhs.push(per_call(&mut |k| {
            sys.rhs(states[k].0, black_box(&states[k].1), &mut dx);
            black_box(&dx);
        }));
    }
    let med = |v: &mut Vec<f64>| {
        v.sort_by(f64::total_cmp);
        v[v.len() / 2]
    };
    let (a, f, r) = (med(&mut an), med(&mut fd), med(&mut rhs));
    // agreement: forward differences carry an O(sqrt(eps)) error
    let mut worst = 0.0f64;
    for (k, (t, x)) in states.iter().enumerate() {
        let (mut ja, mut jf) = (Jac::zeros(), Jac::zeros());
        sys.jacobian_into(*t, x, &mut ja);
        fd_jacobian(&sys, *t, x, &f0[k], &mut jf);
        for i in 0..N_STATE {
            let row = ja.row(i).abs().max().max(1e-300);
            worst = worst.max((ja.row(i) - jf.row(i)).abs().max() / row);
        }
    }
    println!("states {} rounds {rounds}", states.len());
    println!("analytic_jacobian_ns {a:.1}");
    println!("fd_jacobian_ns {f:.1}");
    println!("rhs_ns {r:.1}");
    println!("fd_over_analytic {:.2}", f / a);
    println!("analytic_in_rhs {:.2}", a / r);
    println!("max_row_relative_difference_fd {worst:.2e}");
}
