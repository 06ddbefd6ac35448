//! The multistep engine of `adams.rs` and `bdf.rs`, and LSODA's automatic switching between them
//! (Petzold, "Automatic selection of methods for solving stiff and nonstiff systems of ordinary
//! differential equations", SIAM J. Sci. Stat. Comput. 4, 1983; Hindmarsh's LSODA, dstoda).
//!
//! Both methods keep the backward differences D of one polynomial at spacing h (Shampine and
//! Reichelt 1997, Sec. 2.2), rescaled by R U when h changes; a switch keeps D and the order
//! (at most 5 for BDF). Step and order: after q + 1 steps at one size, the orders q - 1, q, q + 1
//! are compared by the step each allows, err_k^(-1/(k+1)) (scipy's BDF rule); LSODA bounds the
//! Adams steps by stability, h <= SM1[q - 1] / L with L the iteration's Lipschitz estimate.
//!
//! Switching (`Family::Lsoda`, at most once per 20 steps, as LSODA's icount):
//! - Adams -> BDF when the Adams step is bounded by stability and the step BDF would allow at the
//!   same order (the same error estimate times C_bdf / C_adams) is at least RATIO = 5 times it;
//! - BDF -> Adams when the Adams step (the error estimate times C_adams / C_bdf, bounded by
//!   stability with L = ||J|| in the weighted max norm, LSODA's pdnorm) is at least BDF's.
//! Dense output is the polynomial of D; failures and interrupts are the explicit pairs'.
//! Everything lives on the stack: a step does no heap allocation.

use super::bdf::{self, change_d, Implicit, NEWTON_MAXITER};
use super::step_size::{rms_scaled, StepSizeController};
use super::{adams, observe_start, stop_after_step, Integrator, OdeSystem, Stats, Stopped};
use crate::error::Divergence;
use nalgebra::SVector;

const MIN_FACTOR: f64 = 0.2;
const MAX_FACTOR: f64 = 10.0;
/// Differences kept: orders 0..=adams::MAX_ORDER + 2.
const ND: usize = adams::MAX_ORDER + 3;
/// The step advantage BDF needs to be chosen over Adams (LSODA's ratio).
const RATIO: f64 = 5.0;
/// Steps between switches (LSODA's icount).
const STEPS_BETWEEN_SWITCHES: usize = 20;
/// The fraction of LSODA's stability bound SM1 / L the Adams steps keep to.
const STAB_MARGIN: f64 = 0.5;

/// Which methods a run uses.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Family {
    /// Adams-Moulton 1-12, functional iteration
    Adams,
    /// BDF/NDF 1-5, simplified Newton
    Bdf,
    /// Adams and BDF with LSODA's switching, starting with Adams
    Lsoda,
}

/// Settings of a multistep run (the explicit pairs' fields: tolerances, step budget, first step).
#[derive(Debug, Clone, Copy)]
pub struct Multistep {
    pub rtol: f64,
    pub atol: f64,
    pub max_steps: usize,
    /// initial step; None: Hairer's selection for order 1
    pub h0: Option<f64>,
    /// BDF: keep the LU across step-size and order changes by CVODE's rule (false: refactor at
    /// every change, as scipy's BDF)
    pub reuse_lu: bool,
    pub family: Family,
}

impl Multistep {
    /// BDF (as `Bdf::new`).
    pub fn new(rtol: f64, atol: f64, max_steps: usize) -> Self {
        Multistep { rtol, atol, max_steps, h0: None, reuse_lu: true, family: Family::Bdf }
    }

    pub fn adams(rtol: f64, atol: f64, max_steps: usize) -> Self {
        Multistep { family: Family::Adams, ..Self::new(rtol, atol, max_steps) }
    }

    pub fn lsoda(rtol: f64, atol: f64, max_steps: usize) -> Self {
        Multistep { family: Family::Lsoda, ..Self::new(rtol, atol, max_steps) }
    }
}

/// A multistep integration in progress: the differences D, order, step size, the phase (Adams or
/// BDF) and each method's iteration state.
#[derive(Debug, Clone)]
pub struct MultistepRun<const N: usize> {
    pub t: f64,
    d: [SVector<f64, N>; ND],
    pub order: usize,
    pub h: f64,
    /// the current phase: Adams (true) or BDF
    pub adams: bool,
    n_equal_steps: usize,
    steps_since_switch: usize,
    imp: Implicit<N>,
    it: adams::Iteration,
    pub stats: Stats,
    steps: usize,
    bdf_co: bdf::Coeffs,
    adams_co: adams::Coeffs,
}

/// err^(-1/(order+1)): the step factor an error estimate allows at that order.
fn allowed(err: f64, order: usize) -> f64 {
    err.powf(-1.0 / (order as f64 + 1.0))
}

impl<const N: usize> MultistepRun<N> {
    /// Starts at (t0, x0) at order 1: f(t0, x0), the first step (unless `h0` is set) and, for BDF,
    /// the Jacobian.
    pub fn start<Y: OdeSystem<N>>(cfg: &Multistep, sys: &Y, t0: f64, x0: &SVector<f64, N>) -> Self {
        let mut stats = Stats::default();
        let mut f0 = SVector::<f64, N>::zeros();
        sys.rhs(t0, x0, &mut f0);
        stats.n_rhs += 1;
        let h = match cfg.h0 {
            Some(h) => h,
            // the order-1 error estimator: exponent 1/2
            None => StepSizeController { rtol: cfg.rtol, atol: cfg.atol, err_exp: 0.5 }.initial_step(sys, t0, x0, &f0, &mut stats),
        };
        let mut d = [SVector::<f64, N>::zeros(); ND];
        d[0] = *x0;
        d[1] = f0 * h;
        let adams = cfg.family != Family::Bdf;
        let mut imp = Implicit::new();
        if !adams {
            imp.evaluate(sys, t0, x0, &f0, &mut stats);
        }
        MultistepRun { t: t0, d, order: 1, h, adams, n_equal_steps: 0, steps_since_switch: 0, imp, it: adams::Iteration::new(), stats, steps: 0, bdf_co: bdf::Coeffs::new(), adams_co: adams::Coeffs::new() }
    }

    /// The current solution x(t).
    pub fn x(&self) -> SVector<f64, N> {
        self.d[0]
    }

    /// x(to) from the polynomial of D (to in the last step, t - h <= to <= t).
    pub fn dense(&self, to: f64) -> SVector<f64, N> {
        let mut x = self.d[0];
        let mut p = 1.0;
        for k in 1..=self.order {
            // (to - t_{k-1}) / (k h) with t_{k-1} = t - (k - 1) h
            p *= (to - (self.t - (k - 1) as f64 * self.h)) / (k as f64 * self.h);
            x += p * self.d[k];
        }
        x
    }

    /// The error constant of the current method at order k.
    fn error_const(&self, k: usize) -> f64 {
        if self.adams {
            self.adams_co.error_const[k]
        } else {
            self.bdf_co.error_const[k]
        }
    }

    fn max_order(&self) -> usize {
        if self.adams {
            adams::MAX_ORDER
        } else {
            bdf::MAX_ORDER
        }
    }

    /// D and h for a step factor, counting from the next step.
    fn rescale(&mut self, factor: f64) {
        self.h *= factor;
        change_d(&mut self.d, self.order, factor);
        self.n_equal_steps = 0;
    }

    /// A new step size or order chosen: scipy's rule refactors the LU (CVODE's decides by c).
    fn new_size(&mut self, cfg: &Multistep, factor: f64) {
        self.rescale(factor);
        if !cfg.reuse_lu {
            self.imp.lu = None;
        }
    }

    fn stopped(&self, reason: Divergence) -> Stopped {
        Stopped { reason, t: self.t, stats: self.stats }
    }

    /// Petzold's test after an accepted step with error estimate `err` (LSODA, dstoda): Some(step
    /// factor) when the run switches method (the phase is then switched).
    fn switch<Y: OdeSystem<N>>(&mut self, sys: &Y, err: f64, x_new: &SVector<f64, N>, scale: &SVector<f64, N>, safety: f64) -> Option<f64> {
        let q = self.order;
        if q > bdf::MAX_ORDER {
            return None;
        }
        let (c_adams, c_bdf) = (self.adams_co.error_const[q], self.bdf_co.error_const[q]);
        if self.adams {
            let pdh = self.it.pdlast * self.h;
            if pdh == 0.0 {
                return None;
            }
            let rh1 = safety * allowed(err, q);
            let rh1_stab = STAB_MARGIN * adams::SM1[q - 1] / pdh;
            let rh2 = safety * allowed(err * c_bdf / c_adams, q);
            if rh1_stab >= rh1 || rh2 < RATIO * rh1_stab {
                return None;
            }
            // BDF needs the Jacobian at the new point
            let mut f = SVector::<f64, N>::zeros();
            sys.rhs(self.t, x_new, &mut f);
            self.stats.n_rhs += 1;
            self.imp.evaluate(sys, self.t, x_new, &f, &mut self.stats);
            self.adams = false;
            Some(rh2)
        } else {
            // ||J|| in the weighted max norm: max_i sum_j |J_ij| s_j / s_i
            let jac = &self.imp.jac;
            let pdnorm = (0..N).map(|i| (0..N).map(|j| jac[(i, j)].abs() * scale[j]).sum::<f64>() / scale[i]).fold(0.0, f64::max);
            let rh2 = safety * allowed(err, q);
            let mut rh1 = safety * allowed(err * c_adams / c_bdf, q);
            let pdh = pdnorm * self.h;
            if pdh * rh1 > 1e-5 {
                rh1 = rh1.min(STAB_MARGIN * adams::SM1[q - 1] / pdh);
            }
            if rh1 < rh2 {
                return None;
            }
            self.adams = true;
            self.it = adams::Iteration::new();
            Some(rh1)
        }
    }

    /// Integrates to `t_end` exactly, never past it. Output times t_out[*next_out..] in (t, t_end)
    /// are served by dense output (t_end itself too when `observe_end`).
    #[allow(clippy::too_many_arguments)]
    pub fn advance<Y: OdeSystem<N>>(
        &mut self,
        cfg: &Multistep,
        sys: &Y,
        t_end: f64,
        t_out: &[f64],
        next_out: &mut usize,
        observe_end: bool,
        observe: &mut dyn FnMut(usize, f64, &SVector<f64, N>),
        progress: &mut dyn FnMut(f64) -> bool,
    ) -> Result<(), Stopped> {
        let (rtol, atol) = (cfg.rtol, cfg.atol);
        while self.t < t_end {
            let t = self.t;
            let min_step = 10.0 * ((t.abs() * f64::EPSILON).max(f64::MIN_POSITIVE));
            let order = self.order;
            self.imp.new_step();
            let mut rejected = 0usize;
            // try steps until one is accepted
            let (x_new, corr, t_new, safety, err_norm, scale) = loop {
                if self.steps >= cfg.max_steps {
                    return Err(self.stopped(Divergence::MaxSteps { steps: self.steps }));
                }
                // NaN-safe: a NaN step size collapses too
                if !(self.h >= min_step) {
                    return Err(self.stopped(Divergence::StepSizeCollapse { h: self.h }));
                }
                self.steps += 1;
                let mut t_new = t + self.h;
                if t_new >= t_end {
                    t_new = t_end;
                    self.new_size(cfg, (t_end - t) / self.h);
                    self.h = t_end - t;
                }
                let h = t_new - t;
                let (x_predict, hdp) = adams::predict(&self.adams_co, &self.d, order);
                let scale_p = x_predict.map(|v| atol + rtol * v.abs());
                let (corrected, maxit, fail_factor) = if self.adams {
                    (adams::correct(sys, &self.adams_co, order, t_new, h, &x_predict, &hdp, &scale_p, &mut self.it, &mut self.stats), adams::MAXCOR, 0.25)
                } else {
                    (self.imp.correct(sys, &self.bdf_co, &self.d, order, t_new, h, &x_predict, &scale_p, rtol, cfg.reuse_lu, &mut self.stats), NEWTON_MAXITER, 0.5)
                };
                let accepted = match corrected {
                    // no convergence (BDF: with a fresh Jacobian): a smaller step (LSODE: h / 4
                    // for Adams; scipy: h / 2 for BDF)
                    None => {
                        self.rescale(fail_factor);
                        self.imp.lu = None;
                        None
                    }
                    Some((x, corr, n_iter)) => {
                        let safety = 0.9 * (2 * maxit + 1) as f64 / (2 * maxit + n_iter) as f64;
                        let scale = x.map(|v| atol + rtol * v.abs());
                        let err_norm = self.error_const(order) * rms_scaled(&corr, &scale);
                        if StepSizeController::accepts(err_norm) {
                            Some((x, corr, t_new, safety, err_norm, scale))
                        } else {
                            let factor = if err_norm.is_finite() { MIN_FACTOR.max(safety * allowed(err_norm, order)) } else { MIN_FACTOR };
                            // BDF: Newton converged, the LU is kept (modified Newton tolerates the older c)
                            self.rescale(factor);
                            None
                        }
                    }
                };
                if let Some(a) = accepted {
                    self.stats.record(h);
                    self.imp.steps_lu += 1;
                    break a;
                }
                self.stats.n_rejected += 1;
                rejected += 1;
                // a long run of rejections still sees interrupts
                if rejected % 64 == 0 && !progress(t) {
                    return Err(self.stopped(Divergence::Interrupted));
                }
            };
            // the differences of the new point
            if self.adams {
                adams::update(&self.adams_co, &mut self.d, order, &corr);
            } else {
                // scipy's update of D: x_new - x_predict joins every difference
                self.d[order + 2] = corr - self.d[order + 1];
                self.d[order + 1] = corr;
                for i in (0..=order).rev() {
                    let next = self.d[i + 1];
                    self.d[i] += next;
                }
            }
            self.t = t_new;
            self.n_equal_steps += 1;
            self.steps_since_switch += 1;
            let switched = if cfg.family == Family::Lsoda && self.steps_since_switch >= STEPS_BETWEEN_SWITCHES { self.switch(sys, err_norm, &x_new, &scale, safety) } else { None };
            if let Some(factor) = switched {
                self.order = order.min(self.max_order());
                self.new_size(cfg, MAX_FACTOR.min(factor));
                self.steps_since_switch = 0;
                self.stats.n_switches += 1;
            } else if self.n_equal_steps > order {
                // order and step for the next step, once order + 1 steps were taken at this size
                let err_m = if order > 1 { self.error_const(order - 1) * rms_scaled(&self.d[order], &scale) } else { f64::INFINITY };
                let err_p = if order < self.max_order() { self.error_const(order + 1) * rms_scaled(&self.d[order + 2], &scale) } else { f64::INFINITY };
                let norms = [err_m, err_norm, err_p];
                let mut best = 0;
                let mut best_factor = f64::NEG_INFINITY;
                for (i, n) in norms.iter().enumerate() {
                    let mut f = allowed(*n, order + i - 1);
                    // LSODA: the Adams step within its stability region (Adams alone, LSODE's
                    // non-stiff mode, has no bound)
                    if cfg.family == Family::Lsoda && self.adams && self.it.pdlast > 0.0 && i + order > 1 {
                        f = f.min(STAB_MARGIN * adams::SM1[order + i - 2] / (self.it.pdlast * self.h) / safety);
                    }
                    if f > best_factor {
                        best_factor = f;
                        best = i;
                    }
                }
                self.order = order + best - 1;
                self.new_size(cfg, MAX_FACTOR.min(safety * best_factor));
            }
            // dense output on (t, t_new]: the polynomial of D (unchanged by the rescaling)
            while *next_out < t_out.len() && (t_out[*next_out] < t_new || (observe_end && t_out[*next_out] == t_new)) {
                let to = t_out[*next_out];
                let xs = if to == t_new { x_new } else { self.dense(to) };
                observe(*next_out, to, &xs);
                *next_out += 1;
            }
            if let Some(reason) = stop_after_step(sys, t_new, &x_new, progress) {
                return Err(self.stopped(reason));
            }
        }
        Ok(())
    }
}

impl<const N: usize> Integrator<N> for Multistep {
    fn integrate<Y: OdeSystem<N>>(
        &mut self,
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
        let mut next_out = observe_start(t0, x0, t_out, observe);
        if next_out == t_out.len() {
            return Ok(Stats::default());
        }
        let mut run = MultistepRun::<N>::start(self, sys, t0, x0);
        run.advance(self, sys, t_end, t_out, &mut next_out, true, observe, progress)?;
        Ok(run.stats)
    }
}
