//! The safety supervisor and the supervised controller: what runs at every tick between the
//! sensors and the plant (docs/architecture.md, "Supervisor and actuator, per tick").
//!
//! 1. non-finite encoder readings: last good reading, at most `hold_frames` ticks
//! 2. lost or non-finite frames: last good frame, at most `hold_frames` camera periods
//! 3. |sin q2| < `sin_q2_min`: safe stop
//! 4. the controller's step; a non-finite torque: safe stop
//! 5. safe stop (latched): tau = -K_s qdot, the controller no longer steps (adaptation frozen)
//! 6. actuator: rate limit, saturation; 7. optional anti-windup freeze; 8. the torque is finite.

use crate::actuator::Actuator;
use crate::blocks::{Controller, FrameIn, Measurements};
use crate::config::Config;
use crate::error::AvError;
use nalgebra::Vector2;

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum EventKind {
    EncoderInvalid,
    FrameInvalid,
    FrameMissing,
    HoldExpired,
    Singular,
    NonFiniteTorque,
    SafeStop,
    SaturationStart,
    SaturationEnd,
    /// the Euler adaptation step reached adaptation.warn_ratio of its stability measure (RC8)
    AdaptationStiff,
}

impl EventKind {
    pub fn as_str(&self) -> &'static str {
        match self {
            EventKind::EncoderInvalid => "encoder_invalid",
            EventKind::FrameInvalid => "frame_invalid",
            EventKind::FrameMissing => "frame_missing",
            EventKind::HoldExpired => "hold_expired",
            EventKind::Singular => "singular",
            EventKind::NonFiniteTorque => "nonfinite_torque",
            EventKind::SafeStop => "safe_stop",
            EventKind::SaturationStart => "saturation_start",
            EventKind::SaturationEnd => "saturation_end",
            EventKind::AdaptationStiff => "adaptation_stiff",
        }
    }
}

/// One supervisor event: time [s], kind, and a value (frames missed, |sin q2|; else NaN).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Event {
    pub t: f64,
    pub kind: EventKind,
    pub value: f64,
}

#[derive(Debug, Clone, PartialEq)]
pub struct Supervisor {
    pub hold_frames: u32,
    pub sin_q2_min: f64,
    pub freeze_on_saturation: bool,
    pub stop_damping: Vector2<f64>,
    /// camera rate [Hz]
    pub rate_v: f64,
}

impl Supervisor {
    pub fn new(cfg: &Config) -> Self {
        let s = &cfg.supervisor;
        Supervisor {
            hold_frames: s.hold_frames,
            sin_q2_min: s.sin_q2_min,
            freeze_on_saturation: s.freeze_on_saturation,
            stop_damping: Vector2::from(s.stop_damping),
            rate_v: cfg.vision.rate,
        }
    }
}

/// A controller behind the supervisor and the actuator: measurements in, the torque sent out.
#[derive(Debug, Clone)]
pub struct Supervised<C> {
    pub ctrl: C,
    pub sup: Supervisor,
    pub act: Actuator,
    pub events: Vec<Event>,
    good_q: Option<(Vector2<f64>, Vector2<f64>)>,
    bad_encoder_ticks: u32,
    frame: Option<FrameIn>,
    stiff: bool,
    t_good: Option<u64>,
    missed: u64,
    stopped: bool,
    saturated: bool,
    t_prev: Option<u64>,
}

impl<C: Controller> Supervised<C> {
    pub fn new(ctrl: C, sup: Supervisor, act: Actuator) -> Self {
        Supervised {
            ctrl,
            sup,
            act,
            events: Vec::with_capacity(1024),
            good_q: None,
            bad_encoder_ticks: 0,
            frame: None,
            stiff: false,
            t_good: None,
            missed: 0,
            stopped: false,
            saturated: false,
            t_prev: None,
        }
    }

    /// Back to the state before the first step (controller, actuator, latches, event log).
    pub fn reset(&mut self) {
        self.ctrl.reset();
        self.act.reset();
        self.events.clear();
        self.good_q = None;
        self.bad_encoder_ticks = 0;
        self.frame = None;
        self.stiff = false;
        self.t_good = None;
        self.missed = 0;
        self.stopped = false;
        self.saturated = false;
        self.t_prev = None;
    }

    pub fn safe_stopped(&self) -> bool {
        self.stopped
    }

    #[inline]
    fn log(&mut self, t: u64, kind: EventKind, value: f64) {
        self.events.push(Event { t: t as f64 / 1e9, kind, value });
    }

    #[inline]
    fn stop(&mut self, t: u64, cause: EventKind, value: f64) {
        self.log(t, cause, value);
        if !self.stopped {
            self.stopped = true;
            self.log(t, EventKind::SafeStop, f64::NAN);
        }
    }

    /// One tick at t [ns] with the encoder readings and the frame delivered since the previous
    /// tick (None: no new frame). Returns the torque to hold until the next tick; always finite.
    #[inline]
    pub fn step(&mut self, t: u64, q: &Vector2<f64>, qdot: &Vector2<f64>, y_c: Option<&Vector2<f64>>) -> Vector2<f64> {
        let n2 = Vector2::repeat(f64::NAN);
        self.step_frame(t, q, qdot, y_c.map(|y| FrameIn { y_c: *y, t_exposure: f64::NAN, q_exposure: n2 }).as_ref())
    }

    /// [`Supervised::step`] with a frame that may carry its exposure time and encoder reading.
    #[inline]
    pub fn step_frame(&mut self, t: u64, q: &Vector2<f64>, qdot: &Vector2<f64>, y_c: Option<&FrameIn>) -> Vector2<f64> {
        let h = self.t_prev.map_or(0.0, |tp| (t - tp) as f64 / 1e9);
        self.t_prev = Some(t);
        // 1. encoders
        let finite_q = q.iter().chain(qdot.iter()).all(|v| v.is_finite());
        if finite_q {
            self.good_q = Some((*q, *qdot));
            self.bad_encoder_ticks = 0;
        } else {
            self.bad_encoder_ticks += 1;
            self.log(t, EventKind::EncoderInvalid, self.bad_encoder_ticks as f64);
            if self.good_q.is_none() || self.bad_encoder_ticks > self.sup.hold_frames {
                self.stop(t, EventKind::HoldExpired, self.bad_encoder_ticks as f64);
            }
        }
        let (q, qdot) = self.good_q.unwrap_or((Vector2::zeros(), Vector2::zeros()));
        // 2. frames
        let t_good = *self.t_good.get_or_insert(t);
        let mut new_frame = false;
        if let Some(fr) = y_c {
            if fr.y_c.iter().all(|v| v.is_finite()) {
                self.frame = Some(*fr);
                self.t_good = Some(t);
                self.missed = 0;
                new_frame = true;
            } else {
                self.log(t, EventKind::FrameInvalid, f64::NAN);
            }
        }
        if !new_frame && !self.stopped {
            let m = ((t - t_good) as f64 / 1e9 * self.sup.rate_v + 1e-6).floor() as u64;
            // one event per frame missed, at most hold_frames + 1 (a jump in t stops below, it
            // does not log one event per camera period of the gap)
            while self.missed < m.min(self.sup.hold_frames as u64 + 1) {
                self.missed += 1;
                self.log(t, EventKind::FrameMissing, self.missed as f64);
            }
            self.missed = self.missed.max(m);
            if m > self.sup.hold_frames as u64 {
                self.stop(t, EventKind::HoldExpired, m as f64);
            }
        }
        // 3. singularity
        let sin_q2 = q[1].sin().abs();
        if !self.stopped && sin_q2 < self.sup.sin_q2_min {
            self.stop(t, EventKind::Singular, sin_q2);
        }
        // 4. the controller
        let mut tau = None;
        if !self.stopped {
            if let Some(fr) = self.frame {
                let m = Measurements { q, qdot, y_c: fr.y_c, new_frame, t_exposure: fr.t_exposure, q_exposure: fr.q_exposure };
                tau = self.ctrl.step(t as f64 / 1e9, &m);
                let (rho, warn) = self.ctrl.stiffness();
                if rho >= warn && !self.stiff {
                    self.stiff = true;
                    self.log(t, EventKind::AdaptationStiff, rho);
                } else if rho < 0.5 * warn {
                    self.stiff = false;
                }
                if let Some(tc) = tau {
                    if !tc.iter().all(|v| v.is_finite()) {
                        self.stop(t, EventKind::NonFiniteTorque, f64::NAN);
                        tau = None;
                    }
                }
            }
        }
        // 5. safe stop (and before the first frame)
        let tau = tau.unwrap_or_else(|| -self.sup.stop_damping.component_mul(&qdot));
        // 6. actuator
        let (mut tau, clipped) = self.act.apply(&tau, h);
        if clipped != self.saturated {
            self.saturated = clipped;
            self.log(t, if clipped { EventKind::SaturationStart } else { EventKind::SaturationEnd }, f64::NAN);
        }
        // 7. anti-windup
        if clipped && self.sup.freeze_on_saturation && !self.stopped {
            self.ctrl.freeze_adaptation();
        }
        // 8. finite torque
        if !tau.iter().all(|v| v.is_finite()) {
            self.log(t, EventKind::NonFiniteTorque, f64::NAN);
            tau = Vector2::zeros();
        }
        tau
    }
}

/// A step's time t [s] as integer ns, checked as every binding checks it: finite, in [0, 1.8e10) s,
/// and after the previous step's `t_last` [ns] (to the ns).
pub fn tick_ns(t: f64, t_last: Option<u64>) -> Result<u64, AvError> {
    if !(t.is_finite() && t >= 0.0 && t < 1.8e10) {
        return Err(AvError::range("t", t, "finite, >= 0 and < 1.8e10 s"));
    }
    let tn = (t * 1e9).round() as u64;
    match t_last {
        Some(tl) if tn <= tl => Err(AvError::range("t", t, &format!("> the previous step's t = {} s (to the ns)", tl as f64 / 1e9))),
        _ => Ok(tn),
    }
}
