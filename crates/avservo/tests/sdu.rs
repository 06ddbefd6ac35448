//! SDU factorization and the SPR certificate of eq. (36).

use avservo::projection::camera_matrix;
use avservo::config::Config;
use avservo::sdu::{sdu, spr_certificate};
use avservo::AvError;
use nalgebra::Matrix2;
use rand::{rngs::StdRng, Rng, SeedableRng};

fn check(k: &Matrix2<f64>) {
    let f = sdu(k, 1e-12).expect("factorization exists");
    let (s, d, u) = (f.s, Matrix2::from_diagonal(&f.d), f.u);
    assert!((s * d * u - k).abs().max() <= 1e-12 * k.abs().max(), "K != S D U");
    assert!((s - s.transpose()).abs().max() == 0.0, "S not symmetric");
    assert!(s.symmetric_eigenvalues().min() > 0.0, "S not positive definite");
    assert_eq!((u[(0, 0)], u[(1, 0)], u[(1, 1)]), (1.0, 0.0, 1.0), "U not unit upper triangular");
    // sign pattern: sgn(d_1) = sgn(Delta_1), sgn(d_2) = sgn(Delta_2 / Delta_1)
    assert_eq!(f.sgn_d[0], k[(0, 0)].signum());
    assert_eq!(f.sgn_d[1], (k.determinant() / k[(0, 0)]).signum());
    let c = spr_certificate(&s, 10.0).unwrap();
    assert!(c.residual < 1e-9 * c.p.abs().max().max(1.0));
    assert!(c.p.symmetric_eigenvalues().min() > 0.0 && c.q.symmetric_eigenvalues().min() > 0.0);
}

#[test]
fn paper_camera_has_sign_pattern_plus_minus() {
    let k = camera_matrix(&Config::paper().camera);
    assert!((k[(0, 0)] - 497.4).abs() < 0.1 && (k[(0, 1)] - 774.7).abs() < 0.1);
    let f = sdu(&k, 1e-12).unwrap();
    assert_eq!((f.sgn_d[0], f.sgn_d[1]), (1.0, -1.0));
    check(&k);
}

#[test]
fn random_well_conditioned_matrices_factor() {
    let mut rng = StdRng::seed_from_u64(5);
    let mut n = 0;
    while n < 2000 {
        let k: Matrix2<f64> = Matrix2::from_fn(|_, _| rng.random_range(-1000.0..1000.0));
        let sv = k.singular_values();
        if sv.min() < 1e-2 * sv.max() || k[(0, 0)].abs() < 1e-2 * sv.max() {
            continue;
        }
        check(&k);
        n += 1;
    }
}

#[test]
fn matrices_without_factorization_are_refused() {
    for k in [Matrix2::<f64>::new(0.0, 1.0, 1.0, 0.0), Matrix2::new(1.0, 2.0, 2.0, 4.0), Matrix2::new(1e-20, 3.0, 2.0, 1.0f64)] {
        match sdu(&k, 1e-12) {
            Err(AvError::NoSdu { .. }) => {}
            other => panic!("expected NoSdu for {k}, got {other:?}"),
        }
    }
}

#[test]
fn spr_refuses_indefinite_s() {
    assert!(spr_certificate(&Matrix2::new(1.0, 0.0, 0.0, -1.0), 10.0).is_err());
}
