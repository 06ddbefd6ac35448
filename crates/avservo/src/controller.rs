//! The complete controller of Fig. 1 (visual servo, cascade, Slotine-Li, reference model) as one
//! block: measured q, qdot, y_c in, tau out. It knows the arm's kinematics (Remark 1) but neither
//! K_p nor the dynamic parameters a.
//!
//! Used two ways: inside the continuous closed loop (its state derivative is integrated with the
//! arm's), and as a sampled controller ([`Controller::step`]) at its own rate.

use crate::arm::{Arm, Trig};
use crate::cascade::Cascade;
use crate::reference::{reference_model, Reference};
use crate::slotine_li::SlotineLi;
use crate::visual_servo::{VisualServo, VsState};
use nalgebra::{SVector, Vector2, Vector3, Vector5};

/// Offsets in the controller state.
pub mod cidx {
    pub const A_HAT: usize = 0;
    pub const X_R: usize = 5;
    pub const ZETA_Y: usize = 7;
    pub const ZETA_V: usize = 9;
    pub const OMEGA_F: usize = 11;
    pub const THETA_1: usize = 13;
    pub const THETA_2: usize = 16;
    pub const Y_CD: usize = 18;
    pub const YDOT_CD: usize = 20;
    pub const N: usize = 22;
}
pub const N_CTRL: usize = cidx::N;
pub type CtrlState = SVector<f64, N_CTRL>;

#[derive(Debug, Clone, PartialEq)]
pub struct Controller {
    /// kinematics only (l1, l2); `a` is never read here
    pub kinematics: Arm,
    pub slotine_li: SlotineLi,
    pub cascade: Cascade,
    pub visual_servo: VisualServo,
    pub reference: Reference,
}

/// Controller output at one instant.
#[derive(Debug, Clone, Copy)]
pub struct CtrlEval {
    pub tau: Vector2<f64>,
    pub d: CtrlState,
    pub e_c: Vector2<f64>,
    pub r: Vector2<f64>,
    pub v: Vector2<f64>,
    pub sigma: Vector2<f64>,
}

/// x[i..i+2] of a state vector.
#[inline]
pub(crate) fn v2<const N: usize>(x: &SVector<f64, N>, i: usize) -> Vector2<f64> {
    Vector2::new(x[i], x[i + 1])
}
/// x[i..i+len] = v.
#[inline]
pub(crate) fn put<const N: usize>(x: &mut SVector<f64, N>, i: usize, v: &[f64]) {
    x.as_mut_slice()[i..i + v.len()].copy_from_slice(v);
}

impl Controller {
    #[inline]
    pub fn a_hat(x: &CtrlState) -> Vector5<f64> {
        Vector5::from_column_slice(&x.as_slice()[cidx::A_HAT..cidx::A_HAT + 5])
    }

    /// tau and the controller state derivative from the measurements (q, qdot, y_c) at time t.
    #[inline]
    pub fn evaluate(&self, t: f64, x: &CtrlState, q: &Vector2<f64>, qdot: &Vector2<f64>, y_c: &Vector2<f64>) -> CtrlEval {
        self.evaluate_t(t, x, &Trig::new(q), qdot, y_c)
    }

    /// [`Controller::evaluate`] with the sines and cosines of the measured q given.
    #[inline(always)]
    pub fn evaluate_t(&self, t: f64, x: &CtrlState, trig: &Trig, qdot: &Vector2<f64>, y_c: &Vector2<f64>) -> CtrlEval {
        let a_hat = Self::a_hat(x);
        let x_r = v2(x, cidx::X_R);
        let y_cd = v2(x, cidx::Y_CD);
        let ydot_cd = v2(x, cidx::YDOT_CD);
        let vs_state = VsState {
            zeta_y: v2(x, cidx::ZETA_Y),
            zeta_v: v2(x, cidx::ZETA_V),
            omega_f: v2(x, cidx::OMEGA_F),
            theta_1: Vector3::new(x[cidx::THETA_1], x[cidx::THETA_1 + 1], x[cidx::THETA_1 + 2]),
            theta_2: v2(x, cidx::THETA_2),
        };
        let j = self.kinematics.jacobian_t(trig);
        let j_dot = self.kinematics.jacobian_dot_t(trig, qdot);
        // reference and reference model (18)
        let r = self.reference.eval(t);
        let yddot_cd = reference_model(self.visual_servo.lambda_c, &y_cd, &ydot_cd, &r);
        let e_c = y_c - y_cd;
        // visual servo (24)-(43)
        let vs = self.visual_servo.evaluate(&vs_state, y_c, &r, &e_c);
        // cascade (14), (16)
        let cas = self.cascade.evaluate(&x_r, &vs.v, qdot, &j, &j_dot);
        // Slotine-Li (9)-(10)
        let sl = self.slotine_li.law(trig, qdot, &cas.qdot_r, &cas.qddot_r, &cas.sigma, &a_hat, &j);

        let mut d = CtrlState::zeros();
        put(&mut d, cidx::A_HAT, sl.da_hat.as_slice());
        put(&mut d, cidx::X_R, cas.dx_r.as_slice());
        put(&mut d, cidx::ZETA_Y, vs.d.zeta_y.as_slice());
        put(&mut d, cidx::ZETA_V, vs.d.zeta_v.as_slice());
        put(&mut d, cidx::OMEGA_F, vs.d.omega_f.as_slice());
        put(&mut d, cidx::THETA_1, vs.d.theta_1.as_slice());
        put(&mut d, cidx::THETA_2, vs.d.theta_2.as_slice());
        put(&mut d, cidx::Y_CD, ydot_cd.as_slice());
        put(&mut d, cidx::YDOT_CD, yddot_cd.as_slice());
        CtrlEval { tau: sl.tau, d, e_c, r, v: vs.v, sigma: cas.sigma }
    }

    /// One sampled-controller step: tau from the current state and measurements, then the
    /// state advanced by explicit Euler over dt with the measurements held (zero-order hold).
    #[inline]
    pub fn step(&self, t: f64, x: &mut CtrlState, q: &Vector2<f64>, qdot: &Vector2<f64>, y_c: &Vector2<f64>, dt: f64) -> Vector2<f64> {
        let e = self.evaluate(t, x, q, qdot, y_c);
        *x += dt * e.d;
        e.tau
    }
}
