//! Adaptive explicit Runge-Kutta pairs with dense output, one engine for every tableau; the step
//! size is chosen by `step_size::StepSizeController` (scipy's RK45/DOP853 rule, Hairer's initial
//! step). The last stage slot holds f(t + h, x_new), reused as the next step's first stage (FSAL).
//! Stage buffers live on the stack; a step does no heap allocation.

use super::step_size::{rms_scaled, StepSizeController};
use super::{observe_start, stop_after_step, OdeSystem, Stats, Stopped};
use crate::error::Divergence;
use nalgebra::SVector;
use std::marker::PhantomData;

/// A pair with S stage slots (the last one FSAL: A[S-1] = B) and W work vectors for its dense output.
pub trait Tableau<const S: usize, const W: usize> {
    const C: [f64; S];
    /// A[s][j], j < s; row S-1 is B.
    const A: [[f64; S]; S];
    const B: [f64; S];
    /// 1/(q+1), q the order of the error estimator.
    const ERR_EXP: f64;

    /// RMS over components of (x_new - x_embedded) / scale.
    fn err_norm<const N: usize>(k: &[SVector<f64, N>; S], h: f64, scale: &SVector<f64, N>) -> f64;

    /// Called once per step that serves an output time, before `dense`: fills `work` (may evaluate
    /// the RHS; returns how many times it did).
    #[allow(clippy::too_many_arguments)]
    fn prepare_dense<const N: usize, Y: OdeSystem<N>>(
        _sys: &Y,
        _t: f64,
        _h: f64,
        _x: &SVector<f64, N>,
        _x_new: &SVector<f64, N>,
        _k: &[SVector<f64, N>; S],
        _work: &mut [SVector<f64, N>; W],
    ) -> usize {
        0
    }

    /// x(t + theta h), 0 < theta < 1.
    fn dense<const N: usize>(
        theta: f64,
        h: f64,
        x: &SVector<f64, N>,
        k: &[SVector<f64, N>; S],
        work: &[SVector<f64, N>; W],
    ) -> SVector<f64, N>;
}

/// RMS norm of h sum_j E_j k_j / scale: the error of a pair whose weights differ by E.
#[inline]
pub(super) fn err_norm_weights<const N: usize, const S: usize>(
    e: &[f64; S],
    k: &[SVector<f64, N>; S],
    h: f64,
    scale: &SVector<f64, N>,
) -> f64 {
    let mut err = SVector::<f64, N>::zeros();
    for (j, w) in e.iter().enumerate() {
        if *w != 0.0 {
            err += *w * k[j];
        }
    }
    rms_scaled(&(h * err), scale)
}

/// One step of size h from (t, x) with k[0] = f(t, x): fills k[1..S] (k[S-1] = f(t_new, x_new))
/// and returns x_new. `t_new` is t + h, passed so that a step cut to land on t_end ends exactly there.
#[inline]
fn stages<T: Tableau<S, W>, Y: OdeSystem<N>, const N: usize, const S: usize, const W: usize>(
    sys: &Y,
    t: f64,
    x: &SVector<f64, N>,
    h: f64,
    t_new: f64,
    k: &mut [SVector<f64, N>; S],
) -> SVector<f64, N> {
    for s in 1..S - 1 {
        let mut dx = SVector::<f64, N>::zeros();
        for (j, a) in T::A[s].iter().enumerate().take(s) {
            if *a != 0.0 {
                dx += *a * k[j];
            }
        }
        let (_, tail) = k.split_at_mut(s);
        sys.rhs(t + T::C[s] * h, &(x + h * dx), &mut tail[0]);
    }
    let mut dx = SVector::<f64, N>::zeros();
    for (j, b) in T::B.iter().enumerate() {
        if *b != 0.0 {
            dx += *b * k[j];
        }
    }
    let x_new = x + h * dx;
    let (_, tail) = k.split_at_mut(S - 1);
    sys.rhs(t_new, &x_new, &mut tail[0]);
    x_new
}

/// One step of size h with no error control (order tests): x(t + h) and x(t + theta h) from the
/// dense output.
pub fn fixed_step<
    T: Tableau<S, W>,
    Y: OdeSystem<N>,
    const N: usize,
    const S: usize,
    const W: usize,
>(
    sys: &Y,
    t: f64,
    x: &SVector<f64, N>,
    h: f64,
    theta: f64,
) -> (SVector<f64, N>, SVector<f64, N>) {
    let mut k = [SVector::<f64, N>::zeros(); S];
    let mut work = [SVector::<f64, N>::zeros(); W];
    sys.rhs(t, x, &mut k[0]);
    let x_new = stages::<T, Y, N, S, W>(sys, t, x, h, t + h, &mut k);
    T::prepare_dense(sys, t, h, x, &x_new, &k, &mut work);
    (x_new, T::dense(theta, h, x, &k, &work))
}

/// Settings of an adaptive run with tableau T.
#[derive(Debug, Clone, Copy)]
pub struct Erk<T> {
    pub rtol: f64,
    pub atol: f64,
    pub max_steps: usize,
    /// initial step; None: Hairer's selection as in scipy
    pub h0: Option<f64>,
    tableau: PhantomData<T>,
}

impl<T> Erk<T> {
    pub fn new(rtol: f64, atol: f64, max_steps: usize) -> Self {
        Erk {
            rtol,
            atol,
            max_steps,
            h0: None,
            tableau: PhantomData,
        }
    }

    /// The step-size controller of this run (error exponent of T).
    #[inline(always)]
    pub fn controller<const S: usize, const W: usize>(&self) -> StepSizeController
    where
        T: Tableau<S, W>,
    {
        StepSizeController { rtol: self.rtol, atol: self.atol, err_exp: T::ERR_EXP }
    }
}

/// An integration in progress: the state, the FSAL stage, the step size and the statistics.
/// The hybrid loop keeps one across events, so the step size carries over a torque jump.
#[derive(Debug, Clone)]
pub struct ErkRun<T, const N: usize, const S: usize, const W: usize> {
    pub t: f64,
    pub x: SVector<f64, N>,
    k: [SVector<f64, N>; S],
    work: [SVector<f64, N>; W],
    pub h: f64,
    pub stats: Stats,
    steps: usize,
    tableau: PhantomData<T>,
}

impl<T: Tableau<S, W>, const N: usize, const S: usize, const W: usize> ErkRun<T, N, S, W> {
    /// Starts at (t0, x0): evaluates f(t0, x0) and chooses the first step (unless `h0` is set).
    pub fn start<Y: OdeSystem<N>>(cfg: &Erk<T>, sys: &Y, t0: f64, x0: &SVector<f64, N>) -> Self {
        let mut stats = Stats::default();
        let mut k = [SVector::<f64, N>::zeros(); S];
        sys.rhs(t0, x0, &mut k[0]);
        stats.n_rhs += 1;
        let h = match cfg.h0 {
            Some(h) => h,
            None => cfg.controller().initial_step(sys, t0, x0, &k[0].clone(), &mut stats),
        };
        ErkRun {
            t: t0,
            x: *x0,
            k,
            work: [SVector::<f64, N>::zeros(); W],
            h,
            stats,
            steps: 0,
            tableau: PhantomData,
        }
    }

    /// The right-hand side changed at t (a new held input): the FSAL stage is re-evaluated.
    pub fn restart<Y: OdeSystem<N>>(&mut self, sys: &Y) {
        sys.rhs(self.t, &self.x, &mut self.k[0]);
        self.stats.n_rhs += 1;
    }

    /// Integrates to `t_end` exactly, never past it. Output times t_out[*next_out..] that fall in
    /// (t, t_end) are served by dense output (t_end itself too when `observe_end`).
    #[allow(clippy::too_many_arguments)]
    #[inline]
    pub fn advance<Y: OdeSystem<N>>(
        &mut self,
        cfg: &Erk<T>,
        sys: &Y,
        t_end: f64,
        t_out: &[f64],
        next_out: &mut usize,
        observe_end: bool,
        observe: &mut dyn FnMut(usize, f64, &SVector<f64, N>),
        progress: &mut dyn FnMut(f64) -> bool,
    ) -> Result<(), Stopped> {
        let k = &mut self.k;
        let mut t = self.t;
        let mut x = self.x;
        let mut h = self.h;
        let stats = &mut self.stats;
        let ctl = cfg.controller();
        while t < t_end {
            let min_step = 10.0 * ((t.abs() * f64::EPSILON).max(f64::MIN_POSITIVE));
            let mut rejected = false;
            // try steps until one is accepted
            let (x_new, t_new) = loop {
                if self.steps >= cfg.max_steps {
                    let steps = self.steps;
                    self.t = t;
                    self.x = x;
                    return Err(Stopped {
                        reason: Divergence::MaxSteps { steps },
                        t,
                        stats: *stats,
                    });
                }
                // NaN-safe: a NaN step size (non-finite derivatives at the start) collapses too
                if !(h >= min_step) {
                    self.t = t;
                    self.x = x;
                    return Err(Stopped {
                        reason: Divergence::StepSizeCollapse { h },
                        t,
                        stats: *stats,
                    });
                }
                self.steps += 1;
                let mut h_try = h;
                let mut t_new = t + h_try;
                if t_new >= t_end {
                    t_new = t_end;
                    h_try = t_end - t;
                }
                let x_new = stages::<T, Y, N, S, W>(sys, t, &x, h_try, t_new, k);
                stats.n_rhs += S - 1;
                let err_norm = T::err_norm(k, h_try, &ctl.scale(&x, &x_new));
                if StepSizeController::accepts(err_norm) {
                    stats.record(h_try);
                    h = ctl.after_accept(h, h_try, err_norm, rejected);
                    break (x_new, t_new);
                }
                stats.n_rejected += 1;
                rejected = true;
                // a long run of rejections still sees interrupts
                if stats.n_rejected % 64 == 0 && !progress(t) {
                    self.t = t;
                    self.x = x;
                    return Err(Stopped {
                        reason: Divergence::Interrupted,
                        t,
                        stats: *stats,
                    });
                }
                h = ctl.after_reject(h_try, err_norm);
            };
            // dense output on (t, t_new]
            let h_step = t_new - t;
            let mut prepared = false;
            while *next_out < t_out.len()
                && (t_out[*next_out] < t_new || (observe_end && t_out[*next_out] == t_new))
            {
                let to = t_out[*next_out];
                let xs = if to == t_new {
                    x_new
                } else {
                    if !prepared {
                        stats.n_rhs +=
                            T::prepare_dense(sys, t, h_step, &x, &x_new, k, &mut self.work);
                        prepared = true;
                    }
                    T::dense((to - t) / h_step, h_step, &x, k, &self.work)
                };
                observe(*next_out, to, &xs);
                *next_out += 1;
            }
            t = t_new;
            x = x_new;
            k[0] = k[S - 1];
            if let Some(reason) = stop_after_step(sys, t, &x, progress) {
                self.t = t;
                self.x = x;
                self.h = h;
                return Err(Stopped {
                    reason,
                    t,
                    stats: *stats,
                });
            }
        }
        self.t = t;
        self.x = x;
        self.h = h;
        Ok(())
    }
}

/// A whole run over an output grid with tableau T (S stage slots, W dense-output vectors).
pub(super) fn integrate<
    T: Tableau<S, W>,
    Y: OdeSystem<N>,
    const N: usize,
    const S: usize,
    const W: usize,
>(
    cfg: &Erk<T>,
    sys: &Y,
    t0: f64,
    x0: &SVector<f64, N>,
    t_out: &[f64],
    observe: &mut dyn FnMut(usize, f64, &SVector<f64, N>),
    progress: &mut dyn FnMut(f64) -> bool,
) -> Result<Stats, Stopped> {
    let t_end = match t_out.last() {
        Some(&t) => t,
        None => return Ok(Stats::default()),
    };
    let mut run = ErkRun::<T, N, S, W>::start(cfg, sys, t0, x0);
    let mut next_out = observe_start(t0, x0, t_out, observe);
    run.advance(
        cfg,
        sys,
        t_end,
        t_out,
        &mut next_out,
        true,
        observe,
        progress,
    )?;
    Ok(run.stats)
}

/// `Integrator` for a tableau type with its stage and work counts.
macro_rules! integrator_for {
    ($tab:ty, $s:expr, $w:expr) => {
        impl<const N: usize> $crate::integrate::Integrator<N>
            for $crate::integrate::erk::Erk<$tab>
        {
            fn integrate<Y: $crate::integrate::OdeSystem<N>>(
                &mut self,
                sys: &Y,
                t0: f64,
                x0: &nalgebra::SVector<f64, N>,
                t_out: &[f64],
                observe: &mut dyn FnMut(usize, f64, &nalgebra::SVector<f64, N>),
                progress: &mut dyn FnMut(f64) -> bool,
            ) -> Result<$crate::integrate::Stats, $crate::integrate::Stopped> {
                $crate::integrate::erk::integrate::<$tab, Y, N, $s, $w>(
                    self, sys, t0, x0, t_out, observe, progress,
                )
            }
        }
    };
}
pub(super) use integrator_for;
