//! RHS loop of one contender for a profiler:
//!   cargo build --release -p avservo-bench --example profile_rhs
//!   valgrind --tool=callgrind target/release/examples/profile_rhs core|fused|run-core|run-fused 100000
//! `alt N`: both contenders alternating, wall and thread CPU ns per RHS.
//! Inlining depends on the binary: this one has no other caller of Controller::evaluate_trig, so the
//! core's blocks may inline here and not in the bench binary; compare with care.

use avservo::config::Config;
use avservo::integrate::{Dopri5, Integrator, OdeSystem};
use avservo::{ClosedLoop, State, N_STATE};
use avservo_bench::fused::Fused;
use avservo_bench::{states_near, trajectory_states, SplitMix};
use std::hint::black_box;

#[inline(never)]
fn sweep<S: OdeSystem<N_STATE>>(sys: &S, states: &[(f64, State)], n: usize) {
    let mut dx = State::zeros();
    for k in 0..n {
        let (t, x) = &states[k % states.len()];
        sys.rhs(black_box(*t), black_box(x), &mut dx);
        black_box(&mut dx);
    }
}

/// A whole 100 s Dopri5 run of the default preset, no-op observer.
#[inline(never)]
fn run<S: OdeSystem<N_STATE>>(sys: &S, x0: &State) {
    let grid: Vec<f64> = (0..=10_000).map(|k| k as f64 * 0.01).collect();
    let st = Dopri5::new(1e-8, 1e-8, 10_000_000)
        .integrate(sys, 0.0, x0, &grid, &mut |_, _, x| {
            black_box(x);
        }, &mut |_| true)
        .unwrap();
    eprintln!("n_rhs {}", st.n_rhs);
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let who = args.get(1).map(String::as_str).unwrap_or("core");
    let n: usize = args.get(2).and_then(|s| s.parse().ok()).unwrap_or(100_000);
    let mut cfg = Config::default_preset();
    cfg.solver.duration = 10.0;
    let traj = trajectory_states(&cfg);
    let states = states_near(&traj, 256, 1e-2, SplitMix(5).next_u64());
    let cl = ClosedLoop::new(&cfg).unwrap();
    let (fu, x0) = Fused::new(&cfg).unwrap();
    match who {
        "core" => sweep(black_box(&cl), &states, n),
        "fused" => sweep(black_box(&fu), &states, n),
        "alt" => {
            for _ in 0..10 {
                let (w0, c0) = (std::time::Instant::now(), cpu());
                sweep(black_box(&cl), &states, n);
                let (wc, cc) = (w0.elapsed().as_secs_f64(), cpu() - c0);
                let (w0, c0) = (std::time::Instant::now(), cpu());
                sweep(black_box(&fu), &states, n);
                let (wf, cf) = (w0.elapsed().as_secs_f64(), cpu() - c0);
                let k = 1e9 / n as f64;
                println!("wall core {:.1} fused {:.1}   cpu core {:.1} fused {:.1} ns", wc * k, wf * k, cc * k, cf * k);
            }
        }
        "run-core" => run(black_box(&cl), &x0),
        "run-fused" => run(black_box(&fu), &x0),
        _ => panic!("core, fused, alt, run-core or run-fused"),
    }
}

fn cpu() -> f64 {
    let mut ts = libc::timespec { tv_sec: 0, tv_nsec: 0 };
    unsafe { libc::clock_gettime(libc::CLOCK_THREAD_CPUTIME_ID, &mut ts) };
    ts.tv_sec as f64 + ts.tv_nsec as f64 / 1e9
}
