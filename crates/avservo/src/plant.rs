//! Plants: the analytic arm of Sec. 6 as a [`Plant`], and [`Integrated`], which turns any
//! [`Plant`] into a [`SteppedPlant`] by Dormand-Prince 5(4) between events.
//!
//!   x = (q, qdot),  dx/dt = (qdot, M(q)^{-1} (tau - C(q, qdot) qdot - g(q)))   (3)

use crate::arm::{Arm, Trig};
use crate::blocks::{Plant, SteppedPlant};
use crate::error::Divergence;
use crate::integrate::{DormandPrince54, Erk, ErkRun, OdeSystem, Stopped, Tableau};
use nalgebra::{SVector, Vector2, Vector4};

/// The arm with its stop rule: |sin q2| < singular_tol ends the run (assumption A2).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ArmPlant {
    pub arm: Arm,
    pub singular_tol: f64,
}

impl Plant<4> for ArmPlant {
    #[inline(always)]
    fn derivative(&self, _t: f64, x: &Vector4<f64>, tau: &Vector2<f64>, dx: &mut Vector4<f64>) {
        let (q, qdot) = Self::q_qdot(x);
        let qddot = self.arm.forward_dynamics_trig(&Trig::new(&q), &qdot, tau);
        *dx = Vector4::new(qdot[0], qdot[1], qddot[0], qddot[1]);
    }

    #[inline(always)]
    fn q_qdot(x: &Vector4<f64>) -> (Vector2<f64>, Vector2<f64>) {
        (Vector2::new(x[0], x[1]), Vector2::new(x[2], x[3]))
    }

    fn check(&self, _t: f64, x: &Vector4<f64>) -> Option<Divergence> {
        let s2 = x[1].sin();
        (s2.abs() < self.singular_tol).then_some(Divergence::SingularJacobian { sin_q2: s2 })
    }
}

/// A plant with its torque held: the ODE one segment integrates.
struct Held<'a, P> {
    plant: &'a P,
    tau: Vector2<f64>,
}

impl<P: Plant<NX>, const NX: usize> OdeSystem<NX> for Held<'_, P> {
    #[inline(always)]
    fn rhs(&self, t: f64, x: &SVector<f64, NX>, dx: &mut SVector<f64, NX>) {
        self.plant.derivative(t, x, &self.tau, dx);
    }
    fn check(&self, t: f64, x: &SVector<f64, NX>) -> Option<Divergence> {
        self.plant.check(t, x)
    }
}

/// A [`Plant`] integrated between events: the step size carries over events, the FSAL stage is
/// re-evaluated after each torque change, and no step crosses an event. Any adaptive pair T
/// (S stage slots, W dense-output vectors); Dormand-Prince 5(4) by default.
#[derive(Debug, Clone)]
pub struct Integrated<P, const NX: usize, T = DormandPrince54, const S: usize = 7, const W: usize = 0> {
    pub plant: P,
    pub solver: Erk<T>,
    run: ErkRun<T, NX, S, W>,
    tau: Vector2<f64>,
}

impl<P: Plant<NX>, const NX: usize, T: Tableau<S, W>, const S: usize, const W: usize> Integrated<P, NX, T, S, W> {
    pub fn new(plant: P, solver: Erk<T>, t0: f64, x0: &SVector<f64, NX>) -> Self {
        let tau = Vector2::zeros();
        let run = ErkRun::start(&solver, &Held { plant: &plant, tau }, t0, x0);
        Integrated { plant, solver, run, tau }
    }
    pub fn state(&self) -> &SVector<f64, NX> {
        &self.run.x
    }
}

impl<P: Plant<NX>, const NX: usize, T: Tableau<S, W>, const S: usize, const W: usize> SteppedPlant for Integrated<P, NX, T, S, W> {
    fn q_qdot(&self) -> (Vector2<f64>, Vector2<f64>) {
        P::q_qdot(&self.run.x)
    }
    #[inline]
    fn advance(
        &mut self,
        t1: f64,
        tau: &Vector2<f64>,
        t_out: &[f64],
        next_out: &mut usize,
        observe: &mut dyn FnMut(usize, f64, &Vector2<f64>, &Vector2<f64>),
        progress: &mut dyn FnMut(f64) -> bool,
    ) -> Result<(), Stopped> {
        let sys = Held { plant: &self.plant, tau: *tau };
        if *tau != self.tau {
            self.tau = *tau;
            self.run.restart(&sys);
        }
        let mut obs = |k: usize, t: f64, x: &SVector<f64, NX>| {
            let (q, qdot) = P::q_qdot(x);
            observe(k, t, &q, &qdot)
        };
        self.run.advance(&self.solver, &sys, t1, t_out, next_out, false, &mut obs, progress)
    }
    fn stats(&self) -> crate::integrate::Stats {
        self.run.stats
    }
}

/// Moved to `open_loop::arm_open_loop` (a driver, not a plant).
#[deprecated(note = "moved to avservo::open_loop::arm_open_loop")]
pub fn arm_open_loop(cfg: &crate::config::Config, t_knots: &[f64], tau: &[Vector2<f64>], t_out: &[f64]) -> Result<Vec<[f64; 4]>, crate::simulate::SimError> {
    crate::open_loop::arm_open_loop(cfg, t_knots, tau, t_out)
}
