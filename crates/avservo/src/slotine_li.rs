//! Slotine-Li adaptive motion control in joint space (Sec. 6 form of eq. (8)-(10)):
//!
//!   sigma = qdot - qdot_r                                  (8)
//!   tau   = Y(q, qdot, qdot_r, qddot_r) a_hat - K_D sigma  (9), u_2 = 0
//!   da_hat/dt = -Gamma Y^T sigma                           (10)
//!   2 V_r = sigma^T M sigma + a_tilde^T Gamma^{-1} a_tilde (11)
//! State: a_hat (5).
//!
//! Cartesian form, (8)-(10) as written, with sigma_c = ydot - ydot_r = J sigma (ydot_r = x_r = J qdot_r):
//! the Cartesian regressor of (3) is Ybar = J^{-T} Y(q, qdot, qdot_r, qddot_r), so
//! tau = J^T F = Y a_hat - J^T K_D J sigma and da_hat/dt = -Gamma Ybar^T sigma_c = -Gamma Y^T sigma:
//! only the damping changes. V_r is the same number (sigma_c^T Mbar sigma_c = sigma^T M sigma),
//! with dV_r/dt = -sigma_c^T K_D sigma_c (13).
//! With `robust` set, (10) becomes (10') of [`crate::robust`].

use crate::arm::Trig;
use crate::config::MotionSpace;
use crate::regressor::{regressor_a_partials, regressor_t_partials, regressor_trig};
use crate::robust::Modification;
use nalgebra::{Matrix2, Matrix2x5, Matrix5, Matrix5x2, Vector2, Vector5};

#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SlotineLi {
    /// diagonal of K_D
    pub k_d: Vector2<f64>,
    /// diagonal of Gamma
    pub gamma: Vector5<f64>,
    pub space: MotionSpace,
    pub robust: Modification<5>,
}

#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SlotineLiOut {
    pub tau: Vector2<f64>,
    pub da_hat: Vector5<f64>,
}

impl SlotineLi {
    #[inline]
    pub fn law(
        &self,
        trig: &Trig,
        qdot: &Vector2<f64>,
        qdot_r: &Vector2<f64>,
        qddot_r: &Vector2<f64>,
        sigma: &Vector2<f64>,
        a_hat: &Vector5<f64>,
        j: &Matrix2<f64>,
    ) -> SlotineLiOut {
        let y = regressor_trig(trig, qdot, qdot_r, qddot_r);
        let damping = match self.space {
            MotionSpace::Joint => self.k_d.component_mul(sigma),
            MotionSpace::Cartesian => j.transpose() * self.k_d.component_mul(&(j * sigma)),
        };
        let tau = y * a_hat - damping;
        let mut da_hat = -(y.transpose() * sigma).component_mul(&self.gamma);
        if !self.robust.is_none() {
            let m = &self.robust;
            let s_dz = m.dead_zone_vec(sigma);
            let g = -(y.transpose() * s_dz).component_mul(&self.gamma);
            let n = sigma.norm();
            for i in 0..5 {
                da_hat[i] = m.project(a_hat[i], i, g[i] - m.leak(a_hat[i], i, n));
            }
        }
        SlotineLiOut { tau, da_hat }
    }

    /// Partials of [`SlotineLi::law`]'s tau (9) and da_hat/dt (10) (or (10')) with respect to its
    /// inputs q (through trig, and J with `dj_dq` = dJ/dq_k), qdot, qdot_r, qddot_r, sigma, a_hat.
    ///   tau:  d(Y a_hat) from `regressor_a_partials`, d/da_hat = Y; damping K_D sigma, or
    ///         J^T K_D J sigma (Cartesian: d/dq_k = dJ_k^T K_D J sigma + J^T K_D dJ_k sigma)
    ///   (10): -Gamma d(Y^T sigma) from `regressor_t_partials`, d/dsigma = -Gamma Y^T
    ///   (10'): s_dz = dz(sigma) in place of sigma (d s_dz/dsigma from `dead_zone_vec_jacobian`),
    ///         minus the leakage (d/da_hat_i, d/d|sigma|), a row zeroed where the projection acts.
    #[allow(clippy::too_many_arguments)]
    #[inline]
    pub fn partials(
        &self,
        trig: &Trig,
        qdot: &Vector2<f64>,
        qdot_r: &Vector2<f64>,
        qddot_r: &Vector2<f64>,
        sigma: &Vector2<f64>,
        a_hat: &Vector5<f64>,
        j: &Matrix2<f64>,
        dj_dq: &[Matrix2<f64>; 2],
    ) -> SlotineLiPartials {
        let y = regressor_trig(trig, qdot, qdot_r, qddot_r);
        let pa = regressor_a_partials(trig, qdot, qdot_r, qddot_r, a_hat);
        let (damp_sigma, damp_q) = match self.space {
            MotionSpace::Joint => (Matrix2::from_diagonal(&self.k_d), Matrix2::zeros()),
            MotionSpace::Cartesian => {
                let kj = Matrix2::from_diagonal(&self.k_d) * j;
                let col = |k: usize| dj_dq[k].transpose() * (kj * sigma) + kj.transpose() * (dj_dq[k] * sigma);
                (j.transpose() * kj, Matrix2::from_columns(&[col(0), col(1)]))
            }
        };
        let tau = SlTau { q: pa.q - damp_q, qdot: pa.qdot, qdot_r: pa.qdot_r, qddot_r: pa.qddot_r, sigma: -damp_sigma, a_hat: y };
        let gamma = Matrix5::from_diagonal(&self.gamma);
        let da_hat = if self.robust.is_none() {
            let pt = regressor_t_partials(trig, qdot, qdot_r, qddot_r, sigma);
            SlAdapt { q: -gamma * pt.q, qdot: -gamma * pt.qdot, qdot_r: -gamma * pt.qdot_r, qddot_r: -gamma * pt.qddot_r, sigma: -gamma * y.transpose(), a_hat: Matrix5::zeros() }
        } else {
            let m = &self.robust;
            let s_dz = m.dead_zone_vec(sigma);
            let pt = regressor_t_partials(trig, qdot, qdot_r, qddot_r, &s_dz);
            let mut p = SlAdapt {
                q: -gamma * pt.q,
                qdot: -gamma * pt.qdot,
                qdot_r: -gamma * pt.qdot_r,
                qddot_r: -gamma * pt.qddot_r,
                sigma: -gamma * y.transpose() * m.dead_zone_vec_jacobian(sigma),
                a_hat: Matrix5::zeros(),
            };
            let g = -(y.transpose() * s_dz).component_mul(&self.gamma);
            let n = sigma.norm();
            // d|sigma|/dsigma = sigma^T / |sigma| (0 at sigma = 0, where |.| has no derivative)
            let dn = if n > 0.0 { sigma.transpose() / n } else { nalgebra::RowVector2::zeros() };
            for i in 0..5 {
                if m.projecting(a_hat[i], i, g[i] - m.leak(a_hat[i], i, n)) {
                    p.zero_row(i);
                    continue;
                }
                let (dl_dx, dl_de) = m.leak_partials(a_hat[i], i, n);
                p.a_hat[(i, i)] -= dl_dx;
                let row = p.sigma.row(i) - dl_de * dn;
                p.sigma.set_row(i, &row);
            }
            p
        };
        SlotineLiPartials { tau, da_hat }
    }

    /// V_r of eq. (11).
    #[inline]
    pub fn lyapunov(&self, sigma: &Vector2<f64>, m: &Matrix2<f64>, a_hat: &Vector5<f64>, a: &Vector5<f64>) -> f64 {
        let a_tilde = a_hat - a;
        0.5 * (sigma.dot(&(m * sigma)) + a_tilde.component_div(&self.gamma).dot(&a_tilde))
    }
}

/// Partials of tau (9): column k of each 2x2 the derivative with respect to entry k.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SlTau {
    pub q: Matrix2<f64>,
    pub qdot: Matrix2<f64>,
    pub qdot_r: Matrix2<f64>,
    pub qddot_r: Matrix2<f64>,
    pub sigma: Matrix2<f64>,
    pub a_hat: Matrix2x5<f64>,
}

/// Partials of da_hat/dt (10).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SlAdapt {
    pub q: Matrix5x2<f64>,
    pub qdot: Matrix5x2<f64>,
    pub qdot_r: Matrix5x2<f64>,
    pub qddot_r: Matrix5x2<f64>,
    pub sigma: Matrix5x2<f64>,
    pub a_hat: Matrix5<f64>,
}

impl SlAdapt {
    /// Row i zero: a rate the projection holds at 0.
    fn zero_row(&mut self, i: usize) {
        self.q.row_mut(i).fill(0.0);
        self.qdot.row_mut(i).fill(0.0);
        self.qdot_r.row_mut(i).fill(0.0);
        self.qddot_r.row_mut(i).fill(0.0);
        self.sigma.row_mut(i).fill(0.0);
        self.a_hat.row_mut(i).fill(0.0);
    }
}

/// [`SlotineLi::partials`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SlotineLiPartials {
    pub tau: SlTau,
    pub da_hat: SlAdapt,
}
