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

    /// Partials of the outputs `out` of [`Cascade::evaluate`] with respect to its inputs x_r, v,
    /// qdot and q (through J and Jdot: `dj_dq` = dJ/dq_k, `dj_dot_dq` = d(Jdot)/dq_k; d(Jdot)/dqdot_k
    /// = dJ/dq_k), by the chain rule through the three lines of `evaluate`:
    ///   qdot_r = J^{-1} x_r:  d/dq_k = -J^{-1} (dJ/dq_k qdot_r)
    ///   dx_r = v + lambda J sigma (Consistent), v + lambda sigma (Literal)
    ///   qddot_r = J^{-1} b, b = dx_r - Jdot qdot_r:  d/dq_k = J^{-1} (db/dq_k - dJ/dq_k qddot_r)
    #[inline]
    pub fn partials(&self, out: &CascadeOut, j: &Matrix2<f64>, j_dot: &Matrix2<f64>, dj_dq: &[Matrix2<f64>; 2], dj_dot_dq: &[Matrix2<f64>; 2]) -> CascadePartials {
        let det = j[(0, 0)] * j[(1, 1)] - j[(0, 1)] * j[(1, 0)];
        let j_inv = Matrix2::new(j[(1, 1)], -j[(0, 1)], -j[(1, 0)], j[(0, 0)]) / det;
        let cols = |f: &dyn Fn(usize) -> Vector2<f64>| Matrix2::from_columns(&[f(0), f(1)]);
        let z = Matrix2::zeros();
        let i = Matrix2::identity();
        let qdot_r = Wrt { x_r: j_inv, v: z, qdot: z, q: -(j_inv * cols(&|k| dj_dq[k] * out.qdot_r)) };
        let sigma = Wrt { x_r: -qdot_r.x_r, v: z, qdot: i, q: -qdot_r.q };
        let dx_r = match self.reading {
            CascadeReading::Consistent => {
                let lj = self.lambda * j;
                Wrt { x_r: lj * sigma.x_r, v: i, qdot: lj, q: lj * sigma.q + self.lambda * cols(&|k| dj_dq[k] * out.sigma) }
            }
            CascadeReading::Literal => Wrt { x_r: self.lambda * sigma.x_r, v: i, qdot: self.lambda * i, q: self.lambda * sigma.q },
        };
        let b = Wrt {
            x_r: dx_r.x_r - j_dot * qdot_r.x_r,
            v: i,
            qdot: dx_r.qdot - cols(&|k| dj_dq[k] * out.qdot_r),
            q: dx_r.q - j_dot * qdot_r.q - cols(&|k| dj_dot_dq[k] * out.qdot_r),
        };
        let qddot_r = Wrt { x_r: j_inv * b.x_r, v: j_inv, qdot: j_inv * b.qdot, q: j_inv * (b.q - cols(&|k| dj_dq[k] * out.qddot_r)) };
        CascadePartials { qdot_r, sigma, dx_r, qddot_r }
    }
}

/// Partials of one cascade output with respect to the inputs x_r, v, qdot, q (column k: entry k).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Wrt {
    pub x_r: Matrix2<f64>,
    pub v: Matrix2<f64>,
    pub qdot: Matrix2<f64>,
    pub q: Matrix2<f64>,
}

/// [`Cascade::partials`]: one [`Wrt`] per output of [`CascadeOut`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CascadePartials {
    pub qdot_r: Wrt,
    pub sigma: Wrt,
    pub dx_r: Wrt,
    pub qddot_r: Wrt,
}
