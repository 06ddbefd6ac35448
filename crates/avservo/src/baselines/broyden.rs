//! Uncalibrated IBVS with a Broyden image-Jacobian estimate (docs/baselines.md, Sec. 3;
//! Jagersand, Fuentes and Nelson, ICRA 1997; Piepmeier, Lipkin and McMurray, IEEE T-RA 20(1),
//! 2004: for a fixed camera the dynamic update is the static one on y_c):
//!
//!   at a new frame, dq = q - q_p, dy = y_c - y_p; if |dq| >= min_step:
//!     J_hat <- J_hat + alpha (dy - J_hat dq) dq^T / (dq^T dq),  y_p <- y_c, q_p <- q   (B2)
//!   qdot_d = J_hat^-1 (ydot_cd - lambda e_c),  u = J_hat^-1 yddot_cd + K_v (qdot_d - qdot)
//!   tau = Y(q, qdot, qdot, u) a_hat                                                  (B3)
//!
//! J_hat(0) = K_p_hat J(q(0)) at the first frame. With alpha = 1, J_hat dq = dy after each update.

use super::ibvs::velocity_loop;
use super::{Law, Target};
use crate::arm::{solve2, Arm, Trig};
use crate::blocks::{CtrlSignals, Measurements};
use nalgebra::{Matrix2, Vector2, Vector5};

#[derive(Debug, Clone, PartialEq)]
pub struct Broyden {
    pub kinematics: Arm,
    pub k_p_hat: Matrix2<f64>,
    pub lambda: f64,
    pub k_v: Vector2<f64>,
    pub a_hat: Vector5<f64>,
    pub alpha: f64,
    pub min_step: f64,
    /// the estimate of dy_c/dq = K_p J(q)
    pub j_hat: Matrix2<f64>,
    pub y_p: Vector2<f64>,
    pub q_p: Vector2<f64>,
    /// updates so far
    pub updates: u64,
}

impl Broyden {
    pub fn new(cfg: &crate::config::Config, kinematics: Arm, a_hat: Vector5<f64>) -> Self {
        let nan2 = Vector2::repeat(f64::NAN);
        Broyden {
            kinematics,
            k_p_hat: super::believed_camera(cfg),
            lambda: cfg.ibvs.lambda,
            k_v: Vector2::from(cfg.ibvs.k_v),
            a_hat,
            alpha: cfg.broyden.alpha,
            min_step: cfg.broyden.min_step,
            j_hat: Matrix2::repeat(f64::NAN),
            y_p: nan2,
            q_p: nan2,
            updates: 0,
        }
    }

    /// (B2) with the frame y_c seen at joint position q; true if J_hat changed.
    #[inline]
    pub fn update(&mut self, y_c: &Vector2<f64>, q: &Vector2<f64>) -> bool {
        let dq = q - self.q_p;
        let n2 = dq.norm_squared();
        if n2.sqrt() < self.min_step {
            return false;
        }
        let dy = y_c - self.y_p;
        self.j_hat += (self.alpha / n2) * (dy - self.j_hat * dq) * dq.transpose();
        self.y_p = *y_c;
        self.q_p = *q;
        self.updates += 1;
        true
    }
}

impl Law for Broyden {
    fn start(&mut self, m: &Measurements) {
        self.j_hat = self.k_p_hat * self.kinematics.jacobian(&m.q);
        self.y_p = m.y_c;
        self.q_p = m.q;
    }

    #[inline]
    fn evaluate(&mut self, _t: f64, m: &Measurements, g: &Target, frozen: bool) -> Vector2<f64> {
        if m.new_frame && !frozen {
            self.update(&m.y_c, &m.q);
        }
        let trig = Trig::new(&m.q);
        let e_c = m.y_c - g.y_cd;
        let qdot_d = solve2(&self.j_hat, &(g.ydot_cd - self.lambda * e_c));
        let ff = solve2(&self.j_hat, &g.yddot_cd);
        velocity_loop(&trig, &m.qdot, &qdot_d, &ff, &self.k_v, &self.a_hat)
    }

    fn record(&self, out: &mut CtrlSignals) {
        out.a_hat = self.a_hat;
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::Config;

    /// The secant condition J_hat dq = dy holds after every update (alpha = 1), for random steps.
    #[test]
    fn secant_condition_after_every_update() {
        let cfg = Config::default_preset();
        let arm = Arm::new(&cfg.arm);
        let mut b = Broyden::new(&cfg, super::super::kinematics(&arm), arm.a);
        let cam = crate::projection::camera_matrix(&cfg.camera);
        let project = |q: &Vector2<f64>| cam * arm.forward_kinematics(q);
        let mut q = Vector2::new(-0.15, 1.5);
        b.start(&Measurements { q, qdot: Vector2::zeros(), y_c: project(&q), new_frame: true, t_exposure: f64::NAN, q_exposure: Vector2::repeat(f64::NAN) });
        let mut state = 12345u64;
        let mut rnd = || {
            state = state.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
            (state >> 11) as f64 / (1u64 << 53) as f64 - 0.5
        };
        let mut n = 0;
        for _ in 0..200 {
            q += Vector2::new(rnd(), rnd()) * 0.05;
            let (q_p, y_p) = (b.q_p, b.y_p);
            let y = project(&q);
            if b.update(&y, &q) {
                n += 1;
                let (dq, dy) = (q - q_p, y - y_p);
                let res = (b.j_hat * dq - dy).norm();
                assert!(res <= 1e-9 * dy.norm().max(1e-300), "secant residual {res:e} for |dy| = {:e}", dy.norm());
            }
        }
        assert!(n > 150, "only {n} updates");
        // and below min_step nothing moves
        let j = b.j_hat;
        assert!(!b.update(&project(&(q + Vector2::new(1e-4, 0.0))), &(q + Vector2::new(1e-4, 0.0))));
        assert_eq!(b.j_hat, j);
    }
}
