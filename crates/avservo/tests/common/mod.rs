//! Analytic test problems shared by the integrator tests.
#![allow(dead_code)]

use avservo::integrate::{Integrator, Multistep, OdeSystem, Stats};
use avservo::Divergence;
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

/// Max error of an integration of Osc { w: 2 } from its exact start over `grid`, and the stats.
pub fn osc_error<I: Integrator<3>>(integ: &mut I, grid: &[f64]) -> (f64, Stats) {
    let sys = Osc { w: 2.0 };
    let mut err: f64 = 0.0;
    let st = integ
        .integrate(&sys, 0.0, &exact(2.0, 0.0), grid, &mut |_, t, x| err = err.max((x - exact(2.0, t)).abs().max()), &mut |_| true)
        .unwrap();
    (err, st)
}

/// The explicit pairs' failure behaviour for a multistep method `make(rtol, atol, max_steps)`: a
/// blow-up stops by a step-size collapse or a non-finite state near t = 1 with the earlier outputs
/// kept, the step budget by MaxSteps, an interrupt (progress false) after that step.
pub fn stops_as_the_explicit_pairs(make: fn(f64, f64, usize) -> Multistep) {
    let x0 = SVector::<f64, 1>::new(1.0);
    let mut seen = 0;
    let e = make(1e-8, 1e-8, 1_000_000)
        .integrate(&BlowUp, 0.0, &x0, &[0.0, 0.5, 2.0], &mut |_, t, x| {
            seen += 1;
            if t == 0.5 {
                assert!((x[0] - 2.0).abs() < 1e-5, "x(0.5) = 2, got {}", x[0]);
            }
        }, &mut |_| true)
        .unwrap_err();
    assert!(matches!(e.reason, Divergence::StepSizeCollapse { .. } | Divergence::NonFinite), "{:?}", e.reason);
    assert!((e.t - 1.0).abs() < 1e-3, "stopped at t = {}", e.t);
    assert_eq!(seen, 2, "outputs before the blow-up are kept");

    let sys = Osc { w: 2.0 };
    let e = make(1e-12, 1e-12, 10).integrate(&sys, 0.0, &exact(2.0, 0.0), &[0.0, 10.0], &mut |_, _, _| {}, &mut |_| true).unwrap_err();
    assert!(matches!(e.reason, Divergence::MaxSteps { steps: 10 }), "{:?}", e.reason);
    assert!(e.t > 0.0 && e.t < 10.0);

    let mut calls = 0;
    let e = make(1e-8, 1e-8, 1_000_000)
        .integrate(&sys, 0.0, &exact(2.0, 0.0), &[0.0, 10.0], &mut |_, _, _| {}, &mut |_| {
            calls += 1;
            calls < 5
        })
        .unwrap_err();
    assert_eq!(e.reason, Divergence::Interrupted);
    assert!(e.t > 0.0 && e.t < 10.0 && e.stats.n_accepted == 5, "{e:?}");
}
