//! The crate's errors: config errors ([`AvError`]), why an integration stopped ([`Divergence`]), and
//! a run that failed ([`RunError`], with the partial result; `SimError` is it for a `Trajectory`).

use thiserror::Error;

/// Everything that can go wrong in avservo. Config errors name the field and its valid range.
#[derive(Debug, Error, Clone, PartialEq)]
pub enum AvError {
    /// A value outside its valid range (or not finite).
    #[error("{field} = {value}: must be {range}")]
    OutOfRange { field: String, value: String, range: String },
    /// Arrays of mismatched or wrong shape.
    #[error("{field}: expected {expected}, got {got}")]
    Shape { field: String, expected: String, got: String },
    /// Malformed config document (unknown key, unknown preset, wrong type).
    #[error("invalid config: {0}")]
    Parse(String),
    /// K_p has a (near) zero leading principal minor: no SDU factorization exists.
    #[error("no SDU factorization: leading principal minor {index} is {value:.3e} (must be nonzero)")]
    NoSdu { index: usize, value: f64 },
    /// A matrix that must be invertible is (near) singular.
    #[error("{what} is singular (det = {det:.3e})")]
    Singular { what: String, det: f64 },
}

impl AvError {
    pub fn range(field: &str, value: impl std::fmt::Display, range: &str) -> Self {
        AvError::OutOfRange { field: field.into(), value: value.to_string(), range: range.into() }
    }
}

/// Why an integration stopped early.
#[derive(Debug, Clone, PartialEq)]
pub enum Divergence {
    NonFinite,
    StepSizeCollapse { h: f64 },
    SingularJacobian { sin_q2: f64 },
    MaxSteps { steps: usize },
    Interrupted,
    /// an external plant stopped the run (its own message)
    Plant(String),
    /// a recorded signal (e.g. V_r) is infinite, or NaN where it cannot be by design
    NonFiniteSignal { name: &'static str },
}

impl std::fmt::Display for Divergence {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Divergence::NonFinite => write!(f, "state became non-finite"),
            Divergence::StepSizeCollapse { h } => write!(f, "step size collapsed to {h:.3e} s"),
            Divergence::SingularJacobian { sin_q2 } => {
                write!(f, "arm Jacobian near singular (|sin q2| = {:.3e}, assumption A2)", sin_q2.abs())
            }
            Divergence::MaxSteps { steps } => write!(f, "step budget of {steps} steps exhausted"),
            Divergence::Interrupted => write!(f, "interrupted"),
            Divergence::Plant(m) => write!(f, "plant: {m}"),
            Divergence::NonFiniteSignal { name } => write!(f, "signal {name} became non-finite (the states stayed finite)"),
        }
    }
}

/// A run that failed. `P` is the partial result it carries (`simulate::Trajectory`: that is
/// `SimError`); generic so that this module needs nothing from the modules that use it.
#[derive(Debug, Clone, PartialEq)]
pub enum RunError<P> {
    Config(AvError),
    /// The run stopped early; `partial` holds every output time reached.
    Diverged { reason: Divergence, t: f64, partial: Box<P> },
    /// A bug: a panic inside one run of a batch, caught so the other runs survive.
    Internal(String),
}

impl<P> std::fmt::Display for RunError<P> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            RunError::Config(e) => write!(f, "{e}"),
            RunError::Diverged { reason, t, .. } => write!(f, "simulation stopped at t = {t:.6} s: {reason}"),
            RunError::Internal(m) => write!(f, "internal error in avservo core: {m}"),
        }
    }
}
impl<P: std::fmt::Debug> std::error::Error for RunError<P> {}

impl<P> From<AvError> for RunError<P> {
    fn from(e: AvError) -> Self {
        RunError::Config(e)
    }
}
