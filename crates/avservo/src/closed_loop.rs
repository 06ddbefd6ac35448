//! The continuous closed loop of Fig. 1 in the Sec. 6 joint-space form, as one ODE.
//! Evaluation order and initial states: docs/choices.md.

use crate::arm::Arm;
use crate::camera::{camera_matrix, Camera};
use crate::cascade::Cascade;
use crate::config::Config;
use crate::error::{AvError, Divergence};
use crate::integrate::OdeSystem;
use crate::arm::Trig;
use crate::controller::{cidx, put, v2, CtrlState, PaperController, N_CTRL};
use crate::reference::Reference;
use crate::sdu::sdu;
use crate::slotine_li::SlotineLi;
use crate::visual_servo::VisualServo;
use nalgebra::{SVector, Vector2, Vector5};

/// Named layout of the closed-loop state: (name, offset, length).
/// The arm's (q, qdot) followed by the controller state (crate::controller::cidx).
pub mod idx {
    use super::cidx;
    pub const Q: usize = 0;
    pub const QDOT: usize = 2;
    const C: usize = 4;
    pub const A_HAT: usize = C + cidx::A_HAT;
    pub const X_R: usize = C + cidx::X_R;
    pub const ZETA_Y: usize = C + cidx::ZETA_Y;
    pub const ZETA_V: usize = C + cidx::ZETA_V;
    pub const OMEGA_F: usize = C + cidx::OMEGA_F;
    pub const THETA_1: usize = C + cidx::THETA_1;
    pub const THETA_2: usize = C + cidx::THETA_2;
    pub const Y_CD: usize = C + cidx::Y_CD;
    pub const YDOT_CD: usize = C + cidx::YDOT_CD;
    pub const N: usize = C + super::N_CTRL;
}
pub const N_STATE: usize = idx::N;
pub type State = SVector<f64, N_STATE>;

pub const STATE_LAYOUT: [(&str, usize, usize); 11] = [
    ("q", idx::Q, 2),
    ("qdot", idx::QDOT, 2),
    ("a_hat", idx::A_HAT, 5),
    ("x_r", idx::X_R, 2),
    ("zeta_y", idx::ZETA_Y, 2),
    ("zeta_v", idx::ZETA_V, 2),
    ("omega_f", idx::OMEGA_F, 2),
    ("theta_1", idx::THETA_1, 3),
    ("theta_2", idx::THETA_2, 2),
    ("y_cd", idx::Y_CD, 2),
    ("ydot_cd", idx::YDOT_CD, 2),
];

/// Recorded output signals, one row per output time: (name, width).
pub const SIGNAL_LAYOUT: [(&str, usize); 17] = [
    ("q", 2),
    ("qdot", 2),
    ("y", 2),
    ("y_c", 2),
    ("y_cd", 2),
    ("e_c", 2),
    ("r", 2),
    ("tau", 2),
    ("v", 2),
    ("sigma", 2),
    ("theta_1", 3),
    ("theta_2", 2),
    ("a_hat", 5),
    ("V_r", 1),
    ("x_r", 2),
    ("omega_f", 2),
    ("y_c_meas", 2),
];
pub const N_SIGNALS: usize = 37;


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
    /// Builds the loop from a validated config, resolving y_c0 and sgn(d).
    pub fn new(cfg: &Config) -> Result<ClosedLoop, AvError> {
        cfg.validate()?;
        let arm = Arm::new(&cfg.arm);
        let k_p = camera_matrix(&cfg.camera);
        if k_p.determinant().abs() <= 1e-12 * k_p.norm_squared() {
            return Err(AvError::Singular { what: "camera.K_p".into(), det: k_p.determinant() });
        }
        let q0 = Vector2::from(cfg.initial.q);
        let s0 = (q0[1]).sin();
        if s0.abs() < cfg.solver.singular_tol {
            return Err(AvError::range("initial.q[1]", q0[1], &format!("away from 0 and pi (|sin q2| >= solver.singular_tol = {})", cfg.solver.singular_tol)));
        }
        let y_c0 = match cfg.camera.y_c0 {
            Some(v) => Vector2::from(v),
            None => Vector2::from(cfg.initial.y_cd) - k_p * arm.forward_kinematics(&q0),
        };
        let sgn_d = match cfg.control.sgn_d {
            Some(s) => Vector2::from(s),
            None => sdu(&k_p, 1e-12)
                .map_err(|e| match e {
                    AvError::NoSdu { index, value } => AvError::range(
                        "camera.K_p",
                        format!("(leading principal minor {index} = {value:.3e})"),
                        "SDU-factorizable (nonzero leading principal minors), or give control.sgn_d",
                    ),
                    other => other,
                })?
                .sgn_d,
        };
        let k = &cfg.control;
        let i = &cfg.initial;
        let theta0 = Vector5::new(i.theta_1[0], i.theta_1[1], i.theta_1[2], i.theta_2[0], i.theta_2[1]);
        let a_hat0 = match i.a_hat {
            Some(a) => Vector5::from(a),
            None => i.a_hat_ratio * arm.a,
        };
        check_robust(cfg, &sgn_d, &a_hat0)?;
        let (theta_mod, a_mod) = crate::robust::from_config(&cfg.robust, &theta0, &a_hat0);
        let controller = PaperController {
            kinematics: Arm { a: Vector5::zeros(), ..arm },
            slotine_li: SlotineLi { k_d: Vector2::from(k.k_d), gamma: Vector5::from(k.gamma_a), space: k.motion, robust: a_mod },
            cascade: Cascade { lambda: k.lambda, reading: k.cascade },
            visual_servo: VisualServo {
                lambda_c: k.lambda_c,
                lambda_0: k.lambda_0,
                gamma: Vector2::new(k.gamma_1, k.gamma_2),
                sgn_d,
                robust: theta_mod,
            },
            reference: Reference::new(&cfg.reference),
        };
        Ok(ClosedLoop { arm, camera: Camera::new(k_p, y_c0), controller, singular_tol: cfg.solver.singular_tol })
    }

    /// a_hat(0): `initial.a_hat`, or `a_hat_ratio` times the true a (as [`ClosedLoop::new`] resolves it).
    pub fn a_hat0(&self, cfg: &Config) -> Vector5<f64> {
        match cfg.initial.a_hat {
            Some(a) => Vector5::from(a),
            None => cfg.initial.a_hat_ratio * self.arm.a,
        }
    }

    /// Initial state x(0) from the config (docs/choices.md).
    pub fn initial_state(&self, cfg: &Config) -> State {
        let i = &cfg.initial;
        let (q, qdot) = (Vector2::from(i.q), Vector2::from(i.qdot));
        let y_c = self.camera.project(&self.arm.forward_kinematics(&q));
        let xc = self.controller.initial_state(i, &self.a_hat0(cfg), &q, &qdot, &y_c);
        let mut x = State::zeros();
        put(&mut x, idx::Q, &i.q);
        put(&mut x, idx::QDOT, &i.qdot);
        put(&mut x, idx::A_HAT, xc.as_slice());
        x
    }

    /// The closed-loop right-hand side and its intermediate signals.
    #[inline(always)]
    pub fn eval(&self, t: f64, x: &State) -> Eval {
        let q = v2(x, idx::Q);
        let qdot = v2(x, idx::QDOT);
        let xc = CtrlState::from_column_slice(&x.as_slice()[idx::A_HAT..]);
        // kinematics and camera, (1)-(2), (46)-(47)
        let trig = Trig::new(&q);
        let y = self.arm.forward_kinematics_t(&trig);
        let y_c = self.camera.project(&y);
        // controller: visual servo, cascade, Slotine-Li
        let c = self.controller.evaluate_t(t, &xc, &trig, &qdot, &y_c);
        // arm (3)
        let qddot = self.arm.forward_dynamics_t(&trig, &qdot, &c.tau);
        let mut dx = State::zeros();
        put(&mut dx, idx::Q, qdot.as_slice());
        put(&mut dx, idx::QDOT, qddot.as_slice());
        put(&mut dx, idx::A_HAT, c.d.as_slice());
        Eval { dx, y, y_c, e_c: c.e_c, r: c.r, tau: c.tau, v: c.v, sigma: c.sigma }
    }

    /// One output row in SIGNAL_LAYOUT order.
    pub fn signals(&self, t: f64, x: &State, row: &mut [f64; N_SIGNALS]) {
        let e = self.eval(t, x);
        let a_hat = Vector5::from_column_slice(&x.as_slice()[idx::A_HAT..idx::A_HAT + 5]);
        let m = self.arm.inertia(&v2(x, idx::Q));
        let v_r = self.controller.slotine_li.lyapunov(&e.sigma, &m, &a_hat, &self.arm.a);
        let xs = x.as_slice();
        let mut k = 0;
        let mut push = |s: &[f64]| {
            row[k..k + s.len()].copy_from_slice(s);
            k += s.len();
        };
        push(&xs[idx::Q..idx::Q + 4]);
        push(e.y.as_slice());
        push(e.y_c.as_slice());
        push(&xs[idx::Y_CD..idx::Y_CD + 2]);
        push(e.e_c.as_slice());
        push(e.r.as_slice());
        push(e.tau.as_slice());
        push(e.v.as_slice());
        push(e.sigma.as_slice());
        push(&xs[idx::THETA_1..idx::THETA_1 + 5]);
        push(a_hat.as_slice());
        push(&[v_r]);
        push(&xs[idx::X_R..idx::X_R + 2]);
        push(&xs[idx::OMEGA_F..idx::OMEGA_F + 2]);
        push(e.y_c.as_slice()); // y_c_meas: exact sensing
        debug_assert_eq!(k, N_SIGNALS);
    }
}

impl OdeSystem<N_STATE> for ClosedLoop {
    #[inline]
    fn rhs(&self, t: f64, x: &State, dx: &mut State) {
        *dx = self.eval(t, x).dx;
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

/// The projection boxes of `robust` against what the loop resolved: the a box holds a_hat(0), and the
/// theta box keeps theta_1[0] on the side of sgn(d_1) and theta_2[1] on the side of sgn(d_2).
fn check_robust(cfg: &Config, sgn_d: &Vector2<f64>, a_hat0: &Vector5<f64>) -> Result<(), AvError> {
    let r = &cfg.robust;
    if let (Some(lo), Some(hi)) = (&r.a_min, &r.a_max) {
        for i in 0..5 {
            if !(a_hat0[i] >= lo[i] && a_hat0[i] <= hi[i]) {
                let (side, v) = if a_hat0[i] < lo[i] { ("min", lo[i]) } else { ("max", hi[i]) };
                return Err(AvError::range(&format!("robust.a_{side}[{i}]"), v, &format!("such that a_hat(0)[{i}] = {} lies in [a_min, a_max] = [{}, {}]", a_hat0[i], lo[i], hi[i])));
            }
        }
    }
    if let (Some(lo), Some(hi)) = (&r.theta_min, &r.theta_max) {
        for (i, s, name) in [(0usize, sgn_d[0], "theta_1[0]"), (4usize, sgn_d[1], "theta_2[1]")] {
            let ok = if s > 0.0 { lo[i] > 0.0 } else { hi[i] < 0.0 };
            if !ok {
                let (field, v) = if s > 0.0 { ("theta_min", lo[i]) } else { ("theta_max", hi[i]) };
                return Err(AvError::range(&format!("robust.{field}[{i}]"), v, &format!("{} 0: {name} carries sgn(d) = {s:+} (the box may not contain 0 there)", if s > 0.0 { ">" } else { "<" })));
            }
        }
    }
    Ok(())
}
