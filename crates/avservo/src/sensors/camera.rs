//! The camera as a sensor: exposures every T_v, an error model per frame (noise, outliers,
//! quantization, drops independent or in Gilbert bursts) and delivery after a latency L.
//! Each exposure draws six uniforms in a fixed order, dropped or not (docs/architecture.md).

use super::rng::{box_muller, Stream, STREAM_CAMERA};
use crate::config::{DropModel, VisionConfig, LATENCY_RING};
use nalgebra::Vector2;

/// One exposure: what the camera saw, what it added, and when it arrives.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Frame {
    pub t_exposure: u64,
    pub t_delivery: u64,
    pub dropped: bool,
    pub noise: Vector2<f64>,
    pub outlier: Vector2<f64>,
    pub y_c_true: Vector2<f64>,
    pub y_c_meas: Vector2<f64>,
    /// encoder angles latched at exposure
    pub q_exposure: Vector2<f64>,
}

#[derive(Debug, Clone)]
pub struct CameraSensor {
    /// frame rate [Hz]
    pub rate: f64,
    pub latency: u64,
    cfg: VisionConfig,
    rng: Stream,
    /// Gilbert chain state: the previous frame was lost
    bad: bool,
    /// frames exposed but not yet delivered (a fixed ring: no allocation)
    ring: [Option<Frame>; LATENCY_RING],
    head: usize,
    len: usize,
}

/// Q floor(x / Q + 1/2), Q = 0: x.
#[inline]
pub fn quantize(x: f64, q: f64) -> f64 {
    if q > 0.0 { q * (x / q + 0.5).floor() } else { x }
}

impl CameraSensor {
    pub fn new(cfg: &VisionConfig, seed: u64) -> Self {
        CameraSensor {
            rate: cfg.rate,
            latency: (cfg.latency * 1e9).round() as u64,
            cfg: cfg.clone(),
            rng: Stream::new(seed, STREAM_CAMERA),
            bad: false,
            ring: [None; LATENCY_RING],
            head: 0,
            len: 0,
        }
    }

    /// Time of exposure j [ns].
    pub fn exposure_time(&self, j: u64) -> u64 {
        crate::config::schedule_ns(j, self.rate)
    }

    /// Exposes at `t` (ns) on the true image point and queues the frame; returns it.
    pub fn expose(&mut self, t: u64, y_c_true: &Vector2<f64>, q_exposure: &Vector2<f64>) -> Frame {
        let c = &self.cfg;
        let u: [f64; 6] = std::array::from_fn(|_| self.rng.uniform());
        let dropped = match c.drop_model {
            DropModel::Bernoulli => u[0] < c.drop_rate,
            DropModel::Gilbert => {
                let d = c.drop_rate;
                let p_bad = if self.bad { 1.0 - 1.0 / c.burst_length } else { d / (c.burst_length * (1.0 - d)) };
                self.bad = u[0] < p_bad;
                self.bad
            }
        };
        let (n1, n2) = box_muller(u[1], u[2]);
        let noise = c.noise_std * Vector2::new(n1, n2);
        let outlier = if u[3] < c.outlier_rate {
            let (o1, o2) = box_muller(u[4], u[5]);
            c.outlier_std * Vector2::new(o1, o2)
        } else {
            Vector2::zeros()
        };
        let raw = y_c_true + noise + outlier;
        let y_c_meas = Vector2::new(quantize(raw[0], c.quantization), quantize(raw[1], c.quantization));
        let f = Frame { t_exposure: t, t_delivery: t + self.latency, dropped, noise, outlier, y_c_true: *y_c_true, y_c_meas, q_exposure: *q_exposure };
        debug_assert!(self.len < LATENCY_RING, "latency ring overflow (checked in Config::validate)");
        self.ring[(self.head + self.len) % LATENCY_RING] = Some(f);
        self.len += 1;
        f
    }

    /// Delivery time of the oldest queued frame.
    pub fn next_delivery(&self) -> Option<u64> {
        (self.len > 0).then(|| self.ring[self.head].map(|f| f.t_delivery)).flatten()
    }

    /// Delivers every frame due at or before `t`, oldest first; returns the newest one not dropped.
    pub fn deliver(&mut self, t: u64) -> Option<Frame> {
        let mut newest = None;
        while self.len > 0 {
            let f = self.ring[self.head].expect("queued frame");
            if f.t_delivery > t {
                break;
            }
            self.ring[self.head] = None;
            self.head = (self.head + 1) % LATENCY_RING;
            self.len -= 1;
            if !f.dropped {
                newest = Some(f);
            }
        }
        newest
    }
}
