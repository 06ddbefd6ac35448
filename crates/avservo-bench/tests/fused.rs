//! The fused RHS is the closed loop of ClosedLoop::eval: same derivative at states near the paper
//! trajectory, same Dopri5 and Rk4 trajectories.

use avservo::config::{CascadeReading, Config};
use avservo::integrate::{Dopri5, Integrator, OdeSystem, Rk4};
use avservo::{ClosedLoop, State, N_STATE};
use avservo_bench::fused::{Fused, FusedError};
use avservo_bench::{states_near, trajectory_states};

fn short(mut cfg: Config, duration: f64) -> Config {
    cfg.solver.duration = duration;
    cfg.solver.output_dt = 0.05;
    cfg
}

/// max over states and components of |f_i - c_i| / (|c_i| + rms_i), rms_i the rms of component
/// i over the sample: relative, floored at the component's own scale (the loop has terms that
/// cancel, e.g. omega of (24): 1e5-sized terms to a result near 1e1, so an ulp of sin or cos
/// shows as ~1e-13 of the result).
fn rel_err(pairs: &[(State, State)]) -> f64 {
    let mut rms = [0.0f64; N_STATE];
    for (c, _) in pairs {
        for i in 0..N_STATE {
            rms[i] += c[i] * c[i] / pairs.len() as f64;
        }
    }
    let mut worst: f64 = 0.0;
    for (c, f) in pairs {
        for i in 0..N_STATE {
            worst = worst.max((f[i] - c[i]).abs() / (c[i].abs() + rms[i].sqrt()).max(f64::MIN_POSITIVE));
        }
    }
    worst
}

/// (core, fused) RHS at 1000 states near the 100 s trajectory of `along`, with the loop of `cfg`.
fn rhs_pairs(cfg: &Config, along: Config, seed: u64) -> Vec<(State, State)> {
    let traj = trajectory_states(&short(along, 100.0));
    let cl = ClosedLoop::new(cfg).unwrap();
    let (fu, _) = Fused::new(cfg).unwrap();
    states_near(&traj, 1000, 1e-2, seed)
        .iter()
        .map(|(t, x)| {
            let (mut dc, mut df) = (State::zeros(), State::zeros());
            cl.rhs(*t, x, &mut dc);
            fu.rhs(*t, x, &mut df);
            (dc, df)
        })
        .collect()
}

fn check_rhs(cfg: Config, along: Config, seed: u64, what: &str) {
    let e = rel_err(&rhs_pairs(&cfg, along, seed));
    eprintln!("{what}: worst relative RHS difference {e:e}");
    assert!(e <= 1e-12, "{what}: fused RHS differs from ClosedLoop by {e:e} (relative)");
}

#[test]
fn rhs_matches_closed_loop_default_preset() {
    check_rhs(Config::default_preset(), Config::default_preset(), 1, "default preset");
}

#[test]
fn rhs_matches_closed_loop_paper_preset() {
    // gamma_i = 10 (the paper's run leaves its range within 0.01 s): at states near the default run
    check_rhs(Config::paper(), Config::default_preset(), 2, "paper preset");
}

#[test]
fn rhs_matches_closed_loop_literal_cascade() {
    let mut cfg = Config::default_preset();
    cfg.control.cascade = CascadeReading::Literal;
    check_rhs(cfg.clone(), cfg, 3, "literal cascade");
}

#[test]
fn initial_state_is_the_core_one() {
    let cfg = Config::default_preset();
    let (_, x0) = Fused::new(&cfg).unwrap();
    assert_eq!(x0, ClosedLoop::new(&cfg).unwrap().initial_state(&cfg));
}

#[test]
fn non_paper_reference_is_refused() {
    let mut cfg = Config::default_preset();
    cfg.reference = avservo::config::ReferenceConfig::Constant { value: [300.0, 200.0] };
    assert_eq!(Fused::new(&cfg).unwrap_err(), FusedError::Reference);
}

/// States on `grid` and the statistics of `integ` on `sys`.
fn run_with(integ: &mut impl Integrator<N_STATE>, sys: &impl OdeSystem<N_STATE>, x0: &State, grid: &[f64]) -> (Vec<State>, avservo::integrate::Stats) {
    let mut out = Vec::with_capacity(grid.len());
    let stats = integ.integrate(sys, 0.0, x0, grid, &mut |_, _, x| out.push(*x), &mut |_| true).unwrap();
    (out, stats)
}

fn run(sys: &impl OdeSystem<N_STATE>, x0: &State, grid: &[f64]) -> (Vec<State>, avservo::integrate::Stats) {
    run_with(&mut Dopri5::new(1e-8, 1e-8, 10_000_000), sys, x0, grid)
}

#[test]
fn dopri5_10s_trajectory_is_the_core_one() {
    let cfg = Config::default_preset();
    let cl = ClosedLoop::new(&cfg).unwrap();
    let (fu, x0) = Fused::new(&cfg).unwrap();
    let grid: Vec<f64> = (0..=1000).map(|k| k as f64 * 0.01).collect();
    let (xc, sc) = run(&cl, &x0, &grid);
    let (xf, sf) = run(&fu, &x0, &grid);
    assert_eq!(xc.len(), grid.len());
    assert_eq!(xf.len(), grid.len());
    let mut worst: f64 = 0.0;
    for (c, f) in xc.iter().zip(&xf) {
        for i in 0..N_STATE {
            // well inside the integration tolerance 1e-8 (1 + |x|)
            let e = (f[i] - c[i]).abs() / (1.0 + c[i].abs());
            worst = worst.max(e);
        }
    }
    eprintln!("10 s dopri5: worst state difference {worst:e}; steps core {} fused {}", sc.n_accepted, sf.n_accepted);
    assert!(worst <= 1e-9, "trajectories differ by {worst:e}");
    let dn = sc.n_accepted.abs_diff(sf.n_accepted);
    assert!(dn <= sc.n_accepted / 1000 + 2, "accepted steps: core {} fused {}", sc.n_accepted, sf.n_accepted);
}

fn run_rk4(sys: &impl OdeSystem<N_STATE>, x0: &State, grid: &[f64]) -> Vec<State> {
    run_with(&mut Rk4 { dt: 1e-3, max_steps: 10_000 }, sys, x0, grid).0
}

#[test]
fn rk4_1s_trajectory_is_the_core_one() {
    let cfg = Config::default_preset();
    let cl = ClosedLoop::new(&cfg).unwrap();
    let (fu, x0) = Fused::new(&cfg).unwrap();
    let grid: Vec<f64> = (0..=100).map(|k| k as f64 * 0.01).collect();
    let (xc, xf) = (run_rk4(&cl, &x0, &grid), run_rk4(&fu, &x0, &grid));
    assert_eq!(xc.len(), grid.len());
    for (c, f) in xc.iter().zip(&xf) {
        for i in 0..N_STATE {
            assert!((f[i] - c[i]).abs() <= 1e-11 * (1.0 + c[i].abs()), "state {i}: core {} fused {}", c[i], f[i]);
        }
    }
}
