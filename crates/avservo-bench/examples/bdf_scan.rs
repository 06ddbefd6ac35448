//! The multistep methods (BDF, Adams, LSODA's switching) against the explicit pairs on bench/work_precision.py's loop (preset `paper`, gamma_1 =
//! gamma_2 = 1e-5, steady-state filters, 100 s, output every 0.01 s): per tolerance the RHS
//! evaluations, Jacobians, LU factorizations, method switches, max |e_c - e_c_ref| [px] against dopri5 at 1e-12
//! (the work-precision reference) and the median thread CPU time of `simulate` over rounds that
//! rotate the methods.
//!
//!   nice -n 10 cargo run --release -p avservo-bench --example bdf_scan [rounds]

use avservo::config::{FilterInit, Method};
use avservo::integrate::{Bdf, Integrator, OdeSystem, Stats};
use avservo::{simulate, ClosedLoop, Config, State, Trajectory, N_STATE};

fn cpu_s() -> f64 {
    let mut ts = libc::timespec { tv_sec: 0, tv_nsec: 0 };
    unsafe { libc::clock_gettime(libc::CLOCK_THREAD_CPUTIME_ID, &mut ts) };
    ts.tv_sec as f64 + ts.tv_nsec as f64 * 1e-9
}

fn e_c(tr: &Trajectory) -> Vec<[f64; 2]> {
    tr.signals.iter().map(|r| [r[10], r[11]]).collect()
}

/// The loop with the provided forward-difference Jacobian (`OdeSystem::jacobian`'s default, 26 RHS)
/// in place of its analytic one.
struct FdJacobian<'a>(&'a ClosedLoop);
impl OdeSystem<N_STATE> for FdJacobian<'_> {
    fn rhs(&self, t: f64, x: &State, dx: &mut State) {
        self.0.rhs(t, x, dx);
    }
    fn check(&self, t: f64, x: &State) -> Option<avservo::Divergence> {
        self.0.check(t, x)
    }
}

/// The loop integrated by the BDF called directly: `reuse_lu` false is scipy's rule (a new LU at
/// every step-size or order change); `fd` uses forward differences for the Jacobian. Its e_c on the
/// grid, statistics and thread CPU time [ms].
fn direct(cfg: &Config, reuse_lu: bool, fd: bool) -> (Vec<[f64; 2]>, Stats, f64) {
    let sys = ClosedLoop::new(cfg).unwrap();
    let x0 = sys.initial_state(cfg);
    let grid = avservo::simulate::output_grid(cfg);
    let mut ec = Vec::with_capacity(grid.len());
    let mut bdf = Bdf { reuse_lu, ..Bdf::new(cfg.solver.rtol, cfg.solver.atol, cfg.solver.max_steps) };
    let mut observe = |_: usize, t: f64, x: &State| {
        let mut row = [0.0; avservo::N_SIGNALS];
        sys.signals(t, x, &mut row);
        ec.push([row[10], row[11]]);
    };
    let t0 = cpu_s();
    let st = if fd { bdf.integrate(&FdJacobian(&sys), 0.0, &x0, &grid, &mut observe, &mut |_| true) } else { bdf.integrate(&sys, 0.0, &x0, &grid, &mut observe, &mut |_| true) }.unwrap();
    let ms = (cpu_s() - t0) * 1e3;
    (ec, st, ms)
}

fn main() {
    let rounds: usize = std::env::args().nth(1).and_then(|a| a.parse().ok()).unwrap_or(3);
    let mut base = Config::preset("paper").unwrap();
    base.control.gamma_1 = 1e-5;
    base.control.gamma_2 = 1e-5;
    base.initial.filters = FilterInit::SteadyState;
    base.solver.duration = 100.0;
    base.solver.output_dt = 0.01;
    let mut rc = base.clone();
    rc.solver.method = Method::Dopri5;
    rc.solver.rtol = 1e-12;
    rc.solver.atol = 1e-12;
    rc.solver.max_steps = 100_000_000;
    let reference = e_c(&simulate(&rc, &mut |_| true).expect("reference"));
    let tols = [1e-3, 10f64.powf(-3.5), 1e-4, 10f64.powf(-4.5), 1e-5, 10f64.powf(-5.5), 1e-6, 1e-7, 1e-8, 1e-9, 1e-10, 1e-11];
    let methods = [("dopri5", Method::Dopri5), ("tsit5", Method::Tsit5), ("bdf", Method::Bdf), ("adams", Method::Adams), ("lsoda", Method::Lsoda)];
    println!("method tol n_rhs n_steps n_rejected n_jac n_lu n_switches max_err_e_c_px cpu_ms_median");
    for tol in tols {
        let mut cpu: Vec<Vec<f64>> = vec![Vec::new(); methods.len()];
        let mut last: Vec<Option<Trajectory>> = vec![None; methods.len()];
        for r in 0..rounds {
            for k in 0..methods.len() {
                let i = (k + r) % methods.len();
                let mut c = base.clone();
                c.solver.method = methods[i].1;
                c.solver.rtol = tol;
                c.solver.atol = tol;
                let t0 = cpu_s();
                let tr = simulate(&c, &mut |_| true).expect("run");
                cpu[i].push((cpu_s() - t0) * 1e3);
                last[i] = Some(tr);
            }
        }
        for (i, (name, _)) in methods.iter().enumerate() {
            let tr = last[i].as_ref().unwrap();
            let err = e_c(tr).iter().zip(&reference).map(|(a, b)| (a[0] - b[0]).abs().max((a[1] - b[1]).abs())).fold(0.0, f64::max);
            cpu[i].sort_by(f64::total_cmp);
            let s = tr.stats;
            println!("{name} {tol:.3e} {} {} {} {} {} {} {err:.3e} {:.2}", s.n_rhs, s.n_accepted, s.n_rejected, s.n_jac, s.n_lu, s.n_switches, cpu[i][cpu[i].len() / 2]);
        }
        let mut c = base.clone();
        c.solver.rtol = tol;
        c.solver.atol = tol;
        for (name, reuse_lu, fd) in [("bdf-scipy-lu-rule", false, false), ("bdf-fd-jacobian", true, true)] {
            // median CPU time over the rounds, as the methods above
            let mut ms = Vec::new();
            let mut last = None;
            for _ in 0..rounds {
                let (ec, s, t) = direct(&c, reuse_lu, fd);
                ms.push(t);
                last = Some((ec, s));
            }
            ms.sort_by(f64::total_cmp);
            let (ec, s) = last.unwrap();
            let err = ec.iter().zip(&reference).map(|(a, b)| (a[0] - b[0]).abs().max((a[1] - b[1]).abs())).fold(0.0, f64::max);
            println!("{name} {tol:.3e} {} {} {} {} {} {} {err:.3e} {:.2}", s.n_rhs, s.n_accepted, s.n_rejected, s.n_jac, s.n_lu, s.n_switches, ms[ms.len() / 2]);
        }
    }
}
