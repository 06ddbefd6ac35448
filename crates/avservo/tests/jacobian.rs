//! The closed loop's analytic Jacobian (`ClosedLoop::jacobian_into`, its `OdeSystem::jacobian`)
//! and each block's partials against Richardson-extrapolated central differences, at states of
//! simulated trajectories (presets `paper` and `default`) plus seeded perturbations.
//!
//! The bound, entry by entry (`Fd::check`): |J - R| <= 2 e + 1e-9 |R| + 32 eps (|f_i| + T_i) / h_j
//! with R the extrapolated difference quotient (error O(h^6)) and e = |R - R_4|, R_4 the O(h^4)
//! quotient at h/2: e estimates R_4's error, which is larger than R's (O(h^4) against O(h^6)); 1e-9 |R| is the
//! relative floor of an extrapolation that has converged; the last term is the round-off of a
//! difference quotient with step h_j of a quantity whose terms are of size T_i = sum_m |J_im| s_m
//! (s_m: the state's scale), amplified about 6 times by the extrapolation weights (the weight of
//! the h/4 quotient is 64/45, its round-off 4 eps/h). A wrong
//! partial is off by a multiple of |J_ij| or of T_i / s_j, far above every term.

use avservo::arm::{Arm, Trig};
use avservo::closed_loop::Eval;
use avservo::config::{CascadeReading, Leakage, MotionSpace};
use avservo::integrate::{Bdf, Integrator, OdeSystem};
use avservo::regressor::{regressor, regressor_a_partials, regressor_t_partials};
use avservo::robust::Modification;
use avservo::visual_servo::{vs_in, VsState};
use avservo::{simulate, ClosedLoop, Config, State, N_STATE};
use nalgebra::{Matrix2, SMatrix, SVector, Vector2, Vector3, Vector5};
use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};
use std::cell::Cell;

type Jac = SMatrix<f64, N_STATE, N_STATE>;

/// Richardson-extrapolated central differences of f at x, steps h_j = h_rel s_j.
struct Fd {
    /// m x n: the O(h^6) quotient R and its error estimate e
    r: Vec<Vec<f64>>,
    e: Vec<Vec<f64>>,
    /// |f_i| at the stencil's points (max)
    f_mag: Vec<f64>,
    h: Vec<f64>,
}

impl Fd {
    fn new(f: &dyn Fn(&[f64]) -> Vec<f64>, x: &[f64], s: &[f64], h_rel: f64) -> Fd {
        let n = x.len();
        let m = f(x).len();
        let (mut r, mut e) = (vec![vec![0.0; n]; m], vec![vec![0.0; n]; m]);
        let mut f_mag: Vec<f64> = f(x).iter().map(|v| v.abs()).collect();
        let mut h = vec![0.0; n];
        for j in 0..n {
            h[j] = h_rel * s[j];
            let mut d = |hj: f64| -> Vec<f64> {
                let (mut xp, mut xm) = (x.to_vec(), x.to_vec());
                xp[j] += hj;
                xm[j] -= hj;
                let (fp, fm) = (f(&xp), f(&xm));
                for i in 0..m {
                    f_mag[i] = f_mag[i].max(fp[i].abs()).max(fm[i].abs());
                }
                (0..m).map(|i| (fp[i] - fm[i]) / (xp[j] - xm[j])).collect()
            };
            let (d1, d2, d4) = (d(h[j]), d(h[j] / 2.0), d(h[j] / 4.0));
            for i in 0..m {
                let r4_1 = (4.0 * d2[i] - d1[i]) / 3.0;
                let r4_2 = (4.0 * d4[i] - d2[i]) / 3.0;
                r[i][j] = (16.0 * r4_2 - r4_1) / 15.0;
                e[i][j] = (r[i][j] - r4_2).abs();
            }
        }
        Fd { r, e, f_mag, h }
    }

    /// Checks `a` (m x n) entry by entry against the bound of the module comment, skipping the
    /// columns in `skip`; the largest |a - R| / bound.
    fn check(&self, what: &str, a: &dyn Fn(usize, usize) -> f64, s: &[f64], skip: &[usize]) -> f64 {
        let (m, n) = (self.r.len(), self.h.len());
        let mut worst = 0.0f64;
        for i in 0..m {
            let t_i: f64 = (0..n).map(|k| a(i, k).abs() * s[k]).sum();
            for j in (0..n).filter(|j| !skip.contains(j)) {
                let r = self.r[i][j];
                let bound = 2.0 * self.e[i][j] + 1e-9 * r.abs() + 32.0 * f64::EPSILON * (self.f_mag[i] + t_i) / self.h[j];
                let err = (a(i, j) - r).abs();
                assert!(err <= bound, "{what}: d f_{i}/d x_{j} = {:e}, differences {r:e} (error estimate {:e}), |diff| {err:e} > bound {bound:e}", a(i, j), self.e[i][j]);
                worst = worst.max(err / bound);
            }
        }
        worst
    }
}

/// States of a run of `cfg` (its partial result if it diverges: preset `paper` does) at its
/// output times, and each state's scale over the run (max |x_j|, floored).
fn trajectory(cfg: &Config) -> (Vec<(f64, State)>, State) {
    let traj = match simulate(cfg, &mut |_| true) {
        Ok(t) => t,
        Err(avservo::SimError::Diverged { partial, .. }) => *partial,
        Err(e) => panic!("{e}"),
    };
    let xs: Vec<(f64, State)> = traj.t.iter().zip(&traj.states).map(|(t, x)| (*t, State::from_column_slice(x))).collect();
    let mut scale = State::zeros();
    for j in 0..N_STATE {
        scale[j] = xs.iter().map(|(_, x)| x[j].abs()).fold(1e-6, f64::max);
    }
    (xs, scale)
}

fn preset(name: &str) -> Config {
    let mut cfg = Config::preset(name).unwrap();
    if name == "paper" {
        // gamma = 10 diverges within milliseconds: its first 2 ms
        cfg.solver.output_dt = 2e-4;
        cfg.solver.max_steps = 20_000;
    } else {
        cfg.solver.output_dt = 10.0;
    }
    cfg
}

/// x + 10 % of each state's scale, uniformly perturbed.
fn perturb(x: &State, scale: &State, rng: &mut StdRng) -> State {
    State::from_fn(|j, _| x[j] + 0.1 * scale[j] * rng.random_range(-1.0..1.0))
}

fn loop_rhs(sys: &ClosedLoop, t: f64) -> impl Fn(&[f64]) -> Vec<f64> + '_ {
    move |x: &[f64]| {
        let mut dx = State::zeros();
        sys.rhs(t, &State::from_column_slice(x), &mut dx);
        dx.as_slice().to_vec()
    }
}

/// The loop's Jacobian against differences at (t, x); its worst error / bound.
fn check_loop(what: &str, sys: &ClosedLoop, t: f64, x: &State, scale: &State, skip: &[usize]) -> f64 {
    check_loop_h(what, sys, t, x, scale, skip, 1e-2)
}

/// [`check_loop`] with steps h_rel times the states' scales.
fn check_loop_h(what: &str, sys: &ClosedLoop, t: f64, x: &State, scale: &State, skip: &[usize], h_rel: f64) -> f64 {
    let mut jac = Jac::from_element(f64::NAN);
    assert_eq!(sys.jacobian(t, x, &State::zeros(), &mut jac), 0, "the analytic Jacobian evaluates no RHS");
    let fd = Fd::new(&loop_rhs(sys, t), x.as_slice(), scale.as_slice(), h_rel);
    fd.check(&format!("{what} at t = {t}"), &|i, j| jac[(i, j)], scale.as_slice(), skip)
}

#[test]
fn loop_jacobian_matches_differences_on_the_presets() {
    let mut rng = StdRng::seed_from_u64(22);
    for name in ["paper", "default"] {
        let cfg = preset(name);
        let sys = ClosedLoop::new(&cfg).unwrap();
        let (xs, scale) = trajectory(&cfg);
        assert!(xs.len() >= 9, "{name}: {} states", xs.len());
        let mut worst = 0.0f64;
        for (t, x) in &xs {
            worst = worst.max(check_loop(name, &sys, *t, x, &scale, &[]));
            for _ in 0..3 {
                worst = worst.max(check_loop(name, &sys, *t, &perturb(x, &scale, &mut rng), &scale, &[]));
            }
        }
        println!("{name}: worst |J - R| / bound {worst:.2e} over {} states", 4 * xs.len());
    }
}

/// Which side of each dead zone (41'), (10') the loop is on at x.
fn dead_zone_sides(sys: &ClosedLoop, t: f64, x: &State) -> [bool; 3] {
    let e: Eval = sys.eval(t, x);
    let (dz_e, dz_s) = (sys.controller.visual_servo.robust.dead_zone, sys.controller.slotine_li.robust.dead_zone);
    [e.e_c[0].abs() > dz_e, e.e_c[1].abs() > dz_e, e.sigma.norm() > dz_s]
}

/// The stencil of `Fd` (x +- h/4 .. h along each state) stays on one side of every dead zone.
fn smooth_around(sys: &ClosedLoop, t: f64, x: &State, scale: &State) -> bool {
    let side = dead_zone_sides(sys, t, x);
    (0..N_STATE).all(|j| {
        [-1.0, -0.5, -0.25, 0.25, 0.5, 1.0].iter().all(|f| {
            let mut xp = *x;
            xp[j] += f * 1e-2 * scale[j];
            dead_zone_sides(sys, t, &xp) == side
        })
    })
}

#[test]
fn loop_jacobian_matches_differences_with_every_option() {
    // default with the other cascade reading and Slotine-Li space, and the robust modifications
    // (both leakages, both dead zones; the boxes are checked below)
    let cfg = preset("default");
    let (xs, scale) = trajectory(&cfg);
    let base = ClosedLoop::new(&cfg).unwrap();
    let mut rng = StdRng::seed_from_u64(41);
    let theta0 = SVector::<f64, 5>::from_column_slice(&xs[0].1.as_slice()[avservo::state::idx::THETA_1..avservo::state::idx::THETA_1 + 5]);
    let a0 = SVector::<f64, 5>::from_column_slice(&xs[0].1.as_slice()[avservo::state::idx::A_HAT..avservo::state::idx::A_HAT + 5]);
    for variant in 0..4 {
        let mut sys = base.clone();
        match variant {
            0 => sys.controller.cascade.reading = CascadeReading::Literal,
            1 => sys.controller.slotine_li.space = MotionSpace::Cartesian,
            _ => {
                let leakage = if variant == 2 { Leakage::Sigma } else { Leakage::E1 };
                sys.controller.visual_servo.robust = Modification { leakage, rate: 0.3, dead_zone: 2.0, center: theta0, bounds: None };
                sys.controller.slotine_li.robust = Modification { leakage, rate: 0.2, dead_zone: 0.01, center: a0, bounds: None };
            }
        }
        let (mut n, mut inside) = (0, [0usize; 3]);
        for (t, x) in &xs {
            for _ in 0..4 {
                let xp = perturb(x, &scale, &mut rng);
                if variant >= 2 && !smooth_around(&sys, *t, &xp, &scale) {
                    continue;
                }
                for (k, s) in dead_zone_sides(&sys, *t, &xp).iter().enumerate() {
                    inside[k] += usize::from(!s);
                }
                check_loop(&format!("variant {variant}"), &sys, *t, &xp, &scale, &[]);
                n += 1;
            }
        }
        assert!(n >= 20, "variant {variant}: {n} states checked");
        println!("variant {variant}: {n} states, inside the dead zones (e_c1, e_c2, sigma): {inside:?}");
    }
}

#[test]
fn projection_holds_its_rows_at_zero() {
    // a_hat_i on a face of its box with an outward rate: (10')'s row i is zero, in every column but
    // a_hat_i's own (moving a_hat_i inwards leaves the face: a kink). The entry and state of the run
    // whose rate keeps its sign furthest across the stencil (steps 1e-4 of the scales).
    let h_rel = 1e-4;
    let cfg = preset("default");
    let (xs, scale) = trajectory(&cfg);
    let mut sys = ClosedLoop::new(&cfg).unwrap();
    let margin = |t: f64, x: &State, i: usize| {
        let rate = sys.eval(t, x).dx[i];
        let mut m = f64::INFINITY;
        for j in 0..N_STATE {
            for f in [-1.0, 1.0] {
                let mut xp = *x;
                xp[j] += f * h_rel * scale[j];
                m = m.min(sys.eval(t, &xp).dx[i] * rate.signum() / rate.abs());
            }
        }
        m
    };
    let mut cands = Vec::new();
    for (t, x) in &xs {
        for k in 0..5 {
            let i = avservo::state::idx::A_HAT + k;
            cands.push((margin(*t, x, i), *t, *x, k));
        }
    }
    let &(m, t, mut x, k) = cands.iter().max_by(|a, b| a.0.total_cmp(&b.0)).unwrap();
    assert!(m > 0.5, "no state keeps the sign of da_hat/dt across the stencil ({m})");
    let i = avservo::state::idx::A_HAT + k;
    let rate = sys.eval(t, &x).dx[i];
    let (lo, hi) = if rate > 0.0 { (x[i] - 1.0, x[i]) } else { (x[i], x[i] + 1.0) };
    let mut lo_v = SVector::<f64, 5>::repeat(-1e9);
    let mut hi_v = SVector::<f64, 5>::repeat(1e9);
    lo_v[k] = lo;
    hi_v[k] = hi;
    sys.controller.slotine_li.robust = Modification { leakage: Leakage::None, rate: 0.0, dead_zone: 0.0, center: SVector::zeros(), bounds: Some((lo_v, hi_v)) };
    x[i] = if rate > 0.0 { hi } else { lo };
    assert_eq!(sys.eval(t, &x).dx[i], 0.0);
    let mut jac = Jac::zeros();
    sys.jacobian(t, &x, &State::zeros(), &mut jac);
    assert!(jac.row(i).iter().all(|v| *v == 0.0));
    assert!(jac.row(i + 1 - 2 * (k / 4)).iter().any(|v| *v != 0.0), "a free neighbour's row is not zero");
    check_loop_h("projection", &sys, t, &x, &scale, &[i], h_rel);
}

#[test]
fn linear_rows_are_exact() {
    // the rows the paper gives in closed form: dq/dt = qdot, the reference model (18), the filters
    // zeta_y' = -lambda_0 zeta_y + y_c and omega_f' = -lambda_c omega_f + omega with dy_c/dq = K_p J(q)
    let cfg = preset("default");
    let sys = ClosedLoop::new(&cfg).unwrap();
    let (xs, _) = trajectory(&cfg);
    use avservo::state::idx;
    let vs = &sys.controller.visual_servo;
    let (lc, l0) = (vs.lambda_c, vs.lambda_0);
    for (t, x) in &xs {
        let mut jac = Jac::from_element(f64::NAN);
        sys.jacobian(*t, x, &State::zeros(), &mut jac);
        let mut expect = Jac::zeros();
        let dyc = sys.camera.k_p * sys.arm.jacobian(&Vector2::new(x[0], x[1]));
        for k in 0..2 {
            expect[(idx::Q + k, idx::QDOT + k)] = 1.0;
            expect[(idx::Y_CD + k, idx::YDOT_CD + k)] = 1.0;
            expect[(idx::YDOT_CD + k, idx::Y_CD + k)] = -lc * lc;
            expect[(idx::YDOT_CD + k, idx::YDOT_CD + k)] = -2.0 * lc;
            expect[(idx::ZETA_Y + k, idx::ZETA_Y + k)] = -l0;
            expect[(idx::OMEGA_F + k, idx::OMEGA_F + k)] = -lc;
            expect[(idx::OMEGA_F + k, idx::ZETA_Y + k)] = 2.0 * lc * l0 * l0;
            for m in 0..2 {
                expect[(idx::ZETA_Y + k, idx::Q + m)] = dyc[(k, m)];
                expect[(idx::OMEGA_F + k, idx::Q + m)] = -(lc * lc + 2.0 * lc * l0) * dyc[(k, m)];
            }
        }
        for row in [idx::Q, idx::Q + 1, idx::Y_CD, idx::Y_CD + 1, idx::YDOT_CD, idx::YDOT_CD + 1, idx::ZETA_Y, idx::ZETA_Y + 1, idx::OMEGA_F, idx::OMEGA_F + 1] {
            for c in 0..N_STATE {
                let (a, b) = (jac[(row, c)], expect[(row, c)]);
                assert!((a - b).abs() <= 4.0 * f64::EPSILON * b.abs(), "row {row}, column {c}: {a:e} against {b:e}");
            }
        }
    }
}

/// x' = A x: the provided `OdeSystem::jacobian` (forward differences) recovers A, N evaluations.
struct Linear(SMatrix<f64, 3, 3>);
impl OdeSystem<3> for Linear {
    fn rhs(&self, _t: f64, x: &SVector<f64, 3>, dx: &mut SVector<f64, 3>) {
        *dx = self.0 * x;
    }
}

#[test]
fn provided_jacobian_is_forward_differences() {
    let a = SMatrix::<f64, 3, 3>::new(-200.0, 1.0, 0.5, 0.0, -1.0, 3.0, 2.0, -4.0, 0.1);
    let sys = Linear(a);
    let x = SVector::<f64, 3>::new(0.3, -2.0, 5.0);
    let mut jac = SMatrix::<f64, 3, 3>::zeros();
    let n = sys.jacobian(0.0, &x, &(a * x), &mut jac);
    assert_eq!(n, 3);
    // forward differences of a linear map: exact up to the round-off of (f(x + h) - f(x)) / h
    assert!((jac - a).abs().max() < 1e-6 * a.abs().max(), "{jac} against {a}");
}

/// The loop, counting its RHS evaluations.
struct Counted<'a>(&'a ClosedLoop, Cell<usize>);
impl OdeSystem<N_STATE> for Counted<'_> {
    fn rhs(&self, t: f64, x: &State, dx: &mut State) {
        self.1.set(self.1.get() + 1);
        self.0.rhs(t, x, dx);
    }
    fn jacobian(&self, t: f64, x: &State, f0: &State, jac: &mut Jac) -> usize {
        self.0.jacobian(t, x, f0, jac)
    }
}

#[test]
fn bdf_counts_what_the_jacobian_evaluates() {
    // n_rhs is the evaluations made; the analytic Jacobian adds none, forward differences 26 each
    let mut cfg = preset("default");
    cfg.solver.duration = 5.0;
    let sys = ClosedLoop::new(&cfg).unwrap();
    let x0 = sys.initial_state(&cfg);
    let grid = [0.0, 5.0];
    let counted = Counted(&sys, Cell::new(0));
    let stats = Bdf::new(1e-6, 1e-8, 100_000).integrate(&counted, 0.0, &x0, &grid, &mut |_, _, _| {}, &mut |_| true).unwrap();
    assert_eq!(stats.n_rhs, counted.1.get());
    assert!(stats.n_jac >= 2);
    /// The same loop with the provided forward-difference Jacobian.
    struct Differenced<'a>(&'a ClosedLoop);
    impl OdeSystem<N_STATE> for Differenced<'_> {
        fn rhs(&self, t: f64, x: &State, dx: &mut State) {
            self.0.rhs(t, x, dx);
        }
    }
    let mut end = [State::zeros(); 2];
    let fd_stats = Bdf::new(1e-6, 1e-8, 100_000).integrate(&Differenced(&sys), 0.0, &x0, &grid, &mut |k, _, x| end[k] = *x, &mut |_| true).unwrap();
    let mut end_an = State::zeros();
    Bdf::new(1e-6, 1e-8, 100_000).integrate(&sys, 0.0, &x0, &grid, &mut |k, _, x| if k == 1 { end_an = *x }, &mut |_| true).unwrap();
    assert!(fd_stats.n_rhs >= N_STATE * fd_stats.n_jac);
    // both reach the same state to within the tolerance's order (the Jacobian only steers Newton)
    let scale = end[1].abs().map(|v| 1e-8 + 1e-6 * v);
    assert!((end_an - end[1]).component_div(&scale).abs().max() < 1e3, "{end_an} against {}", end[1]);
}

// ---- the blocks' partials ----------------------------------------------------------------

fn vec_of(v: &[f64]) -> Vec<f64> {
    v.to_vec()
}

fn check_block(what: &str, f: &dyn Fn(&[f64]) -> Vec<f64>, x: &[f64], a: &dyn Fn(usize, usize) -> f64) {
    let s: Vec<f64> = x.iter().map(|v| v.abs().max(0.1)).collect();
    Fd::new(f, x, &s, 1e-2).check(what, a, &s, &[]);
}

fn random_point(rng: &mut StdRng) -> (Vector2<f64>, Vector2<f64>, Vector2<f64>, Vector2<f64>) {
    // q2 away from the singular 0 and pi
    let q = Vector2::new(rng.random_range(-1.0..1.0), rng.random_range(0.5..2.6));
    let mut v2 = |lo: f64, hi: f64| Vector2::new(rng.random_range(lo..hi), rng.random_range(lo..hi));
    (q, v2(-2.0, 2.0), v2(-2.0, 2.0), v2(-20.0, 20.0))
}

fn arm() -> Arm {
    ClosedLoop::new(&Config::preset("default").unwrap()).unwrap().arm
}

#[test]
fn arm_partials() {
    let arm = arm();
    let mut rng = StdRng::seed_from_u64(1);
    for _ in 0..20 {
        let (q, qdot, tau, _) = random_point(&mut rng);
        let trig = Trig::new(&q);
        // J, Jdot along q
        let dj = arm.jacobian_dq_trig(&trig);
        let djd = arm.jacobian_dot_dq_trig(&trig, &qdot);
        let x = [q[0], q[1]];
        check_block("dJ/dq", &|x| vec_of(arm.jacobian(&Vector2::new(x[0], x[1])).as_slice()), &x, &|i, k| dj[k].as_slice()[i]);
        check_block("dJdot/dq", &|x| vec_of(arm.jacobian_dot(&Vector2::new(x[0], x[1]), &qdot).as_slice()), &x, &|i, k| djd[k].as_slice()[i]);
        check_block("dJdot/dqdot", &|w| vec_of(arm.jacobian_dot(&q, &Vector2::new(w[0], w[1])).as_slice()), &[qdot[0], qdot[1]], &|i, k| dj[k].as_slice()[i]);
        // forward dynamics (3) in (q, qdot, tau)
        let qddot = arm.forward_dynamics(&q, &qdot, &tau);
        let (fq, fqd, fm) = arm.forward_dynamics_partials_trig(&trig, &qdot, &qddot);
        let x6 = [q[0], q[1], qdot[0], qdot[1], tau[0], tau[1]];
        let f = |x: &[f64]| vec_of(arm.forward_dynamics(&Vector2::new(x[0], x[1]), &Vector2::new(x[2], x[3]), &Vector2::new(x[4], x[5])).as_slice());
        check_block("forward dynamics", &f, &x6, &|i, k| [fq, fqd, fm][k / 2][(i, k % 2)]);
        // independent of the regressor's: Y(q, qdot, qdot, qddot) a = M qddot + C qdot + g, so
        // d qddot/dq = -M^{-1} d(Y a)/dq and d qddot/dqdot = -M^{-1} (d/dqdot + d/dqdot_r)(Y a)
        let pa = regressor_a_partials(&trig, &qdot, &qdot, &qddot, &arm.a);
        assert!((fq + fm * pa.q).abs().max() <= 1e-10 * fq.abs().max().max(1.0));
        assert!((fqd + fm * (pa.qdot + pa.qdot_r)).abs().max() <= 1e-10 * fqd.abs().max().max(1.0));
    }
}

#[test]
fn regressor_partials() {
    let a = arm().a;
    let mut rng = StdRng::seed_from_u64(2);
    for _ in 0..20 {
        let (q, qdot, qdot_r, qddot_r) = random_point(&mut rng);
        let s = Vector2::new(rng.random_range(-1.0..1.0), rng.random_range(-1.0..1.0));
        let x = [q[0], q[1], qdot[0], qdot[1], qdot_r[0], qdot_r[1], qddot_r[0], qddot_r[1]];
        let y_of = |x: &[f64]| regressor(&Vector2::new(x[0], x[1]), &Vector2::new(x[2], x[3]), &Vector2::new(x[4], x[5]), &Vector2::new(x[6], x[7]));
        let trig = Trig::new(&q);
        let pa = regressor_a_partials(&trig, &qdot, &qdot_r, &qddot_r, &a);
        check_block("Y a", &|x| vec_of((y_of(x) * a).as_slice()), &x, &|i, k| [pa.q, pa.qdot, pa.qdot_r, pa.qddot_r][k / 2][(i, k % 2)]);
        let pt = regressor_t_partials(&trig, &qdot, &qdot_r, &qddot_r, &s);
        check_block("Y^T s", &|x| vec_of((y_of(x).transpose() * s).as_slice()), &x, &|i, k| [pt.q, pt.qdot, pt.qdot_r, pt.qddot_r][k / 2][(i, k % 2)]);
    }
}

#[test]
fn cascade_and_slotine_li_partials() {
    let cfg = Config::preset("default").unwrap();
    let base = ClosedLoop::new(&cfg).unwrap().controller;
    let kin = base.kinematics;
    let mut rng = StdRng::seed_from_u64(3);
    let a_hat0 = Vector5::new(2.0, 0.1, 0.1, 30.0, 1.5);
    for variant in 0..4 {
        let (mut cas, mut sl) = (base.cascade, base.slotine_li);
        if variant == 1 {
            cas.reading = CascadeReading::Literal;
            sl.space = MotionSpace::Cartesian;
        }
        if variant >= 2 {
            let leakage = if variant == 2 { Leakage::Sigma } else { Leakage::E1 };
            sl.robust = Modification { leakage, rate: 0.4, dead_zone: 0.05, center: a_hat0 * 0.9, bounds: None };
        }
        for _ in 0..20 {
            let (q, qdot, x_r, v) = random_point(&mut rng);
            let a_hat = a_hat0 + Vector5::from_fn(|_, _| rng.random_range(-0.1..0.1));
            // cascade (14), (16) in (x_r, v, qdot, q)
            let x8 = [x_r[0], x_r[1], v[0], v[1], qdot[0], qdot[1], q[0], q[1]];
            let cas_of = |x: &[f64]| {
                let q = Vector2::new(x[6], x[7]);
                let qd = Vector2::new(x[4], x[5]);
                cas.evaluate(&Vector2::new(x[0], x[1]), &Vector2::new(x[2], x[3]), &qd, &kin.jacobian(&q), &kin.jacobian_dot(&q, &qd))
            };
            let trig = Trig::new(&q);
            let (j, jd) = (kin.jacobian_trig(&trig), kin.jacobian_dot_trig(&trig, &qdot));
            let out = cas.evaluate(&x_r, &v, &qdot, &j, &jd);
            let p = cas.partials(&out, &j, &jd, &kin.jacobian_dq_trig(&trig), &kin.jacobian_dot_dq_trig(&trig, &qdot));
            for (name, w, pick) in [("qdot_r", p.qdot_r, 0), ("sigma", p.sigma, 1), ("dx_r", p.dx_r, 2), ("qddot_r", p.qddot_r, 3)] {
                let f = |x: &[f64]| {
                    let o = cas_of(x);
                    vec_of([o.qdot_r, o.sigma, o.dx_r, o.qddot_r][pick].as_slice())
                };
                check_block(&format!("cascade {name} (variant {variant})"), &f, &x8, &|i, k| [w.x_r, w.v, w.qdot, w.q][k / 2][(i, k % 2)]);
            }
            // Slotine-Li (9)-(10) in (q, qdot, qdot_r, qddot_r, sigma, a_hat)
            let (qdot_r, qddot_r) = (out.qdot_r, out.qddot_r);
            let sigma = out.sigma;
            if variant >= 2 && (sigma.norm() - sl.robust.dead_zone).abs() < 0.2 * sigma.norm() {
                continue; // the stencil would cross the dead zone's edge
            }
            let mut x15 = vec![q[0], q[1], qdot[0], qdot[1], qdot_r[0], qdot_r[1], qddot_r[0], qddot_r[1], sigma[0], sigma[1]];
            x15.extend_from_slice(a_hat.as_slice());
            let law = |x: &[f64]| {
                let q = Vector2::new(x[0], x[1]);
                let trig = Trig::new(&q);
                let o = sl.law(&trig, &Vector2::new(x[2], x[3]), &Vector2::new(x[4], x[5]), &Vector2::new(x[6], x[7]), &Vector2::new(x[8], x[9]), &Vector5::from_column_slice(&x[10..15]), &kin.jacobian(&q));
                let mut v = vec_of(o.tau.as_slice());
                v.extend_from_slice(o.da_hat.as_slice());
                v
            };
            let sp = sl.partials(&trig, &qdot, &qdot_r, &qddot_r, &sigma, &a_hat, &j, &kin.jacobian_dq_trig(&trig));
            let entry = |i: usize, k: usize| -> f64 {
                if i < 2 {
                    let t = &sp.tau;
                    if k < 10 { [t.q, t.qdot, t.qdot_r, t.qddot_r, t.sigma][k / 2][(i, k % 2)] } else { t.a_hat[(i, k - 10)] }
                } else {
                    let d = &sp.da_hat;
                    if k < 10 { [d.q, d.qdot, d.qdot_r, d.qddot_r, d.sigma][k / 2][(i - 2, k % 2)] } else { d.a_hat[(i - 2, k - 10)] }
                }
            };
            check_block(&format!("Slotine-Li (variant {variant})"), &law, &x15, &entry);
        }
    }
}

#[test]
fn visual_servo_partials() {
    let cfg = Config::preset("default").unwrap();
    let base = ClosedLoop::new(&cfg).unwrap().controller.visual_servo;
    let mut rng = StdRng::seed_from_u64(4);
    let theta0 = [1e-3, 2e-4, -3e-3, 5e-4, 1e-3];
    for variant in 0..3 {
        let mut vs = base;
        // gains large enough that the adaptation's terms are visible next to the filters'
        vs.gamma = Vector2::new(1e-2, 2e-2);
        if variant >= 1 {
            let leakage = if variant == 1 { Leakage::Sigma } else { Leakage::E1 };
            vs.robust = Modification { leakage, rate: 0.5, dead_zone: 1.0, center: SVector::from(theta0), bounds: None };
        }
        for _ in 0..20 {
            let mut x: Vec<f64> = (0..15).map(|_| rng.random_range(-50.0..50.0)).collect();
            for k in 0..5 {
                x[vs_in::THETA_1 + k] = theta0[k] * rng.random_range(0.5..1.5);
            }
            if variant >= 1 && (x[vs_in::E_C].abs() - 1.0 < 5.0 || x[vs_in::E_C + 1].abs() - 1.0 < 5.0) {
                continue; // the stencil would cross the dead zone's edge
            }
            let r = Vector2::new(300.0, 250.0);
            let state = |x: &[f64]| VsState {
                zeta_y: Vector2::new(x[0], x[1]),
                zeta_v: Vector2::new(x[2], x[3]),
                omega_f: Vector2::new(x[4], x[5]),
                theta_1: Vector3::new(x[6], x[7], x[8]),
                theta_2: Vector2::new(x[9], x[10]),
            };
            let f = |x: &[f64]| {
                let o = vs.evaluate(&state(x), &Vector2::new(x[11], x[12]), &r, &Vector2::new(x[13], x[14]));
                let d = &o.d;
                let mut v = vec_of(o.v.as_slice());
                for p in [d.zeta_y.as_slice(), d.zeta_v.as_slice(), d.omega_f.as_slice(), d.theta_1.as_slice(), d.theta_2.as_slice()] {
                    v.extend_from_slice(p);
                }
                v
            };
            let p = vs.partials(&state(&x), &Vector2::new(x[11], x[12]), &r, &Vector2::new(x[13], x[14]));
            check_block(&format!("visual servo (variant {variant})"), &f, &x, &|i, k| if i < 2 { p.v[(i, k)] } else { p.d[(i - 2, k)] });
        }
    }
}

#[test]
fn dead_zone_partials() {
    let m = Modification::<1> { dead_zone: 0.5, ..Modification::none() };
    for e in [-3.0, -0.7, 0.6, 2.0] {
        check_block("dz", &|x| vec![m.dead_zone_scalar(x[0])], &[e], &|_, _| m.dead_zone_scalar_slope(e));
    }
    assert_eq!(m.dead_zone_scalar_slope(0.3), 0.0);
    for s in [Vector2::new(1.0, -2.0), Vector2::new(-0.4, 0.5), Vector2::new(3.0, 0.1)] {
        let d = m.dead_zone_vec_jacobian(&s);
        check_block("dz(sigma)", &|x| vec_of(m.dead_zone_vec(&Vector2::new(x[0], x[1])).as_slice()), s.as_slice(), &|i, k| d[(i, k)]);
    }
    assert_eq!(m.dead_zone_vec_jacobian(&Vector2::new(0.1, 0.2)), Matrix2::zeros());
}
