//! The resolve step: what a config means for a run, built once and shared by both loops (the
//! continuous `ClosedLoop` and the hybrid loop): the true arm, the camera with y_c0 resolved, the
//! paper controller with sgn(d) resolved, a_hat(0), and the initial state x(0) from `initial`.

use crate::arm::Arm;
use crate::cascade::Cascade;
use crate::config::Config;
use crate::error::AvError;
use crate::paper_law::PaperController;
use crate::projection::{camera_matrix, Camera};
use crate::reference::Reference;
use crate::sdu::sdu;
use crate::slotine_li::SlotineLi;
use crate::state::{join, State};
use crate::visual_servo::VisualServo;
use nalgebra::{Matrix2, Vector2, Vector4, Vector5};

/// A config resolved for a run.
#[derive(Debug, Clone, PartialEq)]
pub struct Resolved {
    /// the true arm (dynamics with the true a)
    pub arm: Arm,
    /// the exact camera (1)-(2), y_c0 resolved
    pub camera: Camera,
    /// the paper's law, sgn(d) resolved (also the kinematics every controller gets)
    pub controller: PaperController,
    pub a_hat0: Vector5<f64>,
    /// x(0) in STATE_LAYOUT (docs/choices.md, "Initial states")
    pub x0: State,
    pub singular_tol: f64,
}

/// What a run resolved from its config, as recorded with its result.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Setup {
    pub k_p: Matrix2<f64>,
    pub y_c0: Vector2<f64>,
    pub sgn_d: Vector2<f64>,
    pub a: Vector5<f64>,
    pub x0: State,
}

impl Resolved {
    /// The arm's part of x(0): (q, qdot).
    pub fn arm_x0(&self) -> Vector4<f64> {
        self.x0.fixed_rows::<4>(0).into_owned()
    }

    pub fn setup(&self) -> Setup {
        Setup { k_p: self.camera.k_p, y_c0: self.camera.y_c0, sgn_d: self.controller.visual_servo.sgn_d, a: self.arm.a, x0: self.x0 }
    }
}

/// Resolves a validated config: y_c0 (when auto), sgn(d) (when auto, by SDU), a_hat(0), x(0).
pub fn resolve(cfg: &Config) -> Result<Resolved, AvError> {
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
    let a_hat0 = a_hat0(cfg, &arm);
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
    let camera = Camera::new(k_p, y_c0);
    let x0 = initial_state(cfg, &arm, &camera, &controller, &a_hat0);
    Ok(Resolved { arm, camera, controller, a_hat0, x0, singular_tol: cfg.solver.singular_tol })
}

/// a_hat(0): `initial.a_hat`, or `a_hat_ratio` times the true a.
pub fn a_hat0(cfg: &Config, arm: &Arm) -> Vector5<f64> {
    match cfg.initial.a_hat {
        Some(a) => Vector5::from(a),
        None => cfg.initial.a_hat_ratio * arm.a,
    }
}

/// x(0) from `initial` (docs/choices.md): the controller's filters from the exact y_c(0).
pub fn initial_state(cfg: &Config, arm: &Arm, camera: &Camera, controller: &PaperController, a_hat0: &Vector5<f64>) -> State {
    let i = &cfg.initial;
    let (q, qdot) = (Vector2::from(i.q), Vector2::from(i.qdot));
    let y_c = camera.project(&arm.forward_kinematics(&q));
    let xc = controller.initial_state(i, a_hat0, &q, &qdot, &y_c);
    State::from(join(&i.q, &i.qdot, &xc.data.0[0]))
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
