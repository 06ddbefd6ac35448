//! The safety supervisor, one test per case of docs/architecture.md ("Supervisor and actuator,
//! per tick"), on the supervised sampled paper controller with hand-made measurements.

use avservo::config::Config;
use avservo::paper_sampled::{supervised_paper, SampledPaper};
use avservo::supervisor::{EventKind, Supervised};
use avservo::ClosedLoop;
use nalgebra::Vector2;

const MS: u64 = 1_000_000;

struct Bench {
    ctrl: Supervised<SampledPaper>,
    q: Vector2<f64>,
    qdot: Vector2<f64>,
    y_c: Vector2<f64>,
}

fn bench(edit: impl FnOnce(&mut Config)) -> Bench {
    let mut cfg = Config::default_preset();
    cfg.vision.rate = 100.0; // a frame every 10 ticks
    edit(&mut cfg);
    let cl = ClosedLoop::new(&cfg).unwrap();
    let q = Vector2::from(cfg.initial.q);
    Bench { ctrl: supervised_paper(&cfg).unwrap(), q, qdot: Vector2::new(0.3, -0.2), y_c: cl.camera.project(&cl.arm.forward_kinematics(&q)) }
}

impl Bench {
    /// ticks k0..k1 at 1 kHz with a frame every 10 ticks unless `frames` is false
    fn run(&mut self, k0: u64, k1: u64, frames: bool) -> Vector2<f64> {
        let mut tau = Vector2::zeros();
        for k in k0..k1 {
            let y = (frames && k % 10 == 0).then_some(self.y_c);
            tau = self.ctrl.step(k * MS, &self.q, &self.qdot, y.as_ref());
        }
        tau
    }
    fn kinds(&self) -> Vec<EventKind> {
        self.ctrl.events.iter().map(|e| e.kind).collect()
    }
    fn stop_torque(&self) -> Vector2<f64> {
        -self.ctrl.sup.stop_damping.component_mul(&self.qdot)
    }
}

#[test]
fn lost_frames_are_held_for_hold_frames_then_safe_stop() {
    let mut b = bench(|c| c.supervisor.hold_frames = 3);
    b.run(0, 101, true);
    assert!(b.ctrl.events.is_empty() && !b.ctrl.safe_stopped());
    let tau_held = b.run(101, 136, false); // frames due at 110, 120, 130 missed: 3 <= hold_frames
    assert!(!b.ctrl.safe_stopped(), "{:?}", b.ctrl.events);
    assert_ne!(tau_held, b.stop_torque());
    b.run(136, 141, false); // the 4th missing frame (due at 140)
    assert!(b.ctrl.safe_stopped());
    assert_eq!(b.kinds(), [EventKind::FrameMissing, EventKind::FrameMissing, EventKind::FrameMissing, EventKind::FrameMissing, EventKind::HoldExpired, EventKind::SafeStop]);
    let ms: Vec<f64> = b.ctrl.events.iter().map(|e| (e.t * 1e3).round()).collect();
    assert_eq!(ms, [110.0, 120.0, 130.0, 140.0, 140.0, 140.0]);
    // latched: frames coming back change nothing; the adaptation is frozen
    let x_stop = *b.ctrl.ctrl.state();
    let tau = b.run(141, 300, true);
    assert_eq!(tau, b.stop_torque());
    assert_eq!(*b.ctrl.ctrl.state(), x_stop);
}

#[test]
fn a_non_finite_frame_is_discarded_and_counts_as_missing() {
    let mut b = bench(|c| c.supervisor.hold_frames = 1);
    b.run(0, 50, true);
    let nan = Vector2::new(f64::NAN, 1.0);
    b.ctrl.step(50 * MS, &b.q, &b.qdot, Some(&nan)); // the frame due at 50 ms is bad: missing
    assert_eq!(b.kinds(), [EventKind::FrameInvalid, EventKind::FrameMissing]);
    b.run(51, 70, false);
    assert!(b.ctrl.safe_stopped());
    assert!(b.kinds().contains(&EventKind::HoldExpired));
}

#[test]
fn non_finite_encoder_readings_are_held_then_safe_stop() {
    let mut b = bench(|c| c.supervisor.hold_frames = 2);
    b.run(0, 20, true);
    let bad = Vector2::new(f64::INFINITY, 0.0);
    for k in 20..22 {
        let tau = b.ctrl.step(k * MS, &bad, &b.qdot, Some(&b.y_c));
        assert!(tau.iter().all(|v| v.is_finite()));
    }
    assert!(!b.ctrl.safe_stopped());
    b.ctrl.step(22 * MS, &bad, &b.qdot, Some(&b.y_c));
    assert!(b.ctrl.safe_stopped());
    assert_eq!(b.kinds(), [EventKind::EncoderInvalid, EventKind::EncoderInvalid, EventKind::EncoderInvalid, EventKind::HoldExpired, EventKind::SafeStop]);
}

#[test]
fn near_singular_q2_is_a_safe_stop() {
    let mut b = bench(|c| c.supervisor.sin_q2_min = 0.1);
    b.run(0, 10, true);
    b.q[1] = 0.05; // |sin q2| = 0.05 < 0.1
    let tau = b.run(10, 12, true);
    assert!(b.ctrl.safe_stopped());
    assert_eq!(b.kinds(), [EventKind::Singular, EventKind::SafeStop]);
    assert!((b.ctrl.events[0].value - 0.05f64.sin()).abs() < 1e-15);
    assert_eq!(tau, b.stop_torque());
}

#[test]
fn before_the_first_frame_the_stop_torque_is_sent_and_nothing_latches() {
    let mut b = bench(|_| {});
    let tau = b.run(0, 5, false);
    assert_eq!(tau, b.stop_torque());
    assert!(!b.ctrl.ctrl.started() && !b.ctrl.safe_stopped());
    b.run(5, 11, true); // first frame at tick 10
    assert!(b.ctrl.ctrl.started());
}

#[test]
fn saturation_clips_and_optionally_freezes_the_adaptation() {
    let run = |freeze: bool| {
        let mut b = bench(|c| {
            c.actuator.tau_max = Some([1.0, 1.0]);
            c.supervisor.freeze_on_saturation = freeze;
        });
        let tau = b.run(0, 30, true);
        (b, tau)
    };
    let (b, tau) = run(true);
    assert!(tau.iter().all(|v| v.abs() <= 1.0));
    assert_eq!(b.kinds(), [EventKind::SaturationStart]);
    // frozen: a_hat and theta still at their initial values after 30 saturated ticks
    let x = b.ctrl.ctrl.state();
    let (b_free, _) = run(false);
    let xf = b_free.ctrl.ctrl.state();
    let ah0 = ClosedLoop::new(&Config::default_preset()).unwrap().a_hat0(&Config::default_preset());
    for i in 0..5 {
        assert_eq!(x[i], ah0[i], "a_hat moved while frozen");
    }
    assert_eq!(&x.as_slice()[13..18], &[1e-3, 0.0, 0.0, 0.0, -1e-3], "theta moved while frozen");
    assert!((0..5).any(|i| xf[i] != ah0[i]), "a_hat should adapt when not frozen");
}

#[test]
fn the_rate_limit_bounds_each_change() {
    let mut b = bench(|c| c.actuator.tau_rate_max = Some([100.0, 100.0]));
    let mut prev: Option<Vector2<f64>> = None;
    for k in 0..40u64 {
        let y = (k % 10 == 0).then_some(b.y_c);
        let tau = b.ctrl.step(k * MS, &b.q, &b.qdot, y.as_ref());
        if let Some(p) = prev {
            assert!((tau - p).amax() <= 100.0 * 1e-3 + 1e-12, "tick {k}: {tau} after {p}");
        }
        prev = Some(tau);
    }
}

#[test]
fn the_torque_is_finite_whatever_comes_in() {
    let mut b = bench(|_| {});
    b.run(0, 20, true);
    let nan = Vector2::repeat(f64::NAN);
    for k in 20..40u64 {
        let tau = b.ctrl.step(k * MS, &nan, &nan, Some(&nan));
        assert!(tau.iter().all(|v| v.is_finite()), "{tau}");
    }
    // a bad first reading: no good value to hold, stop at once with zero velocity
    let mut c = bench(|_| {});
    let tau = c.ctrl.step(0, &nan, &nan, None);
    assert_eq!(tau, Vector2::zeros());
    assert!(c.ctrl.safe_stopped());
}

#[test]
fn reset_returns_to_the_initial_state() {
    let mut b = bench(|c| c.supervisor.hold_frames = 0);
    let t1 = b.run(0, 30, true);
    b.run(30, 60, false);
    assert!(b.ctrl.safe_stopped());
    b.ctrl.reset();
    assert!(b.ctrl.events.is_empty() && !b.ctrl.safe_stopped() && !b.ctrl.ctrl.started());
    assert_eq!(b.run(0, 30, true), t1);
}
