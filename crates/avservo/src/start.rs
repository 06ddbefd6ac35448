//! The reference blended in from the first frame (docs/real-camera.md, Sec. 4):
//!   beta(s) = 0 (s <= 0), 1 (s >= 1), s^3 (10 - 15 s + 6 s^2) otherwise                (RC10)
//!   r_b(t) = r_0 + beta((t - t_s) / T_b) (r(t) - r_0),  r_0 = the first frame's y_c      (RC11)
//! T_b = start.reference_blend, t_s the controller's start; T_b = 0: r_b = r.

use nalgebra::Vector2;

#[inline]
pub fn beta(s: f64) -> f64 {
    if s <= 0.0 {
        0.0
    } else if s >= 1.0 {
        1.0
    } else {
        s * s * s * (10.0 - 15.0 * s + 6.0 * s * s)
    }
}

/// r_b(t) of (RC11).
#[inline]
pub fn blend(r: &Vector2<f64>, r0: &Vector2<f64>, t: f64, t_s: f64, t_b: f64) -> Vector2<f64> {
    if t_b <= 0.0 {
        return *r;
    }
    let b = beta((t - t_s) / t_b);
    if b == 1.0 { *r } else { r0 + b * (r - r0) }
}
