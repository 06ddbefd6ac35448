//! Calibrated IBVS with a computed-torque velocity loop (docs/baselines.md, Sec. 2):
//!
//!   qdot_d = (K_p_hat J)^-1 (ydot_cd - lambda e_c)                                  (I1)
//!   u = (K_p_hat J)^-1 (yddot_cd - K_p_hat Jdot qdot) + K_v (qdot_d - qdot)
//!   tau = Y(q, qdot, qdot, u) a_hat = M_hat u + C_hat qdot + g_hat                 (I2)
//!
//! Outer loop: Chaumette and Hutchinson, IEEE RAM 2006, eq. (3)-(5); inner: Siciliano et al.,
//! *Robotics*, 2009, Sec. 8.5.2.

use super::{Law, Target};
use crate::arm::{solve2, Arm, Trig};
use crate::blocks::{CtrlSignals, Measurements};
use crate::regressor::regressor_trig;
use nalgebra::{Matrix2, Vector2, Vector5};

#[derive(Debug, Clone, PartialEq)]
pub struct Ibvs {
    pub kinematics: Arm,
    pub k_p_hat: Matrix2<f64>,
    pub lambda: f64,
    pub k_v: Vector2<f64>,
    pub a_hat: Vector5<f64>,
}

impl Ibvs {
    pub fn new(cfg: &crate::config::Config, kinematics: Arm, a_hat: Vector5<f64>) -> Self {
        Ibvs { kinematics, k_p_hat: super::believed_camera(cfg), lambda: cfg.ibvs.lambda, k_v: Vector2::from(cfg.ibvs.k_v), a_hat }
    }
}

/// tau = Y(q, qdot, qdot, u) a_hat with u = qddot_ff + K_v (qdot_d - qdot): (I2), (B3).
#[inline]
pub fn velocity_loop(trig: &Trig, qdot: &Vector2<f64>, qdot_d: &Vector2<f64>, qddot_ff: &Vector2<f64>, k_v: &Vector2<f64>, a_hat: &Vector5<f64>) -> Vector2<f64> {
    let u = qddot_ff + k_v.component_mul(&(qdot_d - qdot));
    regressor_trig(trig, qdot, qdot, &u) * a_hat
}

impl Law for Ibvs {
    #[inline]
    fn evaluate(&mut self, _t: f64, m: &Measurements, g: &Target, _frozen: bool) -> Vector2<f64> {
        let trig = Trig::new(&m.q);
        let j = self.kinematics.jacobian_trig(&trig);
        let j_dot = self.kinematics.jacobian_dot_trig(&trig, &m.qdot);
        let l = self.k_p_hat * j;
        let e_c = m.y_c - g.y_cd;
        let qdot_d = solve2(&l, &(g.ydot_cd - self.lambda * e_c));
        let ff = solve2(&l, &(g.yddot_cd - self.k_p_hat * (j_dot * m.qdot)));
        velocity_loop(&trig, &m.qdot, &qdot_d, &ff, &self.k_v, &self.a_hat)
    }

    fn record(&self, out: &mut CtrlSignals) {
        out.a_hat = self.a_hat;
    }
}
