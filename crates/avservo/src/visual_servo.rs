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
use nalgebra::{SMatrix, Vector2, Vector3};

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

    /// Partials of [`VisualServo::evaluate`]'s v and state derivative with respect to its inputs,
    /// in the order of [`VS_INPUTS`] (the state, then y_c and e_c; r enters no partial), by
    /// forward-mode differentiation of (24), (39)-(43), (28) line by line: each quantity is
    /// carried with its row of partials. Plain (41) is (41') with no dead zone, leakage or box.
    #[inline]
    pub fn partials(&self, s: &VsState, y_c: &Vector2<f64>, r: &Vector2<f64>, e_c: &Vector2<f64>) -> VsPartials {
        type Row = SMatrix<f64, 1, N_VS_IN>;
        let unit = |i: usize| {
            let mut u = Row::zeros();
            u[i] = 1.0;
            u
        };
        let (lc, l0) = (self.lambda_c, self.lambda_0);
        let m = &self.robust;
        // (24)
        let omega = self.omega(&s.zeta_y, y_c, r);
        let d_omega = [0, 1].map(|i| 2.0 * lc * l0 * l0 * unit(vs_in::ZETA_Y + i) - (lc * lc + 2.0 * lc * l0) * unit(vs_in::Y_C + i));
        // (39)-(40): Psi_2 = omega_f, Psi_1 = (omega_f, v_hat_f2)
        let psi_2 = s.omega_f;
        let d_psi_2 = [unit(vs_in::OMEGA_F), unit(vs_in::OMEGA_F + 1)];
        let v_hat_f2 = s.theta_2.dot(&psi_2);
        let d_v_hat_f2 = (0..2).fold(Row::zeros(), |acc, k| acc + s.theta_2[k] * d_psi_2[k] + psi_2[k] * unit(vs_in::THETA_2 + k));
        let psi_1 = Vector3::new(psi_2[0], psi_2[1], v_hat_f2);
        let d_psi_1 = [d_psi_2[0], d_psi_2[1], d_v_hat_f2];
        // (41'): rate_k = -gamma_i sgn(d_i) dz(e_ci) Psi_i,k - L(theta_i,k, |e_ci|), projected
        let rate = |gain: f64, e: f64, e_col: usize, psi: f64, d_psi: &Row, theta: f64, at: usize, th_col: usize| -> (f64, Row) {
            let dz = m.dead_zone_scalar(e);
            let value = gain * dz * psi - m.leak(theta, at, e.abs());
            if m.projecting(theta, at, value) {
                return (0.0, Row::zeros());
            }
            let (dl_dx, dl_de) = m.leak_partials(theta, at, e.abs());
            let d_abs_e = if e == 0.0 { 0.0 } else { e.signum() };
            let d = (gain * m.dead_zone_scalar_slope(e) * psi - dl_de * d_abs_e) * unit(e_col) + (gain * dz) * d_psi - dl_dx * unit(th_col);
            (value, d)
        };
        let g2 = -self.gamma[1] * self.sgn_d[1];
        let mut dtheta_2 = Vector2::zeros();
        let mut d_dtheta_2 = [Row::zeros(); 2];
        for k in 0..2 {
            (dtheta_2[k], d_dtheta_2[k]) = rate(g2, e_c[1], vs_in::E_C + 1, psi_2[k], &d_psi_2[k], s.theta_2[k], 3 + k, vs_in::THETA_2 + k);
        }
        // (42)-(43), row 2 first
        let mut d_v_hat_2 = Row::zeros();
        for k in 0..2 {
            d_v_hat_2 += psi_2[k] * d_dtheta_2[k] + dtheta_2[k] * d_psi_2[k] + omega[k] * unit(vs_in::THETA_2 + k) + s.theta_2[k] * d_omega[k];
        }
        let d_omega_1 = [d_omega[0], d_omega[1], d_v_hat_2];
        let omega_1 = Vector3::new(omega[0], omega[1], dtheta_2.dot(&psi_2) + s.theta_2.dot(&omega));
        let g1 = -self.gamma[0] * self.sgn_d[0];
        let mut dtheta_1 = Vector3::zeros();
        let mut d_dtheta_1 = [Row::zeros(); 3];
        for k in 0..3 {
            (dtheta_1[k], d_dtheta_1[k]) = rate(g1, e_c[0], vs_in::E_C, psi_1[k], &d_psi_1[k], s.theta_1[k], k, vs_in::THETA_1 + k);
        }
        let mut d_v_hat_1 = Row::zeros();
        for k in 0..3 {
            d_v_hat_1 += psi_1[k] * d_dtheta_1[k] + dtheta_1[k] * d_psi_1[k] + omega_1[k] * unit(vs_in::THETA_1 + k) + s.theta_1[k] * d_omega_1[k];
        }
        // (28)
        let d_v = [d_v_hat_1 - 2.0 * lc * unit(vs_in::ZETA_V), d_v_hat_2 - 2.0 * lc * unit(vs_in::ZETA_V + 1)];
        let mut p = VsPartials { v: SMatrix::zeros(), d: SMatrix::zeros() };
        for i in 0..2 {
            p.v.set_row(i, &d_v[i]);
            p.d.set_row(vs_in::ZETA_Y + i, &(-l0 * unit(vs_in::ZETA_Y + i) + unit(vs_in::Y_C + i)));
            p.d.set_row(vs_in::ZETA_V + i, &(-l0 * unit(vs_in::ZETA_V + i) + d_v[i]));
            p.d.set_row(vs_in::OMEGA_F + i, &(-lc * unit(vs_in::OMEGA_F + i) + d_omega[i]));
            p.d.set_row(vs_in::THETA_2 + i, &d_dtheta_2[i]);
        }
        for k in 0..3 {
            p.d.set_row(vs_in::THETA_1 + k, &d_dtheta_1[k]);
        }
        p
    }
}

/// The visual servo's state (its order in the loop state: zeta_y, zeta_v, omega_f, theta_1,
/// theta_2) and inputs y_c, e_c, as offsets of the partials' columns.
pub mod vs_in {
    pub const ZETA_Y: usize = 0;
    pub const ZETA_V: usize = 2;
    pub const OMEGA_F: usize = 4;
    pub const THETA_1: usize = 6;
    pub const THETA_2: usize = 9;
    /// the state's size
    pub const N_STATE: usize = 11;
    pub const Y_C: usize = 11;
    pub const E_C: usize = 13;
}
/// Columns of [`VsPartials`]: the 11 states, y_c (2), e_c (2).
pub const N_VS_IN: usize = 15;
/// Names of the partials' inputs, column by column.
pub const VS_INPUTS: [&str; N_VS_IN] = [
    "zeta_y1", "zeta_y2", "zeta_v1", "zeta_v2", "omega_f1", "omega_f2", "theta_11", "theta_12", "theta_13", "theta_21", "theta_22", "y_c1", "y_c2", "e_c1", "e_c2",
];

/// [`VisualServo::partials`]: rows of v (2) and of the state derivative (11, state order).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct VsPartials {
    pub v: SMatrix<f64, 2, N_VS_IN>,
    pub d: SMatrix<f64, { vs_in::N_STATE }, N_VS_IN>,
}

