//! Fixed camera, eq. (1)-(2): y_c = K_p y + y_c0.

use crate::config::CameraConfig;
use nalgebra::{Matrix2, Vector2};

#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Camera {
    pub k_p: Matrix2<f64>,
    pub y_c0: Vector2<f64>,
}

/// K_p = f/Z diag(-alpha_1, alpha_2) R(phi), eq. (2).
pub fn camera_matrix(c: &CameraConfig) -> Matrix2<f64> {
    let (s, co) = c.phi.sin_cos();
    let scale = Matrix2::new(-c.alpha_1, 0.0, 0.0, c.alpha_2);
    let rot = Matrix2::new(co, s, -s, co);
    (c.f / c.z) * scale * rot
}

impl Camera {
    pub fn new(k_p: Matrix2<f64>, y_c0: Vector2<f64>) -> Self {
        Camera { k_p, y_c0 }
    }

    /// y_c = K_p y + y_c0, eq. (1).
    #[inline]
    pub fn project(&self, y: &Vector2<f64>) -> Vector2<f64> {
        self.k_p * y + self.y_c0
    }
}
