//! The sampled adaptation of the real-camera variant (docs/real-camera.md, Sec. 3): per-parameter
//! gains, the normalized gradient and the linearly implicit step of the laws (10) and (41).
//!
//! For a gradient law x' = -G Y s with s = Y'(x - x*) + ... (Y the regressor, G = diag(g) > 0),
//! over a step h:
//!   normalized:  G_n = G / (1 + mu |Y|^2)                                                (RC7)
//!   Euler:       x+ = x - h G_n Y s,    stable (s = Y' x~ alone) iff rho = h lambda_max(Y' G_n Y) < 2   (RC8)
//!   implicit:    x+ = x - (I + h G_n Y Y')^{-1} h G_n Y s = x - h G_n Y (I + h Y' G_n Y)^{-1} s       (RC9)
//! (RC9) is the backward Euler step of x' = -G_n Y Y'(x - x*) linearized at x, stable for any rho.
//! Theta (41), a scalar error per row i: rate_i = -sgn(d_i) e_i G_i Psi_i / (1 + h Psi_i' G_i Psi_i).
//! a_hat (10), Y (2x5), s = sigma: rate = -G Y' (I_2 + h Y G Y')^{-1} sigma.
//! In the implicit case h is the nominal period of the update, so (42) sees the same rate.

use crate::regressor::regressor_trig;
use crate::visual_servo::{VisualServo, VsOut, VsState};
use nalgebra::{Matrix2, SVector, Vector2, Vector3, Vector5};

/// The options of `adaptation`, resolved.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Adapt {
    pub gamma_1: Vector3<f64>,
    pub gamma_2: Vector2<f64>,
    /// 0: not normalized
    pub mu_theta: f64,
    pub mu_a: f64,
    pub implicit: bool,
    /// nominal period of the theta update [s] (controller period, or camera period on_frame)
    pub h_theta: f64,
    /// controller period [s]
    pub h_a: f64,
}

/// (41) with (RC7)-(RC9) for one row: the rate and rho of (RC8).
#[inline]
pub fn theta_rate<const N: usize>(g: &SVector<f64, N>, sgn_d: f64, e: f64, psi: &SVector<f64, N>, mu: f64, h: f64, implicit: bool) -> (SVector<f64, N>, f64) {
    let n = 1.0 + mu * psi.norm_squared();
    let gn = g / n;
    let rho = h * psi.dot(&gn.component_mul(psi));
    let scale = if implicit { 1.0 / (1.0 + rho) } else { 1.0 };
    ((-sgn_d * e * scale) * gn.component_mul(psi), rho)
}

/// (10) with (RC7)-(RC9): the rate and rho = h lambda_max(Y G_n Y').
#[inline]
pub fn a_rate(g: &Vector5<f64>, y: &nalgebra::Matrix2x5<f64>, sigma: &Vector2<f64>, mu: f64, h: f64, implicit: bool) -> (Vector5<f64>, f64) {
    let n = 1.0 + mu * y.norm_squared();
    let gn = g / n;
    let mut ygy: Matrix2<f64> = Matrix2::zeros();
    for i in 0..2 {
        for j in 0..2 {
            ygy[(i, j)] = (0..5).map(|k| y[(i, k)] * gn[k] * y[(j, k)]).sum::<f64>();
        }
    }
    // largest eigenvalue of the symmetric 2x2
    let (tr, det) = (ygy[(0, 0)] + ygy[(1, 1)], ygy.determinant());
    let lmax = 0.5 * (tr + (tr * tr - 4.0 * det).max(0.0).sqrt());
    let rho = h * lmax;
    let w = if implicit {
        let m = Matrix2::identity() + h * ygy;
        let d = m.determinant();
        Vector2::new(m[(1, 1)] * sigma[0] - m[(0, 1)] * sigma[1], -m[(1, 0)] * sigma[0] + m[(0, 0)] * sigma[1]) / d
    } else {
        *sigma
    };
    (-(y.transpose() * w).component_mul(&gn), rho)
}

/// The regressor Y of (9) at the cascade's qdot_r, qddot_r.
#[inline]
pub fn regressor_of(trig: &crate::arm::Trig, qdot: &Vector2<f64>, qdot_r: &Vector2<f64>, qddot_r: &Vector2<f64>) -> nalgebra::Matrix2x5<f64> {
    regressor_trig(trig, qdot, qdot_r, qddot_r)
}

/// What the adaptation (41) compares: its error and its regressor (Psi_2, and v_hat_f2 of Psi_1).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AdaptInput {
    pub e: Vector2<f64>,
    pub psi_2: Vector2<f64>,
    pub v_hat_f2: f64,
}

/// The visual servo (24), (28), (39)-(43) with the adaptation (41) fed `a` and shaped by (RC7)-(RC9);
/// the filters see y_c. Returns the output and max rho of the two rows.
#[inline]
pub fn visual_servo(vs: &VisualServo, ad: &Adapt, s: &VsState, y_c: &Vector2<f64>, r: &Vector2<f64>, a: &AdaptInput) -> (VsOut, f64) {
    let omega = vs.omega(&s.zeta_y, y_c, r);
    let psi_2 = s.omega_f;
    let v_hat_f2 = s.theta_2.dot(&psi_2);
    let psi_1 = Vector3::new(s.omega_f[0], s.omega_f[1], v_hat_f2);
    let psi_1a = Vector3::new(a.psi_2[0], a.psi_2[1], a.v_hat_f2);
    let (dtheta_2, rho_2) = theta_rate(&ad.gamma_2, vs.sgn_d[1], a.e[1], &a.psi_2, ad.mu_theta, ad.h_theta, ad.implicit);
    let v_hat_2 = dtheta_2.dot(&psi_2) + s.theta_2.dot(&omega);
    let omega_1 = Vector3::new(omega[0], omega[1], v_hat_2);
    let (dtheta_1, rho_1) = theta_rate(&ad.gamma_1, vs.sgn_d[0], a.e[0], &psi_1a, ad.mu_theta, ad.h_theta, ad.implicit);
    let v_hat_1 = dtheta_1.dot(&psi_1) + s.theta_1.dot(&omega_1);
    let v_hat = Vector2::new(v_hat_1, v_hat_2);
    let v = v_hat - 2.0 * vs.lambda_c * s.zeta_v;
    let d = VsState {
        zeta_y: -vs.lambda_0 * s.zeta_y + y_c,
        zeta_v: -vs.lambda_0 * s.zeta_v + v,
        omega_f: -vs.lambda_c * s.omega_f + omega,
        theta_1: dtheta_1,
        theta_2: dtheta_2,
    };
    (VsOut { v, omega, v_hat, d }, rho_1.max(rho_2))
}
