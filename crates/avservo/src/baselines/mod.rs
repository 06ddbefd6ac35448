//! The baseline controllers of docs/baselines.md, each in its own file, on the common
//! [`Controller`] trait through [`Baseline`]: what every baseline shares (the believed camera (B1),
//! the nominal model, the reference model (18) tracked by exact ZOH, the step and freeze logic).

pub mod adaptive_jacobian;
pub mod broyden;
pub mod ibvs;
pub mod kelly;

use crate::arm::{Arm, Trig};
use crate::blocks::{Controller, CtrlSignals, Measurements};
use crate::projection::camera_matrix;
use crate::config::Config;
use crate::reference::{reference_model, Reference};
use crate::regressor::regressor_trig;
use crate::paper_sampled::reference_model_zoh;
use nalgebra::{Matrix2, Vector2, Vector5};

/// K_p_hat of (B1): the camera matrix (2) with the errors of `calibration`.
pub fn believed_camera(cfg: &Config) -> Matrix2<f64> {
    let c = &cfg.calibration;
    let mut cam = cfg.camera.clone();
    cam.phi += c.phi_error;
    (1.0 + c.scale_error) * camera_matrix(&cam)
}

/// Nominal gravity g_hat(q) = Y(q, qdot, 0, 0) a_hat.
#[inline]
pub fn gravity_hat(trig: &Trig, a_hat: &Vector5<f64>) -> Vector2<f64> {
    regressor_trig(trig, &Vector2::zeros(), &Vector2::zeros(), &Vector2::zeros()) * a_hat
}

/// The desired image trajectory at a step: y_cd, ydot_cd, yddot_cd = (18) at r(t), and r(t).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Target {
    pub y_cd: Vector2<f64>,
    pub ydot_cd: Vector2<f64>,
    pub yddot_cd: Vector2<f64>,
    pub r: Vector2<f64>,
}

/// One baseline law: its own states and equations; [`Baseline`] does the rest.
pub trait Law: Clone {
    /// The first step with a frame (a law without states: nothing).
    fn start(&mut self, _m: &Measurements) {}
    /// Forward Euler of the adaptive states over h with the derivative of the last step (a law
    /// without adaptive states: nothing).
    fn advance(&mut self, _h: f64) {}
    /// tau at t; keeps the state derivative for the next `advance`. `frozen`: adaptation held.
    fn evaluate(&mut self, t: f64, m: &Measurements, target: &Target, frozen: bool) -> Vector2<f64>;
    /// sigma, a_hat (where the law has them) of the last step.
    fn record(&self, out: &mut CtrlSignals);
}

/// A baseline law as a sampled controller.
#[derive(Debug, Clone)]
pub struct Baseline<L> {
    pub law: L,
    initial: L,
    pub period: f64,
    lambda_c: f64,
    reference: Reference,
    y_cd0: Vector2<f64>,
    ydot_cd0: Vector2<f64>,
    // reference model state at the last step, and r held since
    y_cd: Vector2<f64>,
    ydot_cd: Vector2<f64>,
    r_last: Vector2<f64>,
    t_last: Option<f64>,
    frozen: bool,
    y_c_last: Vector2<f64>,
}

impl<L: Law> Baseline<L> {
    pub fn new(law: L, cfg: &Config) -> Self {
        let nan2 = Vector2::repeat(f64::NAN);
        Baseline {
            initial: law.clone(),
            law,
            period: 1.0 / cfg.sampling.controller_rate,
            lambda_c: cfg.control.lambda_c,
            reference: Reference::new(&cfg.reference),
            y_cd0: Vector2::from(cfg.initial.y_cd),
            ydot_cd0: Vector2::from(cfg.initial.ydot_cd),
            y_cd: nan2,
            ydot_cd: nan2,
            r_last: nan2,
            t_last: None,
            frozen: false,
            y_c_last: nan2,
        }
    }

    pub fn started(&self) -> bool {
        self.t_last.is_some()
    }

    /// y_cd at the last step (NaN before it).
    pub fn y_cd_at_last(&self) -> Vector2<f64> {
        self.y_cd
    }
}

impl<L: Law> Controller for Baseline<L> {
    fn step(&mut self, t: f64, m: &Measurements) -> Option<Vector2<f64>> {
        match self.t_last {
            None => {
                if !m.new_frame {
                    return None;
                }
                self.y_cd = self.y_cd0;
                self.ydot_cd = self.ydot_cd0;
                self.law.start(m);
            }
            Some(t_last) => {
                let h = t - t_last;
                (self.y_cd, self.ydot_cd) = reference_model_zoh(self.lambda_c, h, &self.y_cd, &self.ydot_cd, &self.r_last);
                if !self.frozen {
                    self.law.advance(h);
                }
            }
        }
        let frozen = self.frozen;
        self.frozen = false;
        self.t_last = Some(t);
        let r = self.reference.eval(t);
        let target = Target { y_cd: self.y_cd, ydot_cd: self.ydot_cd, yddot_cd: reference_model(self.lambda_c, &self.y_cd, &self.ydot_cd, &r), r };
        self.r_last = r;
        self.y_c_last = m.y_c;
        Some(self.law.evaluate(t, m, &target, frozen))
    }

    fn freeze_adaptation(&mut self) {
        self.frozen = true;
    }

    fn reset(&mut self) {
        let law = self.initial.clone();
        let nan2 = Vector2::repeat(f64::NAN);
        self.law = law;
        self.y_cd = nan2;
        self.ydot_cd = nan2;
        self.r_last = nan2;
        self.t_last = None;
        self.frozen = false;
        self.y_c_last = nan2;
    }

    fn period(&self) -> f64 {
        self.period
    }

    fn record(&self, out: &mut CtrlSignals) {
        // before the first step with a frame every controller signal is NaN (docs/architecture.md)
        if self.t_last.is_none() {
            return;
        }
        out.r = self.r_last;
        out.y_c_meas = self.y_c_last;
        self.law.record(out);
    }

    fn y_cd_at(&self, t: f64) -> Vector2<f64> {
        match self.t_last {
            None => self.y_cd0,
            Some(t_last) => reference_model_zoh(self.lambda_c, t - t_last, &self.y_cd, &self.ydot_cd, &self.r_last).0,
        }
    }
}

/// The kinematics a baseline knows (l1, l2; never the dynamic parameters).
pub fn kinematics(arm: &Arm) -> Arm {
    Arm { a: Vector5::zeros(), ..*arm }
}
