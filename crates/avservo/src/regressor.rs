//! Joint-space regressor of the Sec. 6 arm: Y(q, qdot, qdot_r, qddot_r) a = M qddot_r + C qdot_r + g.

use crate::arm::Trig;
use nalgebra::{Matrix2x5, Vector2};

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

#[deprecated(note = "renamed regressor_trig")]
pub fn regressor_t(t: &Trig, qdot: &Vector2<f64>, qdot_r: &Vector2<f64>, qddot_r: &Vector2<f64>) -> Matrix2x5<f64> {
    regressor_trig(t, qdot, qdot_r, qddot_r)
}
