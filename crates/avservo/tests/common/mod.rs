//! Analytic test problems shared by the integrator tests.
#![allow(dead_code)]

use avservo::integrate::OdeSystem;
use nalgebra::SVector;

/// Harmonic oscillator x'' = -w^2 x plus a decaying mode z' = -z: x = cos(w t), z = exp(-t).
pub struct Osc {
    pub w: f64,
}
impl OdeSystem<3> for Osc {
    fn rhs(&self, _t: f64, x: &SVector<f64, 3>, dx: &mut SVector<f64, 3>) {
        dx[0] = x[1];
        dx[1] = -self.w * self.w * x[0];
        dx[2] = -x[2];
    }
}
pub fn exact(w: f64, t: f64) -> SVector<f64, 3> {
    SVector::<f64, 3>::new((w * t).cos(), -w * (w * t).sin(), (-t).exp())
}

/// x' = x^2, x(0) = 1 blows up at t = 1.
pub struct BlowUp;
impl OdeSystem<1> for BlowUp {
    fn rhs(&self, _t: f64, x: &SVector<f64, 1>, dx: &mut SVector<f64, 1>) {
        dx[0] = x[0] * x[0];
    }
}

/// x' = -lambda (x - cos t) - sin t, x(0) = 1: x = cos t for any lambda; with lambda = 200 (the
/// closed loop's fastest real mode) explicit steps are bounded by stability, not accuracy.
pub struct Stiff {
    pub lambda: f64,
}
impl OdeSystem<1> for Stiff {
    fn rhs(&self, t: f64, x: &SVector<f64, 1>, dx: &mut SVector<f64, 1>) {
        dx[0] = -self.lambda * (x[0] - t.cos()) - t.sin();
    }
}
