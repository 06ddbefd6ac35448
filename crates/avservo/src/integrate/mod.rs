//! ODE integrators on fixed-size states: fixed-step RK4, adaptive explicit pairs with dense
//! output (Dormand-Prince 5(4), Tsitouras 5(4), Dormand-Prince 8(5,3)) on one engine (`erk`), and
//! the variable-order multistep methods on another (`lsoda`): the implicit BDF/NDF of ode15s
//! (`bdf`), LSODA's Adams-Moulton (`adams`) and LSODA's switching between them. Stage buffers,
//! differences, Jacobian and LU live on the stack; a step does no heap allocation.
//!
//! Why not a crate: ode_solvers (DOPRI5, DOP853) allocates its output Vec per step and has no hook
//! to stop on a singular Jacobian with the partial result; diffsol targets large/implicit problems.
//! The engine is ~300 lines, each tableau a file; all are tested against analytic solutions.

pub mod adams;
pub mod bdf;
mod dop853;
mod dopri5;
pub mod erk;
pub mod lsoda;
mod rk4;
pub mod step_size;
mod tsit5;

pub use lsoda::{Family, Multistep, MultistepRun};
/// The BDF settings: `Bdf::new` is `Multistep` with `Family::Bdf`.
pub type Bdf = Multistep;
pub use dop853::{Dop853, Dop853Run, DormandPrince853};
pub use dopri5::{Dopri5, Dopri5Run, DormandPrince54};
pub use erk::{Erk, ErkRun, Tableau};
pub use rk4::Rk4;
pub use step_size::StepSizeController;
pub use tsit5::{Tsit5, Tsit5Run, Tsitouras54};

use crate::error::Divergence;
use nalgebra::{SMatrix, SVector};

/// dx/dt = f(t, x).
pub trait OdeSystem<const N: usize> {
    fn rhs(&self, t: f64, x: &SVector<f64, N>, dx: &mut SVector<f64, N>);
    /// J = df/dx at (t, x), where f0 = f(t, x); returns the RHS evaluations it used (counted in
    /// Stats::n_rhs). Default: forward differences (`bdf::fd_jacobian`), N evaluations.
    fn jacobian(&self, t: f64, x: &SVector<f64, N>, f0: &SVector<f64, N>, jac: &mut SMatrix<f64, N, N>) -> usize {
        bdf::fd_jacobian(self, t, x, f0, jac);
        N
    }
    /// Called after every accepted step; Some stops the integration.
    fn check(&self, _t: f64, _x: &SVector<f64, N>) -> Option<Divergence> {
        None
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Stats {
    pub n_accepted: usize,
    pub n_rejected: usize,
    pub n_rhs: usize,
    /// implicit methods (`bdf`, the BDF phase of `lsoda`): Jacobian evaluations (their RHS evaluations are in n_rhs) and
    /// LU factorizations of the iteration matrix; 0 for the explicit pairs
    pub n_jac: usize,
    pub n_lu: usize,
    /// `lsoda`: switches between Adams and BDF
    pub n_switches: usize,
    pub h_min: f64,
    pub h_max: f64,
}

impl Stats {
    fn record(&mut self, h: f64) {
        self.n_accepted += 1;
        if self.n_accepted == 1 {
            self.h_min = h;
            self.h_max = h;
        } else {
            self.h_min = self.h_min.min(h);
            self.h_max = self.h_max.max(h);
        }
    }
}

/// Stopped early: why, where, and the statistics so far.
#[derive(Debug, Clone, PartialEq)]
pub struct Stopped {
    pub reason: Divergence,
    pub t: f64,
    pub stats: Stats,
}

/// Integrates over an output grid `t_out` (increasing, t_out[0] >= t0), calling `observe(k, t, x)`
/// at each output time and `progress(t)` after each step (return false to stop, e.g. on Ctrl-C).
pub trait Integrator<const N: usize> {
    fn integrate<S: OdeSystem<N>>(
        &mut self,
        sys: &S,
        t0: f64,
        x0: &SVector<f64, N>,
        t_out: &[f64],
        observe: &mut dyn FnMut(usize, f64, &SVector<f64, N>),
        progress: &mut dyn FnMut(f64) -> bool,
    ) -> Result<Stats, Stopped>;
}

#[inline]
fn finite<const N: usize>(x: &SVector<f64, N>) -> bool {
    x.iter().all(|v| v.is_finite())
}

/// Serves the output times t_out[..] <= t0 with x0; the index of the first later one.
fn observe_start<const N: usize>(t0: f64, x0: &SVector<f64, N>, t_out: &[f64], observe: &mut dyn FnMut(usize, f64, &SVector<f64, N>)) -> usize {
    let mut next_out = 0usize;
    while next_out < t_out.len() && t_out[next_out] <= t0 {
        observe(next_out, t_out[next_out], x0);
        next_out += 1;
    }
    next_out
}

/// Why an adaptive run stops after an accepted step to (t, x), if it does: a non-finite state, the
/// system's own check, or an interrupt (`progress(t)` false).
#[inline]
fn stop_after_step<const N: usize, Y: OdeSystem<N>>(sys: &Y, t: f64, x: &SVector<f64, N>, progress: &mut dyn FnMut(f64) -> bool) -> Option<Divergence> {
    if !finite(x) {
        Some(Divergence::NonFinite)
    } else if let Some(reason) = sys.check(t, x) {
        Some(reason)
    } else if !progress(t) {
        Some(Divergence::Interrupted)
    } else {
        None
    }
}
