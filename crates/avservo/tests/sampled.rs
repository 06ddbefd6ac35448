//! The sampled loop: convergence to the continuous loop as both periods go to 0, determinism
//! for a fixed seed, and the exact zero-order-hold discretization of the reference model.

use avservo::config::{Config, LoopMode};
use avservo::paper_sampled::reference_model_zoh;
use avservo::simulate::{simulate, Trajectory};
use nalgebra::Vector2;

fn e_c(tr: &Trajectory) -> Vec<[f64; 2]> {
    tr.signals.iter().map(|r| [r[10], r[11]]).collect()
}

fn sampled(rate: f64, duration: f64) -> Config {
    let mut c = Config::default_preset();
    c.solver.duration = duration;
    c.solver.rtol = 1e-10;
    c.solver.atol = 1e-10;
    c.sampling.mode = LoopMode::Sampled;
    c.sampling.controller_rate = rate;
    c.vision.rate = rate;
    c
}

fn max_diff(a: &[[f64; 2]], b: &[[f64; 2]]) -> f64 {
    a.iter().zip(b).map(|(x, y)| (x[0] - y[0]).abs().max((x[1] - y[1]).abs())).fold(0.0, f64::max)
}

#[test]
fn sampled_loop_converges_to_the_continuous_loop_at_first_order() {
    let mut cont = Config::default_preset();
    cont.solver.duration = 5.0;
    cont.solver.rtol = 1e-10;
    cont.solver.atol = 1e-10;
    let reference = e_c(&simulate(&cont, &mut |_| true).unwrap());
    let rates = [250.0, 500.0, 1000.0, 2000.0];
    let errs: Vec<f64> = rates.iter().map(|&r| max_diff(&e_c(&simulate(&sampled(r, 5.0), &mut |_| true).unwrap()), &reference)).collect();
    let orders: Vec<f64> = errs.windows(2).map(|w| (w[0] / w[1]).log2()).collect();
    eprintln!("max |e_c - e_c,cont| per rate {rates:?}: {errs:?}; observed orders {orders:?}");
    for w in errs.windows(2) {
        assert!(w[1] < w[0], "error does not decrease with the period: {errs:?}");
    }
    for p in &orders {
        assert!((0.8..1.3).contains(p), "observed order {p} is not 1 (errors {errs:?})");
    }
}

#[test]
fn a_run_is_bit_identical_for_a_seed_and_differs_for_another() {
    // a run that may stop early: its partial result is compared too
    let run = |c: &Config| match simulate(c, &mut |_| true) {
        Ok(tr) => tr,
        Err(avservo::SimError::Diverged { partial, .. }) => *partial,
        Err(e) => panic!("{e}"),
    };
    let mut c = sampled(1000.0, 2.0);
    c.vision.rate = 250.0;
    c.vision.noise_std = 0.5;
    c.vision.quantization = 0.1;
    c.vision.drop_rate = 0.1;
    c.vision.drop_model = avservo::config::DropModel::Gilbert;
    c.vision.burst_length = 3.0;
    c.vision.outlier_rate = 0.01;
    c.encoder.counts_per_rev = 4096;
    c.encoder.velocity = avservo::config::VelocitySource::Difference;
    c.encoder.velocity_cutoff = 50.0;
    let a = run(&c);
    let b = run(&c);
    assert!(a.t.len() > 10 && a.frames.iter().any(|f| f.dropped) && a.frames.iter().any(|f| f.outlier[0] != 0.0));
    assert_eq!(a.signals.iter().flatten().map(|v| v.to_bits()).collect::<Vec<_>>(), b.signals.iter().flatten().map(|v| v.to_bits()).collect::<Vec<_>>());
    assert_eq!(a.frames, b.frames);
    assert_eq!(a.events, b.events);
    c.sampling.seed = 1;
    let d = run(&c);
    assert_ne!(a.frames, d.frames);
}

#[test]
fn reference_model_zoh_matches_the_matrix_exponential_series() {
    // e^{A h} [z; zd] for A = [[0, 1], [-l^2, -2 l]], by a 60-term Taylor series
    let (l, h) = (10.0, 0.003);
    let (y, yd, r) = (Vector2::new(3.0, -1.0), Vector2::new(0.5, 2.0), Vector2::new(1.0, 1.0));
    let (yp, ydp) = reference_model_zoh(l, h, &y, &yd, &r);
    let a = nalgebra::Matrix2::new(0.0, 1.0, -l * l, -2.0 * l) * h;
    let mut term = nalgebra::Matrix2::identity();
    let mut e = nalgebra::Matrix2::identity();
    for k in 1..60 {
        term = term * a / k as f64;
        e += term;
    }
    for i in 0..2 {
        let z = e * Vector2::new(y[i] - r[i], yd[i]);
        assert!((yp[i] - r[i] - z[0]).abs() < 1e-13, "{} vs {}", yp[i] - r[i], z[0]);
        assert!((ydp[i] - z[1]).abs() < 1e-12);
    }
}
