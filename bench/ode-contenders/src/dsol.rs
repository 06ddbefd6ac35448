//! diffsol (its closure `OdeBuilder` API, nalgebra dense matrices and LU) on an `OdeSystem<26>`:
//! BDF, the SDIRK/ESDIRK tableaux tr_bdf2 and esdirk34, and the explicit tsit45. Without an
//! LLVM/Enzyme backend diffsol takes the Jacobian as a closure for J(x) v; here that is a forward
//! difference of the same RHS, f(x + eps v) - f(x) over eps with f(x) kept per base point, so a
//! dense Jacobian (diffsol applies J to the 26 unit vectors) costs 27 RHS evaluations, as the
//! core's `fd_jacobian`. Driven as the core's integrators are: one step at a time, stop time at the
//! end of the grid, output times served by diffsol's interpolation, then the core's checks (`cvode`'s).

use crate::{count, Run, Task};
use avservo::integrate::{OdeSystem, Stats};
use avservo::{State, N_STATE};
use diffsol::{NalgebraLU, NalgebraMat, OdeBuilder, OdeSolverConfig, OdeSolverMethod, OdeSolverStopReason, VectorCommon};
use std::cell::{Cell, RefCell};

type M = NalgebraMat<f64>;
type LS = NalgebraLU<f64>;

#[derive(Debug, Clone, Copy)]
pub enum Kind {
    Bdf,
    TrBdf2,
    Esdirk34,
    Tsit45,
}

/// Runs `task`.
pub fn run<S: OdeSystem<N_STATE>>(task: &Task<S>, kind: Kind, observe: &mut dyn FnMut(usize, f64, &State), progress: &mut dyn FnMut(f64) -> bool) -> Run {
    let Task { sys, tol, max_steps, x0, t_out } = *task;
    let a0 = count::allocs();
    let n_rhs = Cell::new(0usize);
    let n_base = Cell::new(0usize);
    // (t, x, f(t, x)) of the last J v base point
    let base = RefCell::new((f64::NAN, State::zeros(), State::zeros()));
    let f = |x: &State, t: f64| {
        let mut dx = State::zeros();
        sys.rhs(t, x, &mut dx);
        n_rhs.set(n_rhs.get() + 1);
        dx
    };
    let problem = OdeBuilder::<M>::new()
        .t0(0.0)
        .rtol(tol)
        .atol([tol])
        .rhs_implicit(
            |x: &[f64], _p: &[f64], t: f64, y: &mut [f64]| {
                y.copy_from_slice(f(&State::from_column_slice(x), t).as_slice());
            },
            |x: &[f64], _p: &[f64], t: f64, v: &[f64], y: &mut [f64]| {
                let xs = State::from_column_slice(x);
                let vs = State::from_column_slice(v);
                let mut b = base.borrow_mut();
                if b.0 != t || b.1 != xs {
                    *b = (t, xs, f(&xs, t));
                    n_base.set(n_base.get() + 1);
                }
                let vmax = vs.amax();
                if vmax == 0.0 {
                    y.fill(0.0);
                    return;
                }
                // fd_jacobian's increment sqrt(eps) max(|x_j|, 1) on the components v moves
                let scale = xs.iter().zip(vs.iter()).filter(|(_, vj)| **vj != 0.0).map(|(xj, _)| xj.abs()).fold(1.0, f64::max);
                let eps = f64::EPSILON.sqrt() * scale / vmax;
                let fp = f(&(xs + eps * vs), t);
                y.copy_from_slice(((fp - b.2) / eps).as_slice());
            },
        )
        .init(|_p: &[f64], _t: f64, y: &mut [f64]| y.copy_from_slice(x0.as_slice()), N_STATE)
        .build()
        .expect("diffsol problem");
    let t_end = *t_out.last().unwrap();
    macro_rules! drive {
        ($solver:expr) => {{
            let mut s = $solver.expect("diffsol solver");
            s.set_stop_time(t_end).expect("set_stop_time");
            // diffsol's own budget (default 5000 steps) raised to the run's
            *s.config_mut().as_base_mut().maximum_number_timesteps = max_steps;
            let mut v = s.state().y.clone();
            let a1 = count::allocs();
            let mut next = task.serve_start(observe);
            let mut stop = None;
            let mut steps = 0usize;
            while next < t_out.len() {
                if steps >= max_steps {
                    stop = Some(("max steps".to_string(), s.state().t));
                    break;
                }
                let r = s.step();
                steps += 1;
                let t = s.state().t;
                let r = match r {
                    Ok(r) => r,
                    Err(e) => {
                        stop = Some((format!("diffsol: {e}"), t));
                        break;
                    }
                };
                while next < t_out.len() && t_out[next] <= t {
                    s.interpolate_inplace(t_out[next], &mut v).expect("interpolate");
                    observe(next, t_out[next], &State::from_column_slice(v.inner().as_slice()));
                    next += 1;
                }
                let x = State::from_column_slice(s.state().y.inner().as_slice());
                stop = task.after_step(t, s.state().h, &x, progress);
                if stop.is_some() || matches!(r, OdeSolverStopReason::TstopReached) {
                    break;
                }
            }
            let a2 = count::allocs();
            let g = s.get_statistics();
            let st = Stats {
                n_accepted: g.number_of_steps,
                n_rejected: g.number_of_error_test_failures + g.number_of_nonlinear_solver_fails,
                n_rhs: n_rhs.get(),
                n_jac: n_base.get(),
                n_lu: g.number_of_linear_solver_setups,
                ..Stats::default()
            };
            (st, stop, a1, a2)
        }};
    }
    let (stats, stop, a1, a2) = match kind {
        Kind::Bdf => drive!(problem.bdf::<LS>()),
        Kind::TrBdf2 => drive!(problem.tr_bdf2::<LS>()),
        Kind::Esdirk34 => drive!(problem.esdirk34::<LS>()),
        Kind::Tsit45 => drive!(problem.tsit45()),
    };
    Run { stats, stop, allocs_setup: a1 - a0, allocs_run: a2 - a1 }
}
