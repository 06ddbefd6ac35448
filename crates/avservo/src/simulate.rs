//! Closed-loop simulation driver: output grid, recorded signals, statistics, partial results.

use crate::blocks::{Controller, CtrlSignals, SteppedPlant};
use crate::closed_loop::ClosedLoop;
use crate::config::{Config, ControllerKind, LoopMode, Method};
use crate::controller_kind::{supervised_of, AnyController};
use crate::error::{AvError, Divergence, RunError};
use crate::hybrid_loop::{HybridLoop, Row};
use crate::integrate::{DormandPrince54, DormandPrince853, Erk, Integrator, Multistep, Rk4, Stats, Stopped, Tableau, Tsitouras54};
use crate::plant::{ArmPlant, Integrated};
use crate::plant_fixed::FixedStepped;
use crate::resolve::{resolve, Resolved};
use crate::sensors::{CameraSensor, Encoders, Frame};
use crate::signals::{signal_name, val, Selection, Signals, N_SIGNALS};
use crate::state::{join, N_STATE};
use crate::supervisor::Event;

pub use crate::resolve::Setup;

/// Recorded run: when every signal is recorded (the default), `signals` holds one row of
/// N_SIGNALS values (SIGNAL_LAYOUT) per output time; a run that records the subset `selection`
/// leaves it empty and holds `selection.width()` values per output time in `picked` (row-major).
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Trajectory {
    pub t: Vec<f64>,
    pub signals: Vec<[f64; N_SIGNALS]>,
    pub selection: Selection,
    pub picked: Vec<f64>,
    /// integrated state at each output time (STATE_LAYOUT)
    pub states: Vec<[f64; N_STATE]>,
    pub stats: Stats,
    pub setup: Setup,
    /// wall time of this run [s], measured in the core (per run, also inside a batch)
    pub wall_time_s: f64,
    /// sampled mode: every camera exposure, every supervisor event, the controller ticks
    pub frames: Vec<Frame>,
    pub events: Vec<Event>,
    pub ticks: u64,
}

/// A run that failed, with its partial trajectory (`error::RunError`).
pub type SimError = RunError<Trajectory>;

/// Output grid: solver.t_eval, or 0, output_dt, ..., duration (duration always included).
pub fn output_grid(cfg: &Config) -> Vec<f64> {
    if let Some(te) = &cfg.solver.t_eval {
        return te.clone();
    }
    let s = &cfg.solver;
    let n = (s.duration / s.output_dt + 1e-9).floor() as usize;
    let mut t: Vec<f64> = (0..=n).map(|k| k as f64 * s.output_dt).collect();
    if s.duration - t[n] > 1e-9 * s.duration {
        t.push(s.duration);
    } else {
        t[n] = s.duration;
    }
    t
}

/// Bytes a run reserves before it starts: per output row its time, signals and states; in sampled
/// mode the frame log.
pub fn memory_needed(cfg: &Config, n_rows: usize) -> usize {
    memory_needed_for(cfg, n_rows, Selection::ALL)
}

/// [`memory_needed`] of a run that records the signals of `sel`.
pub fn memory_needed_for(cfg: &Config, n_rows: usize, sel: Selection) -> usize {
    let row = std::mem::size_of::<f64>() * (2 + sel.width()) + std::mem::size_of::<[f64; N_STATE]>();
    let frames = if cfg.sampling.mode == LoopMode::Sampled { (cfg.solver.duration * cfg.vision.rate) as usize + 2 } else { 0 };
    n_rows.saturating_mul(row).saturating_add(frames.saturating_mul(std::mem::size_of::<Frame>()))
}

/// A trajectory with room for `n` rows (and the frame log) and the setup `sys` resolved from
/// `cfg`; a config error naming the output grid when the memory cannot be had (instead of an abort).
fn empty_trajectory(sys: &Resolved, cfg: &Config, n: usize, sel: Selection) -> Result<Trajectory, AvError> {
    let mut traj = Trajectory { setup: sys.setup(), selection: sel, ..Default::default() };
    let n_frames = if cfg.sampling.mode == LoopMode::Sampled { (cfg.solver.duration * cfg.vision.rate) as usize + 2 } else { 0 };
    let (n_full, n_picked) = if sel.is_all() { (n, 0) } else { (0, n.saturating_mul(sel.width())) };
    let ok = traj.t.try_reserve_exact(n).is_ok()
        && traj.signals.try_reserve_exact(n_full).is_ok()
        && traj.picked.try_reserve_exact(n_picked).is_ok()
        && traj.states.try_reserve_exact(n).is_ok()
        && traj.frames.try_reserve_exact(n_frames).is_ok();
    if !ok {
        return Err(out_of_memory(cfg, n, sel));
    }
    Ok(traj)
}

fn out_of_memory(cfg: &Config, n: usize, sel: Selection) -> AvError {
    let (field, value) = match &cfg.solver.t_eval {
        Some(te) => ("solver.t_eval", format!("{} times", te.len())),
        None => ("solver.output_dt", cfg.solver.output_dt.to_string()),
    };
    AvError::range(field, value, &format!("small enough for memory: {n} output rows need {:.3e} bytes, which could not be allocated", memory_needed_for(cfg, n, sel) as f64))
}

/// The output grid of `cfg`, or a config error when it cannot be allocated.
fn try_output_grid(cfg: &Config, sel: Selection) -> Result<Vec<f64>, AvError> {
    let n = match &cfg.solver.t_eval {
        Some(te) => te.len(),
        None => (cfg.solver.duration / cfg.solver.output_dt + 1e-9).floor() as usize + 2,
    };
    let mut probe: Vec<f64> = Vec::new();
    if probe.try_reserve_exact(n).is_err() {
        return Err(out_of_memory(cfg, n, sel));
    }
    drop(probe);
    Ok(output_grid(cfg))
}

/// Runs the closed loop of `cfg`. `progress(fraction)` is called as the run advances; returning
/// false interrupts it (the partial result is kept).
pub fn simulate(cfg: &Config, progress: &mut dyn FnMut(f64) -> bool) -> Result<Trajectory, SimError> {
    simulate_recording(cfg, Selection::ALL, progress)
}

/// [`simulate`] recording only the signals of `sel` (the loop computes only what they need).
pub fn simulate_recording(cfg: &Config, sel: Selection, progress: &mut dyn FnMut(f64) -> bool) -> Result<Trajectory, SimError> {
    let start = std::time::Instant::now();
    let sys = resolve(cfg)?;
    let grid = try_output_grid(cfg, sel)?;
    let mut traj = empty_trajectory(&sys, cfg, grid.len(), sel)?;
    if cfg.sampling.mode == LoopMode::Sampled {
        if cfg.sampling.plant_rk4_step > 0.0 {
            let lp = hybrid_loop_with(cfg, &sys, arm_plant_rk4(cfg, &sys));
            return simulate_sampled(cfg, &sys, &grid, traj, start, lp, progress);
        }
        // the arm integrated by the configured pair (rk4 is refused in sampled mode by validate)
        return match cfg.solver.method {
            Method::Tsit5 => {
                let lp = hybrid_loop_with(cfg, &sys, arm_plant::<Tsitouras54, 7, 0>(cfg, &sys));
                simulate_sampled(cfg, &sys, &grid, traj, start, lp, progress)
            }
            Method::Dop853 => {
                let lp = hybrid_loop_with(cfg, &sys, arm_plant::<DormandPrince853, 13, 10>(cfg, &sys));
                simulate_sampled(cfg, &sys, &grid, traj, start, lp, progress)
            }
            Method::Dopri5 | Method::Rk4 | Method::Bdf | Method::Adams | Method::Lsoda => simulate_sampled(cfg, &sys, &grid, traj, start, hybrid_loop(cfg, &sys), progress),
        };
    }
    let (x0, sys) = (sys.x0, ClosedLoop::of(&sys));
    let duration = cfg.solver.duration;
    let mut observe = |_k: usize, t: f64, x: &nalgebra::SVector<f64, N_STATE>| {
        if sel.is_all() {
            let mut row = [0.0; N_SIGNALS];
            sys.signals(t, x, &mut row);
            traj.signals.push(row);
        } else {
            sys.signals_selected(t, x, sel, &mut traj.picked);
        }
        traj.t.push(t);
        traj.states.push(x.data.0[0]);
    };
    let mut prog = |t: f64| progress(t / duration);
    let out = match cfg.solver.method {
        Method::Dopri5 => erk::<DormandPrince54>(cfg).integrate(&sys, 0.0, &x0, &grid, &mut observe, &mut prog),
        Method::Tsit5 => erk::<Tsitouras54>(cfg).integrate(&sys, 0.0, &x0, &grid, &mut observe, &mut prog),
        Method::Dop853 => erk::<DormandPrince853>(cfg).integrate(&sys, 0.0, &x0, &grid, &mut observe, &mut prog),
        Method::Bdf => Multistep::new(cfg.solver.rtol, cfg.solver.atol, cfg.solver.max_steps).integrate(&sys, 0.0, &x0, &grid, &mut observe, &mut prog),
        Method::Adams => Multistep::adams(cfg.solver.rtol, cfg.solver.atol, cfg.solver.max_steps).integrate(&sys, 0.0, &x0, &grid, &mut observe, &mut prog),
        Method::Lsoda => Multistep::lsoda(cfg.solver.rtol, cfg.solver.atol, cfg.solver.max_steps).integrate(&sys, 0.0, &x0, &grid, &mut observe, &mut prog),
        Method::Rk4 => Rk4 { dt: cfg.solver.dt, max_steps: cfg.solver.max_steps }.integrate(&sys, 0.0, &x0, &grid, &mut observe, &mut prog),
    };
    match out {
        Ok(stats) => {
            traj.stats = stats;
            traj.wall_time_s = start.elapsed().as_secs_f64();
            finished(traj, false)
        }
        Err(Stopped { reason, t, stats }) => {
            traj.stats = stats;
            traj.wall_time_s = start.elapsed().as_secs_f64();
            Err(SimError::Diverged { reason, t, partial: Box::new(traj) })
        }
    }
}

/// The first row with a non-finite signal: infinite anywhere, or NaN in the continuous loop (the
/// sampled loop has NaN by design: controller signals before the first frame, a baseline's absent
/// signals). Its time and the signal's name.
fn first_non_finite(traj: &Trajectory, nan_allowed: bool) -> Option<(f64, &'static str)> {
    let bad = |v: &f64| v.is_infinite() || (!nan_allowed && v.is_nan());
    for (t, row) in traj.t.iter().zip(&traj.signals) {
        if let Some(j) = row.iter().position(bad) {
            return signal_name(j).map(|name| (*t, name));
        }
    }
    let w = traj.selection.width();
    if w > 0 {
        for (t, row) in traj.t.iter().zip(traj.picked.chunks_exact(w)) {
            if let Some(j) = row.iter().position(bad) {
                return traj.selection.name_of(j).map(|name| (*t, name));
            }
        }
    }
    None
}

/// A finished run whose signals are not all finite is reported as stopped there.
fn finished(traj: Trajectory, nan_allowed: bool) -> Result<Trajectory, SimError> {
    match first_non_finite(&traj, nan_allowed) {
        None => Ok(traj),
        Some((t, name)) => Err(SimError::Diverged { reason: Divergence::NonFiniteSignal { name }, t, partial: Box::new(traj) }),
    }
}

/// The adaptive pair T with the config's tolerances and step budget.
fn erk<T>(cfg: &Config) -> Erk<T> {
    Erk::new(cfg.solver.rtol, cfg.solver.atol, cfg.solver.max_steps)
}

/// The analytic arm of `cfg` from its initial state, integrated by the pair T.
fn arm_plant<T: Tableau<S, W>, const S: usize, const W: usize>(cfg: &Config, sys: &Resolved) -> Integrated<ArmPlant, 4, T, S, W> {
    Integrated::new(ArmPlant { arm: sys.arm, singular_tol: sys.singular_tol }, erk::<T>(cfg), 0.0, &sys.arm_x0())
}

/// The analytic arm of `cfg` from its initial state, advanced by classic RK4 steps of at most
/// `sampling.plant_rk4_step` between events.
pub fn arm_plant_rk4(cfg: &Config, sys: &Resolved) -> FixedStepped<ArmPlant, 4> {
    FixedStepped::new(ArmPlant { arm: sys.arm, singular_tol: sys.singular_tol }, cfg.sampling.plant_rk4_step, cfg.solver.max_steps, 0.0, &sys.arm_x0())
}

/// The hybrid loop of `cfg`, resolved as `sys` (docs/architecture.md): the analytic arm, the camera sensor, the
/// encoders and the supervised controller of `controller.kind`.
pub fn hybrid_loop(cfg: &Config, sys: &Resolved) -> HybridLoop<Integrated<ArmPlant, 4>, AnyController> {
    hybrid_loop_with(cfg, sys, arm_plant::<DormandPrince54, 7, 0>(cfg, sys))
}

/// The hybrid loop of `cfg` on another plant (e.g. a physics engine driven from Python).
pub fn hybrid_loop_with<P: SteppedPlant>(cfg: &Config, sys: &Resolved, plant: P) -> HybridLoop<P, AnyController> {
    HybridLoop {
        plant,
        camera: sys.camera,
        kinematics: sys.arm,
        sensor: CameraSensor::new(&cfg.vision, cfg.sampling.seed),
        encoders: Encoders::new(&cfg.encoder, 1.0 / cfg.sampling.controller_rate),
        ctrl: supervised_of(sys, cfg),
        rate_c: cfg.sampling.controller_rate,
        frames: Vec::new(),
        ticks: 0,
    }
}

/// The sampled loop of `cfg` on `plant` instead of the analytic arm (`sampling.mode` is ignored:
/// a stepped plant needs the hybrid loop).
pub fn simulate_with_plant<P: SteppedPlant>(cfg: &Config, plant: P, progress: &mut dyn FnMut(f64) -> bool) -> Result<Trajectory, SimError> {
    simulate_with_plant_recording(cfg, plant, Selection::ALL, progress)
}

/// [`simulate_with_plant`] recording only the signals of `sel`.
pub fn simulate_with_plant_recording<P: SteppedPlant>(cfg: &Config, plant: P, sel: Selection, progress: &mut dyn FnMut(f64) -> bool) -> Result<Trajectory, SimError> {
    let start = std::time::Instant::now();
    let sys = resolve(cfg)?;
    let grid = try_output_grid(cfg, sel)?;
    let traj = empty_trajectory(&sys, cfg, grid.len(), sel)?;
    let lp = hybrid_loop_with(cfg, &sys, plant);
    simulate_sampled(cfg, &sys, &grid, traj, start, lp, progress)
}

fn simulate_sampled<P: SteppedPlant>(
    cfg: &Config,
    sys: &Resolved,
    grid: &[f64],
    mut traj: Trajectory,
    start: std::time::Instant,
    mut lp: HybridLoop<P, AnyController>,
    progress: &mut dyn FnMut(f64) -> bool,
) -> Result<Trajectory, SimError> {
    // the frame log reserved by empty_trajectory
    lp.frames = std::mem::take(&mut traj.frames);
    let (arm, sl) = (sys.arm, sys.controller.slotine_li);
    let paper = cfg.controller.kind == ControllerKind::Paper;
    let sel = traj.selection;
    let with_v_r = paper && sel.has_name("V_r");
    let mut record = |r: &Row<AnyController>| {
        let mut c = CtrlSignals::default();
        r.ctrl.ctrl.record(&mut c);
        let y = arm.forward_kinematics(&r.q);
        let y_c = sys.camera.project(&y);
        let y_cd = r.ctrl.ctrl.y_cd_at(r.t);
        let e_c = y_c - y_cd;
        // V_r (11) is the paper's Lyapunov function; a baseline has its own
        let v_r = if with_v_r { sl.lyapunov(&c.sigma, &arm.inertia(&r.q), &c.a_hat, &arm.a) } else { f64::NAN };
        let row = Signals {
            q: val(&r.q),
            qdot: val(&r.qdot),
            y: val(&y),
            y_c: val(&y_c),
            y_cd: val(&y_cd),
            e_c: val(&e_c),
            r: val(&c.r),
            tau: val(&r.tau),
            v: val(&c.v),
            sigma: val(&c.sigma),
            theta_1: val(&c.theta_1),
            theta_2: val(&c.theta_2),
            a_hat: val(&c.a_hat),
            V_r: [v_r],
            x_r: val(&c.x_r),
            omega_f: val(&c.omega_f),
            y_c_meas: val(&c.y_c_meas),
        };
        if sel.is_all() {
            let mut packed = [0.0; N_SIGNALS];
            row.pack(&mut packed);
            traj.signals.push(packed);
        } else {
            row.pack_selected(sel, &mut traj.picked);
        }
        let st = join(&val(&r.q), &val(&r.qdot), &c.state);
        traj.t.push(r.t);
        traj.states.push(st);
    };
    let duration = cfg.solver.duration;
    let mut prog = |t: f64| progress(t / duration);
    let t_end = (duration * 1e9).round() as u64;
    let out = lp.run(t_end, grid, &mut record, &mut prog);
    traj.stats = lp.plant.stats();
    traj.frames = std::mem::take(&mut lp.frames);
    traj.events = std::mem::take(&mut lp.ctrl.events);
    traj.ticks = lp.ticks;
    traj.wall_time_s = start.elapsed().as_secs_f64();
    match out {
        Ok(()) => finished(traj, true),
        Err(Stopped { reason, t, .. }) => Err(SimError::Diverged { reason, t, partial: Box::new(traj) }),
    }
}

/// Most threads a batch may use.
pub const MAX_WORKERS: usize = 256;

/// Runs many configs in parallel on `workers` threads (None: all cores); results in input order.
/// A panic in one run becomes that run's `SimError::Internal`.
pub fn simulate_many(cfgs: &[Config], workers: Option<usize>) -> Result<Vec<Result<Trajectory, SimError>>, AvError> {
    simulate_many_with(cfgs, workers, &std::sync::atomic::AtomicBool::new(false))
}

/// [`simulate_many`] that stops when `stop` is set: running runs end `Interrupted` at their next
/// step, runs not started end `Interrupted` at t = 0 with an empty partial result.
pub fn simulate_many_with(cfgs: &[Config], workers: Option<usize>, stop: &std::sync::atomic::AtomicBool) -> Result<Vec<Result<Trajectory, SimError>>, AvError> {
    simulate_many_recording(cfgs, workers, Selection::ALL, stop)
}

/// [`simulate_many_with`] where every run records only the signals of `sel`.
pub fn simulate_many_recording(cfgs: &[Config], workers: Option<usize>, sel: Selection, stop: &std::sync::atomic::AtomicBool) -> Result<Vec<Result<Trajectory, SimError>>, AvError> {
    use std::sync::atomic::Ordering::Relaxed;
    use rayon::prelude::*;
    use std::panic::{catch_unwind, AssertUnwindSafe};
    let mut b = rayon::ThreadPoolBuilder::new();
    if let Some(w) = workers {
        if w == 0 || w > MAX_WORKERS {
            return Err(AvError::range("workers", w, &format!(">= 1 and <= {MAX_WORKERS}")));
        }
        b = b.num_threads(w);
    }
    let pool = b.build().map_err(|e| AvError::Parse(e.to_string()))?;
    let one = |c: &Config| {
        if stop.load(Relaxed) {
            let partial = Box::new(Trajectory { selection: sel, ..Default::default() });
            return Err(SimError::Diverged { reason: Divergence::Interrupted, t: 0.0, partial });
        }
        catch_unwind(AssertUnwindSafe(|| simulate_recording(c, sel, &mut |_| !stop.load(Relaxed)))).unwrap_or_else(|p| {
            let msg = p.downcast_ref::<&str>().map(|s| s.to_string()).or_else(|| p.downcast_ref::<String>().cloned());
            Err(SimError::Internal(msg.unwrap_or_default()))
        })
    };
    Ok(pool.install(|| cfgs.par_iter().map(one).collect()))
}
