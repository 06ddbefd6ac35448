//! Adaptive visual servo without image velocity: MRAC of relative degree two with SDU
//! factorization, eq. (19)-(43) and Table 1.
//!
//!   omega = 2 lambda_c lambda_0^2 Lambda^{-1} y_c - (lambda_c^2 + 2 lambda_c lambda_0) y_c + lambda_c^2 r  (24)
//!   omega_f = L^{-1} omega, L(s) = s + lambda_c                                                         (31)
//!   Psi_2 = omega_f,  Psi_1 = [omega_f; v_hat_f2],  v_hat_fi = theta_i^T Psi_i                          (39)-(40)
//!   dtheta_i/dt = -gamma_i sgn(d_i) e_ci Psi_i                                                          (41)
//!   v_hat_i = dtheta_i^T Psi_i + theta_i^T Omega_i,  Omega_2 = omega,  Omega_1 = [omega; v_hat_2]       (42)-(43)
//!   v = v_hat - 2 lambda_c Lambda^{-1} v,  Lambda(s) = s + lambda_0                                     (28)
//! v_hat_2 is computed first: Psi_1 and Omega_1 contain it; there is no algebraic loop.
//! With `robust` set, (41) becomes (41') of [`crate::robust`]; (42) uses the modified rate.
//! State: zeta_y = Lambda^{-1} y_c, zeta_v = Lambda^{-1} v, omega_f, theta_1 (3), theta_2 (2).

use crate::robust::Modification;
use nalgebra::{Vector2, Vector3};

#[derive(Debug, Clone, Copy, PartialEq)]
pub struct VisualServo {
    pub lambda_c: f64,
    pub lambda_0: f64,
    pub gamma: Vector2<f64>,
    pub sgn_d: Vector2<f64>,
    /// of theta = (theta_1, theta_2)
    pub robust: Modification<5>,
}

#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct VsState {
    pub zeta_y: Vector2<f64>,
    pub zeta_v: Vector2<f64>,
    pub omega_f: Vector2<f64>,
    pub theta_1: Vector3<f64>,
    pub theta_2: Vector2<f64>,
}

#[derive(Debug, Clone, Copy, PartialEq)]
pub struct VsOut {
    pub v: Vector2<f64>,
    pub omega: Vector2<f64>,
    pub v_hat: Vector2<f64>,
    /// time derivative of the state
    pub d: VsState,
}

impl VisualServo {
    /// omega of eq. (24).
    #[inline]
    pub fn omega(&self, zeta_y: &Vector2<f64>, y_c: &Vector2<f64>, r: &Vector2<f64>) -> Vector2<f64> {
        let (lc, l0) = (self.lambda_c, self.lambda_0);
        2.0 * lc * l0 * l0 * zeta_y - (lc * lc + 2.0 * lc * l0) * y_c + lc * lc * r
    }

    #[inline]
    pub fn evaluate(&self, s: &VsState, y_c: &Vector2<f64>, r: &Vector2<f64>, e_c: &Vector2<f64>) -> VsOut {
        let omega = self.omega(&s.zeta_y, y_c, r);
        let psi_2 = s.omega_f;
        let v_hat_f2 = s.theta_2.dot(&psi_2);
        let psi_1 = Vector3::new(s.omega_f[0], s.omega_f[1], v_hat_f2);
        let plain = self.robust.is_none();
        let mut dtheta_2 = (-self.gamma[1] * self.sgn_d[1] * e_c[1]) * psi_2;
        if !plain {
            let e = self.robust.dead_zone_scalar(e_c[1]);
            for k in 0..2 {
                let rate = -self.gamma[1] * self.sgn_d[1] * e * psi_2[k] - self.robust.leak(s.theta_2[k], 3 + k, e_c[1].abs());
                dtheta_2[k] = self.robust.project(s.theta_2[k], 3 + k, rate);
            }
        }
        let v_hat_2 = dtheta_2.dot(&psi_2) + s.theta_2.dot(&omega);
        let omega_1 = Vector3::new(omega[0], omega[1], v_hat_2);
        let mut dtheta_1 = (-self.gamma[0] * self.sgn_d[0] * e_c[0]) * psi_1;
        if !plain {
            let e = self.robust.dead_zone_scalar(e_c[0]);
            for k in 0..3 {
                let rate = -self.gamma[0] * self.sgn_d[0] * e * psi_1[k] - self.robust.leak(s.theta_1[k], k, e_c[0].abs());
                dtheta_1[k] = self.robust.project(s.theta_1[k], k, rate);
            }
        }
        let v_hat_1 = dtheta_1.dot(&psi_1) + s.theta_1.dot(&omega_1);
        let v_hat = Vector2::new(v_hat_1, v_hat_2);
        let v = v_hat - 2.0 * self.lambda_c * s.zeta_v;
        let d = VsState {
            zeta_y: -self.lambda_0 * s.zeta_y + y_c,
            zeta_v: -self.lambda_0 * s.zeta_v + v,
            omega_f: -self.lambda_c * s.omega_f + omega,
            theta_1: dtheta_1,
            theta_2: dtheta_2,
        };
        VsOut { v, omega, v_hat, d }
    }
}
