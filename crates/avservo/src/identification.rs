//! theta(0) without calibration (docs/real-camera.md, Sec. 4): a rough camera guess, or a short
//! identification motion at start-up and a least-squares fit of the image on the kinematics.
//!
//! Guess:  K_p_hat = s_g diag(-1, 1) R(phi_g),  R(phi) = [[cos, sin], [-sin, cos]]            (RC15)
//! Motion over [t_0, t_0 + T], phi = 2 pi (t - t_0) / T, A = identify_amplitude:
//!   q_d = q_0 + A ((1 - cos phi) / 2, (sin phi - sin(2 phi) / 2) / 2)                        (RC12)
//!   qdot_r = qdot_d - lambda (q - q_d),  qddot_r = qddot_d - lambda (qdot - qdot_d),
//!   sigma = qdot - qdot_r,  tau = Y(q, qdot, qdot_r, qddot_r) a_hat(0) - K_D sigma              (RC13)
//! Each frame exposed in [t_0, t_0 + T) gives (y_j, k(q_e,j)); with dk_j = k(q_e,j) - k(q_e,0),
//! dy_j = y_j - y_0 and their means over the n frames,
//!   K_p_hat = sum (dy_j - dy_bar)(dk_j - dk_bar)' [sum (dk_j - dk_bar)(dk_j - dk_bar)']^{-1}    (RC16)
//! theta(0) from K_p_hat through its SDU factorization (sdu.rs): u = U[0,1],
//!   theta_2 = row 2 of K_p_hat^{-1}, theta_1 = (K_p_hat^{-1}[0] + u K_p_hat^{-1}[1], -u),
//!   sgn(d) = the signs of K_p_hat's (Delta_1, Delta_2 / Delta_1) (unless control.sgn_d is set)    (RC14)

use crate::arm::{Arm, Trig};
use crate::regressor::regressor_trig;
use nalgebra::{Matrix2, Vector2, Vector5};
use std::f64::consts::TAU;

/// K_p_hat of a guess (RC15).
pub fn guess_k_p(scale: f64, phi: f64) -> Matrix2<f64> {
    let (s, c) = phi.sin_cos();
    scale * Matrix2::new(-c, -s, -s, c)
}

/// theta(0) and sgn(d) from K_p_hat (RC14); None when K_p_hat has no SDU factorization.
pub fn theta_of(k: &Matrix2<f64>) -> Option<([f64; 3], [f64; 2], Vector2<f64>)> {
    let f = crate::sdu::sdu(k, 1e-9).ok()?;
    let (t1, t2) = crate::sdu::theta_star(k, f.u[(0, 1)]).ok()?;
    Some((t1, t2, f.sgn_d))
}

#[derive(Debug, Clone, PartialEq)]
pub struct Identification {
    pub t_0: f64,
    pub duration: f64,
    pub amplitude: f64,
    pub q_0: Vector2<f64>,
    n: f64,
    k_ref: Vector2<f64>,
    y_ref: Vector2<f64>,
    sk: Vector2<f64>,
    sy: Vector2<f64>,
    skk: Matrix2<f64>,
    syk: Matrix2<f64>,
}

impl Identification {
    pub fn new(t_0: f64, duration: f64, amplitude: f64, q_0: Vector2<f64>) -> Self {
        let z = Vector2::zeros();
        Identification { t_0, duration, amplitude, q_0, n: 0.0, k_ref: z, y_ref: z, sk: z, sy: z, skk: Matrix2::zeros(), syk: Matrix2::zeros() }
    }

    pub fn done(&self, t: f64) -> bool {
        t - self.t_0 >= self.duration
    }

    /// q_d, qdot_d, qddot_d of (RC12) at t.
    pub fn desired(&self, t: f64) -> (Vector2<f64>, Vector2<f64>, Vector2<f64>) {
        let w = TAU / self.duration;
        let p = w * (t - self.t_0);
        let (s1, c1) = p.sin_cos();
        let (s2, c2) = (2.0 * p).sin_cos();
        let a = self.amplitude;
        let q = self.q_0 + a * Vector2::new(0.5 * (1.0 - c1), 0.5 * (s1 - 0.5 * s2));
        let qd = a * w * Vector2::new(0.5 * s1, 0.5 * (c1 - c2));
        let qdd = a * w * w * Vector2::new(0.5 * c1, 0.5 * (-s1 + 2.0 * s2));
        (q, qd, qdd)
    }

    /// The torque of (RC13).
    pub fn torque(&self, t: f64, q: &Vector2<f64>, qdot: &Vector2<f64>, lambda: f64, k_d: &Vector2<f64>, a_hat: &Vector5<f64>) -> Vector2<f64> {
        let (qd, qdd, qddd) = self.desired(t);
        let qdot_r = qdd - lambda * (q - qd);
        let qddot_r = qddd - lambda * (qdot - qdd);
        let sigma = qdot - qdot_r;
        regressor_trig(&Trig::new(q), qdot, &qdot_r, &qddot_r) * a_hat - k_d.component_mul(&sigma)
    }

    /// One frame (y at exposure, q at exposure) into the sums of (RC16).
    pub fn add(&mut self, kin: &Arm, y: &Vector2<f64>, q_e: &Vector2<f64>) {
        let k = kin.forward_kinematics(q_e);
        if self.n == 0.0 {
            self.k_ref = k;
            self.y_ref = *y;
        }
        let (dk, dy) = (k - self.k_ref, y - self.y_ref);
        self.n += 1.0;
        self.sk += dk;
        self.sy += dy;
        self.skk += dk * dk.transpose();
        self.syk += dy * dk.transpose();
    }

    pub fn frames(&self) -> usize {
        self.n as usize
    }

    /// K_p_hat of (RC16); None with fewer than 3 frames or a singular motion.
    pub fn k_p(&self) -> Option<Matrix2<f64>> {
        if self.n < 3.0 {
            return None;
        }
        let ckk = self.skk - self.sk * self.sk.transpose() / self.n;
        let cyk = self.syk - self.sy * self.sk.transpose() / self.n;
        let inv = ckk.try_inverse()?;
        let k = cyk * inv;
        k.iter().all(|v| v.is_finite()).then_some(k)
    }
}
