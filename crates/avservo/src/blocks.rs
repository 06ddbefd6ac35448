//! The traits the loops compose (docs/architecture.md): a plant, a stepped plant, a discrete
//! controller, and the measurements and signals that pass between them.
//!
//! Blocks are immutable descriptions; state that changes lives in the loop or, for discrete
//! blocks, in the block's own `&mut self` (changed only at its ticks).

use crate::integrate::Stopped;
use nalgebra::{SVector, Vector2, Vector3, Vector5};

/// A continuous plant with NX states driven by a joint torque: dx/dt = f(t, x, tau).
pub trait Plant<const NX: usize> {
    fn derivative(&self, t: f64, x: &SVector<f64, NX>, tau: &Vector2<f64>, dx: &mut SVector<f64, NX>);
    /// Joint positions and velocities of a state.
    fn q_qdot(x: &SVector<f64, NX>) -> (Vector2<f64>, Vector2<f64>);
    /// Stop the run (e.g. a singular configuration); None: go on.
    fn check(&self, _t: f64, _x: &SVector<f64, NX>) -> Option<crate::error::Divergence> {
        None
    }
}

/// What the hybrid loop drives: a plant that can advance itself to a time with a held torque.
/// The analytic arm is `plant::Integrated<Arm>`; a physics engine implements this directly.
pub trait SteppedPlant {
    fn q_qdot(&self) -> (Vector2<f64>, Vector2<f64>);
    /// Advances to `t1` with `tau` held. Output times `t_out[*next_out..]` in (t, t1) are served by
    /// `observe(k, t, q, qdot)` (dense output), never t1 itself. `progress(t)` may be called
    /// inside the segment; false stops it (`Interrupted`).
    fn advance(
        &mut self,
        t1: f64,
        tau: &Vector2<f64>,
        t_out: &[f64],
        next_out: &mut usize,
        observe: &mut dyn FnMut(usize, f64, &Vector2<f64>, &Vector2<f64>),
        progress: &mut dyn FnMut(f64) -> bool,
    ) -> Result<(), Stopped>;
    /// Integration statistics so far (zeros if the plant does not keep them).
    fn stats(&self) -> crate::integrate::Stats {
        Default::default()
    }
    /// The image point its own camera sees at an exposure (a rendered camera); None: the loop
    /// projects q with the analytic camera (1)-(2).
    fn image(&mut self, _t: f64, _q: &Vector2<f64>) -> Option<Vector2<f64>> {
        None
    }
}

/// What a controller sees at a tick. `y_c` is the newest good frame (held); `new_frame` says
/// whether it arrived since the previous tick.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Measurements {
    pub q: Vector2<f64>,
    pub qdot: Vector2<f64>,
    pub y_c: Vector2<f64>,
    pub new_frame: bool,
    /// the frame's exposure time [s] and the encoder angles latched then; NaN: not carried
    pub t_exposure: f64,
    pub q_exposure: Vector2<f64>,
}

/// A delivered frame: the image point, and (NaN when not carried) its exposure time [s] and the
/// encoder angles latched at exposure.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FrameIn {
    pub y_c: Vector2<f64>,
    pub t_exposure: f64,
    pub q_exposure: Vector2<f64>,
}

/// A discrete-time controller: `step` advances its state from the previous tick to t, then
/// returns tau at t. It owns its state; `reset` returns it to the config's initial state.
pub trait Controller {
    /// None: cannot act yet (e.g. no frame seen); the supervisor sends its stop torque.
    fn step(&mut self, t: f64, m: &Measurements) -> Option<Vector2<f64>>;
    /// Hold the adaptive parameters over the interval that follows the last step.
    fn freeze_adaptation(&mut self);
    fn reset(&mut self);
    /// Nominal period [s].
    fn period(&self) -> f64;
    /// The signals of the last step (NaN where a controller has no such signal).
    fn record(&self, out: &mut CtrlSignals);
    /// y_cd propagated from the last step to t (the reference model, if any).
    fn y_cd_at(&self, _t: f64) -> Vector2<f64> {
        Vector2::repeat(f64::NAN)
    }
    /// rho of the last adaptation step measured against its stability limit, and the ratio at
    /// which to warn (docs/real-camera.md, (RC8)); 0: not monitored.
    fn stiffness(&self) -> (f64, f64) {
        (0.0, f64::INFINITY)
    }
}

/// Controller-side signals of one output row (the names of `SIGNAL_LAYOUT`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CtrlSignals {
    pub r: Vector2<f64>,
    pub v: Vector2<f64>,
    pub sigma: Vector2<f64>,
    pub theta_1: Vector3<f64>,
    pub theta_2: Vector2<f64>,
    pub a_hat: Vector5<f64>,
    pub x_r: Vector2<f64>,
    pub omega_f: Vector2<f64>,
    pub y_c_meas: Vector2<f64>,
    /// the controller's whole state in STATE_LAYOUT order after (q, qdot); NaN if it has another layout
    pub state: [f64; crate::state::N_CTRL],
}

impl Default for CtrlSignals {
    fn default() -> Self {
        let n2 = Vector2::repeat(f64::NAN);
        CtrlSignals {
            r: n2,
            v: n2,
            sigma: n2,
            theta_1: Vector3::repeat(f64::NAN),
            theta_2: n2,
            a_hat: Vector5::repeat(f64::NAN),
            x_r: n2,
            omega_f: n2,
            y_c_meas: n2,
            state: [f64::NAN; crate::state::N_CTRL],
        }
    }
}

impl<P: SteppedPlant + ?Sized> SteppedPlant for &mut P {
    fn q_qdot(&self) -> (Vector2<f64>, Vector2<f64>) {
        (**self).q_qdot()
    }
    fn advance(
        &mut self,
        t1: f64,
        tau: &Vector2<f64>,
        t_out: &[f64],
        next_out: &mut usize,
        observe: &mut dyn FnMut(usize, f64, &Vector2<f64>, &Vector2<f64>),
        progress: &mut dyn FnMut(f64) -> bool,
    ) -> Result<(), Stopped> {
        (**self).advance(t1, tau, t_out, next_out, observe, progress)
    }
    fn stats(&self) -> crate::integrate::Stats {
        (**self).stats()
    }
    fn image(&mut self, t: f64, q: &Vector2<f64>) -> Option<Vector2<f64>> {
        (**self).image(t, q)
    }
}
