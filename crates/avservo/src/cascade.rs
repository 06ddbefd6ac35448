//! Cascade, eq. (14) and (16), in the joint-space form of Sec. 6.
//!
//! (14): (s + lambda) ydot_r = v + lambda ydot, i.e. yddot_r = v + lambda sigma (Cartesian sigma).
//! Sec. 6 replaces the Cartesian loop by a joint-space one: v = d/dt(J qdot_r) - lambda sigma.
//! State x_r = J(q) qdot_r (Cartesian, 2).
//!   Consistent reading: dx_r/dt = v + lambda J sigma  (Cartesian sigma = J sigma; recovers (15))
//!   Literal reading:    dx_r/dt = v + lambda sigma    (joint sigma, as printed)
//!   qdot_r = J^{-1} x_r,  sigma = qdot - qdot_r,  qddot_r = J^{-1}(dx_r/dt - Jdot qdot_r).

use crate::arm::solve2;
use crate::config::CascadeReading;
use nalgebra::{Matrix2, Vector2};

#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Cascade {
    pub lambda: f64,
    pub reading: CascadeReading,
}

#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CascadeOut {
    pub qdot_r: Vector2<f64>,
    pub qddot_r: Vector2<f64>,
    pub sigma: Vector2<f64>,
    pub dx_r: Vector2<f64>,
}

impl Cascade {
    #[inline]
    pub fn evaluate(
        &self,
        x_r: &Vector2<f64>,
        v: &Vector2<f64>,
        qdot: &Vector2<f64>,
        j: &Matrix2<f64>,
        j_dot: &Matrix2<f64>,
    ) -> CascadeOut {
        let qdot_r = solve2(j, x_r);
        let sigma = qdot - qdot_r;
        let dx_r = match self.reading {
            CascadeReading::Consistent => v + self.lambda * (j * sigma),
            CascadeReading::Literal => v + self.lambda * sigma,
        };
        let qddot_r = solve2(j, &(dx_r - j_dot * qdot_r));
        CascadeOut { qdot_r, qddot_r, sigma, dx_r }
    }
}
