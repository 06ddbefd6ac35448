//! Delay compensation of the real-camera variant (docs/real-camera.md, Sec. 2): the exposure time
//! and encoder reading of a frame, a fixed-capacity history of per-tick values, and the image
//! predictor.
//!
//!   t_e = t_d - L (L = compensation.latency known), else the frame's exposure time, else t_d   (RC1)
//!   q_e = the frame's q at exposure (exposure_encoders), else q~(t_e) from the tick history       (RC2)
//!   A(theta) = [[theta_11 + theta_13 theta_21, theta_12 + theta_13 theta_22], [theta_21, theta_22]] (RC3)
//!   K_p_hat = A(theta)^{-1}                                                                        (RC4)
//!   y = y_meas + K_p_hat (k(q) - k(q_e))                                                           (RC5)
//! A history value at t_e is the linear interpolation between the two ticks around it, clamped to
//! the oldest and newest entries (RC6).

use crate::arm::Arm;
use nalgebra::{Matrix2, Vector2};

/// Ticks of history kept.
pub const HIST: usize = crate::config::HISTORY_TICKS;
/// Values per history row: q~ (2), y_cd (2), omega_f (2), v_hat_f2 (1), spare (1).
pub const ROW: usize = 8;
pub mod hidx {
    pub const Q: usize = 0;
    pub const Y_CD: usize = 2;
    pub const OMEGA_F: usize = 4;
    pub const V_HAT_F2: usize = 6;
}

/// A ring of (t, row) at controller ticks, allocated once.
#[derive(Debug, Clone)]
pub struct History {
    t: Box<[f64]>,
    v: Box<[[f64; ROW]]>,
    head: usize,
    len: usize,
}

impl Default for History {
    fn default() -> Self {
        History { t: vec![0.0; HIST].into_boxed_slice(), v: vec![[f64::NAN; ROW]; HIST].into_boxed_slice(), head: 0, len: 0 }
    }
}

impl History {
    pub fn clear(&mut self) {
        self.head = 0;
        self.len = 0;
    }
    /// Appends a row at t (t increasing); the oldest row is dropped when full.
    #[inline]
    pub fn push(&mut self, t: f64, row: &[f64; ROW]) {
        let i = (self.head + self.len) % HIST;
        self.t[i] = t;
        self.v[i] = *row;
        if self.len < HIST {
            self.len += 1;
        } else {
            self.head = (self.head + 1) % HIST;
        }
    }
    #[inline]
    fn idx(&self, k: usize) -> usize {
        (self.head + k) % HIST
    }
    pub fn is_empty(&self) -> bool {
        self.len == 0
    }
    /// The row at time tq (RC6); None when empty.
    #[inline]
    pub fn at(&self, tq: f64) -> Option<[f64; ROW]> {
        if self.len == 0 {
            return None;
        }
        let newest = self.idx(self.len - 1);
        if tq >= self.t[newest] {
            return Some(self.v[newest]);
        }
        // backward scan: t_e lags t by about the latency
        let mut k = self.len - 1;
        while k > 0 {
            let (a, b) = (self.idx(k - 1), self.idx(k));
            if self.t[a] <= tq {
                let w = (tq - self.t[a]) / (self.t[b] - self.t[a]);
                let mut r = [0.0; ROW];
                for j in 0..ROW {
                    r[j] = self.v[a][j] + w * (self.v[b][j] - self.v[a][j]);
                }
                return Some(r);
            }
            k -= 1;
        }
        Some(self.v[self.head])
    }
}

/// A(theta) of (RC3): the map v_hat = A(theta) omega of (39)-(43) with the d theta terms left out.
#[inline]
pub fn a_of_theta(t1: &[f64; 3], t2: &[f64; 2]) -> Matrix2<f64> {
    Matrix2::new(t1[0] + t1[2] * t2[0], t1[1] + t1[2] * t2[1], t2[0], t2[1])
}

/// K_p_hat = A(theta)^{-1} (RC4); None when A is singular.
#[inline]
pub fn k_p_hat(t1: &[f64; 3], t2: &[f64; 2]) -> Option<Matrix2<f64>> {
    let a = a_of_theta(t1, t2);
    let det = a.determinant();
    if !(det.is_finite() && det != 0.0) {
        return None;
    }
    Some(Matrix2::new(a[(1, 1)], -a[(0, 1)], -a[(1, 0)], a[(0, 0)]) / det)
}

/// The predicted image point (RC5); y_meas itself when K_p_hat does not exist.
#[inline]
pub fn predict(kin: &Arm, t1: &[f64; 3], t2: &[f64; 2], y_meas: &Vector2<f64>, q: &Vector2<f64>, q_e: &Vector2<f64>) -> Vector2<f64> {
    match k_p_hat(t1, t2) {
        Some(k) => y_meas + k * (kin.forward_kinematics(q) - kin.forward_kinematics(q_e)),
        None => *y_meas,
    }
}
