//! A [`Plant`] advanced between events by fixed explicit Runge-Kutta steps ([`FixedStepped`]),
//! the alternative to the adaptive pair of [`crate::plant::Integrated`] in the sampled loop
//! (`sampling.plant_rk4_step`).
//!
//! The torque is held over a segment, so the plant is smooth there; the segments of the sampled
//! loop are at most one controller period long. A segment longer than `h_max` is split into
//! equal steps. The stages of a step share the work done at its start ([`SegmentPlant`]: the
//! arm's sin and cos of q, carried to a stage by angle addition). Output rows inside a step
//! come from the cubic Hermite interpolant of its end values and derivatives (Hairer, Norsett
//! and Wanner, Solving ODEs I, II.6, eq. (6.7)); it costs one RHS at the step's end, only for a
//! step that serves a row.

use crate::arm::Trig;
use crate::blocks::{Plant, SteppedPlant};
use crate::error::Divergence;
use crate::integrate::{Stats, Stopped};
use crate::plant::ArmPlant;
use nalgebra::{SVector, Vector2, Vector4};

/// A plant whose RHS at the stages of one step reuses work done at the step's start.
pub trait SegmentPlant<const NX: usize>: Plant<NX> {
    /// What a step computes once at its start x0.
    type Base: Copy;
    fn base(&self, x0: &SVector<f64, NX>) -> Self::Base;
    /// The base at x near the point of `base`, derived from it (the next step's base, from the
    /// step's end); None: too far, use `base(x)`.
    fn rebase(&self, base: &Self::Base, x: &SVector<f64, NX>) -> Option<Self::Base>;
    /// dx/dt at x near the point of `base`; equals `derivative` up to rounding.
    fn derivative_near(&self, base: &Self::Base, t: f64, x: &SVector<f64, NX>, tau: &Vector2<f64>, dx: &mut SVector<f64, NX>);
    /// dx/dt at the point x of `base` itself.
    #[inline(always)]
    fn derivative_at(&self, base: &Self::Base, t: f64, x: &SVector<f64, NX>, tau: &Vector2<f64>, dx: &mut SVector<f64, NX>) {
        self.derivative_near(base, t, x, tau, dx)
    }
    /// `check` at x, given the base at x.
    fn check_at(&self, _base: &Self::Base, t: f64, x: &SVector<f64, NX>) -> Option<Divergence> {
        self.check(t, x)
    }
}

/// Steps whose base is derived from the previous step's end before it is computed afresh: each
/// derivation adds about an ulp of rounding to sin and cos, so they stay within ~64 ulps.
pub const REBASE_MAX: u32 = 64;

/// An explicit Runge-Kutta method of S stages without error estimate.
pub trait FixedTableau<const S: usize> {
    /// A[s][j], j < s
    const A: [[f64; S]; S];
    const B: [f64; S];
    const C: [f64; S];
}

/// The classic fourth-order Runge-Kutta method (Kutta 1901; Hairer, Norsett and Wanner I,
/// Table II.1.2): c = (0, 1/2, 1/2, 1), b = (1/6, 1/3, 1/3, 1/6).
#[derive(Debug, Clone, Copy)]
pub struct ClassicRk4;

impl FixedTableau<4> for ClassicRk4 {
    const A: [[f64; 4]; 4] = [[0.0; 4], [0.5, 0.0, 0.0, 0.0], [0.0, 0.5, 0.0, 0.0], [0.0, 0.0, 1.0, 0.0]];
    const B: [f64; 4] = [1.0 / 6.0, 1.0 / 3.0, 1.0 / 3.0, 1.0 / 6.0];
    const C: [f64; 4] = [0.0, 0.5, 0.5, 1.0];
}

/// The cubic Hermite interpolant on a step of size h: x(t0 + theta h) from x0, f0 = x'(t0),
/// x1, f1 = x'(t0 + h).
#[inline]
pub fn hermite<const N: usize>(theta: f64, h: f64, x0: &SVector<f64, N>, f0: &SVector<f64, N>, x1: &SVector<f64, N>, f1: &SVector<f64, N>) -> SVector<f64, N> {
    let u = 1.0 - theta;
    let h00 = (1.0 + 2.0 * theta) * u * u;
    let h10 = theta * u * u;
    let h01 = theta * theta * (3.0 - 2.0 * theta);
    let h11 = -theta * theta * u;
    h00 * x0 + (h * h10) * f0 + h01 * x1 + (h * h11) * f1
}

/// A [`Plant`] advanced by steps of the fixed method T (S stages) with the torque held: each
/// segment in equal steps of at most `h_max`. The same stop rules as the adaptive pair after
/// every step: a non-finite state, the plant's check, `progress` false (`Interrupted`), and
/// more than `max_steps` steps.
#[derive(Debug, Clone)]
pub struct FixedStepped<P: SegmentPlant<NX>, const NX: usize, T = ClassicRk4, const S: usize = 4> {
    pub plant: P,
    /// longest step [s]
    pub h_max: f64,
    pub max_steps: usize,
    t: f64,
    x: SVector<f64, NX>,
    steps: usize,
    stats: Stats,
    /// the base at x, and how many steps it was derived over
    base: Option<(P::Base, u32)>,
    tableau: std::marker::PhantomData<T>,
}

impl<P: SegmentPlant<NX>, const NX: usize, T: FixedTableau<S>, const S: usize> FixedStepped<P, NX, T, S> {
    pub fn new(plant: P, h_max: f64, max_steps: usize, t0: f64, x0: &SVector<f64, NX>) -> Self {
        FixedStepped { plant, h_max, max_steps, t: t0, x: *x0, steps: 0, stats: Stats::default(), base: None, tableau: std::marker::PhantomData }
    }
    pub fn state(&self) -> &SVector<f64, NX> {
        &self.x
    }

    /// One step of size h from (t, x) with tau held, `base` at x: x(t + h) and k_1 = f(t, x).
    #[inline(always)]
    pub fn step(plant: &P, base: &P::Base, t: f64, x: &SVector<f64, NX>, h: f64, tau: &Vector2<f64>) -> (SVector<f64, NX>, SVector<f64, NX>) {
        let base = *base;
        let mut k = [SVector::<f64, NX>::zeros(); S];
        plant.derivative_at(&base, t, x, tau, &mut k[0]);
        for s in 1..S {
            let mut dx = SVector::<f64, NX>::zeros();
            for (j, a) in T::A[s].iter().enumerate().take(s) {
                if *a != 0.0 {
                    dx += *a * k[j];
                }
            }
            let (_, tail) = k.split_at_mut(s);
            plant.derivative_near(&base, t + T::C[s] * h, &(x + h * dx), tau, &mut tail[0]);
        }
        let mut dx = SVector::<f64, NX>::zeros();
        for (j, b) in T::B.iter().enumerate() {
            if *b != 0.0 {
                dx += *b * k[j];
            }
        }
        (x + h * dx, k[0])
    }

    fn stop(&mut self, reason: Divergence, t: f64, x: SVector<f64, NX>) -> Stopped {
        if self.x != x {
            self.base = None;
        }
        self.t = t;
        self.x = x;
        Stopped { reason, t, stats: self.stats }
    }
}

impl<P: SegmentPlant<NX>, const NX: usize, T: FixedTableau<S>, const S: usize> SteppedPlant for FixedStepped<P, NX, T, S> {
    fn q_qdot(&self) -> (Vector2<f64>, Vector2<f64>) {
        P::q_qdot(&self.x)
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
        let t0 = self.t;
        let span = t1 - t0;
        if span.is_nan() || span <= 0.0 {
            return Ok(());
        }
        // equal steps of at most h_max; a span within 1e-6 h_max of k h_max (an event time
        // converted from ns carries rounding of t's magnitude) is k steps
        let n = (span / self.h_max - 1e-6).ceil().max(1.0) as usize;
        let mut x = self.x;
        let mut t = t0;
        for i in 1..=n {
            if self.steps >= self.max_steps {
                let steps = self.steps;
                return Err(self.stop(Divergence::MaxSteps { steps }, t, x));
            }
            let t_new = if i == n { t1 } else { t0 + span * (i as f64 / n as f64) };
            let h = t_new - t;
            let (base, age) = match self.base {
                Some((b, age)) if age < REBASE_MAX => (b, age),
                _ => (self.plant.base(&x), 0),
            };
            let (x_new, f0) = Self::step(&self.plant, &base, t, &x, h, tau);
            self.steps += 1;
            let st = &mut self.stats;
            st.n_rhs += S;
            st.n_accepted += 1;
            if st.n_accepted == 1 {
                (st.h_min, st.h_max) = (h, h);
            } else {
                (st.h_min, st.h_max) = (st.h_min.min(h), st.h_max.max(h));
            }
            // rows strictly inside (t, t_new): the Hermite cubic, f1 evaluated once
            let mut f1: Option<SVector<f64, NX>> = None;
            while *next_out < t_out.len() && t_out[*next_out] < t_new {
                let f1 = *f1.get_or_insert_with(|| {
                    let mut d = SVector::<f64, NX>::zeros();
                    self.plant.derivative_near(&base, t_new, &x_new, tau, &mut d);
                    self.stats.n_rhs += 1;
                    d
                });
                let to = t_out[*next_out];
                let xs = hermite((to - t) / h, h, &x, &f0, &x_new, &f1);
                let (q, qdot) = P::q_qdot(&xs);
                observe(*next_out, to, &q, &qdot);
                *next_out += 1;
            }
            t = t_new;
            x = x_new;
            if !x.iter().all(|v| v.is_finite()) {
                return Err(self.stop(Divergence::NonFinite, t, x));
            }
            let next = match self.plant.rebase(&base, &x) {
                Some(b) => (b, age + 1),
                None => (self.plant.base(&x), 0),
            };
            self.base = Some(next);
            if let Some(reason) = self.plant.check_at(&next.0, t, &x) {
                return Err(self.stop(reason, t, x));
            }
            if !progress(t) {
                return Err(self.stop(Divergence::Interrupted, t, x));
            }
        }
        self.t = t;
        self.x = x;
        Ok(())
    }
    fn stats(&self) -> Stats {
        self.stats
    }
}

/// Largest |q - q0| [rad] for which a stage takes sin and cos of q by angle addition from q0;
/// beyond it, libm. At |d| <= 1/32 the truncated series below err by at most the next terms,
/// d^9/9! < 8e-20 (sin) and d^8/8! < 2.3e-17 (cos), below half an ulp of their values.
pub const ANGLE_ADDITION_MAX: f64 = 1.0 / 32.0;

/// sin d and cos d by their Taylor series to d^7 and d^6 (|d| <= ANGLE_ADDITION_MAX).
#[inline(always)]
pub fn small_sin_cos(d: f64) -> (f64, f64) {
    const S3: f64 = -1.0 / 6.0;
    const S5: f64 = 1.0 / 120.0;
    const S7: f64 = -1.0 / 5040.0;
    const C4: f64 = 1.0 / 24.0;
    const C6: f64 = -1.0 / 720.0;
    let d2 = d * d;
    let s = d + d * d2 * (S3 + d2 * (S5 + d2 * S7));
    let c = 1.0 + d2 * (-0.5 + d2 * (C4 + d2 * C6));
    (s, c)
}

/// The arm's sin and cos at the step's start, and its q there.
#[derive(Debug, Clone, Copy)]
pub struct ArmBase {
    pub q0: Vector2<f64>,
    pub trig: Trig,
}

impl ArmBase {
    /// sin and cos of q by angle addition from q0: sin(q0 + d) = sin q0 cos d + cos q0 sin d,
    /// cos(q0 + d) = cos q0 cos d - sin q0 sin d. None: q too far from q0.
    #[inline(always)]
    pub fn trig_at(&self, q1: f64, q2: f64) -> Option<Trig> {
        let (d1, d2) = (q1 - self.q0[0], q2 - self.q0[1]);
        if !(d1.abs() <= ANGLE_ADDITION_MAX && d2.abs() <= ANGLE_ADDITION_MAX) {
            return None;
        }
        let b = &self.trig;
        let (sd1, cd1) = small_sin_cos(d1);
        let (sd2, cd2) = small_sin_cos(d2);
        let (s1, c1) = (b.s1 * cd1 + b.c1 * sd1, b.c1 * cd1 - b.s1 * sd1);
        let (s2, c2) = (b.s2 * cd2 + b.c2 * sd2, b.c2 * cd2 - b.s2 * sd2);
        Some(Trig { s1, c1, s2, c2, s12: s1 * c2 + c1 * s2, c12: c1 * c2 - s1 * s2 })
    }
}

impl SegmentPlant<4> for ArmPlant {
    type Base = ArmBase;
    #[inline(always)]
    fn base(&self, x0: &Vector4<f64>) -> ArmBase {
        let q0 = Vector2::new(x0[0], x0[1]);
        ArmBase { q0, trig: Trig::new(&q0) }
    }
    #[inline(always)]
    fn derivative_at(&self, base: &ArmBase, _t: f64, x: &Vector4<f64>, tau: &Vector2<f64>, dx: &mut Vector4<f64>) {
        let qdot = Vector2::new(x[2], x[3]);
        let qddot = self.arm.forward_dynamics_trig(&base.trig, &qdot, tau);
        *dx = Vector4::new(qdot[0], qdot[1], qddot[0], qddot[1]);
    }
    #[inline(always)]
    fn rebase(&self, base: &ArmBase, x: &Vector4<f64>) -> Option<ArmBase> {
        base.trig_at(x[0], x[1]).map(|trig| ArmBase { q0: Vector2::new(x[0], x[1]), trig })
    }
    #[inline(always)]
    fn derivative_near(&self, base: &ArmBase, t: f64, x: &Vector4<f64>, tau: &Vector2<f64>, dx: &mut Vector4<f64>) {
        match base.trig_at(x[0], x[1]) {
            Some(trig) => {
                let qdot = Vector2::new(x[2], x[3]);
                let qddot = self.arm.forward_dynamics_trig(&trig, &qdot, tau);
                *dx = Vector4::new(qdot[0], qdot[1], qddot[0], qddot[1]);
            }
            None => self.derivative(t, x, tau, dx),
        }
    }
    /// |sin q2| < singular_tol, with sin q2 from the base at x (as `ArmPlant::check`).
    #[inline(always)]
    fn check_at(&self, base: &ArmBase, _t: f64, _x: &Vector4<f64>) -> Option<Divergence> {
        let s2 = base.trig.s2;
        (s2.abs() < self.singular_tol).then_some(Divergence::SingularJacobian { sin_q2: s2 })
    }
}

/// Any plant as a [`SegmentPlant`] whose stages share nothing (each calls `derivative`).
#[derive(Debug, Clone, Copy)]
pub struct NoReuse<P>(pub P);

impl<P: Plant<NX>, const NX: usize> Plant<NX> for NoReuse<P> {
    #[inline(always)]
    fn derivative(&self, t: f64, x: &SVector<f64, NX>, tau: &Vector2<f64>, dx: &mut SVector<f64, NX>) {
        self.0.derivative(t, x, tau, dx)
    }
    #[inline(always)]
    fn q_qdot(x: &SVector<f64, NX>) -> (Vector2<f64>, Vector2<f64>) {
        P::q_qdot(x)
    }
    fn check(&self, t: f64, x: &SVector<f64, NX>) -> Option<Divergence> {
        self.0.check(t, x)
    }
}

impl<P: Plant<NX>, const NX: usize> SegmentPlant<NX> for NoReuse<P> {
    type Base = ();
    #[inline(always)]
    fn base(&self, _x0: &SVector<f64, NX>) {}
    #[inline(always)]
    fn rebase(&self, _base: &(), _x: &SVector<f64, NX>) -> Option<()> {
        Some(())
    }
    #[inline(always)]
    fn derivative_near(&self, _base: &(), t: f64, x: &SVector<f64, NX>, tau: &Vector2<f64>, dx: &mut SVector<f64, NX>) {
        self.0.derivative(t, x, tau, dx)
    }
}
