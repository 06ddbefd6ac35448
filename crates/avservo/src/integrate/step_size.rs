//! Step-size control of the adaptive pairs, kept apart from the stepping (as diffrax keeps its
//! controller as an object): scipy's RK45/DOP853 rule. Error in the RMS norm scaled by
//! atol + rtol max(|x|, |x_new|); a step is accepted when that error is below 1; the next step is
//! h 0.9 err^(-1/(q+1)) clipped to [0.2 h, 10 h], q the order of the error estimator, and not above
//! h after a rejection. The first step is Hairer's selection.

use super::{OdeSystem, Stats};
use nalgebra::SVector;

const SAFETY: f64 = 0.9;
const MIN_FACTOR: f64 = 0.2;
const MAX_FACTOR: f64 = 10.0;

/// RMS over components of v / scale.
#[inline]
pub(super) fn rms_scaled<const N: usize>(v: &SVector<f64, N>, scale: &SVector<f64, N>) -> f64 {
    (v.component_div(scale).norm_squared() / N as f64).sqrt()
}

/// The controller of one run: tolerances and the error exponent 1/(q+1).
#[derive(Debug, Clone, Copy)]
pub struct StepSizeController {
    pub rtol: f64,
    pub atol: f64,
    pub err_exp: f64,
}

impl StepSizeController {
    /// The error scale of a step from x to x_new.
    #[inline(always)]
    pub fn scale<const N: usize>(&self, x: &SVector<f64, N>, x_new: &SVector<f64, N>) -> SVector<f64, N> {
        x.zip_map(x_new, |a, b| self.atol + a.abs().max(b.abs()) * self.rtol)
    }

    #[inline(always)]
    pub fn accepts(err_norm: f64) -> bool {
        err_norm < 1.0 && err_norm.is_finite()
    }

    /// The step after an accepted step of h_try, where h is the step the controller had proposed
    /// (h_try < h when the step was cut to land on an end time); `rejected`: this step followed a
    /// rejection.
    #[inline(always)]
    pub fn after_accept(&self, h: f64, h_try: f64, err_norm: f64, rejected: bool) -> f64 {
        // a step cut short keeps the step size it would have had; when even the largest factor
        // cannot lift h_try above h that is h, and the factor (a powf) is not needed (the hybrid
        // loop's steps, cut by its events)
        if h_try < h && h_try * MAX_FACTOR <= h {
            return h;
        }
        let mut factor = if err_norm == 0.0 { MAX_FACTOR } else { MAX_FACTOR.min(SAFETY * err_norm.powf(-self.err_exp)) };
        if rejected {
            factor = factor.min(1.0);
        }
        if h_try < h {
            h.max(h_try * factor)
        } else {
            h_try * factor
        }
    }

    /// The step to retry after a rejected step of h_try.
    #[inline(always)]
    pub fn after_reject(&self, h_try: f64, err_norm: f64) -> f64 {
        if err_norm.is_finite() {
            h_try * MIN_FACTOR.max(SAFETY * err_norm.powf(-self.err_exp))
        } else {
            h_try * MIN_FACTOR
        }
    }

    /// Hairer's initial step from (t0, x0) with f0 = f(t0, x0), as scipy (one RHS evaluation).
    pub fn initial_step<const N: usize, Y: OdeSystem<N>>(&self, sys: &Y, t0: f64, x0: &SVector<f64, N>, f0: &SVector<f64, N>, stats: &mut Stats) -> f64 {
        let scale = x0.map(|v| self.atol + v.abs() * self.rtol);
        let d0 = rms_scaled(x0, &scale);
        let d1 = rms_scaled(f0, &scale);
        let h0 = if d0 < 1e-5 || d1 < 1e-5 { 1e-6 } else { 0.01 * d0 / d1 };
        let x1 = x0 + h0 * f0;
        let mut f1 = SVector::<f64, N>::zeros();
        sys.rhs(t0 + h0, &x1, &mut f1);
        stats.n_rhs += 1;
        let d2 = rms_scaled(&(f1 - f0), &scale) / h0;
        let h1 = if d1 <= 1e-15 && d2 <= 1e-15 { (h0 * 1e-3).max(1e-6) } else { (0.01 / d1.max(d2)).powf(self.err_exp) };
        (100.0 * h0).min(h1)
    }
}
