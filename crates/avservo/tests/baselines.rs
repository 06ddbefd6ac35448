//! Properties from the theory of the baselines and of the robust modifications
//! (docs/baselines.md): the Lyapunov-like function of the adaptive Jacobian law does not rise
//! (its rise vanishes with the period), projection keeps the parameters in their box, the dead
//! zone stops adaptation inside it. The Broyden secant condition is tested in its own file.

use avservo::controller_kind::AnyController;
use avservo::config::{Config, ControllerKind, LoopMode, ReferenceConfig};
use avservo::simulate::{hybrid_loop, simulate};
use avservo::ClosedLoop;
use nalgebra::{Matrix2, Vector2};

fn sampled(kind: ControllerKind, duration: f64) -> Config {
    let mut c = Config::default_preset();
    c.solver.duration = duration;
    c.solver.rtol = 1e-10;
    c.solver.atol = 1e-10;
    c.sampling.mode = LoopMode::Sampled;
    c.controller.kind = kind;
    c
}

/// V of docs/baselines.md Sec. 4 at the ticks of a noise-free run with controller and camera at
/// `rate`: 0.5 s^T M s + 0.5 dy^T (K_p + alpha K_v) dy + 0.5 a~^T L_d^-1 a~ + 0.5 |K_p_hat - K_p|^2 / L_k.
fn adaptive_jacobian_v(rate: f64) -> Vec<f64> {
    let mut cfg = sampled(ControllerKind::AdaptiveJacobian, 2.0);
    cfg.sampling.controller_rate = rate;
    cfg.vision.rate = rate;
    cfg.adaptive_jacobian.velocity_cutoff = 0.0;
    cfg.calibration.scale_error = 0.01;
    cfg.calibration.phi_error = 0.005;
    // start 30 px off the desired point: y_c0 of the default start, shifted
    let y_c0 = ClosedLoop::new(&cfg).unwrap().camera.y_c0 + Vector2::new(30.0, -20.0);
    cfg.camera.y_c0 = Some([y_c0[0], y_c0[1]]);
    let cl = ClosedLoop::new(&cfg).unwrap();
    let aj = &cfg.adaptive_jacobian;
    let (k_p, k_v, alpha) = (Vector2::from(aj.k_p), Vector2::from(aj.k_v), aj.alpha);
    let w = k_p + alpha * k_v;
    let mut lp = hybrid_loop(&cfg, &avservo::resolve::resolve(&cfg).unwrap());
    let n_ticks = (cfg.solver.duration * rate).round() as usize;
    // rows every 5 ms at any rate (a true rise then shows equally at both rates), after the
    // tick there (its law values match its q, qdot)
    let every = (rate * 5e-3).round() as usize;
    let grid: Vec<f64> = (0..=n_ticks / every).map(|k| (every * k) as f64 / rate).collect();
    let mut v = Vec::with_capacity(grid.len());
    let (arm, cam) = (cl.arm, cl.camera);
    lp.run((cfg.solver.duration * 1e9).round() as u64, &grid, &mut |row| {
        let AnyController::AdaptiveJacobian(b) = &row.ctrl.ctrl else { panic!("not adaptive_jacobian") };
        let law = &b.law;
        if !law.s[0].is_finite() {
            return;
        }
        let dy = cam.project(&arm.forward_kinematics(&row.q)) - b.y_cd_at_last();
        let m = arm.inertia(&row.q);
        let a_t = law.a_hat - arm.a;
        let k_t: Matrix2<f64> = law.k_p_hat - cam.k_p;
        v.push(0.5 * law.s.dot(&(m * law.s)) + 0.5 * dy.dot(&w.component_mul(&dy)) + 0.5 * a_t.component_div(&law.l_d).dot(&a_t) + 0.5 * k_t.norm_squared() / law.l_k);
    }, &mut |_| true)
    .unwrap();
    v
}

/// Largest rise between successive samples, relative to V(0).
fn worst_rise(v: &[f64]) -> f64 {
    v.windows(2).map(|w| w[1] - w[0]).fold(f64::NEG_INFINITY, f64::max) / v[0]
}

#[test]
fn adaptive_jacobian_lyapunov_function_does_not_rise() {
    let coarse = adaptive_jacobian_v(2_000.0);
    let fine = adaptive_jacobian_v(20_000.0);
    assert_eq!(coarse.len(), fine.len());
    let (rc, rf) = (worst_rise(&coarse), worst_rise(&fine));
    let fell = 1.0 - fine.last().unwrap() / fine[0];
    eprintln!("worst rise / V(0): {rc:.3e} at 2 kHz, {rf:.3e} at 20 kHz; V falls by {fell:.3e} V(0) over 2 s");
    assert!(fell > 1e-3, "V hardly moves: it falls by {fell:e} V(0)");
    // a rise, if any, is discretization error: small against the dissipation, shrinking with the period
    assert!(rf < 1e-3 * fell, "V rises by {rf:e} V(0) at 20 kHz against a fall of {fell:e} V(0)");
    assert!(rf <= 0.0 || rf < 0.2 * rc.max(0.0), "rise does not shrink with the period: {rc:e} -> {rf:e}");
}

#[test]
fn projection_keeps_the_parameters_in_the_box() {
    let mut cfg = sampled(ControllerKind::Paper, 5.0);
    cfg.vision.noise_std = 1.0;
    cfg.control.gamma_1 = 3e-5;
    cfg.control.gamma_2 = 3e-5;
    let i = &cfg.initial;
    let th0 = [i.theta_1[0], i.theta_1[1], i.theta_1[2], i.theta_2[0], i.theta_2[1]];
    // a box of +-20 % around theta(0) (+-2e-4 where theta(0) = 0): it binds within 5 s
    let lo: [f64; 5] = std::array::from_fn(|k| if th0[k] == 0.0 { -2e-4 } else { th0[k] - 0.2 * th0[k].abs() });
    let hi: [f64; 5] = std::array::from_fn(|k| if th0[k] == 0.0 { 2e-4 } else { th0[k] + 0.2 * th0[k].abs() });
    cfg.robust.theta_min = Some(lo);
    cfg.robust.theta_max = Some(hi);
    let a0 = ClosedLoop::new(&cfg).unwrap().a_hat0(&cfg);
    cfg.robust.a_min = Some(std::array::from_fn(|k| a0[k] * 0.99));
    cfg.robust.a_max = Some(std::array::from_fn(|k| a0[k] * 1.01));
    let tr = simulate(&cfg, &mut |_| true).unwrap();
    let (mut at_theta, mut at_a) = (0, 0);
    for row in &tr.signals {
        // SIGNAL_LAYOUT: theta_1 at 20..23, theta_2 at 23..25, a_hat at 25..30
        for k in 0..5 {
            let th = row[20 + k];
            assert!(th >= lo[k] && th <= hi[k], "theta[{k}] = {th} outside [{}, {}]", lo[k], hi[k]);
            at_theta += (th == lo[k] || th == hi[k]) as usize;
            let a = row[25 + k];
            let (al, ah) = (a0[k] * 0.99, a0[k] * 1.01);
            assert!(a >= al && a <= ah, "a_hat[{k}] = {a} outside [{al}, {ah}]");
            at_a += (a == al || a == ah) as usize;
        }
    }
    assert!(at_theta > 0 && at_a > 0, "the boxes never bound (theta {at_theta}, a_hat {at_a} samples at a bound)");
}

#[test]
fn dead_zone_stops_adaptation_inside_it() {
    // camera at the controller rate, rows at every tick: theta_i is unchanged over an interval
    // that starts with |e_ci| <= d
    let mut cfg = sampled(ControllerKind::Paper, 3.0);
    cfg.vision.rate = 1000.0;
    cfg.vision.noise_std = 0.2;
    cfg.solver.output_dt = 1e-3;
    cfg.robust.dead_zone_e = 1.0;
    let tr = simulate(&cfg, &mut |_| true).map_err(|e| e.to_string()).unwrap();
    let (mut inside, mut moved_outside) = (0, 0);
    for w in tr.signals.windows(2) {
        for (i, (th, n)) in [(20usize, 3usize), (23, 2)].into_iter().enumerate() {
            // measured error at the tick: y_c_meas - y_cd (SIGNAL_LAYOUT: y_cd 8..10, y_c_meas 35..37)
            let e = w[0][35 + i] - w[0][8 + i];
            let same = (0..n).all(|k| w[1][th + k] == w[0][th + k]);
            if e.abs() <= cfg.robust.dead_zone_e {
                inside += 1;
                assert!(same, "theta_{} moved inside the dead zone (|e| = {})", i + 1, e.abs());
            } else if !same {
                moved_outside += 1;
            }
        }
    }
    assert!(inside > 100 && moved_outside > 100, "the test saw {inside} intervals inside and {moved_outside} moving outside");
    // a dead zone wider than every error: nothing adapts at all
    cfg.robust.dead_zone_e = 1e9;
    cfg.robust.dead_zone_sigma = 1e9;
    let tr = simulate(&cfg, &mut |_| true).unwrap();
    let first = tr.signals[1];
    for row in &tr.signals[1..] {
        assert_eq!(&row[20..30], &first[20..30]);
    }
}

#[test]
fn every_controller_tracks_the_paper_reference_noise_free() {
    for kind in [ControllerKind::Kelly, ControllerKind::Ibvs, ControllerKind::Broyden, ControllerKind::AdaptiveJacobian] {
        let cfg = sampled(kind, 10.0);
        assert!(matches!(cfg.reference, ReferenceConfig::Paper { .. }));
        let tr = simulate(&cfg, &mut |_| true).unwrap();
        let n = tr.t.len();
        let rms = (tr.signals[n / 2..].iter().map(|r| r[10] * r[10] + r[11] * r[11]).sum::<f64>() / (n - n / 2) as f64).sqrt();
        eprintln!("{kind:?}: rms |e_c| over 5-10 s = {rms:.3} px");
        assert!(rms < 5.0, "{kind:?} does not track: rms |e_c| = {rms} px");
        assert!(tr.events.is_empty(), "{kind:?}: {:?}", tr.events);
    }
}
