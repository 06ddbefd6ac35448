//! The real-camera variant's blocks against their equations (docs/real-camera.md).

use avservo::adaptation::{a_rate, theta_rate};
use avservo::config::Config;
use avservo::delay_comp::{a_of_theta, k_p_hat, History, ROW};
use avservo::identification::{guess_k_p, theta_of, Identification};
use nalgebra::{Matrix2, Matrix2x5, Vector2, Vector3, Vector5};

fn paper_k_p() -> Matrix2<f64> {
    let cfg = Config::paper();
    avservo::camera::camera_matrix(&cfg.camera)
}

#[test]
fn k_p_hat_of_theta_star_is_k_p() {
    // (RC3)-(RC4): theta* of the SDU member maps back to K_p
    let k = paper_k_p();
    let (t1, t2, sgn) = theta_of(&k).unwrap();
    let kh = k_p_hat(&t1, &t2).unwrap();
    assert!((kh - k).abs().max() < 1e-9 * k.abs().max(), "{kh} vs {k}");
    assert!((a_of_theta(&t1, &t2) * k - Matrix2::identity()).abs().max() < 1e-12);
    assert_eq!(sgn, Vector2::new(1.0, -1.0));
}

#[test]
fn guess_with_the_true_roll_and_scale_is_k_p() {
    let c = Config::paper().camera;
    let g = guess_k_p(c.f * c.alpha_1 / c.z, c.phi);
    assert!((g - paper_k_p()).abs().max() < 1e-9);
}

#[test]
fn identification_recovers_k_p_from_exact_frames() {
    let cfg = Config::paper();
    let kin = avservo::arm::Arm::new(&cfg.arm);
    let k = paper_k_p();
    let y0 = Vector2::new(-229.9, 179.9);
    let q0 = Vector2::from(cfg.initial.q);
    let mut id = Identification::new(0.0, 0.5, 0.05, q0);
    let mut n = 0;
    let mut t = 0.0;
    while !id.done(t) {
        let (qd, _, _) = id.desired(t);
        id.add(&kin, &(k * kin.forward_kinematics(&qd) + y0), &qd);
        n += 1;
        t += 1.0 / 60.0;
    }
    assert_eq!(id.frames(), n);
    let kh = id.k_p().unwrap();
    // the kinematics is nonlinear but the map k -> y is exactly affine: exact up to rounding
    assert!((kh - k).abs().max() < 1e-6 * k.abs().max(), "{kh} vs {k}");
}

#[test]
fn identification_motion_starts_and_ends_at_rest() {
    let id = Identification::new(1.0, 0.5, 0.05, Vector2::new(0.1, 1.5));
    for t in [1.0, 1.5] {
        let (q, qd, _) = id.desired(t);
        assert!((q - Vector2::new(0.1, 1.5)).norm() < 1e-15 && qd.norm() < 1e-12, "{t}: {q} {qd}");
    }
    // qdot_d is the derivative of q_d (central difference)
    let (e, t) = (1e-6, 1.2);
    let (qa, _, _) = id.desired(t - e);
    let (qb, _, _) = id.desired(t + e);
    let (_, qd, _) = id.desired(t);
    assert!(((qb - qa) / (2.0 * e) - qd).norm() < 1e-7);
    let (_, qda, _) = id.desired(t - e);
    let (_, qdb, _) = id.desired(t + e);
    let (_, _, qdd) = id.desired(t);
    assert!(((qdb - qda) / (2.0 * e) - qdd).norm() < 1e-5);
}

#[test]
fn implicit_theta_step_is_the_sherman_morrison_solve() {
    // (RC9): (I + h G Psi Psi')^{-1} h G Psi s, against a direct 3x3 solve
    let g = Vector3::new(1e-6, 2e-6, 5e-7);
    let psi = Vector3::new(300.0, -800.0, 1.2);
    let (e, sgn, h) = (2.5, -1.0, 1e-3);
    let (rate, rho) = theta_rate(&g, sgn, e, &psi, 0.0, h, true);
    let gm = nalgebra::Matrix3::from_diagonal(&g);
    let m = nalgebra::Matrix3::identity() + h * gm * psi * psi.transpose();
    let direct = -(m.try_inverse().unwrap() * (gm * psi * (sgn * e)));
    assert!((rate - direct).norm() < 1e-12 * direct.norm());
    assert!((rho - h * psi.dot(&(gm * psi))).abs() < 1e-12 * rho);
    // Euler: the plain law (41)
    let (euler, _) = theta_rate(&g, sgn, e, &psi, 0.0, h, false);
    assert!((euler + (gm * psi) * (sgn * e)).norm() < 1e-15);
}

#[test]
fn implicit_a_step_is_the_woodbury_solve_and_stable_for_any_gain() {
    let y = Matrix2x5::new(30.0, -2.0, 5.0, 0.5, 0.3, 0.0, 8.0, 25.0, 0.0, 0.3);
    let g = Vector5::repeat(20.0);
    let sigma = Vector2::new(0.4, -0.7);
    let h = 1e-3;
    let (rate, rho) = a_rate(&g, &y, &sigma, 0.0, h, true);
    let gm = nalgebra::SMatrix::<f64, 5, 5>::from_diagonal(&g);
    let m = nalgebra::SMatrix::<f64, 5, 5>::identity() + h * gm * y.transpose() * y;
    let direct = -(m.try_inverse().unwrap() * (gm * y.transpose() * sigma));
    assert!((rate - direct).norm() < 1e-10 * direct.norm(), "{rate} vs {direct}");
    let lmax = (y * gm * y.transpose()).symmetric_eigenvalues().max();
    assert!((rho - h * lmax).abs() < 1e-9 * rho);
    // on the static error s = Y (a - a*), the implicit step contracts for any gain; Euler does not
    let a_err = Vector5::new(1.0, -0.5, 0.2, 0.0, 0.1);
    for gain in [1.0, 1e3, 1e6] {
        let g = Vector5::repeat(gain);
        let s = y * a_err;
        let (ri, _) = a_rate(&g, &y, &s, 0.0, h, true);
        let (re, rho) = a_rate(&g, &y, &s, 0.0, h, false);
        let after_i = y * (a_err + h * ri);
        let after_e = y * (a_err + h * re);
        assert!(after_i.norm() <= s.norm(), "implicit at {gain}");
        if rho > 2.5 {
            assert!(after_e.norm() > s.norm(), "euler at {gain} (rho {rho})");
        }
    }
}

#[test]
fn normalized_gain_divides_by_one_plus_mu_psi_squared() {
    let g = Vector2::new(1e-5, 1e-5);
    let psi = Vector2::new(100.0, 200.0);
    let (r0, _) = theta_rate(&g, 1.0, 1.0, &psi, 0.0, 1e-3, false);
    let (r1, _) = theta_rate(&g, 1.0, 1.0, &psi, 1e-4, 1e-3, false);
    let n = 1.0 + 1e-4 * psi.norm_squared();
    assert!((r0 / n - r1).norm() < 1e-18);
}

#[test]
fn history_interpolates_linearly_and_clamps() {
    let mut h = History::default();
    assert!(h.at(0.0).is_none());
    for k in 0..2000 {
        let mut row = [0.0; ROW];
        row[0] = k as f64;
        h.push(k as f64 * 1e-3, &row);
    }
    let r = h.at(1.2345).unwrap();
    assert!((r[0] - 1234.5).abs() < 1e-9);
    assert_eq!(h.at(5.0).unwrap()[0], 1999.0);
    // the oldest kept row: 2000 - HIST
    assert_eq!(h.at(0.0).unwrap()[0], (2000 - avservo::delay_comp::HIST) as f64);
}

#[test]
fn variant_fields_are_checked_by_name() {
    let mut c = Config::real_camera();
    c.start.theta0 = avservo::config::Theta0::Guess;
    c.start.guess_scale = None;
    assert!(c.validate().unwrap_err().to_string().contains("start.guess_scale"));
    let mut c = Config::real_camera();
    c.sampling.mode = avservo::config::LoopMode::Continuous;
    assert!(c.validate().unwrap_err().to_string().contains("compensation"));
    let mut c = Config::real_camera();
    c.adaptation.mu_a = -1.0;
    assert!(c.validate().unwrap_err().to_string().contains("adaptation.mu_a"));
    let mut c = Config::real_camera();
    c.compensation.latency = Some(5.0);
    assert!(c.validate().unwrap_err().to_string().contains("compensation.latency"));
    let mut c = Config::default_preset();
    c.sampling.mode = avservo::config::LoopMode::Sampled;
    assert!(!c.variant_on() && c.validate().is_ok());
}
