//! Actuator limits, applied to the torque at each tick: a per-joint rate limit
//! |tau_k - tau_{k-1}| <= R h (none at the first tick), then saturation |tau_i| <= tau_max_i.

use crate::config::ActuatorConfig;
use nalgebra::Vector2;

#[derive(Debug, Clone, PartialEq)]
pub struct Actuator {
    pub tau_max: Option<Vector2<f64>>,
    pub rate_max: Option<Vector2<f64>>,
    prev: Option<Vector2<f64>>,
}

impl Actuator {
    pub fn new(c: &ActuatorConfig) -> Self {
        Actuator { tau_max: c.tau_max.map(Vector2::from), rate_max: c.tau_rate_max.map(Vector2::from), prev: None }
    }

    pub fn reset(&mut self) {
        self.prev = None;
    }

    /// The torque sent and whether any joint was clipped; h is the time since the previous tick.
    #[inline]
    pub fn apply(&mut self, tau: &Vector2<f64>, h: f64) -> (Vector2<f64>, bool) {
        let mut out = *tau;
        if let (Some(r), Some(p)) = (self.rate_max, self.prev) {
            for i in 0..2 {
                out[i] = out[i].clamp(p[i] - r[i] * h, p[i] + r[i] * h);
            }
        }
        if let Some(m) = self.tau_max {
            for i in 0..2 {
                out[i] = out[i].clamp(-m[i], m[i]);
            }
        }
        let clipped = out != *tau;
        self.prev = Some(out);
        (out, clipped)
    }
}
