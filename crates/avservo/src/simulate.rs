//! Closed-loop simulation driver: output grid, recorded signals, statistics, partial results.

use crate::closed_loop::{ClosedLoop, State, N_SIGNALS, N_STATE};
use crate::config::{Config, Method};
use crate::error::{AvError, Divergence};
use crate::integrate::{Dopri5, Integrator, Rk4, Stats, Stopped};
use nalgebra::{Matrix2, Vector2, Vector5};

/// What a run resolved from its config.
#[derive(Debug, Clone, PartialEq)]
pub struct Setup {
    pub k_p: Matrix2<f64>,
    pub y_c0: Vector2<f64>,
    pub sgn_d: Vector2<f64>,
    pub a: Vector5<f64>,
    pub x0: State,
}

/// Recorded run: `signals` holds one row of N_SIGNALS values (SIGNAL_LAYOUT) per output time.
#[derive(Debug, Clone, PartialEq)]
pub struct Trajectory {
    pub t: Vec<f64>,
    pub signals: Vec<[f64; N_SIGNALS]>,
    /// integrated state at each output time (STATE_LAYOUT)
    pub states: Vec<[f64; N_STATE]>,
    pub stats: Stats,
    pub setup: Setup,
    /// wall time of this run [s], measured in the core (per run, also inside a batch)
    pub wall_time_s: f64,
}

#[derive(Debug, Clone, PartialEq)]
pub enum SimError {
    Config(AvError),
    /// The run stopped early; `partial` holds every output time reached.
    Diverged { reason: Divergence, t: f64, partial: Box<Trajectory> },
    /// A bug: a panic inside one run of a batch, caught so the other runs survive.
    Internal(String),
}

impl std::fmt::Display for SimError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            SimError::Config(e) => write!(f, "{e}"),
            SimError::Diverged { reason, t, .. } => write!(f, "simulation stopped at t = {t:.6} s: {reason}"),
            SimError::Internal(m) => write!(f, "internal error in avservo core: {m}"),
        }
    }
}
impl std::error::Error for SimError {}

impl From<AvError> for SimError {
    fn from(e: AvError) -> Self {
        SimError::Config(e)
    }
}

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

/// Runs the closed loop of `cfg`. `progress(fraction)` is called as the run advances; returning
/// false interrupts it (the partial result is kept).
pub fn simulate(cfg: &Config, progress: &mut dyn FnMut(f64) -> bool) -> Result<Trajectory, SimError> {
    let start = std::time::Instant::now();
    let sys = ClosedLoop::new(cfg)?;
    let x0 = sys.initial_state(cfg);
    let setup = Setup { k_p: sys.camera.k_p, y_c0: sys.camera.y_c0, sgn_d: sys.controller.visual_servo.sgn_d, a: sys.arm.a, x0 };
    let grid = output_grid(cfg);
    let mut traj = Trajectory {
        t: Vec::with_capacity(grid.len()),
        signals: Vec::with_capacity(grid.len()),
        states: Vec::with_capacity(grid.len()),
        stats: Stats::default(),
        setup,
        wall_time_s: 0.0,
    };
    let duration = cfg.solver.duration;
    let mut observe = |_k: usize, t: f64, x: &nalgebra::SVector<f64, N_STATE>| {
        let mut row = [0.0; N_SIGNALS];
        sys.signals(t, x, &mut row);
        traj.t.push(t);
        traj.signals.push(row);
        traj.states.push(x.data.0[0]);
    };
    let mut prog = |t: f64| progress(t / duration);
    let out = match cfg.solver.method {
        Method::Dopri5 => Dopri5 { rtol: cfg.solver.rtol, atol: cfg.solver.atol, max_steps: cfg.solver.max_steps, h0: None }
            .integrate(&sys, 0.0, &x0, &grid, &mut observe, &mut prog),
        Method::Rk4 => Rk4 { dt: cfg.solver.dt, max_steps: cfg.solver.max_steps }.integrate(&sys, 0.0, &x0, &grid, &mut observe, &mut prog),
    };
    match out {
        Ok(stats) => {
            traj.stats = stats;
            traj.wall_time_s = start.elapsed().as_secs_f64();
            Ok(traj)
        }
        Err(Stopped { reason, t, stats }) => {
            traj.stats = stats;
            traj.wall_time_s = start.elapsed().as_secs_f64();
            Err(SimError::Diverged { reason, t, partial: Box::new(traj) })
        }
    }
}

/// Most threads a batch may use.
pub const MAX_WORKERS: usize = 256;

/// Runs many configs in parallel on `workers` threads (None: all cores); results in input order.
/// A panic in one run becomes that run's `SimError::Internal`.
pub fn simulate_many(cfgs: &[Config], workers: Option<usize>) -> Result<Vec<Result<Trajectory, SimError>>, AvError> {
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
        catch_unwind(AssertUnwindSafe(|| simulate(c, &mut |_| true))).unwrap_or_else(|p| {
            let msg = p.downcast_ref::<&str>().map(|s| s.to_string()).or_else(|| p.downcast_ref::<String>().cloned());
            Err(SimError::Internal(msg.unwrap_or_default()))
        })
    };
    Ok(pool.install(|| cfgs.par_iter().map(one).collect()))
}
