//! Variable-order (1-5), variable-step BDF in the quasi-constant step-size form of Shampine and
//! Reichelt, "The MATLAB ODE Suite" (SIAM J. Sci. Comput. 18, 1997; ode15s), as scipy's `BDF`:
//! the solution's backward differences D at spacing h, rescaled exactly when h changes
//! (`change_d`, their R U of Sec. 2.2); the NDF modification kappa of their Table 1; a simplified
//! Newton iteration on I - c J, c = h / alpha_k, whose LU is kept while the step size and order
//! stay and reused after a rejection; the Jacobian re-evaluated only when Newton fails to converge.
//! Dense output is the interpolating polynomial of D. Failure and interrupt behaviour are the
//! explicit pairs' (`erk`). Everything lives on the stack: a step does no heap allocation.

use super::step_size::{rms_scaled, StepSizeController};
use super::{finite, observe_start, stop_after_step, Integrator, OdeSystem, Stats, Stopped};
use crate::error::Divergence;
use nalgebra::{SMatrix, SVector};

/// Highest order.
pub const MAX_ORDER: usize = 5;
/// Newton iterations per attempt.
const NEWTON_MAXITER: usize = 4;
const MIN_FACTOR: f64 = 0.2;
const MAX_FACTOR: f64 = 10.0;
/// NDF coefficients kappa_k (Shampine and Reichelt, Table 1; kappa_5 = 0: BDF5).
const KAPPA: [f64; MAX_ORDER + 1] = [0.0, -0.1850, -1.0 / 9.0, -0.0823, -0.0415, 0.0];
/// Backward differences kept: orders 0..=MAX_ORDER + 2.
const ND: usize = MAX_ORDER + 3;

/// gamma_k = sum_{j <= k} 1/j, alpha_k = (1 - kappa_k) gamma_k, and the error constants
/// kappa_k gamma_k + 1/(k + 1).
#[derive(Debug, Clone, Copy)]
struct Coeffs {
    gamma: [f64; MAX_ORDER + 2],
    alpha: [f64; MAX_ORDER + 2],
    error_const: [f64; MAX_ORDER + 2],
}

impl Coeffs {
    fn new() -> Self {
        let mut gamma = [0.0; MAX_ORDER + 2];
        let mut alpha = [0.0; MAX_ORDER + 2];
        let mut error_const = [0.0; MAX_ORDER + 2];
        for k in 0..MAX_ORDER + 2 {
            let kappa = if k <= MAX_ORDER { KAPPA[k] } else { 0.0 };
            if k > 0 {
                gamma[k] = gamma[k - 1] + 1.0 / k as f64;
            }
            alpha[k] = (1.0 - kappa) * gamma[k];
            error_const[k] = kappa * gamma[k] + 1.0 / (k + 1) as f64;
        }
        Coeffs { gamma, alpha, error_const }
    }
}

/// R(order, factor): R[i][j] = prod_{r=1..i} (r - 1 - factor j) / r (Shampine and Reichelt, (2.5)).
fn r_matrix(order: usize, factor: f64) -> [[f64; MAX_ORDER + 1]; MAX_ORDER + 1] {
    let mut r = [[0.0; MAX_ORDER + 1]; MAX_ORDER + 1];
    for j in 0..=order {
        r[0][j] = 1.0;
    }
    for i in 1..=order {
        for j in 1..=order {
            r[i][j] = r[i - 1][j] * ((i as f64 - 1.0 - factor * j as f64) / i as f64);
        }
    }
    r
}

/// The differences D[0..=order] for the step size h factor: D <- (R U)^T D.
fn change_d<const N: usize>(d: &mut [SVector<f64, N>; ND], order: usize, factor: f64) {
    let r = r_matrix(order, factor);
    let u = r_matrix(order, 1.0);
    let mut ru = [[0.0; MAX_ORDER + 1]; MAX_ORDER + 1];
    for i in 0..=order {
        for j in 0..=order {
            ru[i][j] = (0..=order).map(|k| r[i][k] * u[k][j]).sum();
        }
    }
    let mut new = [SVector::<f64, N>::zeros(); MAX_ORDER + 1];
    for (j, nj) in new.iter_mut().enumerate().take(order + 1) {
        for (i, di) in d.iter().enumerate().take(order + 1) {
            *nj += ru[i][j] * di;
        }
    }
    d[..=order].copy_from_slice(&new[..=order]);
}

/// LU factors with partial pivoting of an N x N matrix (nalgebra's LU needs typenum bounds a
/// generic const N does not meet), rows stored contiguously so the inner loops vectorize: L below
/// the diagonal (unit diagonal), U on and above.
#[derive(Debug, Clone, Copy)]
pub struct Lu<const N: usize> {
    rows: [[f64; N]; N],
    piv: [usize; N],
}

impl<const N: usize> Lu<N> {
    /// The factors of `a`; None when a pivot is zero or not finite (singular).
    pub fn new(a: SMatrix<f64, N, N>) -> Option<Self> {
        let mut rows = [[0.0; N]; N];
        for (i, row) in rows.iter_mut().enumerate() {
            for (j, v) in row.iter_mut().enumerate() {
                *v = a[(i, j)];
            }
        }
        let mut piv = [0usize; N];
        for k in 0..N {
            let mut p = k;
            for i in k + 1..N {
                if rows[i][k].abs() > rows[p][k].abs() {
                    p = i;
                }
            }
            piv[k] = p;
            if rows[p][k] == 0.0 || !rows[p][k].is_finite() {
                return None;
            }
            rows.swap(p, k);
            let (top, rest) = rows.split_at_mut(k + 1);
            let pivot_row = &top[k];
            let inv = 1.0 / pivot_row[k];
            for row in rest.iter_mut() {
                let l = row[k] * inv;
                row[k] = l;
                if l != 0.0 {
                    for (r, p) in row[k + 1..].iter_mut().zip(&pivot_row[k + 1..]) {
                        *r -= l * p;
                    }
                }
            }
        }
        Some(Lu { rows, piv })
    }

    /// x with A x = b.
    pub fn solve(&self, b: &SVector<f64, N>) -> SVector<f64, N> {
        let mut x = [0.0; N];
        x.copy_from_slice(b.as_slice());
        for k in 0..N {
            x.swap(k, self.piv[k]);
        }
        for i in 0..N {
            let s: f64 = self.rows[i][..i].iter().zip(&x[..i]).map(|(l, v)| l * v).sum();
            x[i] -= s;
        }
        for i in (0..N).rev() {
            let s: f64 = self.rows[i][i + 1..].iter().zip(&x[i + 1..]).map(|(u, v)| u * v).sum();
            x[i] = (x[i] - s) / self.rows[i][i];
        }
        SVector::<f64, N>::from_column_slice(&x)
    }
}

/// Forward-difference Jacobian of f at (t, x) with f0 = f(t, x): N RHS evaluations.
pub fn fd_jacobian<const N: usize, Y: OdeSystem<N> + ?Sized>(sys: &Y, t: f64, x: &SVector<f64, N>, f0: &SVector<f64, N>, jac: &mut SMatrix<f64, N, N>) {
    let mut xp = *x;
    let mut fp = SVector::<f64, N>::zeros();
    for j in 0..N {
        let dx = f64::EPSILON.sqrt() * x[j].abs().max(1.0);
        xp[j] = x[j] + dx;
        let dx = xp[j] - x[j];
        sys.rhs(t, &xp, &mut fp);
        jac.set_column(j, &((fp - f0) / dx));
        xp[j] = x[j];
    }
}

/// Settings of a BDF run (the explicit pairs' fields: tolerances, step budget, first step).
#[derive(Debug, Clone, Copy)]
pub struct Bdf {
    pub rtol: f64,
    pub atol: f64,
    pub max_steps: usize,
    /// initial step; None: Hairer's selection for order 1
    pub h0: Option<f64>,
    /// keep the LU across step-size and order changes by CVODE's rule (false: refactor at every
    /// change, as scipy's BDF)
    pub reuse_lu: bool,
}

impl Bdf {
    pub fn new(rtol: f64, atol: f64, max_steps: usize) -> Self {
        Bdf { rtol, atol, max_steps, h0: None, reuse_lu: true }
    }

    /// Newton's tolerance (on the scaled increment), as scipy's: max(10 eps / rtol, min(0.03, rtol^0.5)).
    fn newton_tol(&self) -> f64 {
        (10.0 * f64::EPSILON / self.rtol).max(0.03f64.min(self.rtol.sqrt()))
    }
}

/// A BDF integration in progress: the differences D, order, step size, Jacobian and its LU.
#[derive(Debug, Clone)]
pub struct BdfRun<const N: usize> {
    pub t: f64,
    d: [SVector<f64, N>; ND],
    pub order: usize,
    pub h: f64,
    n_equal_steps: usize,
    jac: SMatrix<f64, N, N>,
    lu: Option<Lu<N>>,
    /// c = h / alpha_k of the factored matrix, and the steps since it was factored
    c_lu: f64,
    steps_lu: usize,
    pub stats: Stats,
    steps: usize,
    coeffs: Coeffs,
}

/// Outcome of one simplified Newton iteration.
struct Newton<const N: usize> {
    converged: bool,
    n_iter: usize,
    x: SVector<f64, N>,
    d: SVector<f64, N>,
}

impl<const N: usize> BdfRun<N> {
    /// Starts at (t0, x0): f(t0, x0), the first step (unless `h0` is set) and the Jacobian.
    pub fn start<Y: OdeSystem<N>>(cfg: &Bdf, sys: &Y, t0: f64, x0: &SVector<f64, N>) -> Self {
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
        let mut jac = SMatrix::<f64, N, N>::zeros();
        stats.n_rhs += sys.jacobian(t0, x0, &f0, &mut jac);
        stats.n_jac = 1;
        BdfRun { t: t0, d, order: 1, h, n_equal_steps: 0, jac, lu: None, c_lu: f64::NAN, steps_lu: 0, stats, steps: 0, coeffs: Coeffs::new() }
    }

    /// The current solution x(t).
    pub fn x(&self) -> SVector<f64, N> {
        self.d[0]
    }

    /// x(to) from the interpolating polynomial of D (to in the last step, t - h <= to <= t).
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

    /// The simplified Newton iteration for x_new = x_predict + d at t_new (scipy's solve_bdf_system).
    #[allow(clippy::too_many_arguments)]
    fn newton<Y: OdeSystem<N>>(sys: &Y, t_new: f64, x_predict: &SVector<f64, N>, c: f64, psi: &SVector<f64, N>, lu: &Lu<N>, gamrat: f64, scale: &SVector<f64, N>, tol: f64, stats: &mut Stats) -> Newton<N> {
        let mut d = SVector::<f64, N>::zeros();
        let mut x = *x_predict;
        let mut dy_norm_old: Option<f64> = None;
        let mut f = SVector::<f64, N>::zeros();
        for k in 0..NEWTON_MAXITER {
            sys.rhs(t_new, &x, &mut f);
            stats.n_rhs += 1;
            if !finite(&f) {
                return Newton { converged: false, n_iter: k + 1, x, d };
            }
            let mut dy = lu.solve(&(c * f - psi - d));
            if gamrat != 1.0 {
                dy *= gamrat;
            }
            let dy_norm = rms_scaled(&dy, scale);
            let rate = dy_norm_old.map(|old| dy_norm / old);
            if let Some(rate) = rate {
                if rate >= 1.0 || rate.powi((NEWTON_MAXITER - k) as i32) / (1.0 - rate) * dy_norm > tol {
                    return Newton { converged: false, n_iter: k + 1, x, d };
                }
            }
            x += dy;
            d += dy;
            if dy_norm == 0.0 || rate.is_some_and(|rate| rate / (1.0 - rate) * dy_norm < tol) {
                return Newton { converged: true, n_iter: k + 1, x, d };
            }
            dy_norm_old = Some(dy_norm);
        }
        Newton { converged: false, n_iter: NEWTON_MAXITER, x, d }
    }

    fn stopped(&self, reason: Divergence) -> Stopped {
        Stopped { reason, t: self.t, stats: self.stats }
    }

    /// Integrates to `t_end` exactly, never past it. Output times t_out[*next_out..] in (t, t_end)
    /// are served by dense output (t_end itself too when `observe_end`).
    #[allow(clippy::too_many_arguments)]
    pub fn advance<Y: OdeSystem<N>>(
        &mut self,
        cfg: &Bdf,
        sys: &Y,
        t_end: f64,
        t_out: &[f64],
        next_out: &mut usize,
        observe_end: bool,
        observe: &mut dyn FnMut(usize, f64, &SVector<f64, N>),
        progress: &mut dyn FnMut(f64) -> bool,
    ) -> Result<(), Stopped> {
        let (rtol, atol) = (cfg.rtol, cfg.atol);
        let newton_tol = cfg.newton_tol();
        let co = self.coeffs;
        while self.t < t_end {
            let t = self.t;
            let min_step = 10.0 * ((t.abs() * f64::EPSILON).max(f64::MIN_POSITIVE));
            let order = self.order;
            let mut current_jac = false;
            let mut rejected = 0usize;
            // try steps until one is accepted
            let (x_new, d_corr, t_new, safety, err_norm, scale) = loop {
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
                    change_d(&mut self.d, order, (t_end - t) / self.h);
                    self.h = t_end - t;
                    self.n_equal_steps = 0;
                    if !cfg.reuse_lu {
                        self.lu = None;
                    }
                }
                let h = t_new - t;
                let mut x_predict = SVector::<f64, N>::zeros();
                for dk in &self.d[..=order] {
                    x_predict += dk;
                }
                let scale_p = x_predict.map(|v| atol + rtol * v.abs());
                let mut psi = SVector::<f64, N>::zeros();
                for k in 1..=order {
                    psi += co.gamma[k] * self.d[k];
                }
                psi /= co.alpha[order];
                let c = h / co.alpha[order];
                // CVODE's rule (Hindmarsh et al. 2005, Sec. 2.1): the LU of I - c_lu J serves while
                // c / c_lu stays within 30 % and for at most 20 steps; the Newton update is scaled by
                // 2 / (1 + c / c_lu) for the older c
                if cfg.reuse_lu && self.lu.is_some() && ((c / self.c_lu - 1.0).abs() > 0.3 || self.steps_lu >= 20) {
                    self.lu = None;
                }
                let nw = loop {
                    if self.lu.is_none() {
                        self.lu = Lu::new(SMatrix::<f64, N, N>::identity() - c * self.jac);
                        self.c_lu = c;
                        self.steps_lu = 0;
                        self.stats.n_lu += 1;
                    }
                    let gamrat = if cfg.reuse_lu { 2.0 / (1.0 + c / self.c_lu) } else { 1.0 };
                    // a singular iteration matrix counts as a failed iteration
                    let nw = match &self.lu {
                        Some(lu) => Self::newton(sys, t_new, &x_predict, c, &psi, lu, gamrat, &scale_p, newton_tol, &mut self.stats),
                        None => Newton { converged: false, n_iter: NEWTON_MAXITER, x: x_predict, d: SVector::zeros() },
                    };
                    if nw.converged || current_jac {
                        break nw;
                    }
                    // a kept LU of an older c failed: refactor with the Jacobian first
                    if cfg.reuse_lu && self.c_lu != c {
                        self.lu = None;
                        continue;
                    }
                    let mut f = SVector::<f64, N>::zeros();
                    sys.rhs(t_new, &x_predict, &mut f);
                    self.stats.n_rhs += 1 + sys.jacobian(t_new, &x_predict, &f, &mut self.jac);
                    self.stats.n_jac += 1;
                    self.lu = None;
                    current_jac = true;
                };
                let accepted = if !nw.converged {
                    // Newton failed with a fresh Jacobian: halve the step
                    self.h *= 0.5;
                    change_d(&mut self.d, order, 0.5);
                    self.n_equal_steps = 0;
                    self.lu = None;
                    None
                } else {
                    let safety = 0.9 * (2 * NEWTON_MAXITER + 1) as f64 / (2 * NEWTON_MAXITER + nw.n_iter) as f64;
                    let scale = nw.x.map(|v| atol + rtol * v.abs());
                    let err_norm = co.error_const[order] * rms_scaled(&nw.d, &scale);
                    if StepSizeController::accepts(err_norm) {
                        Some((nw.x, nw.d, t_new, safety, err_norm, scale))
                    } else {
                        let factor = if err_norm.is_finite() { MIN_FACTOR.max(safety * err_norm.powf(-1.0 / (order as f64 + 1.0))) } else { MIN_FACTOR };
                        self.h *= factor;
                        change_d(&mut self.d, order, factor);
                        self.n_equal_steps = 0;
                        // Newton converged: the LU is kept (modified Newton tolerates the older c)
                        None
                    }
                };
                if let Some(a) = accepted {
                    self.stats.record(h);
                    self.steps_lu += 1;
                    break a;
                }
                self.stats.n_rejected += 1;
                rejected += 1;
                // a long run of rejections still sees interrupts
                if rejected % 64 == 0 && !progress(t) {
                    return Err(self.stopped(Divergence::Interrupted));
                }
            };
            // the differences of the new point (scipy's update of D)
            self.n_equal_steps += 1;
            self.d[order + 2] = d_corr - self.d[order + 1];
            self.d[order + 1] = d_corr;
            for i in (0..=order).rev() {
                let next = self.d[i + 1];
                self.d[i] += next;
            }
            self.t = t_new;
            // order and step for the next step, once order + 1 steps were taken at this size
            if self.n_equal_steps >= order + 1 {
                let err_m = if order > 1 { co.error_const[order - 1] * rms_scaled(&self.d[order], &scale) } else { f64::INFINITY };
                let err_p = if order < MAX_ORDER { co.error_const[order + 1] * rms_scaled(&self.d[order + 2], &scale) } else { f64::INFINITY };
                let norms = [err_m, err_norm, err_p];
                let mut best = 0;
                let mut best_factor = f64::NEG_INFINITY;
                for (i, n) in norms.iter().enumerate() {
                    let f = n.powf(-1.0 / (order + i) as f64);
                    if f > best_factor {
                        best_factor = f;
                        best = i;
                    }
                }
                let new_order = order + best - 1;
                let factor = MAX_FACTOR.min(safety * best_factor);
                self.order = new_order;
                self.h *= factor;
                change_d(&mut self.d, new_order, factor);
                self.n_equal_steps = 0;
                if !cfg.reuse_lu {
                    self.lu = None;
                }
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

/// `n` steps of fixed size h at fixed order k = history.len() - 1 from the exact history
/// x(t0), x(t0 - h), ..., x(t0 - k h), Newton iterated to round-off with the Jacobian of each step
/// (order tests): x(t0 + n h).
pub fn fixed_steps<const N: usize, Y: OdeSystem<N>>(sys: &Y, t0: f64, h: f64, history: &[SVector<f64, N>], n: usize) -> SVector<f64, N> {
    let order = history.len() - 1;
    assert!((1..=MAX_ORDER).contains(&order), "order 1..=5");
    let co = Coeffs::new();
    // backward differences: D[j] = nabla^j x(t0)
    let mut d = [SVector::<f64, N>::zeros(); ND];
    let mut work: Vec<SVector<f64, N>> = history.to_vec();
    for dj in d.iter_mut().take(order + 1) {
        *dj = work[0];
        work = work.windows(2).map(|w| w[0] - w[1]).collect();
    }
    let mut t = t0;
    let mut f = SVector::<f64, N>::zeros();
    let mut jac = SMatrix::<f64, N, N>::zeros();
    for _ in 0..n {
        let t_new = t + h;
        let mut x = SVector::<f64, N>::zeros();
        for dk in &d[..=order] {
            x += dk;
        }
        let mut psi = SVector::<f64, N>::zeros();
        for k in 1..=order {
            psi += co.gamma[k] * d[k];
        }
        psi /= co.alpha[order];
        let c = h / co.alpha[order];
        let x_predict = x;
        let mut corr = SVector::<f64, N>::zeros();
        for _ in 0..50 {
            sys.rhs(t_new, &x, &mut f);
            sys.jacobian(t_new, &x, &f, &mut jac);
            let lu = Lu::new(SMatrix::<f64, N, N>::identity() - c * jac).expect("nonsingular");
            let dy = lu.solve(&(c * f - psi - corr));
            x += dy;
            corr += dy;
            if dy.abs().max() <= 1e-15 * x.abs().max().max(1.0) {
                break;
            }
        }
        debug_assert!((x - x_predict - corr).abs().max() < 1e-12);
        d[order + 2] = corr - d[order + 1];
        d[order + 1] = corr;
        for i in (0..=order).rev() {
            let next = d[i + 1];
            d[i] += next;
        }
        t = t_new;
    }
    d[0]
}

impl<const N: usize> Integrator<N> for Bdf {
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
        let mut run = BdfRun::<N>::start(self, sys, t0, x0);
        run.advance(self, sys, t_end, t_out, &mut next_out, true, observe, progress)?;
        Ok(run.stats)
    }
}
