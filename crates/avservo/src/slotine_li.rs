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
use crate::regressor::regressor_trig;
use crate::robust::Modification;
use nalgebra::{Matrix2, Vector2, Vector5};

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

    /// V_r of eq. (11).
    #[inline]
    pub fn lyapunov(&self, sigma: &Vector2<f64>, m: &Matrix2<f64>, a_hat: &Vector5<f64>, a: &Vector5<f64>) -> f64 {
        let a_tilde = a_hat - a;
        0.5 * (sigma.dot(&(m * sigma)) + a_tilde.component_div(&self.gamma).dot(&a_tilde))
    }
}
