//! The hot paths allocate nothing: Controller::step, ClosedLoop's RHS, and a whole adaptive (dopri5, tsit5, dop853, bdf, adams, lsoda) or Rk4
//! integration of the closed loop (no-op observer and progress).
//!
//! A counting global allocator counts only on the thread inside `count_allocs`, so the harness
//! and tests running in parallel threads do not pollute the count.

use avservo::config::Config;

use avservo::integrate::{Bdf, Dop853, Dopri5, Integrator, Multistep, OdeSystem, Rk4, Tsit5};
use avservo::{ClosedLoop, State};
use nalgebra::Vector2;
use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;
use std::hint::black_box;
use std::sync::atomic::{AtomicUsize, Ordering};

struct Counting;

static ALLOCS: AtomicUsize = AtomicUsize::new(0);

thread_local! {
    // const-initialized, no destructor: safe to touch from inside the allocator
    static COUNTING: Cell<bool> = const { Cell::new(false) };
}

fn note() {
    if COUNTING.with(|c| c.get()) {
        ALLOCS.fetch_add(1, Ordering::Relaxed);
    }
}

unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        note();
        unsafe { System.alloc(layout) }
    }
    unsafe fn alloc_zeroed(&self, layout: Layout) -> *mut u8 {
        note();
        unsafe { System.alloc_zeroed(layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        note();
        unsafe { System.realloc(ptr, layout, new_size) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        unsafe { System.dealloc(ptr, layout) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

/// Serializes the measured regions (ALLOCS is shared).
static LOCK: std::sync::Mutex<()> = std::sync::Mutex::new(());

/// Heap allocations (alloc, alloc_zeroed, realloc) made by this thread inside `f`.
fn count_allocs<R>(f: impl FnOnce() -> R) -> (R, usize) {
    let _g = LOCK.lock().unwrap_or_else(|e| e.into_inner());
    let before = ALLOCS.load(Ordering::SeqCst);
    COUNTING.with(|c| c.set(true));
    let r = f();
    COUNTING.with(|c| c.set(false));
    (r, ALLOCS.load(Ordering::SeqCst) - before)
}

fn setup() -> (Config, ClosedLoop, State) {
    let cfg = Config::default_preset();
    let cl = ClosedLoop::new(&cfg).unwrap();
    let x0 = cl.initial_state(&cfg);
    (cfg, cl, x0)
}

#[test]
fn counter_sees_allocations() {
    let (_, n) = count_allocs(|| black_box(vec![1.0f64; 8]));
    assert_eq!(n, 1);
}

#[test]
fn sampled_controller_step_allocates_nothing() {
    let (cfg, cl, x0) = setup();
    let q = Vector2::new(x0[0], x0[1]);
    let qdot = Vector2::new(0.1, -0.2);
    let y_c = cl.camera.project(&cl.arm.forward_kinematics(&q));
    let mut ctrl = avservo::paper_sampled::supervised_paper(&cfg).unwrap();
    let (tau, n) = count_allocs(|| {
        let mut tau = Vector2::zeros();
        for k in 0..10_000u64 {
            let frame = (k % 16 == 0).then_some(&y_c);
            tau += ctrl.step(black_box(k * 1_000_000), black_box(&q), black_box(&qdot), frame);
        }
        tau
    });
    assert!(tau.iter().all(|v| v.is_finite()));
    assert!(ctrl.events.is_empty(), "{:?}", ctrl.events);
    assert_eq!(n, 0, "10,000 Supervised<SampledPaper>::step calls allocated {n} times");
}

#[test]
fn every_controller_kind_steps_without_allocating() {
    use avservo::config::ControllerKind::*;
    for kind in [Paper, Kelly, Ibvs, Broyden, AdaptiveJacobian] {
        let (mut cfg, cl, x0) = setup();
        cfg.sampling.mode = avservo::config::LoopMode::Sampled;
        cfg.controller.kind = kind;
        if kind == Paper {
            cfg.robust.leakage = avservo::config::Leakage::Sigma;
            cfg.robust.sigma_theta = 0.1;
            cfg.robust.dead_zone_e = 0.5;
        }
        let q = Vector2::new(x0[0], x0[1]);
        let y_c = cl.camera.project(&cl.arm.forward_kinematics(&q));
        let mut ctrl = avservo::controller_kind::supervised(&cfg).unwrap();
        let (tau, n) = count_allocs(|| {
            let mut tau = Vector2::zeros();
            for k in 0..10_000u64 {
                let qk = q + Vector2::new(1e-5 * k as f64, -1e-5 * k as f64);
                let frame = (k % 16 == 0).then_some(&y_c);
                tau += ctrl.step(black_box(k * 1_000_000), black_box(&qk), black_box(&Vector2::new(0.01, -0.01)), frame);
            }
            tau
        });
        assert!(tau.iter().all(|v| v.is_finite()), "{kind:?}");
        assert_eq!(n, 0, "10,000 steps of {kind:?} allocated {n} times");
    }
}

#[test]
fn hybrid_run_allocates_nothing_after_setup() {
    // 1 s of the sampled loop with noise, drops and latency; the output grid and the frame log
    // are reserved before the run, the recorder is a no-op
    let mut cfg = Config::default_preset();
    cfg.sampling.mode = avservo::config::LoopMode::Sampled;
    cfg.vision.rate = 250.0;
    cfg.vision.noise_std = 0.3;
    cfg.vision.latency = 0.001;
    cfg.vision.drop_rate = 0.05;
    cfg.encoder.counts_per_rev = 1 << 20;
    cfg.encoder.velocity = avservo::config::VelocitySource::Difference;
    cfg.encoder.velocity_cutoff = 100.0;
    let mut lp = avservo::simulate::hybrid_loop(&cfg, &avservo::resolve::resolve(&cfg).unwrap());
    let grid: Vec<f64> = (0..=100).map(|k| k as f64 * 0.01).collect();
    lp.frames.reserve(300);
    let (r, n) = count_allocs(|| lp.run(1_000_000_000, &grid, &mut |row| { black_box(row.q); }, &mut |_| true));
    r.unwrap();
    assert_eq!(lp.ticks, 1001);
    assert_eq!(n, 0, "a 1 s hybrid run allocated {n} times");
}

#[test]
fn a_hybrid_run_with_the_rk4_plant_allocates_nothing() {
    // the same 1 s sampled run as above with sampling.plant_rk4_step = 1 ms, rows also inside segments
    let mut cfg = Config::default_preset();
    cfg.sampling.mode = avservo::config::LoopMode::Sampled;
    cfg.sampling.plant_rk4_step = 1e-3;
    cfg.vision.rate = 250.0;
    cfg.vision.noise_std = 0.3;
    cfg.vision.latency = 0.001;
    cfg.vision.drop_rate = 0.05;
    let sys = avservo::resolve::resolve(&cfg).unwrap();
    let mut lp = avservo::simulate::hybrid_loop_with(&cfg, &sys, avservo::simulate::arm_plant_rk4(&cfg, &sys));
    let grid: Vec<f64> = (0..=400).map(|k| k as f64 * 0.0025 + 0.0001).filter(|t| *t <= 1.0).collect();
    lp.frames.reserve(300);
    let mut rows = 0usize;
    let (r, n) = count_allocs(|| lp.run(1_000_000_000, &grid, &mut |row| { black_box(row.q); rows += 1; }, &mut |_| true));
    r.unwrap();
    assert_eq!(lp.ticks, 1001);
    assert_eq!(rows, grid.len());
    let st = avservo::blocks::SteppedPlant::stats(&lp.plant);
    assert!(st.n_rhs > 4 * 1000, "{st:?}");
    assert_eq!(n, 0, "a 1 s hybrid run with the rk4 plant allocated {n} times");
}

#[test]
fn closed_loop_rhs_allocates_nothing() {
    let (_, cl, x0) = setup();
    let (acc, n) = count_allocs(|| {
        let mut dx = State::zeros();
        let mut acc = 0.0;
        for k in 0..10_000 {
            let mut x = x0;
            x[2] = 1e-4 * k as f64;
            cl.rhs(black_box(k as f64 * 1e-3), black_box(&x), &mut dx);
            acc += dx[3];
        }
        acc
    });
    assert!(acc.is_finite());
    assert_eq!(n, 0, "10,000 ClosedLoop rhs calls allocated {n} times");
}

/// Allocations while `integ` integrates the closed loop over 1 s with a no-op observer.
fn count_run(integ: &mut impl Integrator<{ avservo::N_STATE }>, cl: &ClosedLoop, x0: &State) -> (avservo::integrate::Stats, usize) {
    let grid: Vec<f64> = (0..=100).map(|k| k as f64 * 0.01).collect();
    count_allocs(|| {
        integ
            .integrate(cl, 0.0, x0, &grid, &mut |_, _, x| {
                black_box(x);
            }, &mut |_| true)
            .unwrap()
    })
}

#[test]
fn adaptive_closed_loop_runs_allocate_nothing() {
    let (cfg, cl, x0) = setup();
    let (rt, at, ms) = (cfg.solver.rtol, cfg.solver.atol, cfg.solver.max_steps);
    for (name, (stats, n)) in [
        ("dopri5", count_run(&mut Dopri5::new(rt, at, ms), &cl, &x0)),
        ("tsit5", count_run(&mut Tsit5::new(rt, at, ms), &cl, &x0)),
        ("dop853", count_run(&mut Dop853::new(rt, at, ms), &cl, &x0)),
        // Jacobian, LU and differences on the stack too
        ("bdf", count_run(&mut Bdf::new(rt, at, ms), &cl, &x0)),
        ("adams", count_run(&mut Multistep::adams(rt, at, ms), &cl, &x0)),
        ("lsoda", count_run(&mut Multistep::lsoda(rt, at, ms), &cl, &x0)),
    ] {
        assert!(stats.n_accepted > 10, "{name}: {stats:?}");
        assert_eq!(n, 0, "{name} over 1 s ({} steps) allocated {n} times", stats.n_accepted);
    }
}

#[test]
fn rk4_closed_loop_run_allocates_nothing() {
    let (_, cl, x0) = setup();
    let (stats, n) = count_run(&mut Rk4 { dt: 1e-3, max_steps: 10_000_000 }, &cl, &x0);
    assert_eq!(stats.n_accepted, 1000);
    assert_eq!(n, 0, "Rk4 over 1 s allocated {n} times");
}

#[test]
fn real_camera_variant_steps_and_runs_without_allocating() {
    // issue 17: the exposure histories, the predictor, the implicit adaptation and the
    // identification start allocate only at construction
    for (vs, theta0) in [
        (avservo::config::VsUpdate::EveryTick, avservo::config::Theta0::Identify),
        (avservo::config::VsUpdate::OnFrame, avservo::config::Theta0::Guess),
    ] {
        let mut cfg = Config::real_camera();
        cfg.sampling.vs_update = vs;
        cfg.start.theta0 = theta0;
        cfg.start.guess_scale = Some(-920.0);
        cfg.start.guess_phi = 0.9;
        cfg.vision.latency = 2.0 / 60.0;
        if vs == avservo::config::VsUpdate::EveryTick {
            cfg.adaptation.discretization = avservo::config::Discretization::Euler;
            cfg.adaptation.normalized = true;
            cfg.adaptation.mu_theta = 1e-6;
        }
        let mut lp = avservo::simulate::hybrid_loop(&cfg, &avservo::resolve::resolve(&cfg).unwrap());
        let grid: Vec<f64> = (0..=100).map(|k| k as f64 * 0.01).collect();
        lp.frames.reserve(300);
        let (r, n) = count_allocs(|| lp.run(1_000_000_000, &grid, &mut |row| { black_box(row.q); }, &mut |_| true));
        r.unwrap();
        assert_eq!(lp.ticks, 1001);
        assert!(lp.ctrl.ctrl.started(), "{vs:?}: the controller started after the identification");
        assert_eq!(n, 0, "a 1 s real_camera run ({vs:?}, {theta0:?}) allocated {n} times");
    }
}
