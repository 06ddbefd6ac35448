//! Planar two-link arm, eq. (3) in joint space and (46)-(47), with the Sec. 6 parameters a1..a5.
//!
//!   M(q) qddot + C(q, qdot) qdot + g(q) = tau
//!   M11 = a1 + 2 a2 cos q2, M12 = M21 = a3 + a2 cos q2, M22 = a3
//!   h = a2 sin q2, C11 = -h qdot2, C12 = -h (qdot1 + qdot2), C21 = h qdot1, C22 = 0
//!   g1 = a4 sin q1 + a5 sin(q1 + q2), g2 = a5 sin(q1 + q2)

use crate::config::ArmConfig;
use nalgebra::{Matrix2, Vector2, Vector5};

#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Arm {
    pub l1: f64,
    pub l2: f64,
    /// a = (a1, ..., a5)
    pub a: Vector5<f64>,
}

/// a1..a5 of Sec. 6.
pub fn arm_parameters(c: &ArmConfig) -> Vector5<f64> {
    let a1 = c.i1 + c.m1 * c.lc1 * c.lc1 + c.i2 + c.m2 * c.lc2 * c.lc2 + c.m2 * c.l1 * c.l1;
    let a2 = c.m2 * c.l1 * c.lc2;
    let a3 = c.i2 + c.m2 * c.lc2 * c.lc2;
    let a4 = c.g * (c.m1 * c.lc1 + c.m2 * c.l1);
    let a5 = c.g * c.m2 * c.lc2;
    Vector5::new(a1, a2, a3, a4, a5)
}

/// sin and cos of q1, q2 and q1 + q2, computed once per evaluation and shared by every term.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Trig {
    pub s1: f64,
    pub c1: f64,
    pub s2: f64,
    pub c2: f64,
    pub s12: f64,
    pub c12: f64,
}

impl Trig {
    #[inline]
    pub fn new(q: &Vector2<f64>) -> Self {
        let (s1, c1) = q[0].sin_cos();
        let (s2, c2) = q[1].sin_cos();
        Trig { s1, c1, s2, c2, s12: s1 * c2 + c1 * s2, c12: c1 * c2 - s1 * s2 }
    }
}

impl Arm {
    pub fn new(c: &ArmConfig) -> Self {
        Arm { l1: c.l1, l2: c.l2, a: arm_parameters(c) }
    }

    // `_trig`: the sines and cosines of q given (computed once per evaluation, shared by every term).

    /// y = k(q), eq. (46)-(47).
    #[inline]
    pub fn forward_kinematics_trig(&self, t: &Trig) -> Vector2<f64> {
        Vector2::new(self.l1 * t.c1 + self.l2 * t.c12, self.l1 * t.s1 + self.l2 * t.s12)
    }

    /// J = dk/dq.
    #[inline]
    pub fn jacobian_trig(&self, t: &Trig) -> Matrix2<f64> {
        Matrix2::new(
            -self.l1 * t.s1 - self.l2 * t.s12, -self.l2 * t.s12,
            self.l1 * t.c1 + self.l2 * t.c12, self.l2 * t.c12,
        )
    }

    /// Jdot = dJ/dt along (q, qdot).
    #[inline]
    pub fn jacobian_dot_trig(&self, t: &Trig, qdot: &Vector2<f64>) -> Matrix2<f64> {
        let w1 = qdot[0];
        let w12 = qdot[0] + qdot[1];
        Matrix2::new(
            -self.l1 * t.c1 * w1 - self.l2 * t.c12 * w12, -self.l2 * t.c12 * w12,
            -self.l1 * t.s1 * w1 - self.l2 * t.s12 * w12, -self.l2 * t.s12 * w12,
        )
    }

    #[inline]
    pub fn inertia_trig(&self, t: &Trig) -> Matrix2<f64> {
        let a = &self.a;
        let m12 = a[2] + a[1] * t.c2;
        Matrix2::new(a[0] + 2.0 * a[1] * t.c2, m12, m12, a[2])
    }

    #[inline]
    pub fn coriolis_trig(&self, t: &Trig, qdot: &Vector2<f64>) -> Matrix2<f64> {
        let h = self.a[1] * t.s2;
        Matrix2::new(-h * qdot[1], -h * (qdot[0] + qdot[1]), h * qdot[0], 0.0)
    }

    #[inline]
    pub fn gravity_trig(&self, t: &Trig) -> Vector2<f64> {
        Vector2::new(self.a[3] * t.s1 + self.a[4] * t.s12, self.a[4] * t.s12)
    }

    /// Forward dynamics (3): qddot = M^{-1} (tau - C qdot - g).
    #[inline]
    pub fn forward_dynamics_trig(&self, t: &Trig, qdot: &Vector2<f64>, tau: &Vector2<f64>) -> Vector2<f64> {
        let rhs = tau - self.coriolis_trig(t, qdot) * qdot - self.gravity_trig(t);
        solve2(&self.inertia_trig(t), &rhs)
    }

    // Partials of the terms above (the closed loop's analytic Jacobian, `closed_loop`).

    /// dJ/dq_k, k = 1, 2, of J = dk/dq (46)-(47). Jdot = dJ/dq_1 qdot_1 + dJ/dq_2 qdot_2, so these
    /// are also d(Jdot)/d(qdot_k).
    #[inline]
    pub fn jacobian_dq_trig(&self, t: &Trig) -> [Matrix2<f64>; 2] {
        let (a, b) = (self.l2 * t.c12, self.l2 * t.s12);
        [
            Matrix2::new(-self.l1 * t.c1 - a, -a, -self.l1 * t.s1 - b, -b),
            Matrix2::new(-a, -a, -b, -b),
        ]
    }

    /// d(Jdot)/dq_k = sum_m d2J/(dq_k dq_m) qdot_m along qdot.
    #[inline]
    pub fn jacobian_dot_dq_trig(&self, t: &Trig, qdot: &Vector2<f64>) -> [Matrix2<f64>; 2] {
        let w1 = qdot[0];
        let w12 = qdot[0] + qdot[1];
        let (a, b) = (self.l2 * t.s12 * w12, self.l2 * t.c12 * w12);
        [
            Matrix2::new(self.l1 * t.s1 * w1 + a, a, -self.l1 * t.c1 * w1 - b, -b),
            Matrix2::new(a, a, -b, -b),
        ]
    }

    /// Partials of the forward dynamics (3), qddot = M^{-1} (tau - C qdot - g), at its solution
    /// qddot: (d qddot/dq, d qddot/dqdot, d qddot/dtau = M^{-1}). From M qddot + n(q, qdot) = tau,
    /// n = C qdot + g: d qddot/dq = -M^{-1} (dM/dq qddot + dn/dq), d qddot/dqdot = -M^{-1} dn/dqdot.
    #[inline]
    pub fn forward_dynamics_partials_trig(&self, t: &Trig, qdot: &Vector2<f64>, qddot: &Vector2<f64>) -> (Matrix2<f64>, Matrix2<f64>, Matrix2<f64>) {
        let a = &self.a;
        let (w1, w2) = (qdot[0], qdot[1]);
        let m = self.inertia_trig(t);
        let det = m[(0, 0)] * m[(1, 1)] - m[(0, 1)] * m[(1, 0)];
        let m_inv = Matrix2::new(m[(1, 1)], -m[(0, 1)], -m[(1, 0)], m[(0, 0)]) / det;
        // C qdot = h (-(2 w1 w2 + w2^2), w1^2), h = a2 sin q2; dM/dq2 = -a2 sin q2 [[2, 1], [1, 0]]
        let h = a[1] * t.s2;
        let dh = a[1] * t.c2;
        let dm2_qddot = Vector2::new(-h * (2.0 * qddot[0] + qddot[1]), -h * qddot[0]);
        let dcq_dq2 = dh * Vector2::new(-(2.0 * w1 * w2 + w2 * w2), w1 * w1);
        let dg_dq1 = Vector2::new(a[3] * t.c1 + a[4] * t.c12, a[4] * t.c12);
        let dg_dq2 = Vector2::new(a[4] * t.c12, a[4] * t.c12);
        let dn_dq = Matrix2::from_columns(&[dg_dq1, dg_dq2 + dcq_dq2 + dm2_qddot]);
        let dn_dqdot = Matrix2::new(-2.0 * h * w2, -2.0 * h * (w1 + w2), 2.0 * h * w1, 0.0);
        (-(m_inv * dn_dq), -(m_inv * dn_dqdot), m_inv)
    }

    pub fn forward_kinematics(&self, q: &Vector2<f64>) -> Vector2<f64> {
        self.forward_kinematics_trig(&Trig::new(q))
    }
    pub fn jacobian(&self, q: &Vector2<f64>) -> Matrix2<f64> {
        self.jacobian_trig(&Trig::new(q))
    }
    pub fn jacobian_dot(&self, q: &Vector2<f64>, qdot: &Vector2<f64>) -> Matrix2<f64> {
        self.jacobian_dot_trig(&Trig::new(q), qdot)
    }
    pub fn inertia(&self, q: &Vector2<f64>) -> Matrix2<f64> {
        self.inertia_trig(&Trig::new(q))
    }
    pub fn coriolis(&self, q: &Vector2<f64>, qdot: &Vector2<f64>) -> Matrix2<f64> {
        self.coriolis_trig(&Trig::new(q), qdot)
    }
    pub fn gravity(&self, q: &Vector2<f64>) -> Vector2<f64> {
        self.gravity_trig(&Trig::new(q))
    }
    pub fn forward_dynamics(&self, q: &Vector2<f64>, qdot: &Vector2<f64>, tau: &Vector2<f64>) -> Vector2<f64> {
        self.forward_dynamics_trig(&Trig::new(q), qdot, tau)
    }
    // Former names: `_t` meant "trig given" (t is time everywhere else).
    #[deprecated(note = "renamed forward_kinematics_trig")]
    pub fn forward_kinematics_t(&self, t: &Trig) -> Vector2<f64> {
        self.forward_kinematics_trig(t)
    }
    #[deprecated(note = "renamed jacobian_trig")]
    pub fn jacobian_t(&self, t: &Trig) -> Matrix2<f64> {
        self.jacobian_trig(t)
    }
    #[deprecated(note = "renamed jacobian_dot_trig")]
    pub fn jacobian_dot_t(&self, t: &Trig, qdot: &Vector2<f64>) -> Matrix2<f64> {
        self.jacobian_dot_trig(t, qdot)
    }
    #[deprecated(note = "renamed inertia_trig")]
    pub fn inertia_t(&self, t: &Trig) -> Matrix2<f64> {
        self.inertia_trig(t)
    }
    #[deprecated(note = "renamed coriolis_trig")]
    pub fn coriolis_t(&self, t: &Trig, qdot: &Vector2<f64>) -> Matrix2<f64> {
        self.coriolis_trig(t, qdot)
    }
    #[deprecated(note = "renamed gravity_trig")]
    pub fn gravity_t(&self, t: &Trig) -> Vector2<f64> {
        self.gravity_trig(t)
    }
    #[deprecated(note = "renamed forward_dynamics_trig")]
    pub fn forward_dynamics_t(&self, t: &Trig, qdot: &Vector2<f64>, tau: &Vector2<f64>) -> Vector2<f64> {
        self.forward_dynamics_trig(t, qdot, tau)
    }
}

/// x = A^{-1} b for a 2x2 matrix by Cramer's rule (caller guarantees det != 0).
#[inline]
pub fn solve2(m: &Matrix2<f64>, b: &Vector2<f64>) -> Vector2<f64> {
    let det = m[(0, 0)] * m[(1, 1)] - m[(0, 1)] * m[(1, 0)];
    Vector2::new(
        (m[(1, 1)] * b[0] - m[(0, 1)] * b[1]) / det,
        (m[(0, 0)] * b[1] - m[(1, 0)] * b[0]) / det,
    )
}
