//! Adaptive Jacobian tracking with the image velocity (Cheah, Liu and Slotine, IEEE TAC 51(6),
//! 2006), in image space with the four entries of K_p as kinematic parameters (docs/baselines.md,
//! Sec. 4):
//!
//!   dy = y_c - y_cd,  dydot = ydot_hat - ydot_cd,  ydot_r = ydot_cd - alpha dy,
//!   yddot_r = yddot_cd - alpha dydot                                                   (A1)
//!   J_hat = K_p_hat J,  qdot_r = J_hat^-1 ydot_r,  qddot_r = J_hat^-1 (yddot_r - J_hat_dot qdot_r),
//!   J_hat_dot = dK_p_hat/dt J + K_p_hat Jdot                                           (A2)
//!   s = qdot - qdot_r                                                                  (A3)
//!   tau = -J_hat^T (K_v dydot + K_p dy) - K s + Y(q, qdot, qdot_r, qddot_r) a_hat      (A4)
//!   da_hat/dt = -L_d Y^T s,  dK_p_hat/dt = L_k (K_v dydot + K_p dy) (J qdot)^T         (A5)
//!
//! (A5) for K_p_hat is L_k Y_k^T (K_v dydot + K_p dy) with Y_k theta_k = K_p J qdot. ydot_hat:
//! the frame differences through a first-order filter, updated at each new frame.

use super::{Law, Target};
use crate::arm::{solve2, Arm, Trig};
use crate::blocks::{CtrlSignals, Measurements};
use crate::regressor::regressor_trig;
use nalgebra::{Matrix2, Vector2, Vector5};

#[derive(Debug, Clone, PartialEq)]
pub struct AdaptiveJacobian {
    pub kinematics: Arm,
    pub alpha: f64,
    pub k_p: Vector2<f64>,
    pub k_v: Vector2<f64>,
    pub k: Vector2<f64>,
    pub l_k: f64,
    pub l_d: Vector5<f64>,
    pub velocity_cutoff: f64,
    pub k_p_hat: Matrix2<f64>,
    pub a_hat: Vector5<f64>,
    /// their derivatives at the last step
    pub dk_p_hat: Matrix2<f64>,
    pub da_hat: Vector5<f64>,
    /// image velocity estimate and the last frame
    pub ydot_hat: Vector2<f64>,
    y_prev: Vector2<f64>,
    t_prev: f64,
    pub s: Vector2<f64>,
}

impl AdaptiveJacobian {
    pub fn new(cfg: &crate::config::Config, kinematics: Arm, a_hat: Vector5<f64>) -> Self {
        let c = &cfg.adaptive_jacobian;
        let nan2 = Vector2::repeat(f64::NAN);
        AdaptiveJacobian {
            kinematics,
            alpha: c.alpha,
            k_p: Vector2::from(c.k_p),
            k_v: Vector2::from(c.k_v),
            k: Vector2::from(c.k),
            l_k: c.l_k,
            l_d: Vector5::from(c.l_d),
            velocity_cutoff: c.velocity_cutoff,
            k_p_hat: super::believed_camera(cfg),
            a_hat,
            dk_p_hat: Matrix2::zeros(),
            da_hat: Vector5::zeros(),
            ydot_hat: Vector2::zeros(),
            y_prev: nan2,
            t_prev: f64::NAN,
            s: nan2,
        }
    }
}

impl Law for AdaptiveJacobian {
    fn advance(&mut self, h: f64) {
        self.k_p_hat += h * self.dk_p_hat;
        self.a_hat += h * self.da_hat;
    }

    #[inline]
    fn evaluate(&mut self, t: f64, m: &Measurements, g: &Target, _frozen: bool) -> Vector2<f64> {
        if m.new_frame {
            if self.t_prev.is_finite() {
                let dt = t - self.t_prev;
                let w = (m.y_c - self.y_prev) / dt;
                let b = if self.velocity_cutoff > 0.0 { (-2.0 * std::f64::consts::PI * self.velocity_cutoff * dt).exp() } else { 0.0 };
                self.ydot_hat = b * self.ydot_hat + (1.0 - b) * w;
            }
            self.y_prev = m.y_c;
            self.t_prev = t;
        }
        let trig = Trig::new(&m.q);
        let j = self.kinematics.jacobian_trig(&trig);
        let j_dot = self.kinematics.jacobian_dot_trig(&trig, &m.qdot);
        // (A1)
        let dy = m.y_c - g.y_cd;
        let dydot = self.ydot_hat - g.ydot_cd;
        let ydot_r = g.ydot_cd - self.alpha * dy;
        let yddot_r = g.yddot_cd - self.alpha * dydot;
        // (A5), kinematic part first: (A2) uses it
        let z = self.k_v.component_mul(&dydot) + self.k_p.component_mul(&dy);
        self.dk_p_hat = self.l_k * z * (j * m.qdot).transpose();
        // (A2)-(A3)
        let j_hat = self.k_p_hat * j;
        let j_hat_dot = self.dk_p_hat * j + self.k_p_hat * j_dot;
        let qdot_r = solve2(&j_hat, &ydot_r);
        let qddot_r = solve2(&j_hat, &(yddot_r - j_hat_dot * qdot_r));
        self.s = m.qdot - qdot_r;
        // (A4), (A5)
        let y = regressor_trig(&trig, &m.qdot, &qdot_r, &qddot_r);
        self.da_hat = -(y.transpose() * self.s).component_mul(&self.l_d);
        -j_hat.transpose() * z - self.k.component_mul(&self.s) + y * self.a_hat
    }

    fn record(&self, out: &mut CtrlSignals) {
        out.sigma = self.s;
        out.a_hat = self.a_hat;
    }
}
