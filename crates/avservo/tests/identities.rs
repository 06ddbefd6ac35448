//! Identities from the theory: regressor, skew symmetry, Lyapunov decrease, exact matching.

use avservo::arm::Arm;
use avservo::config::{Config, FilterInit};
use avservo::regressor::regressor;
use avservo::sdu::theta_star;
use avservo::{simulate, SIGNAL_LAYOUT};
use nalgebra::{Matrix2, Vector2};
use rand::{rngs::StdRng, Rng, SeedableRng};

fn column(name: &str) -> (usize, usize) {
    let mut k = 0;
    for (n, w) in SIGNAL_LAYOUT {
        if n == name {
            return (k, w);
        }
        k += w;
    }
    panic!("no signal {name}");
}

fn rand2(rng: &mut StdRng, s: f64) -> Vector2<f64> {
    Vector2::new(rng.random_range(-s..s), rng.random_range(-s..s))
}

#[test]
fn regressor_matches_dynamics_at_random_states() {
    let arm = Arm::new(&Config::paper().arm);
    let mut rng = StdRng::seed_from_u64(7);
    for _ in 0..1000 {
        let (q, qd, qdr, qddr) = (rand2(&mut rng, 3.0), rand2(&mut rng, 5.0), rand2(&mut rng, 5.0), rand2(&mut rng, 50.0));
        let lhs = regressor(&q, &qd, &qdr, &qddr) * arm.a;
        let rhs = arm.inertia(&q) * qddr + arm.coriolis(&q, &qd) * qdr + arm.gravity(&q);
        assert!((lhs - rhs).norm() <= 1e-12 * (1.0 + rhs.norm()), "Y a != M qddot_r + C qdot_r + g at q = {q:?}");
    }
}

#[test]
fn mdot_minus_2c_is_skew_symmetric() {
    let arm = Arm::new(&Config::paper().arm);
    let mut rng = StdRng::seed_from_u64(11);
    let mut largest: f64 = 0.0;
    for _ in 0..1000 {
        let (q, qd) = (rand2(&mut rng, 3.0), rand2(&mut rng, 5.0));
        let h = 1e-6;
        let m_dot: Matrix2<f64> = (arm.inertia(&(q + h * qd)) - arm.inertia(&(q - h * qd))) / (2.0 * h);
        let n = m_dot - 2.0 * arm.coriolis(&q, &qd);
        let sym = n + n.transpose();
        assert!(sym.abs().max() < 1e-7 * (1.0 + m_dot.abs().max()), "Mdot - 2C not skew: {n}");
        largest = largest.max(n.abs().max());
    }
    assert!(largest > 1e-2, "N = Mdot - 2C should not vanish identically");
}

#[test]
fn jacobian_and_its_derivative_match_finite_differences() {
    let arm = Arm::new(&Config::paper().arm);
    let mut rng = StdRng::seed_from_u64(3);
    for _ in 0..200 {
        let (q, qd) = (rand2(&mut rng, 3.0), rand2(&mut rng, 5.0));
        let h = 1e-6;
        for i in 0..2 {
            let mut e = Vector2::zeros();
            e[i] = h;
            let col = (arm.forward_kinematics(&(q + e)) - arm.forward_kinematics(&(q - e))) / (2.0 * h);
            assert!((col - arm.jacobian(&q).column(i)).norm() < 1e-8);
        }
        let jd = (arm.jacobian(&(q + h * qd)) - arm.jacobian(&(q - h * qd))) / (2.0 * h);
        assert!((jd - arm.jacobian_dot(&q, &qd)).abs().max() < 1e-7 * (1.0 + jd.abs().max()));
    }
}

/// V_r of (11) never rises between output samples (beyond integration error) and falls overall.
fn assert_v_r_non_increasing(tr: &avservo::Trajectory) {
    let (k, _) = column("V_r");
    let v: Vec<f64> = tr.signals.iter().map(|r| r[k]).collect();
    let v0 = v[0];
    assert!(v0 > 0.0);
    let worst = v.windows(2).map(|w| w[1] - w[0]).fold(f64::NEG_INFINITY, f64::max);
    assert!(worst <= 1e-9 * v0, "V_r increased by {worst:.3e} (V_r(0) = {v0:.3e})");
    assert!(v[v.len() - 1] < v0, "V_r must decrease overall");
}

/// A 10 s run of the default preset at tight tolerances.
fn tight_10s() -> Config {
    let mut cfg = Config::default_preset();
    cfg.solver.duration = 10.0;
    cfg.solver.rtol = 1e-10;
    cfg.solver.atol = 1e-10;
    cfg
}

#[test]
fn lyapunov_v_r_does_not_increase_along_paper_run() {
    let tr = simulate(&tight_10s(), &mut |_| true).expect("run completes");
    assert_v_r_non_increasing(&tr);
}

#[test]
fn exact_parameters_keep_e_c_at_zero() {
    let mut cfg = Config::default_preset();
    cfg.solver.duration = 10.0;
    cfg.solver.rtol = 1e-11;
    cfg.solver.atol = 1e-11;
    cfg.initial.filters = FilterInit::SteadyState;
    cfg.initial.a_hat_ratio = 1.0;
    let k_p = avservo::projection::camera_matrix(&cfg.camera);
    let u = avservo::sdu::sdu(&k_p, 1e-12).unwrap().u[(0, 1)];
    let (t1, t2) = theta_star(&k_p, u).unwrap();
    cfg.initial.theta_1 = t1;
    cfg.initial.theta_2 = t2;
    let tr = simulate(&cfg, &mut |_| true).expect("run completes");
    let (k, _) = column("e_c");
    let worst = tr.signals.iter().map(|r| r[k].abs().max(r[k + 1].abs())).fold(0.0, f64::max);
    assert!(worst < 1e-8, "max |e_c| = {worst:.3e} px with theta = theta*, a_hat = a");
    // and the same loop with a wrong theta does not track: the test can fail
    cfg.initial.theta_2 = [t2[0] * 1.1, t2[1]];
    let tr = simulate(&cfg, &mut |_| true).expect("run completes");
    let worst = tr.signals.iter().map(|r| r[k].abs().max(r[k + 1].abs())).fold(0.0, f64::max);
    assert!(worst > 1e-3);
}

/// The Cartesian model of (3): Mbar = J^-T M J^-1, Cbar = J^-T (C - M J^-1 Jdot) J^-1, gbar = J^-T g.
/// Mbar yddot_r + Cbar ydot_r + gbar = J^-T Y(q, qdot, J^-1 ydot_r, J^-1 (yddot_r - Jdot J^-1 ydot_r)) a,
/// the reduction the Cartesian Slotine-Li option rests on.
#[test]
fn cartesian_regressor_is_the_joint_one_mapped_by_the_jacobian() {
    let arm = Arm::new(&Config::paper().arm);
    let mut rng = StdRng::seed_from_u64(13);
    for _ in 0..1000 {
        let q = Vector2::new(rng.random_range(-3.0..3.0), rng.random_range(0.3..2.8));
        let (qd, ydr, yddr) = (rand2(&mut rng, 5.0), rand2(&mut rng, 2.0), rand2(&mut rng, 20.0));
        let (j, jd) = (arm.jacobian(&q), arm.jacobian_dot(&q, &qd));
        let ji = j.try_inverse().unwrap();
        let (m, c) = (arm.inertia(&q), arm.coriolis(&q, &qd));
        let m_bar = ji.transpose() * m * ji;
        let c_bar = ji.transpose() * (c - m * ji * jd) * ji;
        let g_bar = ji.transpose() * arm.gravity(&q);
        let lhs = m_bar * yddr + c_bar * ydr + g_bar;
        let qdr = ji * ydr;
        let qddr = ji * (yddr - jd * qdr);
        let rhs = ji.transpose() * (regressor(&q, &qd, &qdr, &qddr) * arm.a);
        assert!((lhs - rhs).norm() <= 1e-9 * (1.0 + lhs.norm()), "Cartesian model mismatch at q = {q:?}");
    }
}

#[test]
fn cartesian_slotine_li_keeps_v_r_non_increasing_and_tracks() {
    let mut cfg = tight_10s();
    cfg.control.motion = avservo::config::MotionSpace::Cartesian;
    cfg.control.k_d = [2000.0, 2000.0]; // N s/m on sigma_c
    let tr = simulate(&cfg, &mut |_| true).expect("run completes");
    assert_v_r_non_increasing(&tr);
    let (ke, _) = column("e_c");
    let last = tr.signals.last().unwrap();
    assert!((last[ke].powi(2) + last[ke + 1].powi(2)).sqrt() < 10.0, "Cartesian run does not track");
    // and the damping really differs from the joint law
    let mut joint = cfg.clone();
    joint.control.motion = avservo::config::MotionSpace::Joint;
    let tj = simulate(&joint, &mut |_| true).unwrap();
    let (kt, _) = column("tau");
    assert!((tj.signals[50][kt] - tr.signals[50][kt]).abs() > 1e-6);
}
