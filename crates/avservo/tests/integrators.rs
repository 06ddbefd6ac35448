//! Integrators against analytic solutions.

use avservo::integrate::erk::fixed_step;
use avservo::integrate::{Dop853, Dopri5, DormandPrince54, DormandPrince853, Integrator, Rk4, Tsit5, Tsitouras54};
use nalgebra::SVector;

mod common;
use common::{exact, BlowUp, Osc, Stiff};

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
fn step_budget_stops_with_statistics() {
    let grid = [0.0, 10.0];
    let sys = Osc { w: 2.0 };
    let r = Dopri5::new(1e-12, 1e-12, 10).integrate(&sys, 0.0, &exact(2.0, 0.0), &grid, &mut |_, _, _| {}, &mut |_| true);
    let e = r.unwrap_err();
    assert!(matches!(e.reason, avservo::Divergence::MaxSteps { steps: 10 }));
    assert!(e.t > 0.0 && e.t < 10.0);
}

// x' = x^2, x(0) = 1 blows up at t = 1: the adaptive scheme stops with a step-size collapse near
// t = 1, the fixed-step one with a non-finite state; both report where.
#[test]
fn finite_time_blow_up_stops_with_step_size_collapse() {
    let x0 = SVector::<f64, 1>::new(1.0);
    let mut seen = 0;
    let r = Dopri5::new(1e-8, 1e-8, 1_000_000).integrate(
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

/// (name, whole run at tolerance tol, RHS per attempted step, order, dense-output order)
type Adaptive = (
    &'static str,
    fn(f64) -> Box<dyn FnMut(&[f64]) -> (f64, avservo::integrate::Stats)>,
    usize,
    f64,
    f64,
);
fn adaptive() -> Vec<Adaptive> {
    vec![
        (
            "dopri5",
            |tol| Box::new(move |g: &[f64]| max_error(&mut Dopri5::new(tol, tol, 10_000_000), g)),
            6,
            5.0,
            4.0,
        ),
        (
            "tsit5",
            |tol| Box::new(move |g: &[f64]| max_error(&mut Tsit5::new(tol, tol, 10_000_000), g)),
            6,
            5.0,
            4.0,
        ),
        (
            "dop853",
            |tol| Box::new(move |g: &[f64]| max_error(&mut Dop853::new(tol, tol, 10_000_000), g)),
            12,
            8.0,
            7.0,
        ),
    ]
}

/// One fixed step of each tableau: (x(t + h), x(t + theta h)).
fn step_of(
    name: &str,
    sys: &Osc,
    x: &SVector<f64, 3>,
    h: f64,
    theta: f64,
) -> (SVector<f64, 3>, SVector<f64, 3>) {
    match name {
        "dopri5" => fixed_step::<DormandPrince54, Osc, 3, 7, 0>(sys, 0.0, x, h, theta),
        "tsit5" => fixed_step::<Tsitouras54, Osc, 3, 7, 0>(sys, 0.0, x, h, theta),
        _ => fixed_step::<DormandPrince853, Osc, 3, 13, 10>(sys, 0.0, x, h, theta),
    }
}

#[test]
fn adaptive_pairs_converge_with_their_order_at_fixed_steps() {
    let sys = Osc { w: 2.0 };
    for (name, _, _, order, _) in adaptive() {
        // global error at t = 1 after n equal steps (the Osc system is autonomous: t = 0 each step)
        let ns: &[usize] = if order > 6.0 {
            &[3, 6, 12]
        } else {
            &[10, 20, 40]
        };
        let errs: Vec<f64> = ns
            .iter()
            .map(|&n| {
                let h = 1.0 / n as f64;
                let mut x = exact(2.0, 0.0);
                for _ in 0..n {
                    x = step_of(name, &sys, &x, h, 0.5).0;
                }
                (x - exact(2.0, 1.0)).abs().max()
            })
            .collect();
        for w in errs.windows(2) {
            let p = (w[0] / w[1]).log2();
            assert!(
                (p - order).abs() < 0.35,
                "{name}: observed order {p:.3} (expected {order}), errors {errs:?}"
            );
        }
    }
}

#[test]
fn dense_output_has_its_order_inside_a_step() {
    let sys = Osc { w: 2.0 };
    for (name, _, _, _, dense_order) in adaptive() {
        // local error at theta = 0.4 of one step from t = 0: O(h^(q+1)), q the interpolant's order
        let hs = [0.4, 0.2, 0.1];
        let errs: Vec<f64> = hs
            .iter()
            .map(|&h| {
                (step_of(name, &sys, &exact(2.0, 0.0), h, 0.4).1 - exact(2.0, 0.4 * h))
                    .abs()
                    .max()
            })
            .collect();
        for w in errs.windows(2) {
            let p = (w[0] / w[1]).log2();
            assert!(
                p > dense_order + 1.0 - 0.35,
                "{name}: local order of the dense output {p:.3}, errors {errs:?}"
            );
        }
    }
}

#[test]
fn adaptive_pairs_error_follows_tolerance() {
    let grid: Vec<f64> = (0..=200).map(|k| k as f64 * 0.05).collect();
    for (name, run, per_step, _, _) in adaptive() {
        let mut prev = f64::INFINITY;
        let mut prev_rhs = 0;
        for tol in [1e-5, 1e-7, 1e-9, 1e-11] {
            let (err, st) = run(tol)(&grid);
            assert!(err < 200.0 * tol, "{name} tol {tol:e}: error {err:e}");
            assert!(err < prev, "{name}: error must shrink with tolerance");
            assert!(
                st.n_rhs > prev_rhs,
                "{name}: work must grow as tolerance tightens"
            );
            let stages = per_step * (st.n_accepted + st.n_rejected) + 2;
            if name == "dop853" {
                // 3 more per step that serves an output time (dense output)
                assert!(
                    st.n_rhs >= stages && st.n_rhs <= stages + 3 * st.n_accepted,
                    "{name}: {st:?}"
                );
            } else {
                assert_eq!(
                    st.n_rhs, stages,
                    "{name}: FSAL, {per_step} new stages per step + 2 at start"
                );
            }
            prev = err;
            prev_rhs = st.n_rhs;
        }
    }
}

#[test]
fn adaptive_pairs_dense_output_is_accurate_between_steps() {
    let grid: Vec<f64> = (0..=1000).map(|k| k as f64 * 0.01).collect();
    for (name, run, _, _, _) in adaptive() {
        let (err, st) = run(1e-8)(&grid);
        assert!(
            st.n_accepted < 1000 / 2,
            "{name}: steps should span several output points"
        );
        assert!(err < 1e-6, "{name}: dense output error {err:e}");
    }
}

#[test]
fn adaptive_pairs_stay_accurate_and_stable_on_a_stiff_mode() {
    let grid: Vec<f64> = (0..=100).map(|k| k as f64 * 0.1).collect();
    let sys = Stiff { lambda: 200.0 };
    let x0 = SVector::<f64, 1>::new(1.0);
    let mut runs: Vec<(&str, Box<dyn Integrator1>)> = vec![
        ("dopri5", Box::new(Dopri5::new(1e-6, 1e-6, 1_000_000))),
        ("tsit5", Box::new(Tsit5::new(1e-6, 1e-6, 1_000_000))),
        ("dop853", Box::new(Dop853::new(1e-6, 1e-6, 1_000_000))),
    ];
    for (name, integ) in runs.iter_mut() {
        let mut err: f64 = 0.0;
        let st = integ.run(&sys, &x0, &grid, &mut |t, x| {
            err = err.max((x[0] - t.cos()).abs())
        });
        assert!(err < 100.0 * 1e-6, "{name}: error {err:e}");
        eprintln!(
            "{name}: max error {err:.1e}, h_max lambda {:.2}, {} RHS",
            st.h_max * 200.0,
            st.n_rhs
        );
        // stability-bound steps: h lambda stays near the edge of the real stability interval
        // (about 3.3 for dopri5, 3.5 tsit5, 6.0 dop853), far below the accuracy-bound step
        assert!(
            st.h_max * 200.0 < 8.0,
            "{name}: h_max {} lambda = {}",
            st.h_max,
            st.h_max * 200.0
        );
    }
}

/// Object-safe wrapper for a list of integrators of a 1-state system.
trait Integrator1 {
    fn run(
        &mut self,
        sys: &Stiff,
        x0: &SVector<f64, 1>,
        grid: &[f64],
        obs: &mut dyn FnMut(f64, &SVector<f64, 1>),
    ) -> avservo::integrate::Stats;
}
impl<I: Integrator<1>> Integrator1 for I {
    fn run(
        &mut self,
        sys: &Stiff,
        x0: &SVector<f64, 1>,
        grid: &[f64],
        obs: &mut dyn FnMut(f64, &SVector<f64, 1>),
    ) -> avservo::integrate::Stats {
        self.integrate(sys, 0.0, x0, grid, &mut |_, t, x| obs(t, x), &mut |_| true)
            .unwrap()
    }
}
