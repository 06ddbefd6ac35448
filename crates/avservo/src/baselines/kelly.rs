//! Kelly's image-based PD with gravity compensation (R. Kelly, IEEE T-RA 12(5), 1996, eq. (9)),
//! with the desired-velocity feedforward of docs/baselines.md:
//!
//!   tau = J^T (S R_hat)^T K_p (y_cd - y_c) + K_v (qdot_d - qdot) + g_hat(q)        (K1)
//!   qdot_d = (K_p_hat J)^-1 ydot_cd if feedforward, else 0                         (K2)
//!
//! S: the sign pattern of (f/Z) diag(-alpha_1, alpha_2); R_hat = R(phi + phi_error). With
//! ydot_cd = 0, (K1) is Kelly's law; V of (K3) is its Lyapunov function.

use super::{gravity_hat, Law, Target};
use crate::arm::{solve2, Arm, Trig};
use crate::blocks::{CtrlSignals, Measurements};
use nalgebra::{Matrix2, Vector2, Vector5};

#[derive(Debug, Clone, PartialEq)]
pub struct Kelly {
    pub kinematics: Arm,
    /// S R_hat
    pub s_r_hat: Matrix2<f64>,
    /// K_p_hat of (B1), for the feedforward
    pub k_p_hat: Matrix2<f64>,
    pub k_p: Vector2<f64>,
    pub k_v: Vector2<f64>,
    pub feedforward: bool,
    pub a_hat: Vector5<f64>,
}

impl Kelly {
    pub fn new(cfg: &crate::config::Config, kinematics: Arm, a_hat: Vector5<f64>) -> Self {
        let c = &cfg.camera;
        let sz = (c.f / c.z).signum();
        let phi = c.phi + cfg.calibration.phi_error;
        let (s, co) = phi.sin_cos();
        let s_r_hat = Matrix2::new(-sz, 0.0, 0.0, sz) * Matrix2::new(co, s, -s, co);
        let k = &cfg.kelly;
        Kelly {
            kinematics,
            s_r_hat,
            k_p_hat: super::believed_camera(cfg),
            k_p: Vector2::from(k.k_p),
            k_v: Vector2::from(k.k_v),
            feedforward: k.feedforward,
            a_hat,
        }
    }
}

impl Law for Kelly {
    #[inline]
    fn evaluate(&mut self, _t: f64, m: &Measurements, g: &Target, _frozen: bool) -> Vector2<f64> {
        let trig = Trig::new(&m.q);
        let j = self.kinematics.jacobian_trig(&trig);
        let y_tilde = g.y_cd - m.y_c;
        let qdot_d = if self.feedforward { solve2(&(self.k_p_hat * j), &g.ydot_cd) } else { Vector2::zeros() };
        j.transpose() * (self.s_r_hat.transpose() * self.k_p.component_mul(&y_tilde)) + self.k_v.component_mul(&(qdot_d - m.qdot)) + gravity_hat(&trig, &self.a_hat)
    }

    fn record(&self, out: &mut CtrlSignals) {
        out.a_hat = self.a_hat;
    }
}
