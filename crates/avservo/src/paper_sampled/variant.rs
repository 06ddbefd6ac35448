//! The real-camera variant of the sampled paper controller (docs/real-camera.md): a
//! [`SampledPaper`] step with the delay compensation of [`crate::delay_comp`], the adaptation of
//! [`crate::adaptation`] and the start of [`crate::start`] and [`crate::identification`].
//! Order within a step at t (RC17):
//!   1. waiting for the first frame / identification motion (theta0 = "identify") / running;
//!   2. running: advance every state over h as the paper's sampled scheme does;
//!   3. push the history row (t, q~, y_cd, omega_f, v_hat_f2 = theta_2' omega_f) of the advanced state;
//!   4. a new frame: t_e (RC1), q_e (RC2), and with time_aligned the adaptation input
//!      e = y_meas - y_cd(t_e), Psi_2 = omega_f(t_e), v_hat_f2(t_e) (RC6), held until the next frame
//!      (e = 0 when t_e precedes the start);
//!   5. the image point y (RC5 with predictor, else y_meas), r_b (RC11), and the law of
//!      docs/choices.md with y in (24) and the filters, e_c = y - y_cd, and (41) fed the time-aligned
//!      input (else e_c and the current Psi), shaped by (RC7)-(RC9).

use crate::adaptation::{a_rate, visual_servo, Adapt, AdaptInput};
use crate::arm::Trig;
use crate::blocks::Measurements;
use crate::config::{CompensationConfig, Config, Discretization, StartConfig, Theta0, VsUpdate};
use crate::paper_law::{CtrlEval, PaperController};
use crate::state::{cidx, put, v2};
use crate::delay_comp::{hidx, predict, History, ROW};
use crate::identification::{guess_k_p, theta_of, Identification};
use super::SampledPaper;
use nalgebra::{Matrix2, Vector2, Vector3};

#[derive(Debug, Clone, PartialEq)]
enum Phase {
    Wait,
    Identify(Identification),
    Run,
}

/// The variant's options and its own state (the paper's states stay in [`SampledPaper`]).
#[derive(Debug, Clone)]
pub struct RealCam {
    pub comp: CompensationConfig,
    pub start: StartConfig,
    pub ad: Adapt,
    pub euler: bool,
    pub warn_ratio: f64,
    sgn_d_given: bool,
    pub(crate) sgn_d_cfg: Vector2<f64>,
    hist: History,
    phase: Phase,
    y_meas: Vector2<f64>,
    q_e: Vector2<f64>,
    adapt_in: AdaptInput,
    r_0: Vector2<f64>,
    t_s: f64,
    rho: f64,
    /// K_p_hat that gave theta(0) (guess or identification); None: from the config
    pub k_p_hat0: Option<Matrix2<f64>>,
}

impl RealCam {
    /// The variant of `cfg`; None when no option of it is set (the paper's sampled scheme).
    pub fn of(cfg: &Config, law: &PaperController) -> Option<Box<RealCam>> {
        if !cfg.variant_on() {
            return None;
        }
        let k = &cfg.control;
        let a = &cfg.adaptation;
        let h_theta = match cfg.sampling.vs_update {
            VsUpdate::EveryTick => 1.0 / cfg.sampling.controller_rate,
            VsUpdate::OnFrame => 1.0 / cfg.vision.rate,
        };
        let ad = Adapt {
            gamma_1: Vector3::from(a.gamma_theta_1.unwrap_or([k.gamma_1; 3])),
            gamma_2: Vector2::from(a.gamma_theta_2.unwrap_or([k.gamma_2; 2])),
            mu_theta: if a.normalized { a.mu_theta } else { 0.0 },
            mu_a: if a.normalized { a.mu_a } else { 0.0 },
            implicit: a.discretization == Discretization::Implicit,
            h_theta,
            h_a: 1.0 / cfg.sampling.controller_rate,
        };
        let n2 = Vector2::repeat(f64::NAN);
        Some(Box::new(RealCam {
            comp: cfg.compensation.clone(),
            start: cfg.start.clone(),
            ad,
            euler: a.discretization == Discretization::Euler,
            warn_ratio: a.warn_ratio,
            sgn_d_given: k.sgn_d.is_some(),
            sgn_d_cfg: law.visual_servo.sgn_d,
            hist: History::default(),
            phase: Phase::Wait,
            y_meas: n2,
            q_e: n2,
            adapt_in: AdaptInput { e: Vector2::zeros(), psi_2: Vector2::zeros(), v_hat_f2: 0.0 },
            r_0: n2,
            t_s: f64::NAN,
            rho: 0.0,
            k_p_hat0: None,
        }))
    }

    pub fn reset(&mut self) {
        let n2 = Vector2::repeat(f64::NAN);
        self.hist.clear();
        self.phase = Phase::Wait;
        self.y_meas = n2;
        self.q_e = n2;
        self.adapt_in = AdaptInput { e: Vector2::zeros(), psi_2: Vector2::zeros(), v_hat_f2: 0.0 };
        self.r_0 = n2;
        self.t_s = f64::NAN;
        self.rho = 0.0;
        self.k_p_hat0 = None;
    }

    /// (rho, warn ratio) of (RC8) for the supervisor; not monitored with the implicit step.
    pub fn stiffness(&self) -> (f64, f64) {
        if self.euler { (self.rho, self.warn_ratio) } else { (0.0, f64::INFINITY) }
    }

    /// t_e (RC1) and q_e (RC2) of a frame delivered at t.
    fn exposure(&self, t: f64, m: &Measurements) -> (f64, Vector2<f64>) {
        let t_e = match self.comp.latency {
            Some(l) => t - l,
            None if m.t_exposure.is_finite() => m.t_exposure,
            None => t,
        };
        let q_e = if self.comp.exposure_encoders && m.q_exposure.iter().all(|v| v.is_finite()) {
            m.q_exposure
        } else {
            match self.hist.at(t_e) {
                Some(r) => Vector2::new(r[hidx::Q], r[hidx::Q + 1]),
                None => m.q,
            }
        };
        (t_e, q_e)
    }
}

impl SampledPaper {
    /// The variant's step (RC17).
    pub(crate) fn step_variant(&mut self, t: f64, m: &Measurements) -> Option<Vector2<f64>> {
        let mut rc = self.rc.take().expect("variant");
        let out = self.step_rc(&mut rc, t, m);
        self.rc = Some(rc);
        out
    }

    fn step_rc(&mut self, rc: &mut RealCam, t: f64, m: &Measurements) -> Option<Vector2<f64>> {
        let trig = Trig::new(&m.q);
        let running = rc.phase == Phase::Run;
        if running {
            self.advance_from(self.t_last.expect("running"), t, m.new_frame);
        }
        // 3. the history row of the advanced state
        let mut row = [f64::NAN; ROW];
        row[hidx::Q] = m.q[0];
        row[hidx::Q + 1] = m.q[1];
        if running {
            let x = &self.x;
            row[hidx::Y_CD] = x[cidx::Y_CD];
            row[hidx::Y_CD + 1] = x[cidx::Y_CD + 1];
            row[hidx::OMEGA_F] = x[cidx::OMEGA_F];
            row[hidx::OMEGA_F + 1] = x[cidx::OMEGA_F + 1];
            row[hidx::V_HAT_F2] = v2(x, cidx::THETA_2).dot(&v2(x, cidx::OMEGA_F));
        }
        rc.hist.push(t, &row);
        // 4. the frame
        let mut t_e = f64::NAN;
        if m.new_frame {
            let (te, qe) = rc.exposure(t, m);
            t_e = te;
            rc.y_meas = m.y_c;
            rc.q_e = qe;
            if running && rc.comp.time_aligned {
                rc.adapt_in = aligned(&rc.hist, t_e, &m.y_c, &self.x);
            }
        }
        // 1. waiting, identification
        let mut start: Option<Option<Matrix2<f64>>> = None;
        if rc.phase == Phase::Wait {
            if !m.new_frame {
                return None;
            }
            if rc.start.theta0 == Theta0::Identify {
                let mut id = Identification::new(t, rc.start.identify_duration, rc.start.identify_amplitude, m.q);
                id.add(&self.law.kinematics, &m.y_c, &rc.q_e);
                rc.phase = Phase::Identify(id);
            } else {
                start = Some(None);
            }
        } else if let Phase::Identify(id) = &mut rc.phase {
            if m.new_frame && t_e >= id.t_0 {
                id.add(&self.law.kinematics, &m.y_c, &rc.q_e);
            }
            if id.done(t) {
                start = Some(id.k_p());
            }
        }
        if let Phase::Identify(id) = &rc.phase {
            if start.is_none() {
                let tau = id.torque(t, &m.q, &m.qdot, self.law.cascade.lambda, &self.law.slotine_li.k_d, &self.a_hat0);
                self.last.tau = tau;
                return Some(tau);
            }
        }
        if let Some(k) = start {
            self.start_run(rc, t, m, k);
        }
        self.frozen = false;
        self.t_last = Some(t);
        // 5. the law
        let y = self.image_point(rc, &m.q);
        let r = crate::start::blend(&self.law.reference.eval(t), &rc.r_0, t, rc.t_s, rc.start.reference_blend);
        let y_cd = v2(&self.x, cidx::Y_CD);
        let e_c = y - y_cd;
        let a_in = if rc.comp.time_aligned {
            rc.adapt_in
        } else {
            let w = v2(&self.x, cidx::OMEGA_F);
            AdaptInput { e: e_c, psi_2: w, v_hat_f2: v2(&self.x, cidx::THETA_2).dot(&w) }
        };
        let e = match self.vs_update {
            VsUpdate::EveryTick => self.eval_full(rc, &trig, &m.qdot, &y, &r, &a_in),
            VsUpdate::OnFrame => {
                if m.new_frame || !running {
                    let full = self.eval_full(rc, &trig, &m.qdot, &y, &r, &a_in);
                    self.hold_vs(t, full)
                } else {
                    let mut e = self.law.evaluate_motion(&self.x, &trig, &m.qdot, &r, &self.v_held);
                    rc.rho = rc.rho.max(self.fix_a_hat(rc, &mut e, &trig, &m.qdot));
                    e.e_c = e_c;
                    e
                }
            }
        };
        self.f = e.d;
        self.r_last = e.r;
        self.last = e;
        self.y_c_last = m.y_c;
        Some(e.tau)
    }

    /// y of (RC5) (predictor on) or the held frame.
    fn image_point(&self, rc: &RealCam, q: &Vector2<f64>) -> Vector2<f64> {
        if !rc.comp.predictor {
            return rc.y_meas;
        }
        let x = &self.x;
        let t1 = [x[cidx::THETA_1], x[cidx::THETA_1 + 1], x[cidx::THETA_1 + 2]];
        let t2 = [x[cidx::THETA_2], x[cidx::THETA_2 + 1]];
        predict(&self.law.kinematics, &t1, &t2, &rc.y_meas, q, &rc.q_e)
    }

    /// The controller's start at t: theta(0) (config, guess or the identified K_p_hat), sgn(d),
    /// the reference blend's r_0 and y_cd(0) = r_0 (blend on), the paper's initial state.
    fn start_run(&mut self, rc: &mut RealCam, t: f64, m: &Measurements, k_ident: Option<Matrix2<f64>>) {
        let mut init = self.initial.clone();
        let k_hat = match rc.start.theta0 {
            Theta0::Config => None,
            Theta0::Guess => Some(guess_k_p(rc.start.guess_scale.expect("validated"), rc.start.guess_phi)),
            Theta0::Identify => k_ident,
        };
        if let Some((t1, t2, sgn)) = k_hat.as_ref().and_then(theta_of) {
            init.theta_1 = t1;
            init.theta_2 = t2;
            if !rc.sgn_d_given {
                self.law.visual_servo.sgn_d = sgn;
            }
            rc.k_p_hat0 = k_hat;
        }
        put(&mut self.x, cidx::THETA_1, &init.theta_1);
        put(&mut self.x, cidx::THETA_2, &init.theta_2);
        let y = if rc.comp.predictor {
            predict(&self.law.kinematics, &init.theta_1, &init.theta_2, &rc.y_meas, &m.q, &rc.q_e)
        } else {
            rc.y_meas
        };
        if rc.start.reference_blend > 0.0 {
            init.y_cd = [y[0], y[1]];
            init.ydot_cd = [0.0, 0.0];
        }
        rc.r_0 = y;
        rc.t_s = t;
        self.x = self.law.initial_state(&init, &self.a_hat0, &m.q, &m.qdot, &y);
        self.t_vs = t;
        rc.phase = Phase::Run;
    }

    /// The paper's law at the variant's inputs (RC17 step 5).
    fn eval_full(&self, rc: &mut RealCam, trig: &Trig, qdot: &Vector2<f64>, y: &Vector2<f64>, r: &Vector2<f64>, a_in: &AdaptInput) -> CtrlEval {
        let (vs, rho_t) = visual_servo(&self.law.visual_servo, &rc.ad, &PaperController::vs_state(&self.x), y, r, a_in);
        let mut e = self.law.evaluate_motion(&self.x, trig, qdot, r, &vs.v);
        put(&mut e.d, cidx::ZETA_Y, vs.d.zeta_y.as_slice());
        put(&mut e.d, cidx::ZETA_V, vs.d.zeta_v.as_slice());
        put(&mut e.d, cidx::OMEGA_F, vs.d.omega_f.as_slice());
        put(&mut e.d, cidx::THETA_1, vs.d.theta_1.as_slice());
        put(&mut e.d, cidx::THETA_2, vs.d.theta_2.as_slice());
        e.e_c = y - v2(&self.x, cidx::Y_CD);
        let rho_a = self.fix_a_hat(rc, &mut e, trig, qdot);
        rc.rho = rho_t.max(rho_a);
        e
    }

    /// da_hat of (10) replaced by (RC7)-(RC9); returns its rho.
    fn fix_a_hat(&self, rc: &RealCam, e: &mut CtrlEval, trig: &Trig, qdot: &Vector2<f64>) -> f64 {
        let kin = &self.law.kinematics;
        let (j, j_dot) = (kin.jacobian_trig(trig), kin.jacobian_dot_trig(trig, qdot));
        let cas = self.law.cascade.evaluate(&v2(&self.x, cidx::X_R), &e.v, qdot, &j, &j_dot);
        let y = crate::adaptation::regressor_of(trig, qdot, &cas.qdot_r, &cas.qddot_r);
        let (rate, rho) = a_rate(&self.law.slotine_li.gamma, &y, &cas.sigma, rc.ad.mu_a, rc.ad.h_a, rc.ad.implicit);
        put(&mut e.d, cidx::A_HAT, rate.as_slice());
        rho
    }
}

/// The time-aligned input of (41) at t_e (RC17 step 4).
fn aligned(hist: &History, t_e: f64, y_meas: &Vector2<f64>, x: &crate::state::CtrlState) -> AdaptInput {
    let w = v2(x, cidx::OMEGA_F);
    let now = AdaptInput { e: Vector2::zeros(), psi_2: w, v_hat_f2: v2(x, cidx::THETA_2).dot(&w) };
    let Some(r) = hist.at(t_e) else { return now };
    if r[hidx::Y_CD..=hidx::V_HAT_F2].iter().any(|v| !v.is_finite()) {
        return now;
    }
    AdaptInput {
        e: y_meas - Vector2::new(r[hidx::Y_CD], r[hidx::Y_CD + 1]),
        psi_2: Vector2::new(r[hidx::OMEGA_F], r[hidx::OMEGA_F + 1]),
        v_hat_f2: r[hidx::V_HAT_F2],
    }
}
