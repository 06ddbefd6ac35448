//! The complete controller of Fig. 1 (visual servo, cascade, Slotine-Li, reference model) as one
//! block: measured q, qdot, y_c in, tau out. It knows the arm's kinematics (Remark 1) but neither
//! K_p nor the dynamic parameters a.
//!
//! A pure law: (t, controller state, measurements) -> (tau, state derivative). It is used two ways:
//! inside the continuous closed loop (its state derivative is integrated with the arm's), and
//! discretized at the controller rate by `paper_sampled::SampledPaper`.

use crate::arm::{Arm, Trig};
use crate::cascade::Cascade;
use crate::config::{FilterInit, InitialConfig};
use crate::cascade::Wrt;
use crate::reference::{reference_model, reference_model_partials, Reference};
use crate::slotine_li::SlotineLi;
use crate::visual_servo::{vs_in, VisualServo, VsState, N_VS_IN};
use nalgebra::{Matrix2, SMatrix, Vector2, Vector3, Vector5};

pub use crate::state::{cidx, CtrlState, N_CTRL};
use crate::state::{add_cols, idx, mul_rows, put, set_rows, v2, Rows, N_STATE};

#[derive(Debug, Clone, PartialEq)]
pub struct PaperController {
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

impl PaperController {
    #[inline]
    pub fn a_hat(x: &CtrlState) -> Vector5<f64> {
        Vector5::from_column_slice(&x.as_slice()[cidx::A_HAT..cidx::A_HAT + 5])
    }

    /// The controller state at the start (docs/choices.md, "Initial states") from the measured
    /// q, qdot and y_c: steady-state filters are set from them, the rest from `initial`.
    pub fn initial_state(&self, i: &InitialConfig, a_hat: &Vector5<f64>, q: &Vector2<f64>, qdot: &Vector2<f64>, y_c: &Vector2<f64>) -> CtrlState {
        let mut x = CtrlState::zeros();
        put(&mut x, cidx::A_HAT, a_hat.as_slice());
        put(&mut x, cidx::THETA_1, &i.theta_1);
        put(&mut x, cidx::THETA_2, &i.theta_2);
        put(&mut x, cidx::Y_CD, &i.y_cd);
        put(&mut x, cidx::YDOT_CD, &i.ydot_cd);
        if i.filters == FilterInit::SteadyState {
            let vs = &self.visual_servo;
            let zeta_y = y_c / vs.lambda_0;
            // at rest before t = 0: r(0-) = y_cd(0), the reference model's resting input
            let omega = vs.omega(&zeta_y, y_c, &Vector2::from(i.y_cd));
            put(&mut x, cidx::X_R, (self.kinematics.jacobian(q) * qdot).as_slice());
            put(&mut x, cidx::ZETA_Y, zeta_y.as_slice());
            put(&mut x, cidx::OMEGA_F, (omega / vs.lambda_c).as_slice());
        }
        x
    }

    /// tau and the controller state derivative from the measurements (q, qdot, y_c) at time t.
    #[inline]
    pub fn evaluate(&self, t: f64, x: &CtrlState, q: &Vector2<f64>, qdot: &Vector2<f64>, y_c: &Vector2<f64>) -> CtrlEval {
        self.evaluate_trig(t, x, &Trig::new(q), qdot, y_c)
    }

    /// [`PaperController::evaluate`] with the sines and cosines of the measured q given.
    #[inline(always)]
    pub fn evaluate_trig(&self, t: f64, x: &CtrlState, trig: &Trig, qdot: &Vector2<f64>, y_c: &Vector2<f64>) -> CtrlEval {
        let r = self.reference.eval(t);
        let e_c = y_c - v2(x, cidx::Y_CD);
        // visual servo (24)-(43)
        let vs = self.visual_servo.evaluate(&Self::vs_state(x), y_c, &r, &e_c);
        let mut e = self.evaluate_motion(x, trig, qdot, &r, &vs.v);
        put(&mut e.d, cidx::ZETA_Y, vs.d.zeta_y.as_slice());
        put(&mut e.d, cidx::ZETA_V, vs.d.zeta_v.as_slice());
        put(&mut e.d, cidx::OMEGA_F, vs.d.omega_f.as_slice());
        put(&mut e.d, cidx::THETA_1, vs.d.theta_1.as_slice());
        put(&mut e.d, cidx::THETA_2, vs.d.theta_2.as_slice());
        e.e_c = e_c;
        e
    }

    /// The controller's rows of the closed loop's Jacobian: writes d(dx_c/dt)/dx into the rows
    /// `idx::A_HAT..` of `jac` (columns: the loop state, `idx`; the rows must be zero on entry)
    /// and returns tau with d tau/dx. The measurements are the loop's q, qdot and y_c(q), with
    /// `dyc_dq` = dy_c/dq. The chain rule through `evaluate_trig`, block by block, with each
    /// block's partials: `VisualServo::partials`, `Cascade::partials`, `SlotineLi::partials`,
    /// `reference_model_partials`, J's derivatives from `Arm`.
    #[allow(clippy::too_many_arguments)]
    pub fn jacobian_trig(&self, t: f64, x: &CtrlState, trig: &Trig, qdot: &Vector2<f64>, y_c: &Vector2<f64>, dyc_dq: &Matrix2<f64>, jac: &mut SMatrix<f64, N_STATE, N_STATE>) -> (Vector2<f64>, Rows<2>) {
        let r = self.reference.eval(t);
        let e_c = y_c - v2(x, cidx::Y_CD);
        // visual servo (24)-(43): its state columns, y_c(q), e_c = y_c(q) - y_cd
        let vs_s = Self::vs_state(x);
        let vs = self.visual_servo.evaluate(&vs_s, y_c, &r, &e_c);
        let vp = self.visual_servo.partials(&vs_s, y_c, &r, &e_c);
        fn to_loop<const R: usize>(p: &SMatrix<f64, R, N_VS_IN>, dyc_dq: &Matrix2<f64>) -> Rows<R> {
            let mut out = Rows::<R>::zeros();
            out.data.0[idx::ZETA_Y..idx::ZETA_Y + vs_in::N_STATE].copy_from_slice(&p.data.0[..vs_in::N_STATE]);
            for m in 0..2 {
                for i in 0..R {
                    let (pyc, pec) = (p[(i, vs_in::Y_C + m)], p[(i, vs_in::E_C + m)]);
                    out[(i, idx::Y_CD + m)] = -pec;
                    // through y_c(q): (p_y_c + p_e_c) dy_c/dq
                    for k in 0..2 {
                        out[(i, idx::Q + k)] += (pyc + pec) * dyc_dq[(m, k)];
                    }
                }
            }
            out
        }
        let d_v = to_loop(&vp.v, dyc_dq);
        set_rows(jac, idx::ZETA_Y, &to_loop(&vp.d, dyc_dq));
        // cascade (14), (16)
        let kin = &self.kinematics;
        let (a_hat, x_r) = (Self::a_hat(x), v2(x, cidx::X_R));
        let j = kin.jacobian_trig(trig);
        let j_dot = kin.jacobian_dot_trig(trig, qdot);
        let dj = kin.jacobian_dq_trig(trig);
        let cas = self.cascade.evaluate(&x_r, &vs.v, qdot, &j, &j_dot);
        let cp = self.cascade.partials(&cas, &j, &j_dot, &dj, &kin.jacobian_dot_dq_trig(trig, qdot));
        let tangent = |w: &Wrt| {
            let mut out = mul_rows(&w.v, &d_v);
            add_cols(&mut out, idx::Q, &w.q);
            add_cols(&mut out, idx::QDOT, &w.qdot);
            add_cols(&mut out, idx::X_R, &w.x_r);
            out
        };
        let (d_qdot_r, d_sigma, d_qddot_r) = (tangent(&cp.qdot_r), tangent(&cp.sigma), tangent(&cp.qddot_r));
        set_rows(jac, idx::X_R, &tangent(&cp.dx_r));
        // Slotine-Li (9)-(10)
        let sl = &self.slotine_li;
        let tau = sl.law(trig, qdot, &cas.qdot_r, &cas.qddot_r, &cas.sigma, &a_hat, &j).tau;
        let sp = sl.partials(trig, qdot, &cas.qdot_r, &cas.qddot_r, &cas.sigma, &a_hat, &j, &dj);
        let mut d_tau = mul_rows(&sp.tau.qdot_r, &d_qdot_r) + mul_rows(&sp.tau.qddot_r, &d_qddot_r) + mul_rows(&sp.tau.sigma, &d_sigma);
        add_cols(&mut d_tau, idx::Q, &sp.tau.q);
        add_cols(&mut d_tau, idx::QDOT, &sp.tau.qdot);
        add_cols(&mut d_tau, idx::A_HAT, &sp.tau.a_hat);
        let mut d_a = mul_rows(&sp.da_hat.qdot_r, &d_qdot_r) + mul_rows(&sp.da_hat.qddot_r, &d_qddot_r) + mul_rows(&sp.da_hat.sigma, &d_sigma);
        add_cols(&mut d_a, idx::Q, &sp.da_hat.q);
        add_cols(&mut d_a, idx::QDOT, &sp.da_hat.qdot);
        add_cols(&mut d_a, idx::A_HAT, &sp.da_hat.a_hat);
        set_rows(jac, idx::A_HAT, &d_a);
        // reference model (18): d y_cd/dt = ydot_cd, d ydot_cd/dt = yddot_cd
        let (dy, dyd) = reference_model_partials(self.visual_servo.lambda_c);
        for i in 0..2 {
            jac[(idx::Y_CD + i, idx::YDOT_CD + i)] = 1.0;
            jac[(idx::YDOT_CD + i, idx::Y_CD + i)] = dy;
            jac[(idx::YDOT_CD + i, idx::YDOT_CD + i)] = dyd;
        }
        (tau, d_tau)
    }

    /// The visual-servo part of the state.
    #[inline(always)]
    pub fn vs_state(x: &CtrlState) -> VsState {
        VsState {
            zeta_y: v2(x, cidx::ZETA_Y),
            zeta_v: v2(x, cidx::ZETA_V),
            omega_f: v2(x, cidx::OMEGA_F),
            theta_1: Vector3::new(x[cidx::THETA_1], x[cidx::THETA_1 + 1], x[cidx::THETA_1 + 2]),
            theta_2: v2(x, cidx::THETA_2),
        }
    }

    /// Reference model (18), cascade (14)/(16) and Slotine-Li (9)-(10) for a given Cartesian
    /// command v at reference r. The visual-servo derivatives are left at 0 and e_c at NaN.
    #[inline(always)]
    pub fn evaluate_motion(&self, x: &CtrlState, trig: &Trig, qdot: &Vector2<f64>, r: &Vector2<f64>, v: &Vector2<f64>) -> CtrlEval {
        let a_hat = Self::a_hat(x);
        let x_r = v2(x, cidx::X_R);
        let y_cd = v2(x, cidx::Y_CD);
        let ydot_cd = v2(x, cidx::YDOT_CD);
        let j = self.kinematics.jacobian_trig(trig);
        let j_dot = self.kinematics.jacobian_dot_trig(trig, qdot);
        // reference model (18)
        let yddot_cd = reference_model(self.visual_servo.lambda_c, &y_cd, &ydot_cd, r);
        // cascade (14), (16)
        let cas = self.cascade.evaluate(&x_r, v, qdot, &j, &j_dot);
        // Slotine-Li (9)-(10)
        let sl = self.slotine_li.law(trig, qdot, &cas.qdot_r, &cas.qddot_r, &cas.sigma, &a_hat, &j);

        let mut d = CtrlState::zeros();
        put(&mut d, cidx::A_HAT, sl.da_hat.as_slice());
        put(&mut d, cidx::X_R, cas.dx_r.as_slice());
        put(&mut d, cidx::Y_CD, ydot_cd.as_slice());
        put(&mut d, cidx::YDOT_CD, yddot_cd.as_slice());
        CtrlEval { tau: sl.tau, d, e_c: Vector2::repeat(f64::NAN), r: *r, v: *v, sigma: cas.sigma }
    }
}
