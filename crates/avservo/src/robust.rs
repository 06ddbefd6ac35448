//! Robust modifications of the paper's adaptation laws (41) and (10) (docs/baselines.md, Sec. 5;
//! Ioannou and Sun, *Robust Adaptive Control*, 1996, Ch. 8; e1: Narendra and Annaswamy 1987):
//!
//!   dz(e, d) = sign(e) max(|e| - d, 0);  vector: sigma max(0, 1 - d/|sigma|)     (dead zone)
//!   (41'): dtheta_i/dt = -gamma_i sgn(d_i) dz(e_ci) Psi_i - L_theta,i
//!   (10'): da_hat/dt   = -Gamma Y^T dz(sigma) - L_a
//!   sigma: L = s (x - x(0));  e1: L = s |e| (x - x(0))                              (leakage)
//!   projection onto [lo, hi]: a rate pointing out of the box at its boundary is set to 0;
//!   the sampled loop also clips after each update.

use crate::config::{Leakage, RobustConfig};
use nalgebra::{Matrix2, SVector, Vector2};

/// The modification of one adaptation law with N parameters.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Modification<const N: usize> {
    pub leakage: Leakage,
    /// leakage rate s
    pub rate: f64,
    /// dead zone width d; 0: none
    pub dead_zone: f64,
    /// leakage centre x(0)
    pub center: SVector<f64, N>,
    pub bounds: Option<(SVector<f64, N>, SVector<f64, N>)>,
}

impl<const N: usize> Modification<N> {
    /// No modification: the law as printed.
    pub fn none() -> Self {
        Modification { leakage: Leakage::None, rate: 0.0, dead_zone: 0.0, center: SVector::zeros(), bounds: None }
    }

    pub fn is_none(&self) -> bool {
        self.leakage == Leakage::None && self.dead_zone == 0.0 && self.bounds.is_none()
    }

    /// dz(e, d), the continuous dead zone.
    #[inline]
    pub fn dead_zone_scalar(&self, e: f64) -> f64 {
        if self.dead_zone == 0.0 {
            return e;
        }
        e.signum() * (e.abs() - self.dead_zone).max(0.0)
    }

    /// sigma max(0, 1 - d/|sigma|).
    #[inline]
    pub fn dead_zone_vec(&self, s: &Vector2<f64>) -> Vector2<f64> {
        if self.dead_zone == 0.0 {
            return *s;
        }
        let n = s.norm();
        if n <= self.dead_zone { Vector2::zeros() } else { s * (1.0 - self.dead_zone / n) }
    }

    /// The leakage term L for the entries `at..at+len` of x, with error magnitude `e` (e1).
    #[inline]
    pub fn leak(&self, x: f64, i: usize, e: f64) -> f64 {
        match self.leakage {
            Leakage::None => 0.0,
            Leakage::Sigma => self.rate * (x - self.center[i]),
            Leakage::E1 => self.rate * e * (x - self.center[i]),
        }
    }

    /// The rate of entry i with the projection applied.
    #[inline]
    pub fn project(&self, x: f64, i: usize, rate: f64) -> f64 {
        match &self.bounds {
            Some((lo, hi)) if (x >= hi[i] && rate > 0.0) || (x <= lo[i] && rate < 0.0) => 0.0,
            _ => rate,
        }
    }

    // Partials (the closed loop's analytic Jacobian). The dead zone and the projection are
    // piecewise smooth: the derivative of the branch taken.

    /// d dz(e, d)/de: 1 outside the zone (or without one), 0 inside.
    #[inline]
    pub fn dead_zone_scalar_slope(&self, e: f64) -> f64 {
        if self.dead_zone == 0.0 || e.abs() > self.dead_zone {
            1.0
        } else {
            0.0
        }
    }

    /// d[sigma max(0, 1 - d/|sigma|)]/dsigma = (1 - d/|sigma|) I + d/|sigma|^3 sigma sigma^T outside
    /// the zone, 0 inside.
    #[inline]
    pub fn dead_zone_vec_jacobian(&self, s: &Vector2<f64>) -> Matrix2<f64> {
        if self.dead_zone == 0.0 {
            return Matrix2::identity();
        }
        let n = s.norm();
        if n <= self.dead_zone {
            Matrix2::zeros()
        } else {
            Matrix2::identity() * (1.0 - self.dead_zone / n) + (self.dead_zone / (n * n * n)) * (s * s.transpose())
        }
    }

    /// (dL/dx, dL/de) of the leakage term `leak(x, i, e)`.
    #[inline]
    pub fn leak_partials(&self, x: f64, i: usize, e: f64) -> (f64, f64) {
        match self.leakage {
            Leakage::None => (0.0, 0.0),
            Leakage::Sigma => (self.rate, 0.0),
            Leakage::E1 => (self.rate * e, self.rate * (x - self.center[i])),
        }
    }

    /// Whether `project(x, i, rate)` holds the rate at 0 (its derivative is then 0).
    #[inline]
    pub fn projecting(&self, x: f64, i: usize, rate: f64) -> bool {
        matches!(&self.bounds, Some((lo, hi)) if (x >= hi[i] && rate > 0.0) || (x <= lo[i] && rate < 0.0))
    }

    /// Entry i clipped to the box.
    #[inline]
    pub fn clip(&self, x: f64, i: usize) -> f64 {
        match &self.bounds {
            Some((lo, hi)) => x.clamp(lo[i], hi[i]),
            None => x,
        }
    }
}

/// The modifications of theta = (theta_1, theta_2) (41) and of a_hat (10) from `robust`, centred
/// on the initial values.
pub fn from_config(r: &RobustConfig, theta0: &SVector<f64, 5>, a0: &SVector<f64, 5>) -> (Modification<5>, Modification<5>) {
    let boxed = |lo: &Option<[f64; 5]>, hi: &Option<[f64; 5]>| match (lo, hi) {
        (Some(l), Some(h)) => Some((SVector::from(*l), SVector::from(*h))),
        _ => None,
    };
    let theta = Modification { leakage: r.leakage, rate: r.sigma_theta, dead_zone: r.dead_zone_e, center: *theta0, bounds: boxed(&r.theta_min, &r.theta_max) };
    let a = Modification { leakage: r.leakage, rate: r.sigma_a, dead_zone: r.dead_zone_sigma, center: *a0, bounds: boxed(&r.a_min, &r.a_max) };
    (theta, a)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn dead_zone_is_continuous_and_zero_inside() {
        let m = Modification::<1> { dead_zone: 2.0, ..Modification::none() };
        assert_eq!(m.dead_zone_scalar(1.9), 0.0);
        assert_eq!(m.dead_zone_scalar(-2.0), 0.0);
        assert!((m.dead_zone_scalar(3.0) - 1.0).abs() < 1e-15);
        assert!((m.dead_zone_scalar(-3.0) + 1.0).abs() < 1e-15);
        assert_eq!(m.dead_zone_vec(&Vector2::new(1.0, 1.0)), Vector2::zeros());
        let v = m.dead_zone_vec(&Vector2::new(3.0, 4.0));
        assert!((v.norm() - 3.0).abs() < 1e-14);
    }

    #[test]
    fn projection_stops_outward_rates_only() {
        let m = Modification::<1> { bounds: Some((SVector::from([-1.0]), SVector::from([1.0]))), ..Modification::none() };
        assert_eq!(m.project(1.0, 0, 2.0), 0.0);
        assert_eq!(m.project(1.0, 0, -2.0), -2.0);
        assert_eq!(m.project(-1.5, 0, -2.0), 0.0);
        assert_eq!(m.project(0.0, 0, 2.0), 2.0);
        assert_eq!(m.clip(1.5, 0), 1.0);
    }
}
