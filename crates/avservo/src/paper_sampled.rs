//! The paper's controller at the controller rate: [`PaperController`] evaluated at each tick on
//! the held measurements, each state advanced by the exact zero-order-hold solution of its own
//! equation with its input held over the interval (docs/architecture.md, "The paper's
//! controller, sampled"):
//!
//!   integrators a_hat (10), x_r (14)/(16), theta_i (41):    x+ = x + h f
//!   filters x' = -l x + u: zeta_y, zeta_v (l = lambda_0), omega_f (l = lambda_c):
//!                                                           x+ = x + ((1 - e^{-l h}) / l) f
//!   reference model (18), r held, z = y_cd - r, E = e^{-lambda_c h}:
//!       y_cd+ = r + E ((1 + lambda_c h) z + h ydot_cd),  ydot_cd+ = E (-lambda_c^2 h z + (1 - lambda_c h) ydot_cd)
//!
//! The adaptation laws are integrators of a gradient held over the interval, i.e. forward Euler
//! of (10) and (41); frozen, they do not move. With a projection box (`robust`), each update is
//! clipped to the box (docs/baselines.md, Sec. 5).


/// The real-camera variant's step (docs/real-camera.md), a part of this controller.
pub mod variant;
use crate::arm::Trig;
use crate::blocks::{Controller, CtrlSignals, Measurements};
use crate::actuator::Actuator;
use crate::config::{Config, InitialConfig, VsUpdate};
use crate::error::AvError;
use crate::resolve::resolve;
use crate::supervisor::{Supervised, Supervisor};
use crate::paper_law::{CtrlEval, PaperController};
use crate::state::{cidx, put, v2, CtrlState, N_CTRL};
use nalgebra::{Vector2, Vector3, Vector5};

#[derive(Debug, Clone)]
pub struct SampledPaper {
    pub law: PaperController,
    pub period: f64,
    pub vs_update: VsUpdate,
    pub(crate) initial: InitialConfig,
    pub(crate) a_hat0: Vector5<f64>,
    /// state at the last step, and its derivative there
    pub(crate) x: CtrlState,
    pub(crate) f: CtrlState,
    pub(crate) t_last: Option<f64>,
    pub(crate) r_last: Vector2<f64>,
    pub(crate) frozen: bool,
    // on_frame: the visual servo's own step
    pub(crate) t_vs: f64,
    pub(crate) f_vs: CtrlState,
    pub(crate) v_held: Vector2<f64>,
    pub(crate) frozen_vs: bool,
    pub(crate) last: CtrlEval,
    pub(crate) y_c_last: Vector2<f64>,
    /// the real-camera variant (docs/real-camera.md); None: the paper's sampled scheme
    pub(crate) rc: Option<Box<variant::RealCam>>,
}

/// Exact ZOH of the reference model (18) over h with r held.
#[inline]
pub fn reference_model_zoh(lambda_c: f64, h: f64, y: &Vector2<f64>, ydot: &Vector2<f64>, r: &Vector2<f64>) -> (Vector2<f64>, Vector2<f64>) {
    let e = (-lambda_c * h).exp();
    let z = y - r;
    let lh = lambda_c * h;
    (r + e * ((1.0 + lh) * z + h * ydot), e * (-lambda_c * lambda_c * h * z + (1.0 - lh) * ydot))
}

#[inline]
fn add(x: &mut CtrlState, f: &CtrlState, at: usize, len: usize, w: f64) {
    for i in at..at + len {
        x[i] += w * f[i];
    }
}

/// (1 - e^{-l h}) / l
#[inline]
fn filter_step(l: f64, h: f64) -> f64 {
    -(-l * h).exp_m1() / l
}

impl SampledPaper {
    pub fn new(law: PaperController, period: f64, vs_update: VsUpdate, initial: &InitialConfig, a_hat0: Vector5<f64>) -> Self {
        let nan2 = Vector2::repeat(f64::NAN);
        let last = CtrlEval { tau: nan2, d: CtrlState::zeros(), e_c: nan2, r: nan2, v: nan2, sigma: nan2 };
        SampledPaper {
            law,
            period,
            vs_update,
            initial: initial.clone(),
            a_hat0,
            x: CtrlState::repeat(f64::NAN),
            f: CtrlState::zeros(),
            t_last: None,
            r_last: nan2,
            frozen: false,
            t_vs: 0.0,
            f_vs: CtrlState::zeros(),
            v_held: nan2,
            frozen_vs: false,
            last,
            y_c_last: nan2,
            rc: None,
        }
    }

    /// With the real-camera options of `cfg` (none set: unchanged).
    pub fn with_variant(mut self, cfg: &crate::config::Config) -> Self {
        self.rc = variant::RealCam::of(cfg, &self.law);
        self
    }

    /// The variant's K_p_hat that gave theta(0) (start.theta0 = "guess" or "identify").
    pub fn k_p_hat0(&self) -> Option<nalgebra::Matrix2<f64>> {
        self.rc.as_ref().and_then(|r| r.k_p_hat0)
    }

    /// The state at the last step (STATE_LAYOUT order after q, qdot); NaN before the first frame.
    pub fn state(&self) -> &CtrlState {
        &self.x
    }
    pub fn started(&self) -> bool {
        self.t_last.is_some()
    }

    /// The visual-servo states advanced over h with their derivative f.
    #[inline]
    pub(crate) fn advance_vs(&mut self, f: &CtrlState, h: f64, frozen: bool) {
        let vs = &self.law.visual_servo;
        let w0 = filter_step(vs.lambda_0, h);
        let wc = filter_step(vs.lambda_c, h);
        add(&mut self.x, f, cidx::ZETA_Y, 2, w0);
        add(&mut self.x, f, cidx::ZETA_V, 2, w0);
        add(&mut self.x, f, cidx::OMEGA_F, 2, wc);
        if !frozen {
            add(&mut self.x, f, cidx::THETA_1, 5, h);
            let m = &self.law.visual_servo.robust;
            if m.bounds.is_some() {
                for i in 0..5 {
                    self.x[cidx::THETA_1 + i] = m.clip(self.x[cidx::THETA_1 + i], i);
                }
            }
        }
    }

    /// "on_frame": keep the visual servo's derivative and v of the frame's evaluation for its own step;
    /// the per-tick advance of the returned evaluation moves only the motion part.
    #[inline]
    pub(crate) fn hold_vs(&mut self, t: f64, full: CtrlEval) -> CtrlEval {
        self.f_vs = full.d;
        self.t_vs = t;
        self.v_held = full.v;
        let mut e = full;
        for i in cidx::ZETA_Y..cidx::Y_CD {
            e.d[i] = 0.0;
        }
        e
    }

    /// Every state from the previous tick t_last to t: the motion states, and the visual servo's
    /// at every tick ("every_tick") or at a tick with a new frame ("on_frame").
    #[inline]
    pub(crate) fn advance_from(&mut self, t_last: f64, t: f64, new_frame: bool) {
        let h = t - t_last;
        self.advance_motion(h);
        match self.vs_update {
            VsUpdate::EveryTick => {
                let f = self.f;
                self.advance_vs(&f, h, self.frozen);
            }
            VsUpdate::OnFrame => {
                self.frozen_vs |= self.frozen;
                if new_frame {
                    let f = self.f_vs;
                    self.advance_vs(&f, t - self.t_vs, self.frozen_vs);
                    self.frozen_vs = false;
                }
            }
        }
    }

    /// Everything but the visual servo advanced over h.
    #[inline]
    pub(crate) fn advance_motion(&mut self, h: f64) {
        let f = self.f;
        if !self.frozen {
            add(&mut self.x, &f, cidx::A_HAT, 5, h);
            let m = &self.law.slotine_li.robust;
            if m.bounds.is_some() {
                for i in 0..5 {
                    self.x[cidx::A_HAT + i] = m.clip(self.x[cidx::A_HAT + i], i);
                }
            }
        }
        add(&mut self.x, &f, cidx::X_R, 2, h);
        let (y, yd) = reference_model_zoh(self.law.visual_servo.lambda_c, h, &v2(&self.x, cidx::Y_CD), &v2(&self.x, cidx::YDOT_CD), &self.r_last);
        put(&mut self.x, cidx::Y_CD, y.as_slice());
        put(&mut self.x, cidx::YDOT_CD, yd.as_slice());
    }
}

impl Controller for SampledPaper {
    #[inline]
    fn step(&mut self, t: f64, m: &Measurements) -> Option<Vector2<f64>> {
        if self.rc.is_some() {
            return self.step_variant(t, m);
        }
        let trig = Trig::new(&m.q);
        match self.t_last {
            None => {
                if !m.new_frame {
                    return None;
                }
                self.x = self.law.initial_state(&self.initial, &self.a_hat0, &m.q, &m.qdot, &m.y_c);
                self.t_vs = t;
            }
            Some(t_last) => {
                self.advance_from(t_last, t, m.new_frame);
            }
        }
        self.frozen = false;
        self.t_last = Some(t);
        let e = match self.vs_update {
            VsUpdate::EveryTick => self.law.evaluate_trig(t, &self.x, &trig, &m.qdot, &m.y_c),
            VsUpdate::OnFrame => {
                if m.new_frame {
                    let full = self.law.evaluate_trig(t, &self.x, &trig, &m.qdot, &m.y_c);
                    self.hold_vs(t, full)
                } else {
                    let r = self.law.reference.eval(t);
                    let mut e = self.law.evaluate_motion(&self.x, &trig, &m.qdot, &r, &self.v_held);
                    e.e_c = m.y_c - v2(&self.x, cidx::Y_CD);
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

    fn freeze_adaptation(&mut self) {
        self.frozen = true;
    }

    fn reset(&mut self) {
        let mut rc = self.rc.take();
        if let Some(r) = rc.as_mut() {
            r.reset();
            self.law.visual_servo.sgn_d = r.sgn_d_cfg;
        }
        let fresh = SampledPaper::new(self.law.clone(), self.period, self.vs_update, &self.initial, self.a_hat0);
        *self = fresh;
        self.rc = rc;
    }

    fn stiffness(&self) -> (f64, f64) {
        self.rc.as_ref().map_or((0.0, f64::INFINITY), |r| r.stiffness())
    }

    fn period(&self) -> f64 {
        self.period
    }

    fn record(&self, out: &mut CtrlSignals) {
        let x = &self.x;
        out.r = self.last.r;
        out.v = self.last.v;
        out.sigma = self.last.sigma;
        out.theta_1 = Vector3::new(x[cidx::THETA_1], x[cidx::THETA_1 + 1], x[cidx::THETA_1 + 2]);
        out.theta_2 = v2(x, cidx::THETA_2);
        out.a_hat = PaperController::a_hat(x);
        out.x_r = v2(x, cidx::X_R);
        out.omega_f = v2(x, cidx::OMEGA_F);
        out.y_c_meas = self.y_c_last;
        out.state.copy_from_slice(&x.as_slice()[..N_CTRL]);
    }

    fn y_cd_at(&self, t: f64) -> Vector2<f64> {
        match self.t_last {
            None => Vector2::from(self.initial.y_cd),
            Some(t_last) => {
                reference_model_zoh(self.law.visual_servo.lambda_c, t - t_last, &v2(&self.x, cidx::Y_CD), &v2(&self.x, cidx::YDOT_CD), &self.r_last).0
            }
        }
    }
}

/// The paper's controller as a robot runs it: sampled at `sampling.controller_rate`, behind the
/// supervisor and the actuator limits of `cfg`, y_c0 and sgn(d) resolved as in the continuous loop.
/// (`controller_kind::supervised` gives the controller of `controller.kind`.)
pub fn supervised_paper(cfg: &Config) -> Result<Supervised<SampledPaper>, AvError> {
    let r = resolve(cfg)?;
    let ctrl = SampledPaper::new(r.controller.clone(), 1.0 / cfg.sampling.controller_rate, cfg.sampling.vs_update, &cfg.initial, r.a_hat0).with_variant(cfg);
    Ok(Supervised::new(ctrl, Supervisor::new(cfg), Actuator::new(&cfg.actuator)))
}
