//! Integrators against analytic solutions.

use avservo::integrate::{Dopri5, Integrator, OdeSystem, Rk4};
use nalgebra::SVector;

/// Harmonic oscillator x'' = -w^2 x plus a decaying mode z' = -z: x = cos(w t), z = exp(-t).
struct Osc {
    w: f64,
}
impl OdeSystem<3> for Osc {
    fn rhs(&self, _t: f64, x: &SVector<f64, 3>, dx: &mut SVector<f64, 3>) {
        dx[0] = x[1];
        dx[1] = -self.w * self.w * x[0];
        dx[2] = -x[2];
    }
}
fn exact(w: f64, t: f64) -> SVector<f64, 3> {
    SVector::<f64, 3>::new((w * t).cos(), -w * (w * t).sin(), (-t).exp())
}

fn max_error(integ: &mut impl Integrator<3>, t_out: &[f64]) -> (f64, avservo::integrate::Stats) {
    let sys = Osc { w: 2.0 };
    let mut err: f64 = 0.0;
    let x0 = exact(2.0, 0.0);
    let stats = integ
        .integrate(&sys, 0.0, &x0, t_out, &mut |_, t, x| err = err.max((x - exact(2.0, t)).abs().max()), &mut |_| true)
        .unwrap();
    (err, stats)
}

#[test]
fn rk4_converges_with_order_four() {
    let grid: Vec<f64> = (0..=10).map(|k| k as f64).collect();
    let mut errs = vec![];
    for dt in [0.02, 0.01, 0.005] {
        errs.push(max_error(&mut Rk4 { dt, max_steps: 10_000_000 }, &grid).0);
    }
    for w in errs.windows(2) {
        let order = (w[0] / w[1]).log2();
        assert!((order - 4.0).abs() < 0.15, "observed order {order:.3}, errors {errs:?}");
    }
}

#[test]
fn dopri5_error_follows_tolerance() {
    let grid: Vec<f64> = (0..=200).map(|k| k as f64 * 0.05).collect();
    let mut prev = f64::INFINITY;
    let mut prev_rhs = 0;
    for tol in [1e-5, 1e-7, 1e-9, 1e-11] {
        let (err, st) = max_error(&mut Dopri5 { rtol: tol, atol: tol, max_steps: 10_000_000, h0: None }, &grid);
        assert!(err < 200.0 * tol, "tol {tol:e}: error {err:e}");
        assert!(err < prev, "error must shrink with tolerance");
        assert!(st.n_rhs > prev_rhs, "work must grow as tolerance tightens");
        assert_eq!(st.n_rhs, 6 * (st.n_accepted + st.n_rejected) + 2, "FSAL: 6 new stages per step + 2 at start");
        prev = err;
        prev_rhs = st.n_rhs;
    }
}

#[test]
fn dopri5_dense_output_is_accurate_between_steps() {
    // a coarse tolerance makes steps much longer than the output spacing
    let grid: Vec<f64> = (0..=1000).map(|k| k as f64 * 0.01).collect();
    let (err, st) = max_error(&mut Dopri5 { rtol: 1e-8, atol: 1e-8, max_steps: 1_000_000, h0: None }, &grid);
    assert!(st.n_accepted < 1000 / 2, "steps should span several output points");
    assert!(err < 1e-6, "dense output error {err:e}");
}

#[test]
fn step_budget_stops_with_statistics() {
    let grid = [0.0, 10.0];
    let sys = Osc { w: 2.0 };
    let r = Dopri5 { rtol: 1e-12, atol: 1e-12, max_steps: 10, h0: None }.integrate(&sys, 0.0, &exact(2.0, 0.0), &grid, &mut |_, _, _| {}, &mut |_| true);
    let e = r.unwrap_err();
    assert!(matches!(e.reason, avservo::Divergence::MaxSteps { steps: 10 }));
    assert!(e.t > 0.0 && e.t < 10.0);
}

/// x' = x^2, x(0) = 1 blows up at t = 1: the adaptive scheme stops with a step-size collapse near
/// t = 1, the fixed-step one with a non-finite state; both report where.
struct BlowUp;
impl OdeSystem<1> for BlowUp {
    fn rhs(&self, _t: f64, x: &SVector<f64, 1>, dx: &mut SVector<f64, 1>) {
        dx[0] = x[0] * x[0];
    }
}

#[test]
fn finite_time_blow_up_stops_with_step_size_collapse() {
    let x0 = SVector::<f64, 1>::new(1.0);
    let mut seen = 0;
    let r = Dopri5 { rtol: 1e-8, atol: 1e-8, max_steps: 1_000_000, h0: None }.integrate(
        &BlowUp,
        0.0,
        &x0,
        &[0.0, 0.5, 2.0],
        &mut |_, t, x| {
            seen += 1;
            if t == 0.5 {
                assert!((x[0] - 2.0).abs() < 1e-6, "x(0.5) = 1/(1 - 0.5) = 2, got {}", x[0]);
            }
        },
        &mut |_| true,
    );
    let e = r.unwrap_err();
    assert!(matches!(e.reason, avservo::Divergence::StepSizeCollapse { .. }), "{:?}", e.reason);
    assert!((e.t - 1.0).abs() < 1e-3, "stopped at t = {}", e.t);
    assert_eq!(seen, 2, "outputs before the blow-up are kept");
}

#[test]
fn rk4_blow_up_stops_with_non_finite_state() {
    let x0 = SVector::<f64, 1>::new(1.0);
    let r = Rk4 { dt: 0.01, max_steps: 1_000_000 }.integrate(&BlowUp, 0.0, &x0, &[0.0, 3.0], &mut |_, _, _| {}, &mut |_| true);
    let e = r.unwrap_err();
    assert_eq!(e.reason, avservo::Divergence::NonFinite);
    assert!(e.t > 0.9 && e.t < 3.0, "stopped at t = {}", e.t);
}
