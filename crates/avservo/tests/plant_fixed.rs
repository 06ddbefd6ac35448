//! `plant_fixed`: classic RK4 between events with the torque held (`sampling.plant_rk4_step`).
//! Order and dense output on an analytic held-input problem, the arm's angle addition against
//! libm, the stop rules, and a sampled run against the default plant integration.

use avservo::blocks::{Plant, SteppedPlant};
use avservo::config::{Config, LoopMode};
use avservo::error::Divergence;
use avservo::plant::ArmPlant;
use avservo::plant_fixed::{hermite, small_sin_cos, ArmBase, FixedStepped, FixedTableau, NoReuse, SegmentPlant, ANGLE_ADDITION_MAX};
use avservo::simulate;
use nalgebra::{Vector2, Vector4};

/// Two undamped oscillators driven by a held torque: q'' = tau - w^2 q, w = (3, 5) rad/s.
#[derive(Debug, Clone, Copy)]
struct Oscillators;
const W: [f64; 2] = [3.0, 5.0];

impl Plant<4> for Oscillators {
    fn derivative(&self, _t: f64, x: &Vector4<f64>, tau: &Vector2<f64>, dx: &mut Vector4<f64>) {
        *dx = Vector4::new(x[2], x[3], tau[0] - W[0] * W[0] * x[0], tau[1] - W[1] * W[1] * x[1]);
    }
    fn q_qdot(x: &Vector4<f64>) -> (Vector2<f64>, Vector2<f64>) {
        (Vector2::new(x[0], x[1]), Vector2::new(x[2], x[3]))
    }
}

/// The exact solution from x0 after time t with tau held.
fn exact(x0: &Vector4<f64>, tau: &Vector2<f64>, t: f64) -> Vector4<f64> {
    let mut x = Vector4::zeros();
    for i in 0..2 {
        let (w, qs) = (W[i], tau[i] / (W[i] * W[i]));
        let (s, c) = (w * t).sin_cos();
        x[i] = qs + (x0[i] - qs) * c + x0[i + 2] / w * s;
        x[i + 2] = -(x0[i] - qs) * w * s + x0[i + 2] * c;
    }
    x
}

const X0: Vector4<f64> = Vector4::new(0.3, -0.2, 0.5, 1.0);
const TAU: Vector2<f64> = Vector2::new(2.0, -7.0);

/// Max error at t = 1 s over `segments` equal segments, each one advance() with h_max = its length.
fn global_error(segments: usize) -> f64 {
    let h = 1.0 / segments as f64;
    let mut p = FixedStepped::<_, 4>::new(NoReuse(Oscillators), h, usize::MAX, 0.0, &X0);
    for k in 1..=segments {
        p.advance(k as f64 * h, &TAU, &[], &mut 0, &mut |_, _, _, _| {}, &mut |_| true).unwrap();
    }
    (p.state() - exact(&X0, &TAU, 1.0)).amax()
}

#[test]
fn rk4_is_fourth_order_on_the_held_input_problem() {
    let e: Vec<f64> = [25, 50, 100, 200].iter().map(|&n| global_error(n)).collect();
    for w in e.windows(2) {
        let order = (w[0] / w[1]).log2();
        assert!((3.85..4.15).contains(&order), "observed order {order:.3} ({e:?})");
    }
    assert!(e[3] < 2e-8, "{e:?}");
}

#[test]
fn a_long_segment_is_split_into_equal_steps_of_at_most_h_max() {
    // one advance over 1 s with h_max = 1/100 takes the same 100 steps as 100 advances
    let mut p = FixedStepped::<_, 4>::new(NoReuse(Oscillators), 0.01, usize::MAX, 0.0, &X0);
    p.advance(1.0, &TAU, &[], &mut 0, &mut |_, _, _, _| {}, &mut |_| true).unwrap();
    assert_eq!(p.stats().n_accepted, 100);
    assert_eq!(p.stats().n_rhs, 400);
    assert!((p.state() - exact(&X0, &TAU, 1.0)).amax() < 2.0 * global_error(100));
    // a span a few ulps above h_max is still one step
    let mut p = FixedStepped::<_, 4>::new(NoReuse(Oscillators), 1e-3, usize::MAX, 99.999, &X0);
    p.advance(100.0, &TAU, &[], &mut 0, &mut |_, _, _, _| {}, &mut |_| true).unwrap();
    assert!(std::hint::black_box(100.0f64) - 99.999 > 1e-3, "the span is above h_max");
    assert_eq!(p.stats().n_accepted, 1);
}

#[test]
fn hermite_dense_output_has_local_error_of_order_four() {
    // the interpolant on exact end values and derivatives: error O(h^4) inside the step
    let f = |x: &Vector4<f64>| {
        let mut d = Vector4::zeros();
        Oscillators.derivative(0.0, x, &TAU, &mut d);
        d
    };
    let err = |h: f64| {
        let x1 = exact(&X0, &TAU, h);
        (0..=10).map(|i| 0.05 + 0.09 * i as f64).map(|th| (hermite(th, h, &X0, &f(&X0), &x1, &f(&x1)) - exact(&X0, &TAU, th * h)).amax()).fold(0.0, f64::max)
    };
    let e: Vec<f64> = [0.08, 0.04, 0.02, 0.01].iter().map(|&h| err(h)).collect();
    for w in e.windows(2) {
        let order = (w[0] / w[1]).log2();
        assert!((3.8..4.2).contains(&order), "observed order {order:.3} ({e:?})");
    }
}

#[test]
fn rows_inside_a_step_come_from_the_dense_output() {
    let mut p = FixedStepped::<_, 4>::new(NoReuse(Oscillators), 0.02, usize::MAX, 0.0, &X0);
    let t_out = [0.003, 0.011, 0.02, 0.037];
    let (mut next, mut rows) = (0usize, Vec::new());
    p.advance(0.04, &TAU, &t_out, &mut next, &mut |k, t, q, qd| rows.push((k, t, *q, *qd)), &mut |_| true).unwrap();
    // 0.02 is a step's end, never served as inside: the caller records it at the event
    assert_eq!(rows.iter().map(|r| r.0).collect::<Vec<_>>(), vec![0, 1, 2, 3]);
    for (_, t, q, qd) in &rows {
        let x = exact(&X0, &TAU, *t);
        assert!((q[0] - x[0]).abs().max((q[1] - x[1]).abs()).max((qd[0] - x[2]).abs()).max((qd[1] - x[3]).abs()) < 2e-5, "t = {t}");
    }
    // one extra RHS per step that served a row
    assert_eq!(p.stats().n_rhs, 2 * 4 + 2);
}

#[test]
fn small_sin_cos_and_angle_addition_match_libm() {
    let mut worst = 0.0f64;
    for i in -1000..=1000 {
        let d = ANGLE_ADDITION_MAX * i as f64 / 1000.0;
        let (s, c) = small_sin_cos(d);
        worst = worst.max((s - d.sin()).abs() / d.abs().max(1e-300)).max((c - d.cos()).abs());
    }
    assert!(worst <= 2.5e-16, "{worst:e}");
    let base = ArmBase { q0: Vector2::new(0.7, -2.1), trig: avservo::arm::Trig::new(&Vector2::new(0.7, -2.1)) };
    let t = base.trig_at(0.7 + 0.03, -2.1 - 0.02).unwrap();
    let want = avservo::arm::Trig::new(&Vector2::new(0.73, -2.12));
    for (a, b) in [(t.s1, want.s1), (t.c1, want.c1), (t.s2, want.s2), (t.c2, want.c2), (t.s12, want.s12), (t.c12, want.c12)] {
        assert!((a - b).abs() < 1e-15, "{a} vs {b}");
    }
    assert!(base.trig_at(0.7 + 1.01 * ANGLE_ADDITION_MAX, -2.1).is_none());
}

fn arm_plant(singular_tol: f64) -> ArmPlant {
    let cfg = Config::default_preset();
    let sys = avservo::resolve::resolve(&cfg).unwrap();
    ArmPlant { arm: sys.arm, singular_tol }
}

#[test]
fn the_arm_with_angle_addition_equals_its_libm_derivative() {
    let p = arm_plant(1e-3);
    let x0 = Vector4::new(0.4, 1.9, 0.8, -1.3);
    let base = p.base(&x0);
    let tau = Vector2::new(3.0, -1.0);
    for (dq1, dq2) in [(0.0, 0.0), (1e-4, -3e-4), (0.02, 0.03), (0.2, 0.0)] {
        let x = Vector4::new(x0[0] + dq1, x0[1] + dq2, 0.7, -1.2);
        let (mut a, mut b) = (Vector4::zeros(), Vector4::zeros());
        p.derivative_near(&base, 0.0, &x, &tau, &mut a);
        p.derivative(0.0, &x, &tau, &mut b);
        assert!((a - b).amax() <= 1e-13 * b.amax(), "{dq1} {dq2}: {a} vs {b}");
    }
}

#[test]
fn the_singular_configuration_and_an_interrupt_stop_as_with_the_adaptive_pair() {
    // |sin q2| = sin 0.5 = 0.479 < 0.6: the first step's end stops the run
    let x0 = Vector4::new(0.3, 0.5, 0.0, 0.0);
    let mut p = FixedStepped::<_, 4>::new(arm_plant(0.6), 1e-3, usize::MAX, 0.0, &x0);
    let e = p.advance(0.001, &Vector2::zeros(), &[], &mut 0, &mut |_, _, _, _| {}, &mut |_| true).unwrap_err();
    assert!(matches!(e.reason, Divergence::SingularJacobian { sin_q2 } if (sin_q2 - 0.5f64.sin()).abs() < 1e-4), "{:?}", e.reason);
    assert_eq!(e.t, 0.001);
    let mut a = avservo::plant::Integrated::new(arm_plant(0.6), avservo::integrate::Dopri5::new(1e-8, 1e-8, 1000), 0.0, &x0);
    let ea = a.advance(0.001, &Vector2::zeros(), &[], &mut 0, &mut |_, _, _, _| {}, &mut |_| true).unwrap_err();
    assert!(matches!(ea.reason, Divergence::SingularJacobian { .. }) && ea.t == e.t, "{ea:?}");
    let mut p = FixedStepped::<_, 4>::new(arm_plant(1e-3), 1e-3, usize::MAX, 0.0, &Vector4::new(0.3, 1.5, 0.0, 0.0));
    let mut calls = 0;
    let e = p.advance(0.01, &Vector2::zeros(), &[], &mut 0, &mut |_, _, _, _| {}, &mut |_| { calls += 1; calls < 4 }).unwrap_err();
    assert_eq!(e.reason, Divergence::Interrupted);
    assert!((e.t - 0.004).abs() < 1e-15, "{}", e.t);
    // the step budget
    let mut p = FixedStepped::<_, 4>::new(arm_plant(1e-3), 1e-3, 3, 0.0, &Vector4::new(0.3, 1.5, 0.0, 0.0));
    let e = p.advance(0.01, &Vector2::zeros(), &[], &mut 0, &mut |_, _, _, _| {}, &mut |_| true).unwrap_err();
    assert_eq!(e.reason, Divergence::MaxSteps { steps: 3 });
}

/// The bench's sampled loop (noise 0.3 px, quantization 0.1 px), 10 s.
fn sampled(rk4: f64) -> avservo::Trajectory {
    let mut cfg = Config::default_preset();
    cfg.sampling.mode = LoopMode::Sampled;
    cfg.vision.noise_std = 0.3;
    cfg.vision.quantization = 0.1;
    cfg.solver.duration = 10.0;
    cfg.sampling.plant_rk4_step = rk4;
    simulate::simulate(&cfg, &mut |_| true).unwrap()
}

#[test]
fn a_sampled_run_with_rk4_agrees_with_the_default_plant_integration() {
    // the accuracy asked of the plant integration (docs/choices.md): |y_c error| <= 1e-7 px, so
    // that the 0.1 px quantization of a frame flips with probability < 1e-6 per frame
    let (a, b) = (sampled(0.0), sampled(1e-3));
    assert_eq!(a.t.len(), b.t.len());
    assert_eq!(b.stats.n_rhs, 4 * b.stats.n_accepted);
    assert!(b.stats.n_rhs * 10 < a.stats.n_rhs * 6, "{} vs {} RHS", b.stats.n_rhs, a.stats.n_rhs);
    let ec = a.signals.iter().zip(&b.signals).map(|(x, y)| (x[10] - y[10]).abs().max((x[11] - y[11]).abs())).fold(0.0, f64::max);
    let q = a.states.iter().zip(&b.states).map(|(x, y)| (0..4).map(|i| (x[i] - y[i]).abs()).fold(0.0, f64::max)).fold(0.0, f64::max);
    assert!(ec < 1e-7, "max |e_c difference| {ec:e} px");
    assert!(q < 1e-9, "max |(q, qdot) difference| {q:e}");
    assert!(a.frames.iter().zip(&b.frames).all(|(x, y)| x.y_c_meas == y.y_c_meas), "a quantized frame differs");
    // the same run with Kutta's third-order method (3 stages) misses the bound: the comparison can fail
    let mut cfg = Config::default_preset();
    cfg.sampling.mode = LoopMode::Sampled;
    cfg.vision.noise_std = 0.3;
    cfg.vision.quantization = 0.1;
    cfg.solver.duration = 10.0;
    let sys = avservo::resolve::resolve(&cfg).unwrap();
    let k3 = FixedStepped::<_, 4, Kutta3, 3>::new(arm_plant(sys.singular_tol), 1e-3, usize::MAX, 0.0, &sys.arm_x0());
    let c = simulate::simulate_with_plant(&cfg, k3, &mut |_| true).unwrap();
    let ec_c = a.signals.iter().zip(&c.signals).map(|(x, y)| (x[10] - y[10]).abs().max((x[11] - y[11]).abs())).fold(0.0, f64::max);
    assert!(ec_c > 1e-6, "{ec_c:e}");
}

/// Kutta's third-order method (Hairer, Norsett and Wanner I, Table II.1.1).
struct Kutta3;
impl FixedTableau<3> for Kutta3 {
    const A: [[f64; 3]; 3] = [[0.0; 3], [0.5, 0.0, 0.0], [-1.0, 2.0, 0.0]];
    const B: [f64; 3] = [1.0 / 6.0, 2.0 / 3.0, 1.0 / 6.0];
    const C: [f64; 3] = [0.0, 0.5, 1.0];
}
