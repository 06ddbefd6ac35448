//! A driver for cross-checks against other engines: the arm of a config driven open loop by a
//! piecewise-constant torque, integrated as in the hybrid loop.

use crate::blocks::SteppedPlant;
use crate::config::Config;
use crate::error::AvError;
use crate::integrate::Dopri5;
use crate::plant::{ArmPlant, Integrated};
use crate::resolve::resolve;
use crate::simulate::{SimError, Trajectory};
use nalgebra::Vector2;

/// The arm of `cfg` from its initial state, driven open loop: `tau[k]` held on
/// [t_knots[k], t_knots[k+1]), integrated as in the hybrid loop; states [q, qdot] at `t_out`
/// (nondecreasing, within the knots). For cross-checks against other engines.
pub fn arm_open_loop(cfg: &Config, t_knots: &[f64], tau: &[Vector2<f64>], t_out: &[f64]) -> Result<Vec<[f64; 4]>, SimError> {
    if t_knots.len() < 2 || tau.len() != t_knots.len() - 1 {
        return Err(AvError::Shape { field: "tau".into(), expected: format!("{} torques for {} knots", t_knots.len().saturating_sub(1), t_knots.len()), got: tau.len().to_string() }.into());
    }
    for w in t_knots.windows(2) {
        if !(w[1] > w[0]) {
            return Err(AvError::range("t_knots", w[1], "strictly increasing").into());
        }
    }
    for w in t_out.windows(2) {
        if !(w[1] >= w[0]) {
            return Err(AvError::range("t_out", w[1], "nondecreasing").into());
        }
    }
    let (t0, t1) = (t_knots[0], t_knots[t_knots.len() - 1]);
    if let Some(&t) = t_out.iter().find(|&&t| !(t >= t0 && t <= t1)) {
        return Err(AvError::range("t_out", t, &format!("within [t_knots[0], t_knots[-1]] = [{t0}, {t1}]")).into());
    }
    let r = resolve(cfg)?;
    let solver = Dopri5::new(cfg.solver.rtol, cfg.solver.atol, cfg.solver.max_steps);
    let mut plant = Integrated::new(ArmPlant { arm: r.arm, singular_tol: 0.0 }, solver, t_knots[0], &r.arm_x0());
    let mut out = vec![[f64::NAN; 4]; t_out.len()];
    let mut next = 0usize;
    let row = |q: &Vector2<f64>, qd: &Vector2<f64>| [q[0], q[1], qd[0], qd[1]];
    for (k, u) in tau.iter().enumerate() {
        let (q, qd) = plant.q_qdot();
        while next < t_out.len() && t_out[next] <= t_knots[k] {
            out[next] = row(&q, &qd);
            next += 1;
        }
        let n_inside = next + t_out[next..].partition_point(|&g| g < t_knots[k + 1]);
        let mut obs = |j: usize, _t: f64, q: &Vector2<f64>, qd: &Vector2<f64>| out[j] = row(q, qd);
        plant.advance(t_knots[k + 1], u, &t_out[..n_inside], &mut next, &mut obs, &mut |_| true).map_err(|s| SimError::Diverged {
            reason: s.reason,
            t: s.t,
            partial: Box::new(Trajectory::default()),
        })?;
    }
    let (q, qd) = plant.q_qdot();
    for r in out.iter_mut().skip(next) {
        *r = row(&q, &qd);
    }
    Ok(out)
}
