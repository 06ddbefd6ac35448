//! Joint encoders read at every controller tick: q~ = D floor(q / D + 1/2), D = 2 pi / counts,
//! and the velocity either exact or by a backward difference of q~ through a first-order
//! low-pass, discretized exactly for an input held over T_c:
//!   w_k = (q~_k - q~_{k-1}) / T_c,   qdot~_k = b qdot~_{k-1} + (1 - b) w_k,   b = exp(-2 pi f_c T_c).

use super::camera::quantize;
use crate::config::{EncoderConfig, VelocitySource};
use nalgebra::Vector2;

#[derive(Debug, Clone, PartialEq)]
pub struct Encoders {
    /// resolution D [rad]; 0: exact
    pub resolution: f64,
    pub velocity: VelocitySource,
    /// filter pole b; 0: no filter
    pub b: f64,
    pub t_c: f64,
    prev: Option<Vector2<f64>>,
    qdot_f: Vector2<f64>,
}

impl Encoders {
    pub fn new(cfg: &EncoderConfig, t_c: f64) -> Self {
        let resolution = if cfg.counts_per_rev == 0 { 0.0 } else { std::f64::consts::TAU / cfg.counts_per_rev as f64 };
        let b = if cfg.velocity_cutoff > 0.0 { (-std::f64::consts::TAU * cfg.velocity_cutoff * t_c).exp() } else { 0.0 };
        Encoders { resolution, velocity: cfg.velocity, b, t_c, prev: None, qdot_f: Vector2::zeros() }
    }

    /// q~ latched at an exposure (the quantization only; the velocity filter is not touched).
    #[inline]
    pub fn latch(&self, q: &Vector2<f64>) -> Vector2<f64> {
        q.map(|v| quantize(v, self.resolution))
    }

    /// (q~, qdot~) at a tick from the true (q, qdot).
    #[inline]
    pub fn read(&mut self, q: &Vector2<f64>, qdot: &Vector2<f64>) -> (Vector2<f64>, Vector2<f64>) {
        let qm = q.map(|v| quantize(v, self.resolution));
        let qdm = match self.velocity {
            VelocitySource::Exact => *qdot,
            VelocitySource::Difference => {
                let w = (qm - self.prev.unwrap_or(qm)) / self.t_c;
                self.qdot_f = self.b * self.qdot_f + (1.0 - self.b) * w;
                self.qdot_f
            }
        };
        self.prev = Some(qm);
        (qm, qdm)
    }
}
