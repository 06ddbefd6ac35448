//! The Adams-Moulton method (`integrate::adams`) and LSODA's switching (`integrate::lsoda`) against
//! analytic solutions: exactness and order at fixed steps, tolerance proportionality, dense
//! output, the switch to BDF where a problem turns stiff and back where it stops being stiff, and
//! the explicit pairs' failure behaviour.

use avservo::integrate::adams::{fixed_steps, MAX_ORDER};
use avservo::integrate::{Dopri5, Integrator, Multistep, MultistepRun, OdeSystem, Stats};
use nalgebra::SVector;

mod common;
use common::{exact, osc_error, Osc};

/// x' = k t^(k-1): x = t^k.
struct Power(usize);
impl OdeSystem<1> for Power {
    fn rhs(&self, t: f64, _x: &SVector<f64, 1>, dx: &mut SVector<f64, 1>) {
        dx[0] = self.0 as f64 * t.powi(self.0 as i32 - 1);
    }
}

/// The oscillator without the decaying mode (whose real eigenvalue -1 bounds the high orders'
/// fixed steps by stability before their error shows above round-off).
struct Rotation;
impl OdeSystem<2> for Rotation {
    fn rhs(&self, _t: f64, x: &SVector<f64, 2>, dx: &mut SVector<f64, 2>) {
        dx[0] = x[1];
        dx[1] = -x[0];
    }
}
fn rotation(t: f64) -> SVector<f64, 2> {
    SVector::<f64, 2>::new(t.cos(), -t.sin())
}

/// The order observed from the errors e0, e1 at steps h0, h1.
fn observed(e0: f64, e1: f64, h0: f64, h1: f64) -> f64 {
    (e0 / e1).ln() / (h0 / h1).ln()
}

#[test]
fn each_order_is_exact_for_polynomials_of_its_degree_only() {
    // order q: p' interpolates f at q points, so x = t^q is integrated exactly and t^(q+1) is not
    let h = 0.1;
    for q in 1..=MAX_ORDER {
        let err = |k: usize| {
            let hist: Vec<SVector<f64, 1>> = (0..=q).map(|j| SVector::<f64, 1>::new((-(j as f64) * h).powi(k as i32))).collect();
            (fixed_steps(&Power(k), 0.0, h, &hist, 10)[0] - 1.0).abs()
        };
        assert!(err(q) < 1e-12, "order {q}: error {:e} on t^{q}", err(q));
        assert!(err(q + 1) > 1e-9, "order {q}: error {:e} on t^{}", err(q + 1), q + 1);
    }
}

#[test]
fn each_order_converges_with_its_order_at_fixed_steps() {
    let sys = Osc { w: 1.0 };
    for q in 1..=9usize {
        let errs: Vec<(f64, f64)> = [32usize, 64, 128]
            .iter()
            .map(|&n| {
                let h = 4.0 / n as f64;
                let hist: Vec<SVector<f64, 3>> = (0..=q).map(|j| exact(1.0, -(j as f64) * h)).collect();
                (h, (fixed_steps(&sys, 0.0, h, &hist, n) - exact(1.0, 4.0)).abs().max())
            })
            .collect();
        for w in errs.windows(2) {
            let p = observed(w[0].1, w[1].1, w[0].0, w[1].0);
            assert!((p - q as f64).abs() < 0.3, "order {q}: observed {p:.3}, errors {errs:?}");
        }
    }
    // orders 10 and 11 reach their asymptotic rate only just above round-off (order 12: the
    // exactness test above); 11 is still 0.6 above it at the finest steps
    for (q, ns, tol) in [(10usize, [80usize, 96], 0.3), (11, [64, 80], 0.6)] {
        let errs: Vec<(f64, f64)> = ns
            .iter()
            .map(|&n| {
                let h = 8.0 / n as f64;
                let hist: Vec<SVector<f64, 2>> = (0..=q).map(|j| rotation(-(j as f64) * h)).collect();
                (h, (fixed_steps(&Rotation, 0.0, h, &hist, n) - rotation(8.0)).abs().max())
            })
            .collect();
        let p = observed(errs[0].1, errs[1].1, errs[0].0, errs[1].0);
        assert!((p - q as f64).abs() < tol, "order {q}: observed {p:.3}, errors {errs:?}");
    }
}

#[test]
fn error_follows_tolerance() {
    let grid: Vec<f64> = (0..=200).map(|k| k as f64 * 0.05).collect();
    // (settings, error bound / tol, least error reduction per 100x tolerance): the 10 s global
    // error of a local error control; lsoda's Adams steps also keep within their stability bound
    // (LSODA's, halved), which caps the order on this oscillator
    for (make, bound, shrink) in [(Multistep::adams as fn(f64, f64, usize) -> Multistep, 300.0, 50.0), (Multistep::lsoda, 2000.0, 5.0)] {
        let mut prev = f64::INFINITY;
        let mut rhs = vec![];
        for tol in [1e-4, 1e-6, 1e-8, 1e-10] {
            let (err, st) = osc_error(&mut make(tol, tol, 10_000_000), &grid);
            assert!(err < bound * tol && err > tol, "tol {tol:e}: error {err:e}");
            assert!(err < prev / shrink, "error must shrink with tolerance: {err:e} after {prev:e}");
            assert_eq!((st.n_jac, st.n_lu, st.n_switches), (0, 0, 0), "non-stiff: Adams throughout {st:?}");
            prev = err;
            rhs.push(st.n_rhs as f64);
        }
        // orders up to 12: 100x tighter costs well under 100^(1/5) = 2.5x more RHS
        for w in rhs.windows(2) {
            assert!(w[1] / w[0] < 2.5, "RHS counts {rhs:?}");
        }
    }
}

#[test]
fn dense_output_is_accurate_between_steps() {
    let coarse: Vec<f64> = (0..=200).map(|k| k as f64 * 0.05).collect();
    let fine: Vec<f64> = (0..=1000).map(|k| k as f64 * 0.01).collect();
    let (err_coarse, st_coarse) = osc_error(&mut Multistep::adams(1e-8, 1e-8, 10_000_000), &coarse);
    let (err, st) = osc_error(&mut Multistep::adams(1e-8, 1e-8, 10_000_000), &fine);
    assert_eq!(st, st_coarse, "the output grid does not change the steps");
    assert!(st.n_accepted < 1000 / 2, "steps should span several output points: {st:?}");
    // the interpolant is as accurate as the steps
    assert!(err < 1.5 * err_coarse, "dense output error {err:e}, at the coarse grid {err_coarse:e}");
}

/// x' = -lambda(t) (x - cos t) - sin t, x = cos t; lambda(t) = 1 + 999 exp(-((t - 5) / 1.2)^8):
/// non-stiff up to t = 3 and after t = 7, stiff (lambda = 1000) around t = 5.
struct TurnsStiff;
fn lambda(t: f64) -> f64 {
    1.0 + 999.0 * (-((t - 5.0) / 1.2).powi(8)).exp()
}
impl OdeSystem<1> for TurnsStiff {
    fn rhs(&self, t: f64, x: &SVector<f64, 1>, dx: &mut SVector<f64, 1>) {
        dx[0] = -lambda(t) * (x[0] - t.cos()) - t.sin();
    }
}

#[test]
fn lsoda_switches_to_bdf_where_stiff_and_back() {
    let cfg = Multistep::lsoda(1e-6, 1e-6, 1_000_000);
    let x0 = SVector::<f64, 1>::new(1.0);
    let mut run = MultistepRun::start(&cfg, &TurnsStiff, 0.0, &x0);
    let mut err: f64 = 0.0;
    let mut next = 0;
    // the ends of the accepted steps
    let mut ts: Vec<f64> = vec![];
    let mut leg = |run: &mut MultistepRun<1>, t_end: f64, err: &mut f64, ts: &mut Vec<f64>| {
        run.advance(&cfg, &TurnsStiff, t_end, &[], &mut next, false, &mut |_, _, _| {}, &mut |t| {
            ts.push(t);
            true
        })
        .unwrap();
        *err = err.max((run.x()[0] - t_end.cos()).abs());
    };
    leg(&mut run, 2.5, &mut err, &mut ts);
    assert!(run.adams && run.stats.n_switches == 0, "non-stiff start: Adams {:?}", run.stats);
    leg(&mut run, 5.0, &mut err, &mut ts);
    // BDF: on 4 < t < 5 (lambda > 790) h lambda far past Adams' (< 0.6) and the explicit pairs'
    // (< 6) stability limits
    assert!(!run.adams && run.stats.n_switches == 1, "stiff: BDF {:?}", run.stats);
    let h_stiff = ts.windows(2).filter(|w| w[0] > 4.0 && w[1] < 5.0).map(|w| w[1] - w[0]).fold(0.0, f64::max);
    assert!(h_stiff * lambda(4.0) > 20.0, "h lambda = {}", h_stiff * lambda(4.0));
    leg(&mut run, 9.5, &mut err, &mut ts);
    assert!(run.adams && run.stats.n_switches == 2, "non-stiff again: Adams {:?}", run.stats);
    assert!(err < 1e-4, "error {err:e}");
    // Adams alone is bounded by stability in the stiff phase
    let mut adams: Stats = Stats::default();
    let mut a = Multistep::adams(1e-6, 1e-6, 1_000_000);
    if let Ok(st) = a.integrate(&TurnsStiff, 0.0, &x0, &[0.0, 9.5], &mut |_, _, _| {}, &mut |_| true) {
        adams = st;
    }
    assert!(2 * run.stats.n_rhs < adams.n_rhs, "lsoda {:?}, adams {adams:?}", run.stats);
    let dp = Dopri5::new(1e-6, 1e-6, 1_000_000).integrate(&TurnsStiff, 0.0, &x0, &[0.0, 9.5], &mut |_, _, _| {}, &mut |_| true).unwrap();
    assert!(2 * run.stats.n_rhs < dp.n_rhs, "lsoda {:?}, dopri5 {dp:?}", run.stats);
}

#[test]
fn blow_up_budget_and_interrupt_stop_as_the_explicit_pairs() {
    common::stops_as_the_explicit_pairs(Multistep::adams);
    common::stops_as_the_explicit_pairs(Multistep::lsoda);
}
