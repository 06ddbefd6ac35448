//! The hybrid run taken apart, for the bench and the profiler: one run's tick inputs and torques
//! ([`tick_log`]), then the plant with its integrator replayed alone over the same events
//! ([`replay_plant`], also with a nearly free [`LinearPlant`]), and the supervised controller
//! replayed alone over the same inputs ([`replay_ctrl`]).

use avservo::blocks::{Plant, SteppedPlant};
use avservo::config::{schedule_ns, Config};
use avservo::integrate::{Dopri5, Stats};
use avservo::plant::Integrated;
use avservo::simulate::hybrid_loop;
use avservo::resolve::resolve;
use nalgebra::{Vector2, Vector4};

/// What each tick of a hybrid run fed its controller and plant: (q, qdot) read at the tick, the
/// frame delivered since the previous tick, and the torque sent.
#[derive(Debug, Clone)]
pub struct TickLog {
    pub t_ns: Vec<u64>,
    pub q: Vec<Vector2<f64>>,
    pub qdot: Vec<Vector2<f64>>,
    pub frame: Vec<Option<Vector2<f64>>>,
    pub tau: Vec<Vector2<f64>>,
    /// every event time of the run (ticks, exposures, deliveries), increasing, ending at t_end
    pub events: Vec<u64>,
    pub stats: Stats,
}

/// One hybrid run of `cfg` with rows at every tick. The encoders must be exact
/// (`encoder.counts_per_rev = 0`, velocity "exact"), so that the row's (q, qdot) is the reading.
pub fn tick_log(cfg: &Config) -> TickLog {
    tick_log_with(cfg, hybrid_loop(cfg, &resolve(cfg).expect("hybrid config")))
}

/// [`tick_log`] of the hybrid loop `lp` (e.g. on another plant integration).
pub fn tick_log_with<P: SteppedPlant, C: avservo::blocks::Controller>(cfg: &Config, mut lp: avservo::hybrid_loop::HybridLoop<P, C>) -> TickLog {
    assert!(cfg.encoder.counts_per_rev == 0 && cfg.encoder.velocity == avservo::config::VelocitySource::Exact, "exact encoders only");
    let t_end = (cfg.solver.duration * 1e9).round() as u64;
    let rate = cfg.sampling.controller_rate;
    let t_ns: Vec<u64> = (0..).map(|k| schedule_ns(k, rate)).take_while(|&t| t <= t_end).collect();
    let grid: Vec<f64> = t_ns.iter().map(|&t| t as f64 / 1e9).collect();
    let (mut q, mut qdot, mut tau) = (Vec::new(), Vec::new(), Vec::new());
    lp.run(t_end, &grid, &mut |r| {
        q.push(r.q);
        qdot.push(r.qdot);
        tau.push(r.tau);
    }, &mut |_| true)
    .expect("hybrid run");
    assert_eq!(q.len(), t_ns.len(), "one row per tick");
    // the newest frame not dropped that was delivered in (t_{k-1}, t_k]
    let mut frame = vec![None; t_ns.len()];
    let mut events: Vec<u64> = t_ns.clone();
    for f in &lp.frames {
        events.push(f.t_exposure);
        events.push(f.t_delivery);
        if !f.dropped {
            let k = t_ns.partition_point(|&t| t < f.t_delivery);
            if k < t_ns.len() {
                frame[k] = Some(f.y_c_meas);
            }
        }
    }
    events.push(t_end);
    events.retain(|&t| t <= t_end);
    events.sort_unstable();
    events.dedup();
    TickLog { t_ns, q, qdot, frame, tau, events, stats: lp.plant.stats() }
}

/// A plant with an almost free RHS, dx = (qdot, tau - qdot): replayed over the same events it
/// leaves the cost of Dopri5 itself (stages, error norm, step control, FSAL restarts).
#[derive(Debug, Clone, Copy)]
pub struct LinearPlant;

impl Plant<4> for LinearPlant {
    #[inline(always)]
    fn derivative(&self, _t: f64, x: &Vector4<f64>, tau: &Vector2<f64>, dx: &mut Vector4<f64>) {
        *dx = Vector4::new(x[2], x[3], tau[0] - x[2], tau[1] - x[3]);
    }
    #[inline(always)]
    fn q_qdot(x: &Vector4<f64>) -> (Vector2<f64>, Vector2<f64>) {
        (Vector2::new(x[0], x[1]), Vector2::new(x[2], x[3]))
    }
}

/// A plant and its integrator alone: `Integrated<P>` over the run's event times with the
/// recorded torques (what the hybrid loop does between its events, without sensors, controller
/// or recording). With `ArmPlant` it retraces the run bit for bit (same n_rhs) as long as the
/// segment ends are converted from ns as `HybridLoop::run` does (t as f64 / 1e9).
#[inline(never)]
pub fn replay_plant<P: Plant<4>>(cfg: &Config, p: P, log: &TickLog) -> Stats {
    let i = &cfg.initial;
    let x0 = Vector4::new(i.q[0], i.q[1], i.qdot[0], i.qdot[1]);
    let solver = Dopri5::new(cfg.solver.rtol, cfg.solver.atol, cfg.solver.max_steps);
    let mut plant = Integrated::new(p, solver, 0.0, &x0);
    let (mut k, mut tau, mut next_out) = (0usize, Vector2::zeros(), 0usize);
    for win in log.events.windows(2) {
        if k < log.t_ns.len() && log.t_ns[k] == win[0] {
            tau = log.tau[k];
            k += 1;
        }
        plant.advance(win[1] as f64 / 1e9, &tau, &[], &mut next_out, &mut |_, _, _, _| {}, &mut |_| true).expect("plant replay");
    }
    std::hint::black_box(plant.state());
    plant.stats()
}

/// The supervised controller of `cfg` alone, stepped with the run's tick inputs into `taus`;
/// true if every torque is bit-identical to the run's.
#[inline(never)]
pub fn replay_ctrl(cfg: &Config, log: &TickLog, taus: &mut [Vector2<f64>]) -> bool {
    let mut c = avservo::paper_sampled::supervised_paper(cfg).expect("hybrid config");
    for k in 0..log.t_ns.len() {
        taus[k] = c.step(std::hint::black_box(log.t_ns[k]), &log.q[k], &log.qdot[k], log.frame[k].as_ref());
    }
    taus == log.tau.as_slice()
}
