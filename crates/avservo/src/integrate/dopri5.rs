//! Adaptive Dormand-Prince 5(4) (FSAL) with Shampine's quartic dense output, the pair and the
//! step-size control of scipy's RK45: error = h K^T E in the RMS norm scaled by
//! atol + rtol max(|x|, |x_new|); factor = 0.9 err^(-1/5) clipped to [0.2, 10].

use super::{finite, Integrator, OdeSystem, Stats, Stopped};
use crate::error::Divergence;
use nalgebra::SVector;

const C: [f64; 6] = [0.0, 1.0 / 5.0, 3.0 / 10.0, 4.0 / 5.0, 8.0 / 9.0, 1.0];
const A: [[f64; 5]; 6] = [
    [0.0, 0.0, 0.0, 0.0, 0.0],
    [1.0 / 5.0, 0.0, 0.0, 0.0, 0.0],
    [3.0 / 40.0, 9.0 / 40.0, 0.0, 0.0, 0.0],
    [44.0 / 45.0, -56.0 / 15.0, 32.0 / 9.0, 0.0, 0.0],
    [19372.0 / 6561.0, -25360.0 / 2187.0, 64448.0 / 6561.0, -212.0 / 729.0, 0.0],
    [9017.0 / 3168.0, -355.0 / 33.0, 46732.0 / 5247.0, 49.0 / 176.0, -5103.0 / 18656.0],
];
const B: [f64; 6] = [35.0 / 384.0, 0.0, 500.0 / 1113.0, 125.0 / 192.0, -2187.0 / 6784.0, 11.0 / 84.0];
const E: [f64; 7] = [
    -71.0 / 57600.0, 0.0, 71.0 / 16695.0, -71.0 / 1920.0, 17253.0 / 339200.0, -22.0 / 525.0, 1.0 / 40.0,
];
const P: [[f64; 4]; 7] = [
    [1.0, -8048581381.0 / 2820520608.0, 8663915743.0 / 2820520608.0, -12715105075.0 / 11282082432.0],
    [0.0, 0.0, 0.0, 0.0],
    [0.0, 131558114200.0 / 32700410799.0, -68118460800.0 / 10900136933.0, 87487479700.0 / 32700410799.0],
    [0.0, -1754552775.0 / 470086768.0, 14199869525.0 / 1410260304.0, -10690763975.0 / 1880347072.0],
    [0.0, 127303824393.0 / 49829197408.0, -318862633887.0 / 49829197408.0, 701980252875.0 / 199316789632.0],
    [0.0, -282668133.0 / 205662961.0, 2019193451.0 / 616988883.0, -1453857185.0 / 822651844.0],
    [0.0, 40617522.0 / 29380423.0, -110615467.0 / 29380423.0, 69997945.0 / 29380423.0],
];
const SAFETY: f64 = 0.9;
const MIN_FACTOR: f64 = 0.2;
const MAX_FACTOR: f64 = 10.0;

#[derive(Debug, Clone, Copy)]
pub struct Dopri5 {
    pub rtol: f64,
    pub atol: f64,
    pub max_steps: usize,
    /// initial step; None: Hairer's selection as in scipy
    pub h0: Option<f64>,
}

#[inline]
fn rms_scaled<const N: usize>(v: &SVector<f64, N>, scale: &SVector<f64, N>) -> f64 {
    (v.component_div(scale).norm_squared() / N as f64).sqrt()
}

impl Dopri5 {
    fn initial_step<const N: usize, S: OdeSystem<N>>(
        &self,
        sys: &S,
        t0: f64,
        x0: &SVector<f64, N>,
        f0: &SVector<f64, N>,
        stats: &mut Stats,
    ) -> f64 {
        let scale = x0.map(|v| self.atol + v.abs() * self.rtol);
        let d0 = rms_scaled(x0, &scale);
        let d1 = rms_scaled(f0, &scale);
        let h0 = if d0 < 1e-5 || d1 < 1e-5 { 1e-6 } else { 0.01 * d0 / d1 };
        let x1 = x0 + h0 * f0;
        let mut f1 = SVector::<f64, N>::zeros();
        sys.rhs(t0 + h0, &x1, &mut f1);
        stats.n_rhs += 1;
        let d2 = rms_scaled(&(f1 - f0), &scale) / h0;
        let h1 = if d1 <= 1e-15 && d2 <= 1e-15 {
            (h0 * 1e-3).max(1e-6)
        } else {
            (0.01 / d1.max(d2)).powf(1.0 / 5.0)
        };
        (100.0 * h0).min(h1)
    }
}

/// An integration in progress: the state, the FSAL stage, the step size and the statistics.
/// The hybrid loop keeps one across events, so the step size carries over a torque jump.
#[derive(Debug, Clone)]
pub struct Dopri5Run<const N: usize> {
    pub t: f64,
    pub x: SVector<f64, N>,
    k: [SVector<f64, N>; 7],
    pub h: f64,
    pub stats: Stats,
    steps: usize,
}

impl<const N: usize> Dopri5Run<N> {
    /// Starts at (t0, x0): evaluates f(t0, x0) and chooses the first step (unless `h0` is set).
    pub fn start<S: OdeSystem<N>>(cfg: &Dopri5, sys: &S, t0: f64, x0: &SVector<f64, N>) -> Self {
        let mut stats = Stats::default();
        let mut k = [SVector::<f64, N>::zeros(); 7];
        sys.rhs(t0, x0, &mut k[0]);
        stats.n_rhs += 1;
        let h = match cfg.h0 {
            Some(h) => h,
            None => cfg.initial_step(sys, t0, x0, &k[0].clone(), &mut stats),
        };
        Dopri5Run { t: t0, x: *x0, k, h, stats, steps: 0 }
    }

    /// The right-hand side changed at t (a new held input): the FSAL stage is re-evaluated.
    pub fn restart<S: OdeSystem<N>>(&mut self, sys: &S) {
        sys.rhs(self.t, &self.x, &mut self.k[0]);
        self.stats.n_rhs += 1;
    }

    /// Integrates to `t_end` exactly, never past it. Output times t_out[*next_out..] that fall in
    /// (t, t_end) are served by dense output (t_end itself too when `observe_end`).
    #[allow(clippy::too_many_arguments)]
    #[inline]
    pub fn advance<S: OdeSystem<N>>(
        &mut self,
        cfg: &Dopri5,
        sys: &S,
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
        while t < t_end {
            let min_step = 10.0 * ((t.abs() * f64::EPSILON).max(f64::MIN_POSITIVE));
            let mut rejected = false;
            // try steps until one is accepted
            let (x_new, t_new) = loop {
                if self.steps >= cfg.max_steps {
                    let steps = self.steps;
                    self.t = t;
                    self.x = x;
                    return Err(Stopped { reason: Divergence::MaxSteps { steps }, t, stats: *stats });
                }
                // NaN-safe: a NaN step size (non-finite derivatives at the start) collapses too
                if !(h >= min_step) {
                    self.t = t;
                    self.x = x;
                    return Err(Stopped { reason: Divergence::StepSizeCollapse { h }, t, stats: *stats });
                }
                self.steps += 1;
                let mut h_try = h;
                let mut t_new = t + h_try;
                if t_new >= t_end {
                    t_new = t_end;
                    h_try = t_end - t;
                }
                for s in 1..6 {
                    let mut dx = SVector::<f64, N>::zeros();
                    for (j, a) in A[s].iter().enumerate().take(s) {
                        dx += *a * k[j];
                    }
                    let (_, tail) = k.split_at_mut(s);
                    sys.rhs(t + C[s] * h_try, &(x + h_try * dx), &mut tail[0]);
                }
                let mut dx = SVector::<f64, N>::zeros();
                for (j, b) in B.iter().enumerate() {
                    dx += *b * k[j];
                }
                let x_new = x + h_try * dx;
                {
                    let (_, tail) = k.split_at_mut(6);
                    sys.rhs(t_new, &x_new, &mut tail[0]);
                }
                stats.n_rhs += 6;
                let mut err = SVector::<f64, N>::zeros();
                for (j, e) in E.iter().enumerate() {
                    err += *e * k[j];
                }
                err *= h_try;
                let scale = x.zip_map(&x_new, |a, b| cfg.atol + a.abs().max(b.abs()) * cfg.rtol);
                let err_norm = rms_scaled(&err, &scale);
                if err_norm < 1.0 && err_norm.is_finite() {
                    stats.record(h_try);
                    // a step cut short by t_end keeps the step size it would have had; when even
                    // the largest factor cannot lift h_try above h that is h, and the factor (a
                    // powf) is not needed (the hybrid loop's steps, cut by its events)
                    h = if h_try < h && h_try * MAX_FACTOR <= h {
                        h
                    } else {
                        let mut factor = if err_norm == 0.0 { MAX_FACTOR } else { MAX_FACTOR.min(SAFETY * err_norm.powf(-0.2)) };
                        if rejected {
                            factor = factor.min(1.0);
                        }
                        if h_try < h { h.max(h_try * factor) } else { h_try * factor }
                    };
                    break (x_new, t_new);
                }
                stats.n_rejected += 1;
                rejected = true;
                // a long run of rejections still sees interrupts
                if stats.n_rejected % 64 == 0 && !progress(t) {
                    self.t = t;
                    self.x = x;
                    return Err(Stopped { reason: Divergence::Interrupted, t, stats: *stats });
                }
                h = if err_norm.is_finite() { h_try * MIN_FACTOR.max(SAFETY * err_norm.powf(-0.2)) } else { h_try * MIN_FACTOR };
            };
            // dense output on (t, t_new]
            let h_step = t_new - t;
            while *next_out < t_out.len() && (t_out[*next_out] < t_new || (observe_end && t_out[*next_out] == t_new)) {
                let to = t_out[*next_out];
                let xs = if to == t_new {
                    x_new
                } else {
                    let th = (to - t) / h_step;
                    let p = [th, th * th, th * th * th, th * th * th * th];
                    let mut acc = SVector::<f64, N>::zeros();
                    for (j, kj) in k.iter().enumerate() {
                        let w = P[j][0] * p[0] + P[j][1] * p[1] + P[j][2] * p[2] + P[j][3] * p[3];
                        if w != 0.0 {
                            acc += w * kj;
                        }
                    }
                    x + h_step * acc
                };
                observe(*next_out, to, &xs);
                *next_out += 1;
            }
            t = t_new;
            x = x_new;
            k[0] = k[6];
            let stop = if !finite(&x) {
                Some(Divergence::NonFinite)
            } else if let Some(reason) = sys.check(t, &x) {
                Some(reason)
            } else if !progress(t) {
                Some(Divergence::Interrupted)
            } else {
                None
            };
            if let Some(reason) = stop {
                self.t = t;
                self.x = x;
                self.h = h;
                return Err(Stopped { reason, t, stats: *stats });
            }
        }
        self.t = t;
        self.x = x;
        self.h = h;
        Ok(())
    }
}

impl<const N: usize> Integrator<N> for Dopri5 {
    fn integrate<S: OdeSystem<N>>(
        &mut self,
        sys: &S,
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
        let mut run = Dopri5Run::start(self, sys, t0, x0);
        let mut next_out = 0usize;
        while next_out < t_out.len() && t_out[next_out] <= t0 {
            observe(next_out, t_out[next_out], x0);
            next_out += 1;
        }
        run.advance(self, sys, t_end, t_out, &mut next_out, true, observe, progress)?;
        Ok(run.stats)
    }
}
