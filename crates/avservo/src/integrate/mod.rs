//! ODE integrators on fixed-size states: fixed-step RK4 and adaptive Dormand-Prince 5(4) with
//! dense output. Stage buffers live on the stack; a step does no heap allocation.
//!
//! Why not a crate: ode_solvers (DOPRI5) allocates its output Vec per step and has no hook to stop
//! on a singular Jacobian with the partial result; diffsol targets large/implicit problems. Both
//! schemes here are ~200 lines and are tested against analytic solutions.

mod dopri5;
mod rk4;

pub use dopri5::{Dopri5, Dopri5Run};
pub use rk4::Rk4;

use crate::error::Divergence;
use nalgebra::SVector;

/// dx/dt = f(t, x).
pub trait OdeSystem<const N: usize> {
    fn rhs(&self, t: f64, x: &SVector<f64, N>, dx: &mut SVector<f64, N>);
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
