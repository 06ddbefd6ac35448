//! Variable-order (1-5), variable-step BDF in the quasi-constant step-size form of Shampine and
//! Reichelt, "The MATLAB ODE Suite" (SIAM J. Sci. Comput. 18, 1997; ode15s), as scipy's `BDF`:
//! the solution's backward differences D at spacing h, rescaled exactly when h changes
//! (`change_d`, their R U of Sec. 2.2); the NDF modification kappa of their Table 1; a simplified
//! Newton iteration on I - c J, c = h / alpha_k, whose LU is kept while the step size and order
//! stay and reused after a rejection; the Jacobian re-evaluated only when Newton fails to converge.
//! This file holds the BDF corrector and its iteration matrix; the step loop, step and order
//! selection and dense output (the interpolating polynomial of D) are the multistep engine's
//! (`lsoda`), shared with Adams. Everything lives on the stack: a step does no heap allocation.

use super::adams;
use super::step_size::rms_scaled;
use super::{finite, OdeSystem, Stats};
use nalgebra::{SMatrix, SVector};

/// Highest order.
pub const MAX_ORDER: usize = 5;
/// Newton iterations per attempt.
pub(super) const NEWTON_MAXITER: usize = 4;
/// NDF coefficients kappa_k (Shampine and Reichelt, Table 1; kappa_5 = 0: BDF5).
const KAPPA: [f64; MAX_ORDER + 1] = [0.0, -0.1850, -1.0 / 9.0, -0.0823, -0.0415, 0.0];
/// Orders the difference rescaling serves (Adams' too).
const MAX_Q: usize = adams::MAX_ORDER;

/// gamma_k = sum_{j <= k} 1/j, alpha_k = (1 - kappa_k) gamma_k, and the error constants
/// kappa_k gamma_k + 1/(k + 1).
#[derive(Debug, Clone, Copy)]
pub(super) struct Coeffs {
    pub gamma: [f64; MAX_ORDER + 2],
    pub alpha: [f64; MAX_ORDER + 2],
    pub error_const: [f64; MAX_ORDER + 2],
}

impl Coeffs {
    pub fn new() -> Self {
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
fn r_matrix(order: usize, factor: f64) -> [[f64; MAX_Q + 1]; MAX_Q + 1] {
    let mut r = [[0.0; MAX_Q + 1]; MAX_Q + 1];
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

/// The differences D[0..=order] for the step size h factor: D <- (R U)^T D (any polynomial of
/// degree <= order, so Adams' too).
pub(super) fn change_d<const N: usize, const M: usize>(d: &mut [SVector<f64, N>; M], order: usize, factor: f64) {
    let r = r_matrix(order, factor);
    let u = r_matrix(order, 1.0);
    let mut ru = [[0.0; MAX_Q + 1]; MAX_Q + 1];
    for i in 0..=order {
        for j in 0..=order {
            ru[i][j] = (0..=order).map(|k| r[i][k] * u[k][j]).sum();
        }
    }
    let mut new = [SVector::<f64, N>::zeros(); MAX_Q + 1];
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

/// Newton's tolerance (on the scaled increment), as scipy's: max(10 eps / rtol, min(0.03, rtol^0.5)).
pub(super) fn newton_tol(rtol: f64) -> f64 {
    (10.0 * f64::EPSILON / rtol).max(0.03f64.min(rtol.sqrt()))
}

/// The BDF phase's iteration matrix: the Jacobian, the LU of I - c J and its c, and the steps
/// since it was factored.
#[derive(Debug, Clone)]
pub(super) struct Implicit<const N: usize> {
    pub jac: SMatrix<f64, N, N>,
    pub lu: Option<Lu<N>>,
    c_lu: f64,
    pub steps_lu: usize,
    /// the Jacobian belongs to the current step (a failure then halves h)
    current_jac: bool,
}

/// Outcome of one simplified Newton iteration.
struct Newton<const N: usize> {
    converged: bool,
    n_iter: usize,
    x: SVector<f64, N>,
    d: SVector<f64, N>,
}

impl<const N: usize> Implicit<N> {
    pub fn new() -> Self {
        Implicit { jac: SMatrix::zeros(), lu: None, c_lu: f64::NAN, steps_lu: 0, current_jac: false }
    }

    /// J at (t, x) by the system's `jacobian` (f = f(t, x) given), counted in `stats`.
    pub fn evaluate<Y: OdeSystem<N>>(&mut self, sys: &Y, t: f64, x: &SVector<f64, N>, f: &SVector<f64, N>, stats: &mut Stats) {
        stats.n_rhs += sys.jacobian(t, x, f, &mut self.jac);
        stats.n_jac += 1;
        self.lu = None;
    }

    /// A new step begins: its Jacobian is not yet the current one.
    pub fn new_step(&mut self) {
        self.current_jac = false;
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

    /// The BDF corrector at t_new = t + h from the differences D of order k (Shampine and Reichelt,
    /// (2.3) with kappa): x_new = x_predict + d with (I - c J) d = c f(x_new) - psi, c = h / alpha_k,
    /// psi = sum gamma_j D_j / alpha_k. The LU is kept by CVODE's rule when `reuse_lu`; a failure
    /// with an older LU refactors, then re-evaluates the Jacobian once. Some((x_new, d, Newton
    /// iterations)), None: no convergence with the current Jacobian.
    #[allow(clippy::too_many_arguments)]
    pub fn correct<Y: OdeSystem<N>, const M: usize>(&mut self, sys: &Y, co: &Coeffs, d: &[SVector<f64, N>; M], order: usize, t_new: f64, h: f64, x_predict: &SVector<f64, N>, scale: &SVector<f64, N>, rtol: f64, reuse_lu: bool, stats: &mut Stats) -> Option<(SVector<f64, N>, SVector<f64, N>, usize)> {
        let tol = newton_tol(rtol);
        let mut psi = SVector::<f64, N>::zeros();
        for k in 1..=order {
            psi += co.gamma[k] * d[k];
        }
        psi /= co.alpha[order];
        let c = h / co.alpha[order];
        // CVODE's rule (Hindmarsh et al. 2005, Sec. 2.1): the LU of I - c_lu J serves while
        // c / c_lu stays within 30 % and for at most 20 steps; the Newton update is scaled by
        // 2 / (1 + c / c_lu) for the older c
        if reuse_lu && self.lu.is_some() && ((c / self.c_lu - 1.0).abs() > 0.3 || self.steps_lu >= 20) {
            self.lu = None;
        }
        loop {
            if self.lu.is_none() {
                self.lu = Lu::new(SMatrix::<f64, N, N>::identity() - c * self.jac);
                self.c_lu = c;
                self.steps_lu = 0;
                stats.n_lu += 1;
            }
            let gamrat = if reuse_lu { 2.0 / (1.0 + c / self.c_lu) } else { 1.0 };
            // a singular iteration matrix counts as a failed iteration
            let nw = match &self.lu {
                Some(lu) => Self::newton(sys, t_new, x_predict, c, &psi, lu, gamrat, scale, tol, stats),
                None => Newton { converged: false, n_iter: NEWTON_MAXITER, x: *x_predict, d: SVector::zeros() },
            };
            if nw.converged {
                return Some((nw.x, nw.d, nw.n_iter));
            }
            if self.current_jac {
                return None;
            }
            // a kept LU of an older c failed: refactor with the Jacobian first
            if reuse_lu && self.c_lu != c {
                self.lu = None;
                continue;
            }
            let mut f = SVector::<f64, N>::zeros();
            sys.rhs(t_new, x_predict, &mut f);
            stats.n_rhs += 1;
            self.evaluate(sys, t_new, x_predict, &f, stats);
            self.current_jac = true;
        }
    }
}

impl<const N: usize> Default for Implicit<N> {
    fn default() -> Self {
        Self::new()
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
    let mut d = [SVector::<f64, N>::zeros(); MAX_ORDER + 3];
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

