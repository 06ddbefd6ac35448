//! exploratory
use avservo::integrate::OdeSystem;
use avservo::{simulate, ClosedLoop, Config, State, N_STATE};
use nalgebra::SMatrix;

type Jac = SMatrix<f64, N_STATE, N_STATE>;

fn central(sys: &ClosedLoop, t: f64, x: &State, j: usize, h: f64) -> State {
    let (mut xp, mut xm) = (*x, *x);
    xp[j] += h;
    xm[j] -= h;
    let (mut fp, mut fm) = (State::zeros(), State::zeros());
    sys.rhs(t, &xp, &mut fp);
    sys.rhs(t, &xm, &mut fm);
    (fp - fm) / ((xp[j] - xm[j]))
}

#[test]
fn explore() {
    for name in ["paper", "default"] {
        let mut cfg = Config::preset(name).unwrap();
        if name == "paper" {
            cfg.solver.output_dt = 2e-4;
            cfg.solver.max_steps = 20_000;
        } else {
            cfg.solver.output_dt = 10.0;
        }
        let traj = match simulate(&cfg, &mut |_| true) {
            Ok(t) => t,
            Err(avservo::SimError::Diverged { partial, .. }) => *partial,
            Err(e) => panic!("{e:?}"),
        };
        let sys = ClosedLoop::new(&cfg).unwrap();
        let xs: Vec<State> = traj.states.iter().map(|s| State::from_column_slice(s)).collect();
        let mut span = State::zeros();
        for j in 0..N_STATE {
            let lo = xs.iter().map(|x| x[j]).fold(f64::INFINITY, f64::min);
            let hi = xs.iter().map(|x| x[j]).fold(f64::NEG_INFINITY, f64::max);
            span[j] = hi - lo;
            println!("{name} state {j}: [{lo:.3e}, {hi:.3e}]");
        }
        for (k, x) in xs.iter().enumerate() {
            let t = traj.t[k];
            let mut ja = Jac::zeros();
            sys.jacobian(t, x, &State::zeros(), &mut ja);
            let mut worst = (0.0, 0, 0, 0.0, 0.0);
            for j in 0..N_STATE {
                let s = x[j].abs().max(span[j]).max(1e-9);
                let h = 1e-2 * s;
                let d = |h: f64| central(&sys, t, x, j, h);
                let r1 = |h: f64| (4.0 * d(h / 2.0) - d(h)) / 3.0;
                let r2 = (16.0 * r1(h / 2.0) - r1(h)) / 15.0;
                for i in 0..N_STATE {
                    let rowscale = (0..N_STATE).map(|m| ja[(i, m)].abs() * x[m].abs().max(span[m])).fold(0.0, f64::max) / s;
                    let e = (ja[(i, j)] - r2[i]).abs() / (ja[(i, j)].abs() + rowscale + 1e-300);
                    if e > worst.0 {
                        worst = (e, i, j, ja[(i, j)], r2[i]);
                    }
                }
            }
            println!("{name} t={t}: worst rel {:.2e} at ({}, {}) an {:.6e} fd {:.6e}", worst.0, worst.1, worst.2, worst.3, worst.4);
        }
    }
}
