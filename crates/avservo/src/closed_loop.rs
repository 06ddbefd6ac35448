//! The continuous closed loop of Fig. 1 in the Sec. 6 joint-space form, as one ODE.
//! Evaluation order and initial states: docs/choices.md; the setup: `resolve`.

use crate::arm::{Arm, Trig};
use crate::config::Config;
use crate::error::{AvError, Divergence};
use crate::integrate::OdeSystem;
use crate::paper_law::PaperController;
use crate::projection::Camera;
use crate::resolve::{resolve, Resolved};
use crate::signals::{val, val2, Selection, Signals};
use crate::state::{add_cols, mul_rows, put, set_rows, v2, CtrlState};
use nalgebra::{SMatrix, Vector2, Vector5};

pub use crate::signals::{N_SIGNALS, SIGNAL_LAYOUT};
pub use crate::state::{idx, State, N_STATE, STATE_LAYOUT};

#[derive(Debug, Clone, PartialEq)]
pub struct ClosedLoop {
    /// the true arm (dynamics with the true a)
    pub arm: Arm,
    pub camera: Camera,
    pub controller: PaperController,
    pub singular_tol: f64,
}

/// Everything the loop computes at one (t, x).
#[derive(Debug, Clone, Copy)]
pub struct Eval {
    pub dx: State,
    pub y: Vector2<f64>,
    pub y_c: Vector2<f64>,
    pub e_c: Vector2<f64>,
    pub r: Vector2<f64>,
    pub tau: Vector2<f64>,
    pub v: Vector2<f64>,
    pub sigma: Vector2<f64>,
}

impl ClosedLoop {
    /// Builds the loop from a validated config (`resolve`).
    pub fn new(cfg: &Config) -> Result<ClosedLoop, AvError> {
        Ok(ClosedLoop::of(&resolve(cfg)?))
    }

    /// The loop of a resolved config.
    pub fn of(r: &Resolved) -> ClosedLoop {
        ClosedLoop { arm: r.arm, camera: r.camera, controller: r.controller.clone(), singular_tol: r.singular_tol }
    }

    /// a_hat(0) of `cfg` (as `resolve` computes it).
    pub fn a_hat0(&self, cfg: &Config) -> Vector5<f64> {
        crate::resolve::a_hat0(cfg, &self.arm)
    }

    /// Initial state x(0) from the config (as `resolve` builds it).
    pub fn initial_state(&self, cfg: &Config) -> State {
        crate::resolve::initial_state(cfg, &self.arm, &self.camera, &self.controller, &self.a_hat0(cfg))
    }

    /// The closed-loop right-hand side and its intermediate signals.
    #[inline(always)]
    pub fn eval(&self, t: f64, x: &State) -> Eval {
        let q = v2(x, idx::Q);
        let qdot = v2(x, idx::QDOT);
        let xc = CtrlState::from_column_slice(&x.as_slice()[idx::A_HAT..]);
        // kinematics and camera, (1)-(2), (46)-(47)
        let trig = Trig::new(&q);
        let y = self.arm.forward_kinematics_trig(&trig);
        let y_c = self.camera.project(&y);
        // controller: visual servo, cascade, Slotine-Li
        let c = self.controller.evaluate_trig(t, &xc, &trig, &qdot, &y_c);
        // arm (3)
        let qddot = self.arm.forward_dynamics_trig(&trig, &qdot, &c.tau);
        let mut dx = State::zeros();
        put(&mut dx, idx::Q, qdot.as_slice());
        put(&mut dx, idx::QDOT, qddot.as_slice());
        put(&mut dx, idx::A_HAT, c.d.as_slice());
        Eval { dx, y, y_c, e_c: c.e_c, r: c.r, tau: c.tau, v: c.v, sigma: c.sigma }
    }

    /// The analytic Jacobian df/dx of [`ClosedLoop::eval`]'s dx at (t, x), every entry written:
    /// dq/dt = qdot; the controller's rows (`PaperController::jacobian_trig`, with y_c(q) of
    /// (1)-(2), (46)-(47): dy_c/dq = K_p J(q) of the true arm); the arm's rows (3) by
    /// `Arm::forward_dynamics_partials_trig`, d qddot/dx = M^{-1} d tau/dx + the explicit q, qdot terms.
    pub fn jacobian_into(&self, t: f64, x: &State, jac: &mut SMatrix<f64, N_STATE, N_STATE>) {
        jac.as_mut_slice().fill(0.0);
        let q = v2(x, idx::Q);
        let qdot = v2(x, idx::QDOT);
        let xc = CtrlState::from_column_slice(&x.as_slice()[idx::A_HAT..]);
        let trig = Trig::new(&q);
        let y_c = self.camera.project(&self.arm.forward_kinematics_trig(&trig));
        let dyc_dq = self.camera.k_p * self.arm.jacobian_trig(&trig);
        let (tau, d_tau) = self.controller.jacobian_trig(t, &xc, &trig, &qdot, &y_c, &dyc_dq, jac);
        jac[(idx::Q, idx::QDOT)] = 1.0;
        jac[(idx::Q + 1, idx::QDOT + 1)] = 1.0;
        let qddot = self.arm.forward_dynamics_trig(&trig, &qdot, &tau);
        let (f_q, f_qdot, m_inv) = self.arm.forward_dynamics_partials_trig(&trig, &qdot, &qddot);
        let mut d_qddot = mul_rows(&m_inv, &d_tau);
        add_cols(&mut d_qddot, idx::Q, &f_q);
        add_cols(&mut d_qddot, idx::QDOT, &f_qdot);
        set_rows(jac, idx::QDOT, &d_qddot);
    }

    /// One output row in SIGNAL_LAYOUT order.
    pub fn signals(&self, t: f64, x: &State, row: &mut [f64; N_SIGNALS]) {
        self.row(t, x, Selection::ALL).pack(row);
    }

    /// The signals of `sel` at (t, x), appended to `out` in SIGNAL_LAYOUT order. The loop is
    /// evaluated only when a signal needs it, V_r (11) only when it is selected.
    pub fn signals_selected(&self, t: f64, x: &State, sel: Selection, out: &mut Vec<f64>) {
        self.row(t, x, sel).pack_selected(sel, out);
    }

    /// The output row at (t, x); signals outside `sel` that would need work are NaN. The
    /// controller is evaluated only for its signals; the camera signals alone need only (1)-(2),
    /// computed as `eval` does (the same values bit for bit).
    #[inline]
    fn row(&self, t: f64, x: &State, sel: Selection) -> Signals {
        const CONTROLLER: Selection = Selection::of(&["r", "tau", "v", "sigma", "V_r"]);
        const CAMERA: Selection = Selection::of(&["y", "y_c", "e_c", "y_c_meas"]);
        const V_R: Selection = Selection::of(&["V_r"]);
        let nan = Vector2::repeat(f64::NAN);
        let e = if sel.intersects(CONTROLLER) {
            self.eval(t, x)
        } else if sel.intersects(CAMERA) {
            let y = self.arm.forward_kinematics_trig(&Trig::new(&v2(x, idx::Q)));
            let y_c = self.camera.project(&y);
            let e_c = y_c - v2(x, idx::Y_CD);
            Eval { dx: State::zeros(), y, y_c, e_c, r: nan, tau: nan, v: nan, sigma: nan }
        } else {
            Eval { dx: State::zeros(), y: nan, y_c: nan, e_c: nan, r: nan, tau: nan, v: nan, sigma: nan }
        };
        let a_hat = Vector5::from_column_slice(&x.as_slice()[idx::A_HAT..idx::A_HAT + 5]);
        let v_r = if sel.intersects(V_R) {
            let m = self.arm.inertia(&v2(x, idx::Q));
            self.controller.slotine_li.lyapunov(&e.sigma, &m, &a_hat, &self.arm.a)
        } else {
            f64::NAN
        };
        let xs = x.as_slice();
        Signals {
            q: val2(xs, idx::Q),
            qdot: val2(xs, idx::QDOT),
            y: val(&e.y),
            y_c: val(&e.y_c),
            y_cd: val2(xs, idx::Y_CD),
            e_c: val(&e.e_c),
            r: val(&e.r),
            tau: val(&e.tau),
            v: val(&e.v),
            sigma: val(&e.sigma),
            theta_1: [xs[idx::THETA_1], xs[idx::THETA_1 + 1], xs[idx::THETA_1 + 2]],
            theta_2: val2(xs, idx::THETA_2),
            a_hat: val(&a_hat),
            V_r: [v_r],
            x_r: val2(xs, idx::X_R),
            omega_f: val2(xs, idx::OMEGA_F),
            y_c_meas: val(&e.y_c), // exact sensing
        }
    }
}

impl OdeSystem<N_STATE> for ClosedLoop {
    #[inline]
    fn rhs(&self, t: f64, x: &State, dx: &mut State) {
        *dx = self.eval(t, x).dx;
    }

    /// The analytic Jacobian ([`ClosedLoop::jacobian_into`]): no RHS evaluations.
    fn jacobian(&self, t: f64, x: &State, _f0: &State, jac: &mut SMatrix<f64, N_STATE, N_STATE>) -> usize {
        self.jacobian_into(t, x, jac);
        0
    }

    fn check(&self, _t: f64, x: &State) -> Option<Divergence> {
        if x.iter().any(|v| !v.is_finite()) {
            return Some(Divergence::NonFinite);
        }
        let s2 = x[idx::Q + 1].sin();
        if s2.abs() < self.singular_tol {
            return Some(Divergence::SingularJacobian { sin_q2: s2 });
        }
        None
    }
}
