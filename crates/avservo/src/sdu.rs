//! SDU factorization K_p = S D U (Costa et al. 2003) and the SPR condition (36).
//!
//! From the LDU factorization K_p = L D_1 U_1 (exists iff every leading principal minor is nonzero):
//!   S = L |D_1| L^T   (symmetric positive definite)
//!   D = sgn(D_1)      (d_k = sgn(Delta_k / Delta_{k-1}))
//!   U = D L^{-T} D U_1 (unit upper triangular)
//! so that S D U = L |D_1| D U_1 = L D_1 U_1 = K_p. The factorization is not unique; this is the
//! member with |D| = I.

use crate::error::AvError;
use nalgebra::{Matrix2, Vector2};

#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Sdu {
    pub s: Matrix2<f64>,
    pub d: Vector2<f64>,
    pub u: Matrix2<f64>,
    /// leading principal minors Delta_1, Delta_2
    pub minors: Vector2<f64>,
    /// sgn(d_i), eq. (41)
    pub sgn_d: Vector2<f64>,
}

/// Leading principal minors (Delta_1, Delta_2) of a 2x2 matrix.
pub fn leading_minors(k: &Matrix2<f64>) -> Vector2<f64> {
    Vector2::new(k[(0, 0)], k.determinant())
}

/// K = S D U. Refused (AvError::NoSdu) when a leading minor is below `rel_tol * ||K||^k`.
pub fn sdu(k: &Matrix2<f64>, rel_tol: f64) -> Result<Sdu, AvError> {
    if k.iter().any(|x| !x.is_finite()) {
        return Err(AvError::range("K", "non-finite entry", "finite"));
    }
    if !(rel_tol.is_finite() && rel_tol >= 0.0) {
        return Err(AvError::range("rel_tol", rel_tol, "finite and >= 0"));
    }
    let minors = leading_minors(k);
    let scale = k.norm().max(f64::MIN_POSITIVE);
    for i in 0..2 {
        if minors[i].abs() <= rel_tol * scale.powi(i as i32 + 1) {
            return Err(AvError::NoSdu { index: i + 1, value: minors[i] });
        }
    }
    // LDU: K = L D1 U1
    let d1 = Vector2::new(minors[0], minors[1] / minors[0]);
    let l = Matrix2::new(1.0, 0.0, k[(1, 0)] / k[(0, 0)], 1.0);
    let u1 = Matrix2::new(1.0, k[(0, 1)] / k[(0, 0)], 0.0, 1.0);
    let sgn_d = d1.map(|x| x.signum());
    let abs_d1 = Matrix2::from_diagonal(&d1.abs());
    let dm = Matrix2::from_diagonal(&sgn_d);
    let s = l * abs_d1 * l.transpose();
    let l_inv_t = Matrix2::new(1.0, -l[(1, 0)], 0.0, 1.0);
    let u = dm * l_inv_t * dm * u1;
    Ok(Sdu { s, d: sgn_d, u, minors, sgn_d })
}

/// Certificate of eq. (36) for the error system (35).
///
/// With C_m (sI - A_m)^{-1} B_m = G_m(s) I and C_m B_m = 0, the transfer of {A_m, B_m1 S, C_m} is
/// W(s) S = lambda_c^2/(s + lambda_c) S. Its minimal realization {A = -lambda_c I, B = lambda_c^2 I, C = I}
/// satisfies (36) with P = S^{-1}/lambda_c^2 and Q = lambda_c P, which are positive definite iff S is.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SprCertificate {
    pub p: Matrix2<f64>,
    pub q: Matrix2<f64>,
    /// residual max |A'P + PA + 2Q| + max |S B' P - C|
    pub residual: f64,
    /// min over omega of lambda_min(He(W(j omega) S)) omega^2-scaled limit: lambda_c^3 lambda_min(S)
    pub hf_margin: f64,
    /// lambda_min(S)
    pub s_min_eig: f64,
}

pub fn spr_certificate(s: &Matrix2<f64>, lambda_c: f64) -> Result<SprCertificate, AvError> {
    if s.iter().any(|x| !x.is_finite()) {
        return Err(AvError::range("S", "non-finite entry", "finite"));
    }
    if !(lambda_c.is_finite() && lambda_c > 0.0) {
        return Err(AvError::range("lambda_c", lambda_c, "finite and > 0"));
    }
    if (s - s.transpose()).norm() > 1e-12 * s.norm() {
        return Err(AvError::range("S", "non-symmetric matrix", "symmetric"));
    }
    let s_min_eig = s.symmetric_eigenvalues().min();
    if s_min_eig <= 0.0 {
        return Err(AvError::range("S", format!("lambda_min = {s_min_eig:.3e}"), "positive definite"));
    }
    let s_inv = s.try_inverse().ok_or(AvError::Singular { what: "S".into(), det: s.determinant() })?;
    let p = s_inv / (lambda_c * lambda_c);
    let q = lambda_c * p;
    let a = -lambda_c * Matrix2::identity();
    let b = lambda_c * lambda_c * Matrix2::identity();
    let r1 = (a.transpose() * p + p * a + 2.0 * q).abs().max();
    let r2 = (s * b.transpose() * p - Matrix2::identity()).abs().max();
    Ok(SprCertificate { p, q, residual: r1 + r2, hf_margin: lambda_c.powi(3) * s_min_eig, s_min_eig })
}

/// theta* matching K_p (pitfalls item 6): theta_2* = row 2 of K_p^{-1},
/// theta_1* = [K_p^{-1}[0] + u K_p^{-1}[1], -u]; u = U[0,1] gives the SDU member.
pub fn theta_star(k_p: &Matrix2<f64>, u: f64) -> Result<([f64; 3], [f64; 2]), AvError> {
    if k_p.iter().any(|x| !x.is_finite()) {
        return Err(AvError::range("K_p", "non-finite entry", "finite"));
    }
    if !u.is_finite() {
        return Err(AvError::range("u", u, "finite"));
    }
    let inv = k_p.try_inverse().ok_or_else(|| AvError::Singular { what: "K_p".into(), det: k_p.determinant() })?;
    let t1 = [inv[(0, 0)] + u * inv[(1, 0)], inv[(0, 1)] + u * inv[(1, 1)], -u];
    let t2 = [inv[(1, 0)], inv[(1, 1)]];
    Ok((t1, t2))
}
