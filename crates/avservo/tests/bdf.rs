//! The BDF/NDF integrator (`integrate::bdf`) against analytic solutions: its order at fixed steps,
//! tolerance proportionality, dense output, a stiff mode where the explicit pairs are
//! stability-bound, the finite-difference Jacobian, and the explicit pairs' failure behaviour.

use avservo::integrate::bdf::{fd_jacobian, fixed_steps, Lu};
use avservo::integrate::{Bdf, Dopri5, Integrator, OdeSystem, Stats};
use nalgebra::{SMatrix, SVector};

mod common;
use common::{exact, Osc, Stiff};

/// scipy's algorithm (a new LU at every change of step size or order).
fn scipy_bdf(tol: f64) -> Bdf {
    Bdf { reuse_lu: false, ..Bdf::new(tol, tol, 10_000_000) }
}

fn run_osc(tol: f64, grid: &[f64]) -> (f64, Stats) {
    run_osc_with(scipy_bdf(tol), grid)
}

fn run_osc_with(mut bdf: Bdf, grid: &[f64]) -> (f64, Stats) {
    common::osc_error(&mut bdf, grid)
}

#[test]
fn each_order_converges_with_its_order_at_fixed_steps() {
    let sys = Osc { w: 2.0 };
    for order in 1..=5usize {
        // global error at t = 1 after n equal steps from the exact history
        let ns: [usize; 3] = if order >= 4 { [20, 40, 80] } else { [40, 80, 160] };
        let errs: Vec<f64> = ns
            .iter()
            .map(|&n| {
                let h = 1.0 / n as f64;
                let hist: Vec<SVector<f64, 3>> = (0..=order).map(|j| exact(2.0, -(j as f64) * h)).collect();
                (fixed_steps(&sys, 0.0, h, &hist, n) - exact(2.0, 1.0)).abs().max()
            })
            .collect();
        for w in errs.windows(2) {
            let p = (w[0] / w[1]).log2();
            assert!((p - order as f64).abs() < 0.3, "order {order}: observed {p:.3}, errors {errs:?}");
        }
    }
}

/// scipy 1.17.1's `solve_ivp(..., method="BDF")` (the same ode15s NDF algorithm, written
/// independently in Python) on these problems: its max error over the output grid. Command:
/// `solve_ivp(f, (0, 10), x0, method="BDF", rtol=tol, atol=tol, t_eval=grid)`, f and x0 as here.
const SCIPY_OSC_GRID_005: [(f64, f64); 4] = [(1e-4, 0.006547851285765294), (1e-6, 0.00017237708432005228), (1e-8, 4.3056674279284834e-06), (1e-10, 9.3082057839311e-08)];
const SCIPY_OSC_GRID_001_TOL_1E8: f64 = 4.309394934898236e-06;
const SCIPY_STIFF_TOL_1E6: [(f64, f64); 2] = [(200.0, 2.4902362483203433e-07), (1e5, 3.292464356707825e-07)];

/// Same algorithm, same error to a few digits (round-off and the Jacobian differ).
fn agrees(ours: f64, scipy: f64) -> bool {
    (ours - scipy).abs() <= 1e-3 * scipy
}

#[test]
fn error_follows_tolerance_as_scipy_bdf() {
    let grid: Vec<f64> = (0..=200).map(|k| k as f64 * 0.05).collect();
    let mut prev = f64::INFINITY;
    let mut rhs = vec![];
    for (tol, scipy) in SCIPY_OSC_GRID_005 {
        let (err, st) = run_osc(tol, &grid);
        assert!(agrees(err, scipy), "tol {tol:e}: error {err:e}, scipy's BDF {scipy:e}");
        assert!(err < 1000.0 * tol, "tol {tol:e}: error {err:e}");
        assert!(err < prev, "error must shrink with tolerance: {err:e} after {prev:e}");
        prev = err;
        rhs.push(st.n_rhs as f64);
    }
    // a method of order p needs about tol^(-1/p) steps: 100x tighter costs 100^(1/p) (order 1:
    // 100x, order 5: 2.5x); the variable order keeps it under 5x per factor of 100
    for w in rhs.windows(2) {
        assert!(w[1] / w[0] < 5.0, "RHS counts {rhs:?}");
    }
}

#[test]
fn reusing_the_lu_keeps_the_accuracy_with_fewer_factorizations() {
    let grid: Vec<f64> = (0..=200).map(|k| k as f64 * 0.05).collect();
    for (tol, scipy) in SCIPY_OSC_GRID_005 {
        let (err, st) = run_osc_with(Bdf::new(tol, tol, 10_000_000), &grid);
        let (_, st_scipy) = run_osc(tol, &grid);
        assert!(err < 3.0 * scipy, "tol {tol:e}: error {err:e}, scipy's algorithm {scipy:e}");
        assert!(2 * st.n_lu < st_scipy.n_lu, "tol {tol:e}: {} LU against {}", st.n_lu, st_scipy.n_lu);
    }
}

#[test]
fn dense_output_is_accurate_between_steps() {
    let grid: Vec<f64> = (0..=1000).map(|k| k as f64 * 0.01).collect();
    let (err, st) = run_osc(1e-8, &grid);
    assert!(st.n_accepted < 1000 / 2, "steps should span several output points: {st:?}");
    // the interpolant is as accurate as the steps: the error on the fine grid is the coarse grid's
    assert!(agrees(err, SCIPY_OSC_GRID_001_TOL_1E8), "dense output error {err:e}, scipy's {SCIPY_OSC_GRID_001_TOL_1E8:e}");
    assert!(err < 1.01 * SCIPY_OSC_GRID_005[2].1, "dense output error {err:e}");
}

#[test]
fn stiff_mode_does_not_bound_the_step() {
    let grid: Vec<f64> = (0..=100).map(|k| k as f64 * 0.1).collect();
    let x0 = SVector::<f64, 1>::new(1.0);
    for (lambda, scipy) in SCIPY_STIFF_TOL_1E6 {
        let sys = Stiff { lambda };
        let mut err: f64 = 0.0;
        let st = scipy_bdf(1e-6).integrate(&sys, 0.0, &x0, &grid, &mut |_, t, x| err = err.max((x[0] - t.cos()).abs()), &mut |_| true).unwrap();
        assert!(err < 100.0 * 1e-6 && agrees(err, scipy), "lambda {lambda}: error {err:e}, scipy's {scipy:e}");
        // explicit pairs keep h lambda below about 6 (dop853); BDF steps by accuracy alone
        assert!(st.h_max * lambda > 20.0, "lambda {lambda}: h_max lambda = {}", st.h_max * lambda);
        if lambda == 200.0 {
            let dp = Dopri5::new(1e-6, 1e-6, 10_000_000).integrate(&sys, 0.0, &x0, &grid, &mut |_, _, _| {}, &mut |_| true).unwrap();
            assert!(st.n_rhs * 3 < dp.n_rhs, "BDF {} RHS, dopri5 {}", st.n_rhs, dp.n_rhs);
        }
    }
}

#[test]
fn finite_difference_jacobian_and_lu_solve() {
    let sys = Osc { w: 2.0 };
    let x = SVector::<f64, 3>::new(0.3, -0.7, 1.1);
    let mut f = SVector::<f64, 3>::zeros();
    sys.rhs(0.0, &x, &mut f);
    let mut j = SMatrix::<f64, 3, 3>::zeros();
    fd_jacobian(&sys, 0.0, &x, &f, &mut j);
    let exact = SMatrix::<f64, 3, 3>::new(0.0, 1.0, 0.0, -4.0, 0.0, 0.0, 0.0, 0.0, -1.0);
    assert!((j - exact).abs().max() < 1e-7, "{j}");
    let a = SMatrix::<f64, 3, 3>::identity() - 0.1 * exact;
    let b = SVector::<f64, 3>::new(1.0, 2.0, 3.0);
    let xs = Lu::new(a).unwrap().solve(&b);
    assert!((a * xs - b).abs().max() < 1e-14);
    // a zero pivot column is singular
    assert!(Lu::new(SMatrix::<f64, 2, 2>::new(1.0, 0.0, 2.0, 0.0)).is_none());
}

#[test]
fn blow_up_budget_and_interrupt_stop_as_the_explicit_pairs() {
    common::stops_as_the_explicit_pairs(Bdf::new);
}
