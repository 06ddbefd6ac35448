//! The controller a config chooses (`controller.kind`): the sampled paper controller or a baseline,
//! as one enum the loops are generic over (one match per call, static dispatch inside).

use crate::baselines::{adaptive_jacobian::AdaptiveJacobian, broyden::Broyden, ibvs::Ibvs, kelly::Kelly, Baseline};
use crate::blocks::{Controller, CtrlSignals, Measurements};
use crate::config::{Config, ControllerKind};
use crate::state::CtrlState;
use crate::paper_sampled::SampledPaper;
use crate::supervisor::{Supervised, Supervisor};
use crate::actuator::Actuator;
use crate::error::AvError;
use crate::resolve::{resolve, Resolved};
use nalgebra::Vector2;

#[derive(Debug, Clone)]
pub enum AnyController {
    Paper(SampledPaper),
    Kelly(Baseline<Kelly>),
    Ibvs(Baseline<Ibvs>),
    Broyden(Baseline<Broyden>),
    AdaptiveJacobian(Baseline<AdaptiveJacobian>),
}

macro_rules! each {
    ($self:expr, $c:ident => $e:expr) => {
        match $self {
            AnyController::Paper($c) => $e,
            AnyController::Kelly($c) => $e,
            AnyController::Ibvs($c) => $e,
            AnyController::Broyden($c) => $e,
            AnyController::AdaptiveJacobian($c) => $e,
        }
    };
}

impl AnyController {
    /// The controller of `cfg`, from its resolved setup `sys` (kinematics, a_hat(0), y_c0, sgn(d)).
    pub fn of(sys: &Resolved, cfg: &Config) -> AnyController {
        let kin = sys.controller.kinematics;
        let a0 = sys.a_hat0;
        match cfg.controller.kind {
            ControllerKind::Paper => {
                let t_c = 1.0 / cfg.sampling.controller_rate;
                AnyController::Paper(SampledPaper::new(sys.controller.clone(), t_c, cfg.sampling.vs_update, &cfg.initial, a0).with_variant(cfg))
            }
            ControllerKind::Kelly => AnyController::Kelly(Baseline::new(Kelly::new(cfg, kin, a0), cfg)),
            ControllerKind::Ibvs => AnyController::Ibvs(Baseline::new(Ibvs::new(cfg, kin, a0), cfg)),
            ControllerKind::Broyden => AnyController::Broyden(Baseline::new(Broyden::new(cfg, kin, a0), cfg)),
            ControllerKind::AdaptiveJacobian => AnyController::AdaptiveJacobian(Baseline::new(AdaptiveJacobian::new(cfg, kin, a0), cfg)),
        }
    }

    pub fn kind(&self) -> ControllerKind {
        match self {
            AnyController::Paper(_) => ControllerKind::Paper,
            AnyController::Kelly(_) => ControllerKind::Kelly,
            AnyController::Ibvs(_) => ControllerKind::Ibvs,
            AnyController::Broyden(_) => ControllerKind::Broyden,
            AnyController::AdaptiveJacobian(_) => ControllerKind::AdaptiveJacobian,
        }
    }

    /// Whether the controller has stepped (seen its first frame).
    pub fn started(&self) -> bool {
        each!(self, c => c.started())
    }

    /// The paper controller's state (STATE_LAYOUT order after q, qdot); None for a baseline.
    pub fn paper_state(&self) -> Option<&CtrlState> {
        match self {
            AnyController::Paper(c) => Some(c.state()),
            _ => None,
        }
    }
}

impl Controller for AnyController {
    #[inline]
    fn step(&mut self, t: f64, m: &Measurements) -> Option<Vector2<f64>> {
        each!(self, c => c.step(t, m))
    }
    fn freeze_adaptation(&mut self) {
        each!(self, c => c.freeze_adaptation())
    }
    fn reset(&mut self) {
        each!(self, c => c.reset())
    }
    fn period(&self) -> f64 {
        each!(self, c => c.period())
    }
    fn record(&self, out: &mut CtrlSignals) {
        each!(self, c => c.record(out))
    }
    fn y_cd_at(&self, t: f64) -> Vector2<f64> {
        each!(self, c => c.y_cd_at(t))
    }
    fn stiffness(&self) -> (f64, f64) {
        each!(self, c => c.stiffness())
    }
}

/// The controller of `cfg` behind the supervisor and the actuator limits of `cfg`.
pub fn supervised(cfg: &Config) -> Result<Supervised<AnyController>, AvError> {
    Ok(supervised_of(&resolve(cfg)?, cfg))
}

/// [`supervised`] from the setup already resolved from `cfg`.
pub fn supervised_of(sys: &Resolved, cfg: &Config) -> Supervised<AnyController> {
    Supervised::new(AnyController::of(sys, cfg), Supervisor::new(cfg), Actuator::new(&cfg.actuator))
}
