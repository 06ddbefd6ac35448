//! Joint-space regressor of the Sec. 6 arm: Y(q, qdot, qdot_r, qddot_r) a = M qddot_r + C qdot_r + g.

use crate::arm::Trig;
use nalgebra::{Matrix2, Matrix2x5, Matrix5x2, SMatrix, Vector2, Vector5};

#[inline]
pub fn regressor(q: &Vector2<f64>, qdot: &Vector2<f64>, qdot_r: &Vector2<f64>, qddot_r: &Vector2<f64>) -> Matrix2x5<f64> {
    regressor_trig(&Trig::new(q), qdot, qdot_r, qddot_r)
}

/// The regressor with the sines and cosines of q given.
#[inline]
pub fn regressor_trig(t: &Trig, qdot: &Vector2<f64>, qdot_r: &Vector2<f64>, qddot_r: &Vector2<f64>) -> Matrix2x5<f64> {
    let (s2, c2, s1, s12) = (t.s2, t.c2, t.s1, t.s12);
    let (w1, w2) = (qdot[0], qdot[1]);
    let (r1, r2) = (qdot_r[0], qdot_r[1]);
    let (rr1, rr2) = (qddot_r[0], qddot_r[1]);
    Matrix2x5::new(
        rr1, c2 * (2.0 * rr1 + rr2) - s2 * (w2 * r1 + (w1 + w2) * r2), rr2, s1, s12,
        0.0, c2 * rr1 + s2 * w1 * r1, rr1 + rr2, 0.0, s12,
    )
}

/// Partials of a regressor product with respect to q, qdot, qdot_r, qddot_r (one matrix each,
/// column k: the derivative with respect to entry k).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RegressorPartials<const R: usize> {
    pub q: SMatrix<f64, R, 2>,
    pub qdot: SMatrix<f64, R, 2>,
    pub qdot_r: SMatrix<f64, R, 2>,
    pub qddot_r: SMatrix<f64, R, 2>,
}

/// Partials of Y a = M(q) qddot_r + C(q, qdot) qdot_r + g(q) (the arm's terms with parameters a),
/// differentiated entry by entry from `regressor_trig` (its derivative with respect to a is Y).
#[inline]
pub fn regressor_a_partials(t: &Trig, qdot: &Vector2<f64>, qdot_r: &Vector2<f64>, qddot_r: &Vector2<f64>, a: &Vector5<f64>) -> RegressorPartials<2> {
    let (s2, c2, c1, c12) = (t.s2, t.c2, t.c1, t.c12);
    let (w1, w2) = (qdot[0], qdot[1]);
    let (r1, r2) = (qdot_r[0], qdot_r[1]);
    let (rr1, rr2) = (qddot_r[0], qddot_r[1]);
    let (a1, a2, a3, a4, a5) = (a[0], a[1], a[2], a[3], a[4]);
    RegressorPartials {
        q: Matrix2::new(
            a4 * c1 + a5 * c12, a2 * (-s2 * (2.0 * rr1 + rr2) - c2 * (w2 * r1 + (w1 + w2) * r2)) + a5 * c12,
            a5 * c12, a2 * (-s2 * rr1 + c2 * w1 * r1) + a5 * c12,
        ),
        qdot: Matrix2::new(-a2 * s2 * r2, -a2 * s2 * (r1 + r2), a2 * s2 * r1, 0.0),
        qdot_r: Matrix2::new(-a2 * s2 * w2, -a2 * s2 * (w1 + w2), a2 * s2 * w1, 0.0),
        qddot_r: Matrix2::new(a1 + 2.0 * a2 * c2, a2 * c2 + a3, a2 * c2 + a3, a3),
    }
}

/// Partials of Y^T s (5) for a fixed s (its derivative with respect to s is Y^T).
#[inline]
pub fn regressor_t_partials(t: &Trig, qdot: &Vector2<f64>, qdot_r: &Vector2<f64>, qddot_r: &Vector2<f64>, s: &Vector2<f64>) -> RegressorPartials<5> {
    let (s2, c2, c1, c12) = (t.s2, t.c2, t.c1, t.c12);
    let (w1, w2) = (qdot[0], qdot[1]);
    let (r1, r2) = (qdot_r[0], qdot_r[1]);
    let (rr1, rr2) = (qddot_r[0], qddot_r[1]);
    let (s0, s1) = (s[0], s[1]);
    let mut p = RegressorPartials { q: Matrix5x2::zeros(), qdot: Matrix5x2::zeros(), qdot_r: Matrix5x2::zeros(), qddot_r: Matrix5x2::zeros() };
    // (Y^T s)_2 = s0 [c2 (2 rr1 + rr2) - s2 (w2 r1 + (w1 + w2) r2)] + s1 [c2 rr1 + s2 w1 r1]
    p.q[(1, 1)] = s0 * (-s2 * (2.0 * rr1 + rr2) - c2 * (w2 * r1 + (w1 + w2) * r2)) + s1 * (-s2 * rr1 + c2 * w1 * r1);
    p.qdot[(1, 0)] = -s0 * s2 * r2 + s1 * s2 * r1;
    p.qdot[(1, 1)] = -s0 * s2 * (r1 + r2);
    p.qdot_r[(1, 0)] = -s0 * s2 * w2 + s1 * s2 * w1;
    p.qdot_r[(1, 1)] = -s0 * s2 * (w1 + w2);
    p.qddot_r[(1, 0)] = 2.0 * c2 * s0 + c2 * s1;
    p.qddot_r[(1, 1)] = c2 * s0;
    // (Y^T s)_1 = s0 rr1, (Y^T s)_3 = s0 rr2 + s1 (rr1 + rr2)
    p.qddot_r[(0, 0)] = s0;
    p.qddot_r[(2, 0)] = s1;
    p.qddot_r[(2, 1)] = s0 + s1;
    // (Y^T s)_4 = s0 sin q1, (Y^T s)_5 = (s0 + s1) sin(q1 + q2)
    p.q[(3, 0)] = s0 * c1;
    p.q[(4, 0)] = (s0 + s1) * c12;
    p.q[(4, 1)] = (s0 + s1) * c12;
    p
}

#[deprecated(note = "renamed regressor_trig")]
pub fn regressor_t(t: &Trig, qdot: &Vector2<f64>, qdot_r: &Vector2<f64>, qddot_r: &Vector2<f64>) -> Matrix2x5<f64> {
    regressor_trig(t, qdot, qdot_r, qddot_r)
}
