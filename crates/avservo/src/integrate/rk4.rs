//! Classical fixed-step Runge-Kutta of order 4. Steps of `dt`, shortened to land on output times.

use super::{finite, Integrator, OdeSystem, Stats, Stopped};
use crate::error::Divergence;
use nalgebra::SVector;

#[derive(Debug, Clone, Copy)]
pub struct Rk4 {
    pub dt: f64,
    pub max_steps: usize,
}

impl Rk4 {
    #[inline]
    pub fn step<const N: usize, S: OdeSystem<N>>(sys: &S, t: f64, x: &SVector<f64, N>, h: f64) -> SVector<f64, N> {
        let mut k1 = SVector::<f64, N>::zeros();
        let mut k2 = k1;
        let mut k3 = k1;
        let mut k4 = k1;
        sys.rhs(t, x, &mut k1);
        sys.rhs(t + 0.5 * h, &(x + (0.5 * h) * k1), &mut k2);
        sys.rhs(t + 0.5 * h, &(x + (0.5 * h) * k2), &mut k3);
        sys.rhs(t + h, &(x + h * k3), &mut k4);
        x + (h / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
    }
}

impl<const N: usize> Integrator<N> for Rk4 {
    fn integrate<S: OdeSystem<N>>(
        &mut self,
        sys: &S,
        t0: f64,
        x0: &SVector<f64, N>,
        t_out: &[f64],
        observe: &mut dyn FnMut(usize, f64, &SVector<f64, N>),
        progress: &mut dyn FnMut(f64) -> bool,
    ) -> Result<Stats, Stopped> {
        let mut stats = Stats::default();
        let mut t = t0;
        let mut x = *x0;
        let mut steps = 0usize;
        for (k, &t_target) in t_out.iter().enumerate() {
            while t_target - t > 1e-12 * t_target.abs().max(1.0) {
                if steps >= self.max_steps {
                    return Err(Stopped { reason: Divergence::MaxSteps { steps }, t, stats });
                }
                let h = self.dt.min(t_target - t);
                x = Rk4::step(sys, t, &x, h);
                t = if h == self.dt { t + h } else { t_target };
                steps += 1;
                stats.n_rhs += 4;
                stats.record(h);
                if !finite(&x) {
                    return Err(Stopped { reason: Divergence::NonFinite, t, stats });
                }
                if let Some(reason) = sys.check(t, &x) {
                    return Err(Stopped { reason, t, stats });
                }
                if !progress(t) {
                    return Err(Stopped { reason: Divergence::Interrupted, t, stats });
                }
            }
            observe(k, t_target, &x);
        }
        Ok(stats)
    }
}
