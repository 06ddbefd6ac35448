//! The variable-order (1-12) Adams-Moulton corrector of LSODE/LSODA's non-stiff mode (Hindmarsh,
//! "ODEPACK, a systematized collection of ODE solvers", 1983; Byrne and Hindmarsh, ACM TOMS 1,
//! 1975), written on the backward differences D of `bdf.rs` instead of a Nordsieck array: both hold
//! the same polynomial p of degree q, and D is rescaled by the same R U when h changes.
//!
//! At order q, p(t_n) = x_n and p' interpolates f at t_n, ..., t_{n-q+1} (Hairer, Norsett and
//! Wanner I, Sec. III.1, (1.8)). A step to t_{n+1} = t_n + h predicts p and corrects it by
//! E l(x), x = (t - t_{n+1}) / h, with
//!   E = h f(t_{n+1}, x_{n+1}) - h p'(t_{n+1}),  l(x) = int_{-1}^{x} prod_{i=1}^{q-1} (u + i) du / (q - 1)!,
//! so that the new p keeps p(t_n) = x_n and p' = f at t_{n+1}, ..., t_{n-q+2}: the new value
//! x_{n+1} = x_pred + l(0) E is Adams-Moulton of order q. E is found by functional iteration (no Jacobian, no linear
//! algebra) with LSODE's convergence test. E ~ h^{q+1} x^{(q+1)}, so the local error is
//! |gamma*_q| ||E||, gamma*_q the Adams-Moulton error constants (HNW I, Sec. III.1, Table 1.2);
//! the error test uses LSODE's constant q |gamma*_q| (its tesco), q times that.

use super::step_size::rms_scaled;
use super::{finite, OdeSystem, Stats};
use nalgebra::SVector;

/// Highest order.
pub const MAX_ORDER: usize = 12;
/// Corrector iterations per attempt (LSODE's maxcor).
pub(super) const MAXCOR: usize = 3;
/// Half-widths of the Adams stability regions on the negative real axis, h |lambda| <= SM1[q - 1]
/// (LSODA's sm1, Petzold 1983).
pub(super) const SM1: [f64; MAX_ORDER] = [0.5, 0.575, 0.55, 0.45, 0.35, 0.25, 0.2, 0.15, 0.1, 0.075, 0.05, 0.025];

/// Per order q: the corrector's differences ell[q][k] = nabla^k l(0), the harmonic numbers H_k
/// (h p'(t_{n+1}) = sum_k H_k D_k) and the error-test constants q |gamma*_q|.
#[derive(Debug, Clone, Copy)]
pub(super) struct Coeffs {
    pub ell: [[f64; MAX_ORDER + 1]; MAX_ORDER + 1],
    pub harmonic: [f64; MAX_ORDER + 1],
    pub error_const: [f64; MAX_ORDER + 2],
}

impl Coeffs {
    pub fn new() -> Self {
        let mut harmonic = [0.0; MAX_ORDER + 1];
        for k in 1..=MAX_ORDER {
            harmonic[k] = harmonic[k - 1] + 1.0 / k as f64;
        }
        // gamma*_m = -sum_{j=1..m} gamma*_{m-j} / (j + 1), gamma*_0 = 1 (HNW I, (1.13) of Sec. III.1)
        let mut gs = [0.0; MAX_ORDER + 2];
        gs[0] = 1.0;
        for m in 1..MAX_ORDER + 2 {
            gs[m] = -(1..=m).map(|j| gs[m - j] / (j + 1) as f64).sum::<f64>();
        }
        // LSODE's error-test constants (cfode: 1 / tesco(2, q) = int_{-1}^{0} x prod_{i=1}^{q-1}
        // (x + i) dx / (q - 1)!), which equal q |gamma*_q|: q times the leading term of the local
        // error, as LSODE/LSODA test it
        let mut error_const = [0.0; MAX_ORDER + 2];
        for (q, c) in error_const.iter_mut().enumerate() {
            *c = q.max(1) as f64 * gs[q].abs();
        }
        let mut ell = [[0.0; MAX_ORDER + 1]; MAX_ORDER + 1];
        for (q, row) in ell.iter_mut().enumerate().skip(1) {
            // P(u) = prod_{i=1}^{q-1} (u + i), coefficients c[0..q)
            let mut c = [0.0; MAX_ORDER + 1];
            c[0] = 1.0;
            for i in 1..q {
                for k in (1..=i).rev() {
                    c[k] = c[k] * i as f64 + c[k - 1];
                }
                c[0] *= i as f64;
            }
            let fact: f64 = (1..q).map(|i| i as f64).product();
            // A(u) = int_0^u P, l(x) = (A(x) - A(-1)) / (q - 1)!
            let a = |u: f64| (0..q).rev().fold(0.0, |acc, i| acc * u + c[i] / (i + 1) as f64) * u;
            let l = |x: f64| (a(x) - a(-1.0)) / fact;
            for (k, v) in row.iter_mut().enumerate().take(q + 1) {
                let mut binom = 1.0;
                let mut s = 0.0;
                for j in 0..=k {
                    s += if j % 2 == 0 { binom } else { -binom } * l(-(j as f64));
                    binom = binom * (k - j) as f64 / (j + 1) as f64;
                }
                *v = s;
            }
        }
        Coeffs { ell, harmonic, error_const }
    }
}

impl Default for Coeffs {
    fn default() -> Self {
        Self::new()
    }
}

/// The functional iteration's estimates carried from step to step: LSODE's convergence rate
/// `crate` and LSODA's Lipschitz estimate, max of rate / (h l(0)) over one attempt's iterations
/// (`pdest`), the last nonzero one kept in `pdlast` (an attempt that converges at once has none).
#[derive(Debug, Clone, Copy)]
pub(super) struct Iteration {
    pub crate_: f64,
    pub pdest: f64,
    pub pdlast: f64,
}

impl Iteration {
    pub fn new() -> Self {
        Iteration { crate_: 0.7, pdest: 0.0, pdlast: 0.0 }
    }
}

/// x_pred = sum_k D_k and h p'(t_{n+1}) = sum_k H_k D_k of the prediction.
pub(super) fn predict<const N: usize, const M: usize>(co: &Coeffs, d: &[SVector<f64, N>; M], order: usize) -> (SVector<f64, N>, SVector<f64, N>) {
    let mut x = d[0];
    let mut hdp = SVector::<f64, N>::zeros();
    for k in 1..=order {
        x += d[k];
        hdp += co.harmonic[k] * d[k];
    }
    (x, hdp)
}

/// The corrector at t_new = t + h by functional iteration, at most MAXCOR evaluations; LSODE's
/// test (stode): converged when del min(1, 1.5 crate) q |gamma*_q| <= 0.5 / (q + 2), del the RMS
/// of the last update. Some((x_new, E, evaluations)); None: diverged, no convergence or a
/// non-finite f.
#[allow(clippy::too_many_arguments)]
pub(super) fn correct<const N: usize, Y: OdeSystem<N>>(sys: &Y, co: &Coeffs, order: usize, t_new: f64, h: f64, x_pred: &SVector<f64, N>, hdp: &SVector<f64, N>, scale: &SVector<f64, N>, it: &mut Iteration, stats: &mut Stats) -> Option<(SVector<f64, N>, SVector<f64, N>, usize)> {
    let l0 = co.ell[order][0];
    let conit = 0.5 / (order + 2) as f64;
    let mut x = *x_pred;
    let mut e = SVector::<f64, N>::zeros();
    let mut f = SVector::<f64, N>::zeros();
    let mut del_prev = 0.0;
    it.pdest = 0.0;
    for m in 0..MAXCOR {
        sys.rhs(t_new, &x, &mut f);
        stats.n_rhs += 1;
        if !finite(&f) {
            return None;
        }
        let e_new = h * f - hdp;
        let dx = l0 * (e_new - e);
        x += dx;
        e = e_new;
        let del = rms_scaled(&dx, scale);
        // an update at round-off has converged and says nothing of the rate (LSODA)
        if del <= 100.0 * f64::EPSILON * rms_scaled(x_pred, scale) {
            return Some((x, e, m + 1));
        }
        if m > 0 {
            let rm = if del <= 1024.0 * del_prev { del / del_prev } else { 1024.0 };
            it.crate_ = (0.2 * it.crate_).max(rm);
            it.pdest = it.pdest.max(rm / (h * l0).abs());
        }
        if del * (1.5 * it.crate_).min(1.0) * co.error_const[order] <= conit {
            if it.pdest > 0.0 {
                it.pdlast = it.pdest;
            }
            return Some((x, e, m + 1));
        }
        if m > 0 && del > 2.0 * del_prev {
            return None;
        }
        del_prev = del;
    }
    None
}

/// The differences of the accepted step: D_k <- sum_{j >= k} D_j + ell_k E for k <= q (the
/// prediction plus the correction), and E and its change since the last step in D_{q+1}, D_{q+2}
/// (the order q + 1 estimate; D_{q+1} = E is also the new difference when the order rises).
pub(super) fn update<const N: usize, const M: usize>(co: &Coeffs, d: &mut [SVector<f64, N>; M], order: usize, e: &SVector<f64, N>) {
    d[order + 2] = e - d[order + 1];
    d[order + 1] = *e;
    for i in (0..order).rev() {
        let next = d[i + 1];
        d[i] += next;
    }
    for (k, dk) in d.iter_mut().enumerate().take(order + 1) {
        *dk += co.ell[order][k] * e;
    }
}

/// `n` steps of fixed size h at fixed order q = history.len() - 1 from the differences of the
/// exact x(t0), x(t0 - h), ..., x(t0 - q h) (order tests; the start's O(h^{q+1}) mismatch of p'
/// stays below the global O(h^q)), each corrector iterated to round-off: x(t0 + n h).
pub fn fixed_steps<const N: usize, Y: OdeSystem<N>>(sys: &Y, t0: f64, h: f64, history: &[SVector<f64, N>], n: usize) -> SVector<f64, N> {
    let order = history.len() - 1;
    assert!((1..=MAX_ORDER).contains(&order), "order 1..=12");
    let co = Coeffs::new();
    let mut d = [SVector::<f64, N>::zeros(); MAX_ORDER + 3];
    let mut work = [SVector::<f64, N>::zeros(); MAX_ORDER + 1];
    work[..=order].copy_from_slice(history);
    for j in 0..=order {
        d[j] = work[0];
        for i in 0..order - j {
            work[i] -= work[i + 1];
        }
    }
    let mut t = t0;
    let mut f = SVector::<f64, N>::zeros();
    for _ in 0..n {
        let t_new = t + h;
        let (x_pred, hdp) = predict(&co, &d, order);
        let mut e = SVector::<f64, N>::zeros();
        for _ in 0..200 {
            sys.rhs(t_new, &(x_pred + co.ell[order][0] * e), &mut f);
            let e_new = h * f - hdp;
            let done = (e_new - e).abs().max() <= 1e-16 * (x_pred.abs().max() + e.abs().max());
            e = e_new;
            if done {
                break;
            }
        }
        update(&co, &mut d, order, &e);
        t = t_new;
    }
    d[0]
}
