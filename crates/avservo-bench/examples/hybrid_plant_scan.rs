//! The plant integration of the sampled loop (issue 22, item 3): how few RHS evaluations per
//! 1 ms tick reach the loop's accuracy. Runs `avservo_bench::hybrid_config` (100 s, 1 kHz
//! controller, 60 Hz camera, noise 0.3 px, quantization 0.1 px) and the same without
//! quantization, with the arm between events integrated by
//!   - the adaptive pair of `solver` (today's default: tsit5 at rtol = atol = 1e-8),
//!   - one fixed explicit step per segment (steps <= h_max): Euler, explicit midpoint, Kutta's
//!     third order, classic RK4, the 5th-order solution of Dormand-Prince without its error
//!     estimate; the stages take sin/cos of q by angle addition from the step's start
//!     (`plant_fixed::SegmentPlant`), RK4 also without that reuse;
//!
//! against a reference of the same sampled loop: dopri5 at rtol = atol = 1e-12 between events.
//! Per case: RHS per tick, max |q - q_ref| [rad], |qdot - qdot_ref| [rad/s] and |e_c - e_c_ref|
//! [px] over the 10,001 output rows, max |y_c - y_c_ref| of the true image point at the 6,001
//! exposures [px], the frames whose quantized measurement differs from the reference's, and the
//! median thread CPU time of `simulate_with_plant` over rounds that rotate the cases.
//! Prints one JSON object per line (bench/hybrid_scan.py makes the table).
//!
//!   nice -n 10 cargo run --release -p avservo-bench --example hybrid_plant_scan [rounds] [duration_s]
//! Also `... hybrid_plant_scan ratio [rounds] [duration_s]`: the continuous run, the sampled run
//! with the default plant integration and with `sampling.plant_rk4_step = 1e-3`, through
//! `simulate()`, rotating rounds, thread CPU and wall; and `... hybrid_plant_scan one MODE`
//! (MODE continuous | adaptive | rk4) for one run of each under callgrind.

use avservo::blocks::SteppedPlant;
use avservo::config::Method;
use avservo::plant::ArmPlant;
use avservo::plant_fixed::{ClassicRk4, FixedStepped, FixedTableau, NoReuse};
use avservo::resolve::resolve;
use avservo::simulate::{simulate_with_plant, simulate};
use avservo::{Config, Trajectory};
use std::hint::black_box;
use std::time::Instant;

fn cpu_s() -> f64 {
    let mut ts = libc::timespec { tv_sec: 0, tv_nsec: 0 };
    // SAFETY: clock_gettime writes one timespec through a valid pointer.
    unsafe { libc::clock_gettime(libc::CLOCK_THREAD_CPUTIME_ID, &mut ts) };
    ts.tv_sec as f64 + ts.tv_nsec as f64 * 1e-9
}

/// Euler's method.
struct Euler;
impl FixedTableau<1> for Euler {
    const A: [[f64; 1]; 1] = [[0.0]];
    const B: [f64; 1] = [1.0];
    const C: [f64; 1] = [0.0];
}
/// The explicit midpoint rule (Runge 1895).
struct Midpoint;
impl FixedTableau<2> for Midpoint {
    const A: [[f64; 2]; 2] = [[0.0, 0.0], [0.5, 0.0]];
    const B: [f64; 2] = [0.0, 1.0];
    const C: [f64; 2] = [0.0, 0.5];
}
/// Kutta's third-order method (Hairer, Norsett and Wanner I, Table II.1.1).
struct Kutta3;
impl FixedTableau<3> for Kutta3 {
    const A: [[f64; 3]; 3] = [[0.0; 3], [0.5, 0.0, 0.0], [-1.0, 2.0, 0.0]];
    const B: [f64; 3] = [1.0 / 6.0, 2.0 / 3.0, 1.0 / 6.0];
    const C: [f64; 3] = [0.0, 0.5, 1.0];
}
/// The 5th-order solution of Dormand and Prince (1980), 6 stages, no error estimate.
struct Dp5;
impl FixedTableau<6> for Dp5 {
    const A: [[f64; 6]; 6] = [
        [0.0; 6],
        [1.0 / 5.0, 0.0, 0.0, 0.0, 0.0, 0.0],
        [3.0 / 40.0, 9.0 / 40.0, 0.0, 0.0, 0.0, 0.0],
        [44.0 / 45.0, -56.0 / 15.0, 32.0 / 9.0, 0.0, 0.0, 0.0],
        [19372.0 / 6561.0, -25360.0 / 2187.0, 64448.0 / 6561.0, -212.0 / 729.0, 0.0, 0.0],
        [9017.0 / 3168.0, -355.0 / 33.0, 46732.0 / 5247.0, 49.0 / 176.0, -5103.0 / 18656.0, 0.0],
    ];
    const B: [f64; 6] = [35.0 / 384.0, 0.0, 500.0 / 1113.0, 125.0 / 192.0, -2187.0 / 6784.0, 11.0 / 84.0];
    const C: [f64; 6] = [0.0, 1.0 / 5.0, 3.0 / 10.0, 4.0 / 5.0, 8.0 / 9.0, 1.0];
}

fn arm(cfg: &Config) -> (ArmPlant, nalgebra::Vector4<f64>) {
    let sys = resolve(cfg).expect("hybrid config");
    (ArmPlant { arm: sys.arm, singular_tol: sys.singular_tol }, sys.arm_x0())
}

/// One sampled run of `cfg` with the arm integrated as `case` says (h_max [s] for a fixed step).
fn run(cfg: &Config, case: &str, h: f64) -> Trajectory {
    let (p, x0) = arm(cfg);
    let n = cfg.solver.max_steps;
    fn go<P: SteppedPlant>(cfg: &Config, plant: P) -> Trajectory {
        simulate_with_plant(cfg, plant, &mut |_| true).expect("sampled run")
    }
    match case {
        "adaptive" => simulate(cfg, &mut |_| true).expect("sampled run"),
        "reference" => {
            let mut c = cfg.clone();
            c.solver.method = Method::Dopri5;
            c.solver.rtol = 1e-12;
            c.solver.atol = 1e-12;
            simulate(&c, &mut |_| true).expect("reference run")
        }
        "euler" => go(cfg, FixedStepped::<_, 4, Euler, 1>::new(p, h, n, 0.0, &x0)),
        "midpoint" => go(cfg, FixedStepped::<_, 4, Midpoint, 2>::new(p, h, n, 0.0, &x0)),
        "kutta3" => go(cfg, FixedStepped::<_, 4, Kutta3, 3>::new(p, h, n, 0.0, &x0)),
        "rk4" => go(cfg, FixedStepped::<_, 4, ClassicRk4, 4>::new(p, h, n, 0.0, &x0)),
        "rk4_no_reuse" => go(cfg, FixedStepped::<_, 4, ClassicRk4, 4>::new(NoReuse(p), h, n, 0.0, &x0)),
        "dp5" => go(cfg, FixedStepped::<_, 4, Dp5, 6>::new(p, h, n, 0.0, &x0)),
        _ => panic!("unknown case {case}"),
    }
}

fn max_diff(a: &Trajectory, b: &Trajectory, cols: std::ops::Range<usize>, states: bool) -> f64 {
    let mut m = 0.0f64;
    for k in 0..a.t.len().min(b.t.len()) {
        for j in cols.clone() {
            let (x, y) = if states { (a.states[k][j], b.states[k][j]) } else { (a.signals[k][j], b.signals[k][j]) };
            m = m.max((x - y).abs());
        }
    }
    m
}

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(|a, b| a.partial_cmp(b).unwrap());
    v[v.len() / 2]
}

fn scan(rounds: usize, duration: f64) {
    let mut quant = avservo_bench::hybrid_config();
    quant.solver.duration = duration;
    let mut smooth = quant.clone();
    smooth.vision.quantization = 0.0;
    let cases: &[(&str, f64)] = &[
        ("adaptive", 0.0),
        ("euler", 1e-3),
        ("midpoint", 1e-3),
        ("kutta3", 1e-3),
        ("rk4", 1e-3),
        ("rk4_no_reuse", 1e-3),
        ("dp5", 1e-3),
        ("rk4", 2.5e-4),
    ];
    for (label, cfg) in [("quantized", &quant), ("unquantized", &smooth)] {
        let r = run(cfg, "reference", 0.0);
        let mut cpu = vec![Vec::new(); cases.len()];
        let mut trs: Vec<Option<Trajectory>> = vec![None; cases.len()];
        for round in 0..rounds.max(1) {
            for i in 0..cases.len() {
                let j = (i + round) % cases.len();
                let (case, h) = cases[j];
                let c0 = cpu_s();
                let tr = black_box(run(cfg, case, h));
                cpu[j].push(cpu_s() - c0);
                trs[j] = Some(tr);
            }
        }
        for (j, (case, h)) in cases.iter().enumerate() {
            let tr = trs[j].as_ref().unwrap();
            let frames_differ = tr.frames.iter().zip(&r.frames).filter(|(a, b)| a.y_c_meas != b.y_c_meas).count();
            let y_true = tr.frames.iter().zip(&r.frames).map(|(a, b)| (a.y_c_true - b.y_c_true).amax()).fold(0.0, f64::max);
            println!(
                "{{\"config\": \"{label}\", \"case\": \"{case}\", \"h_max\": {h:e}, \"rhs_per_tick\": {:.4}, \"n_rhs\": {}, \"ticks\": {}, \
                 \"err_q\": {:e}, \"err_qdot\": {:e}, \"err_e_c\": {:e}, \"err_y_c_frames\": {:e}, \"frames_differ\": {}, \"frames\": {}, \
                 \"cpu_ms\": {:.3}, \"ref_n_rhs\": {}}}",
                tr.stats.n_rhs as f64 / tr.ticks as f64,
                tr.stats.n_rhs,
                tr.ticks,
                max_diff(tr, &r, 0..2, true),
                max_diff(tr, &r, 2..4, true),
                max_diff(tr, &r, 10..12, false),
                y_true,
                frames_differ,
                tr.frames.len(),
                median(cpu[j].clone()) * 1e3,
                r.stats.n_rhs,
            );
        }
    }
}

/// The continuous run and the sampled run (default plant integration, RK4 at 1 ms) through
/// simulate(), in rotating rounds: thread CPU and wall per round.
fn ratio(rounds: usize, duration: f64) {
    let mut cont = Config::default_preset();
    cont.solver.duration = duration;
    let mut hy = avservo_bench::hybrid_config();
    hy.solver.duration = duration;
    let mut rk = hy.clone();
    rk.sampling.plant_rk4_step = 1e-3;
    let cfgs = [("continuous", &cont), ("adaptive", &hy), ("rk4", &rk)];
    for c in &cfgs {
        black_box(simulate(c.1, &mut |_| true).expect("warm-up"));
    }
    for round in 0..rounds {
        for i in 0..cfgs.len() {
            let (name, cfg) = cfgs[(i + round) % cfgs.len()];
            let (w0, c0) = (Instant::now(), cpu_s());
            let tr = black_box(simulate(cfg, &mut |_| true).expect("100 s run"));
            let (cpu, wall) = (cpu_s() - c0, w0.elapsed().as_secs_f64());
            println!("{{\"round\": {round}, \"case\": \"{name}\", \"cpu_s\": {cpu:.6}, \"wall_s\": {wall:.6}, \"n_rhs\": {}, \"ticks\": {}}}", tr.stats.n_rhs, tr.ticks);
        }
    }
}

/// `plant` over the events of `log` with its torques (avservo_bench::hybrid::replay_plant for any plant).
#[inline(never)]
fn replay<P: SteppedPlant>(log: &avservo_bench::hybrid::TickLog, mut plant: P) -> avservo::integrate::Stats {
    let (mut k, mut tau, mut next_out) = (0usize, nalgebra::Vector2::zeros(), 0usize);
    for win in log.events.windows(2) {
        if k < log.t_ns.len() && log.t_ns[k] == win[0] {
            tau = log.tau[k];
            k += 1;
        }
        plant.advance(win[1] as f64 / 1e9, &tau, &[], &mut next_out, &mut |_, _, _, _| {}, &mut |_| true).expect("plant replay");
    }
    black_box(plant.q_qdot());
    plant.stats()
}

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let num = |i: usize, d: f64| args.get(i).map(|s| s.parse::<f64>().expect("a number")).unwrap_or(d);
    match args.first().map(String::as_str) {
        Some("ratio") => ratio(num(1, 15.0) as usize, num(2, 100.0)),
        Some("replay") => {
            // the plant alone over one run's events and torques: log-only, then adaptive | rk4
            // the log of a run with the same plant integration (an open-loop replay of another run's
            // torques drifts away from it)
            let cfg = avservo_bench::hybrid_config();
            let (p, x0) = arm(&cfg);
            let sys = resolve(&cfg).unwrap();
            let log = match args.get(1).map(String::as_str) {
                Some("rk4") | Some("log-rk4") => avservo_bench::hybrid::tick_log_with(&cfg, avservo::simulate::hybrid_loop_with(&cfg, &sys, FixedStepped::<_, 4>::new(p, 1e-3, usize::MAX, 0.0, &x0))),
                _ => avservo_bench::hybrid::tick_log(&cfg),
            };
            let st = match args.get(1).map(String::as_str) {
                Some("adaptive") => replay(&log, avservo::simulate::hybrid_loop(&cfg, &resolve(&cfg).unwrap()).plant),
                Some("rk4") => replay(&log, FixedStepped::<_, 4>::new(p, 1e-3, usize::MAX, 0.0, &x0)),
                _ => Default::default(),
            };
            eprintln!("replay: {st:?}");
        }
        Some("one") => {
            let mut cfg = if args.get(1).map(String::as_str) == Some("continuous") { Config::default_preset() } else { avservo_bench::hybrid_config() };
            if args.get(1).map(String::as_str) == Some("rk4") {
                cfg.sampling.plant_rk4_step = 1e-3;
            }
            let tr = simulate(black_box(&cfg), &mut |_| true).expect("100 s run");
            eprintln!("n_rhs {}, ticks {}, rows {}", tr.stats.n_rhs, tr.ticks, tr.t.len());
        }
        _ => scan(num(0, 3.0) as usize, num(1, 100.0)),
    }
}
