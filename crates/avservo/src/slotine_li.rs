//! Slotine-Li adaptive motion control in joint space (Sec. 6 form of eq. (8)-(10)):
//!
//!   sigma = qdot - qdot_r                                  (8)
//!   tau   = Y(q, qdot, qdot_r, qddot_r) a_hat - K_D sigma  (9), u_2 = 0
//!   da_hat/dt = -Gamma Y^T sigma                           (10)
//!   2 V_r = sigma^T M sigma + a_tilde^T Gamma^{-1} a_tilde (11)
//! State: a_hat (5).

use crate::arm::Trig;
use crate::regressor::regressor_t;
use nalgebra::{Matrix2, Vector2, Vector5};

#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SlotineLi {
    /// diagonal of K_D
    pub k_d: Vector2<f64>,
    /// diagonal of Gamma
    pub gamma: Vector5<f64>,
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
    ) -> SlotineLiOut {
        let y = regressor_t(trig, qdot, qdot_r, qddot_r);
        let tau = y * a_hat - self.k_d.component_mul(sigma);
        let da_hat = -(y.transpose() * sigma).component_mul(&self.gamma);
        SlotineLiOut { tau, da_hat }
    }

    /// V_r of eq. (11).
    #[inline]
    pub fn lyapunov(&self, sigma: &Vector2<f64>, m: &Matrix2<f64>, a_hat: &Vector5<f64>, a: &Vector5<f64>) -> f64 {
        let a_tilde = a_hat - a;
        0.5 * (sigma.dot(&(m * sigma)) + a_tilde.component_div(&self.gamma).dot(&a_tilde))
    }
}
