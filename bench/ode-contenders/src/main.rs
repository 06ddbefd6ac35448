//! SUNDIALS CVODE and diffsol against the core's integrators on bench/work_precision.py's loop
//! (preset `paper`, gamma_1 = gamma_2 = 1e-5, steady-state filters, 100 s, output every 0.01 s):
//! every contender integrates the same `ClosedLoop` RHS (`OdeSystem<26>` of the core) with the
//! same observer (e_c from `ClosedLoop::signals` at each output time). Error: max |e_c - e_c_ref|
//! [px] against dopri5 at 1e-12 (the work-precision reference, through `simulate`).
//!
//!   scan [rounds]   per method and rtol = atol: RHS evaluations, steps, rejected steps, Jacobians,
//!                   LU/linear setups, error, median thread CPU [ms] over rounds that rotate the
//!                   methods, heap allocations in setup and while integrating, and whether every
//!                   round gave the same e_c bit for bit
//!   behaviour       each method interrupted by `progress` at t >= 50 s, and on an RHS that turns
//!                   non-finite at t >= 30 s: how and where it stops, and the rows it served
//!   versions        the SUNDIALS version of the headers it was built against
//!
//! Run by bench/cvode_scan.py (which builds this crate and writes bench/results.md).

mod count;
mod cvode;
mod dsol;

use avservo::config::Method;
use avservo::error::Divergence;
use avservo::integrate::{Bdf, Dopri5, Integrator, OdeSystem, Stats, Tsit5};
use avservo::{simulate, ClosedLoop, State, N_SIGNALS, N_STATE};

/// One run's counts, how it stopped early (if it did) and its heap allocations.
pub struct Run {
    pub stats: Stats,
    pub stop: Option<(String, f64)>,
    pub allocs_setup: usize,
    pub allocs_run: usize,
}

/// One integration: the system, rtol = atol = tol, the step budget, x(0) at t = 0, the output grid.
pub struct Task<'a, S> {
    pub sys: &'a S,
    pub tol: f64,
    pub max_steps: usize,
    pub x0: &'a State,
    pub t_out: &'a [f64],
}

impl<S: OdeSystem<N_STATE>> Task<'_, S> {
    /// Serves the output times t_out[..] <= 0 with x0; the index of the next one.
    pub fn serve_start(&self, observe: &mut dyn FnMut(usize, f64, &State)) -> usize {
        let mut next = 0;
        while next < self.t_out.len() && self.t_out[next] <= 0.0 {
            observe(next, self.t_out[next], self.x0);
            next += 1;
        }
        next
    }

    /// The core's checks after an accepted step of size h to (t, x): why the run stops, if it does
    /// (a step below 10 eps |t| as `erk`'s StepSizeCollapse, a non-finite state, the system's
    /// `check`, `progress` false).
    pub fn after_step(&self, t: f64, h: f64, x: &State, progress: &mut dyn FnMut(f64) -> bool) -> Option<(String, f64)> {
        let why = if h.abs() < 10.0 * (t.abs() * f64::EPSILON).max(f64::MIN_POSITIVE) {
            format!("StepSizeCollapse h {h:e}")
        } else if !x.iter().all(|v| v.is_finite()) {
            "non-finite state".into()
        } else if let Some(reason) = self.sys.check(t, x) {
            format!("{reason:?}")
        } else if !progress(t) {
            "interrupted".into()
        } else {
            return None;
        };
        Some((why, t))
    }
}

#[derive(Clone, Copy)]
enum M {
    Core(Method),
    Cvode(cvode::Kind),
    Diffsol(dsol::Kind),
}

const METHODS: [(&str, M); 11] = [
    ("dopri5", M::Core(Method::Dopri5)),
    ("tsit5", M::Core(Method::Tsit5)),
    ("bdf", M::Core(Method::Bdf)),
    ("cvode-adams", M::Cvode(cvode::Kind::AdamsFixedPoint)),
    ("cvode-adams-newton", M::Cvode(cvode::Kind::AdamsNewton)),
    ("cvode-bdf", M::Cvode(cvode::Kind::Bdf)),
    ("cvode-bdf-corejac", M::Cvode(cvode::Kind::BdfCoreJac)),
    ("diffsol-bdf", M::Diffsol(dsol::Kind::Bdf)),
    ("diffsol-tr_bdf2", M::Diffsol(dsol::Kind::TrBdf2)),
    ("diffsol-esdirk34", M::Diffsol(dsol::Kind::Esdirk34)),
    ("diffsol-tsit45", M::Diffsol(dsol::Kind::Tsit45)),
];

fn cpu_s() -> f64 {
    let mut ts = libc::timespec { tv_sec: 0, tv_nsec: 0 };
    unsafe { libc::clock_gettime(libc::CLOCK_THREAD_CPUTIME_ID, &mut ts) };
    ts.tv_sec as f64 + ts.tv_nsec as f64 * 1e-9
}

/// Runs method `m` on `sys`: the core's integrators through `Integrator::integrate`, the
/// contenders through their drivers; all with the same observer and progress hooks.
fn run<S: OdeSystem<N_STATE>>(
    m: M,
    sys: &S,
    tol: f64,
    max_steps: usize,
    x0: &State,
    grid: &[f64],
    observe: &mut dyn FnMut(usize, f64, &State),
    progress: &mut dyn FnMut(f64) -> bool,
) -> Run {
    match m {
        M::Core(method) => {
            let a0 = count::allocs();
            let out = match method {
                Method::Dopri5 => Dopri5::new(tol, tol, max_steps).integrate(sys, 0.0, x0, grid, observe, progress),
                Method::Tsit5 => Tsit5::new(tol, tol, max_steps).integrate(sys, 0.0, x0, grid, observe, progress),
                Method::Bdf => Bdf::new(tol, tol, max_steps).integrate(sys, 0.0, x0, grid, observe, progress),
                _ => unreachable!(),
            };
            let a1 = count::allocs();
            let (stats, stop) = match out {
                Ok(s) => (s, None),
                Err(s) => (s.stats, Some((format!("{:?}", s.reason), s.t))),
            };
            Run { stats, stop, allocs_setup: 0, allocs_run: a1 - a0 }
        }
        M::Cvode(k) => cvode::run(&Task { sys, tol, max_steps, x0, t_out: grid }, k, observe, progress),
        M::Diffsol(k) => dsol::run(&Task { sys, tol, max_steps, x0, t_out: grid }, k, observe, progress),
    }
}


/// e_c at every output time of a run of `m` (and the run), from the loop's own signals.
fn e_c_run(m: M, sys: &ClosedLoop, tol: f64, max_steps: usize, x0: &State, grid: &[f64]) -> (Vec<[f64; 2]>, Run, f64) {
    let mut ec = Vec::with_capacity(grid.len());
    let t0 = cpu_s();
    let r = run(m, sys, tol, max_steps, x0, grid, &mut |_, t, x| {
        let mut row = [0.0; N_SIGNALS];
        sys.signals(t, x, &mut row);
        ec.push([row[10], row[11]]);
    }, &mut |_| true);
    let ms = (cpu_s() - t0) * 1e3;
    (ec, r, ms)
}

/// The counter sees Rust's allocations and the C library's, and none in a core run.
fn self_check(sys: &ClosedLoop, x0: &State, grid: &[f64]) {
    let a = count::allocs();
    let v: Vec<f64> = std::hint::black_box(Vec::with_capacity(100));
    assert_eq!(count::allocs() - a, 1, "a Rust Vec is one allocation");
    drop(v);
    let a = count::allocs();
    unsafe {
        let mut ctx = std::ptr::null_mut();
        sundials_sys::SUNContext_Create(std::ptr::null_mut(), &mut ctx);
        let y = sundials_sys::N_VNew_Serial(N_STATE as sundials_sys::sunindextype, ctx);
        sundials_sys::N_VDestroy(y);
        sundials_sys::SUNContext_Free(&mut ctx);
    }
    assert!(count::allocs() - a >= 2, "libsundials' mallocs are counted");
    let (_, r, _) = e_c_run(METHODS[0].1, sys, 1e-6, 1_000_000, x0, &grid[..101]);
    assert_eq!(r.allocs_run, 0, "a core run allocates nothing while integrating");
}

fn scan(rounds: usize) {
    let base = avservo_bench::work_precision_loop();
    let sys = ClosedLoop::new(&base).unwrap();
    let x0 = sys.initial_state(&base);
    let grid = avservo::simulate::output_grid(&base);
    let max_steps = 10_000_000;
    let mut rc = base.clone();
    rc.solver.method = Method::Dopri5;
    rc.solver.rtol = 1e-12;
    rc.solver.atol = 1e-12;
    rc.solver.max_steps = 100_000_000;
    let reference: Vec<[f64; 2]> = simulate(&rc, &mut |_| true).expect("reference").signals.iter().map(|r| [r[10], r[11]]).collect();
    count::counting(true);
    self_check(&sys, &x0, &grid);
    // half decades 1e-3 .. 1e-12; a method stops scanning after two consecutive points at or below
    // 1e-7 px, or after a run whose CPU time exceeds CAP_MS (bench/work_precision.py's rules)
    const CAP_MS: f64 = 4000.0;
    let tols: Vec<f64> = (6..=24).map(|k| 10f64.powf(-(k as f64) / 2.0)).collect();
    let mut active = vec![true; METHODS.len()];
    let mut below = vec![0usize; METHODS.len()];
    println!("method tol n_rhs n_steps n_rejected n_jac n_lu max_err_e_c_px cpu_ms_median allocs_setup allocs_run deterministic stop");
    for tol in tols {
        let idx: Vec<usize> = (0..METHODS.len()).filter(|&i| active[i]).collect();
        if idx.is_empty() {
            break;
        }
        let mut cpu: Vec<Vec<f64>> = vec![Vec::new(); METHODS.len()];
        let mut first: Vec<Option<(Vec<[f64; 2]>, Run)>> = (0..METHODS.len()).map(|_| None).collect();
        let mut same = vec![true; METHODS.len()];
        for r in 0..rounds {
            for k in 0..idx.len() {
                let i = idx[(k + r) % idx.len()];
                let (ec, run, ms) = e_c_run(METHODS[i].1, &sys, tol, max_steps, &x0, &grid);
                cpu[i].push(ms);
                match &first[i] {
                    None => first[i] = Some((ec, run)),
                    Some((ec0, run0)) => {
                        let bits = |v: &Vec<[f64; 2]>| v.iter().flat_map(|p| [p[0].to_bits(), p[1].to_bits()]).collect::<Vec<u64>>();
                        same[i] &= bits(ec0) == bits(&ec) && run0.stats == run.stats;
                    }
                }
            }
        }
        for &i in &idx {
            let (ec, run) = first[i].as_ref().unwrap();
            let err = if ec.len() == reference.len() {
                ec.iter().zip(&reference).map(|(a, b)| (a[0] - b[0]).abs().max((a[1] - b[1]).abs())).fold(0.0, |m: f64, e| if e.is_nan() { f64::INFINITY } else { m.max(e) })
            } else {
                f64::INFINITY
            };
            cpu[i].sort_by(f64::total_cmp);
            let med = cpu[i][cpu[i].len() / 2];
            let s = run.stats;
            let stop = match &run.stop {
                None => "-".to_string(),
                Some((why, t)) => format!("{}@{t:.4}", why.replace(' ', "_")),
            };
            println!(
                "{} {tol:.3e} {} {} {} {} {} {err:.3e} {med:.2} {} {} {} {stop}",
                METHODS[i].0, s.n_rhs, s.n_accepted, s.n_rejected, s.n_jac, s.n_lu, run.allocs_setup, run.allocs_run, same[i] as u8
            );
            below[i] = if err <= 1e-7 { below[i] + 1 } else { 0 };
            if below[i] >= 2 || med > CAP_MS || run.stop.is_some() {
                active[i] = false;
            }
        }
    }
}

/// The loop with an RHS that is NaN from t_bad on (a blow-up as the explicit pairs' tests make).
struct Poisoned<'a> {
    inner: &'a ClosedLoop,
    t_bad: f64,
}

impl OdeSystem<N_STATE> for Poisoned<'_> {
    fn rhs(&self, t: f64, x: &State, dx: &mut State) {
        self.inner.rhs(t, x, dx);
        if t >= self.t_bad {
            dx[0] = f64::NAN;
        }
    }
    fn check(&self, t: f64, x: &State) -> Option<Divergence> {
        self.inner.check(t, x)
    }
}

fn behaviour() {
    let base = avservo_bench::work_precision_loop();
    let sys = ClosedLoop::new(&base).unwrap();
    let x0 = sys.initial_state(&base);
    let grid = avservo::simulate::output_grid(&base);
    let tol = 1e-6;
    println!("method case stop t_stop rows_served last_row_t");
    for (name, m) in METHODS {
        let mut rows = 0usize;
        let mut last = f64::NAN;
        let r = run(m, &sys, tol, 10_000_000, &x0, &grid, &mut |_, t, _| {
            rows += 1;
            last = t;
        }, &mut |t| t < 50.0);
        let (why, t) = r.stop.unwrap_or(("completed".into(), f64::NAN));
        println!("{name} interrupt@50 {} {t:.6} {rows} {last:.2}", why.replace(' ', "_"));
        let bad = Poisoned { inner: &sys, t_bad: 30.0 };
        let (mut rows, mut last, mut finite) = (0usize, f64::NAN, true);
        let r = run(m, &bad, tol, 1_000_000, &x0, &grid, &mut |_, t, x| {
            rows += 1;
            last = t;
            finite &= x.iter().all(|v| v.is_finite());
        }, &mut |_| true);
        let (why, t) = r.stop.unwrap_or(("completed".into(), f64::NAN));
        println!("{name} nan-rhs@30 {}{} {t:.6} {rows} {last:.2}", why.replace(' ', "_"), if finite { "" } else { "(non-finite_rows_served)" });
    }
}

fn main() {
    let mut args = std::env::args().skip(1);
    match args.next().as_deref() {
        Some("scan") => scan(args.next().and_then(|a| a.parse().ok()).unwrap_or(3)),
        Some("behaviour") => behaviour(),
        Some("versions") => println!(
            "sundials_headers {}.{}.{}",
            sundials_sys::SUNDIALS_VERSION_MAJOR,
            sundials_sys::SUNDIALS_VERSION_MINOR,
            sundials_sys::SUNDIALS_VERSION_PATCH
        ),
        _ => {
            eprintln!("usage: ode-contenders scan [rounds] | behaviour | versions");
            std::process::exit(2);
        }
    }
}
