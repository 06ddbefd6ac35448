//! Rust-side bench: core ClosedLoop vs the fused limit, the sampled controller step, and the
//! hybrid (sampled) 100 s run against the continuous one with a breakdown of where its time goes.
//!
//!   cargo run --release -p avservo-bench -- [--quick] [--json out.json]
//!
//! Contenders run in one process, alternating (the order flips every repeat); every figure is a
//! median over repeats with its min, max and quartiles. Nothing here asserts a speed.
//!
//! JSON (--json): rhs_ns_core, rhs_ns_fused [ns per RHS, thread CPU time], rhs_ratio (ratio of
//! medians); run100_s_core, run100_s_fused [s, wall] and run100_cpu_s_* [s, thread CPU] for the
//! 100 s dopri5 run; ctrl_step_ns_median, ctrl_step_ns_p90, ctrl_step_ns_p99 [ns per call, timer
//! included]; hybrid_cpu_s, continuous_cpu_s [s, thread CPU of simulate()], hybrid_ratio_cpu,
//! hybrid_ratio_wall, hybrid_n_rhs, hybrid_ticks and the hybrid_part_* breakdown (section (d)).
//! Each median X has X_min, X_max, X_q1, X_q3, X_iqr, X_n; *_wall and *_paired
//! variants and run metadata sit beside them. Thread CPU time leaves out the time a shared
//! machine makes the thread wait for a core.

use avservo::blocks::Plant;
use avservo::config::Config;
use avservo::paper_law::CtrlState;
use avservo::integrate::{Dopri5, Integrator, OdeSystem, Stats};
use avservo::plant::ArmPlant;
use avservo::resolve::{resolve, Resolved};
use avservo::simulate::{hybrid_loop, output_grid};
use avservo::{simulate, ClosedLoop, State, N_STATE};
use avservo_bench::fused::Fused;
use avservo_bench::hybrid::{replay_ctrl, replay_plant, tick_log, LinearPlant, TickLog};
use avservo_bench::{states_near, trajectory_states};
use nalgebra::{Vector2, Vector4};
use serde_json::{json, Map, Value};
use std::hint::black_box;
use std::time::Instant;

/// Target of issue 4: core at most this many times the fused time per RHS.
const RHS_RATIO_TARGET: f64 = 1.3;
/// Target of issue 4: controller step median [ns].
const CTRL_STEP_TARGET_NS: f64 = 1000.0;
/// Target of the hybrid loop: its 100 s run at most this many times the continuous one.
const HYBRID_RATIO_TARGET: f64 = 3.0;

/// (t, controller state, q, qdot, y_c)
type CtrlInput = (f64, CtrlState, Vector2<f64>, Vector2<f64>, Vector2<f64>);

struct Sizes {
    rhs_states: usize,
    rhs_repeats: usize,
    rhs_min_pass_s: f64,
    run_repeats: usize,
    ctrl_calls: usize,
    ctrl_repeats: usize,
    /// (d): horizon of the hybrid and continuous runs [s], repeats of each part
    hy_duration: f64,
    hy_repeats: usize,
}

const FULL: Sizes = Sizes { rhs_states: 1024, rhs_repeats: 41, rhs_min_pass_s: 0.02, run_repeats: 21, ctrl_calls: 200_000, ctrl_repeats: 5, hy_duration: 100.0, hy_repeats: 15 };
const QUICK: Sizes = Sizes { rhs_states: 256, rhs_repeats: 7, rhs_min_pass_s: 0.003, run_repeats: 3, ctrl_calls: 20_000, ctrl_repeats: 2, hy_duration: 10.0, hy_repeats: 3 };

/// Order statistics of a sample.
#[derive(Debug, Clone, Copy)]
struct Summary {
    median: f64,
    min: f64,
    max: f64,
    q1: f64,
    q3: f64,
    p90: f64,
    p99: f64,
    n: usize,
}

fn quantile(sorted: &[f64], p: f64) -> f64 {
    let pos = p * (sorted.len() - 1) as f64;
    let (lo, hi) = (pos.floor() as usize, pos.ceil() as usize);
    sorted[lo] + (pos - lo as f64) * (sorted[hi] - sorted[lo])
}

fn summary(xs: &[f64]) -> Summary {
    let mut s = xs.to_vec();
    s.sort_by(|a, b| a.partial_cmp(b).unwrap());
    Summary {
        median: quantile(&s, 0.5),
        min: s[0],
        max: s[s.len() - 1],
        q1: quantile(&s, 0.25),
        q3: quantile(&s, 0.75),
        p90: quantile(&s, 0.9),
        p99: quantile(&s, 0.99),
        n: s.len(),
    }
}

/// `prefix`, `prefix_min`, `prefix_max`, `prefix_q1`, `prefix_q3`, `prefix_iqr` (and n).
fn put_summary(m: &mut Map<String, Value>, prefix: &str, s: &Summary) {
    m.insert(prefix.into(), json!(s.median));
    for (k, v) in [("min", s.min), ("max", s.max), ("q1", s.q1), ("q3", s.q3), ("iqr", s.q3 - s.q1)] {
        m.insert(format!("{prefix}_{k}"), json!(v));
    }
    m.insert(format!("{prefix}_n"), json!(s.n));
}

/// CPU time of the calling thread [s]: on a shared machine it leaves out the time the thread
/// waits for a core, which wall time counts.
fn cpu_now() -> f64 {
    let mut ts = libc::timespec { tv_sec: 0, tv_nsec: 0 };
    // SAFETY: clock_gettime writes one timespec through a valid pointer.
    unsafe { libc::clock_gettime(libc::CLOCK_THREAD_CPUTIME_ID, &mut ts) };
    ts.tv_sec as f64 + ts.tv_nsec as f64 / 1e9
}

/// A timed region: (wall, thread CPU) seconds.
fn timed<R>(f: impl FnOnce() -> R) -> (R, Wc) {
    let (w0, c0) = (Instant::now(), cpu_now());
    let r = f();
    let c = cpu_now() - c0;
    (r, Wc { wall: w0.elapsed().as_secs_f64(), cpu: c })
}

#[derive(Debug, Clone, Copy)]
struct Wc {
    wall: f64,
    cpu: f64,
}

/// One pass: `inner` sweeps over the states; (wall, cpu) ns per RHS evaluation.
#[inline(never)]
fn rhs_pass<S: OdeSystem<N_STATE>>(sys: &S, states: &[(f64, State)], inner: usize) -> Wc {
    let sys = black_box(sys);
    let mut dx = State::zeros();
    let ((), w) = timed(|| {
        for _ in 0..inner {
            for (t, x) in states {
                sys.rhs(black_box(*t), black_box(x), &mut dx);
                black_box(&mut dx);
            }
        }
    });
    let k = 1e9 / (inner * states.len()) as f64;
    Wc { wall: w.wall * k, cpu: w.cpu * k }
}

/// One whole Dopri5 run over the output grid with a no-op observer.
#[inline(never)]
fn run_pass<S: OdeSystem<N_STATE>>(sys: &S, cfg: &Config, x0: &State, grid: &[f64]) -> Stats {
    let mut integ = Dopri5::new(cfg.solver.rtol, cfg.solver.atol, cfg.solver.max_steps);
    integ
        .integrate(black_box(sys), 0.0, x0, grid, &mut |_, _, x| {
            black_box(x);
        }, &mut |_| true)
        .expect("100 s run")
}

/// Two contenders alternating: the order flips every repeat.
fn alternate<T>(repeats: usize, mut a: impl FnMut() -> T, mut b: impl FnMut() -> T) -> (Vec<T>, Vec<T>) {
    let (mut va, mut vb) = (Vec::with_capacity(repeats), Vec::with_capacity(repeats));
    for r in 0..repeats {
        if r % 2 == 0 {
            va.push(a());
            vb.push(b());
        } else {
            vb.push(b());
            va.push(a());
        }
    }
    (va, vb)
}

/// [`replay_plant`] timed: (n_rhs, time).
#[inline(never)]
fn plant_replay<P: Plant<4>>(cfg: &Config, p: P, log: &TickLog) -> (usize, Wc) {
    let (st, w) = timed(|| replay_plant(cfg, p, log));
    (st.n_rhs, w)
}

/// [`replay_ctrl`] timed: (torques bit-identical to the run's, time).
#[inline(never)]
fn ctrl_replay(cfg: &Config, log: &TickLog, taus: &mut [Vector2<f64>]) -> (bool, Wc) {
    timed(|| replay_ctrl(cfg, log, taus))
}

/// The whole hybrid loop without recording (a no-op recorder on the output grid).
#[inline(never)]
fn hybrid_norecord(cfg: &Config, sys: &Resolved, grid: &[f64]) -> Wc {
    let mut lp = hybrid_loop(cfg, sys);
    let t_end = (cfg.solver.duration * 1e9).round() as u64;
    let (r, w) = timed(|| lp.run(t_end, grid, &mut |r| { black_box(r.q); }, &mut |_| true));
    r.expect("hybrid run");
    w
}

/// ns per ArmPlant::derivative (the hybrid loop's plant RHS) over the run's tick states and
/// torques. `chained`: each evaluation starts from the previous one's result (x += 1e-6 dx), as
/// the stages of a Runge-Kutta step do, so its latency counts; otherwise independent states
/// (throughput, as in (a)).
#[inline(never)]
fn plant_rhs_pass(p: &ArmPlant, xs: &[(Vector4<f64>, Vector2<f64>)], inner: usize, chained: bool) -> Wc {
    let p = black_box(p);
    let mut dx = Vector4::zeros();
    let ((), w) = timed(|| {
        if chained {
            for (x0, tau) in xs {
                let mut x = *x0;
                for _ in 0..inner {
                    p.derivative(0.0, &x, tau, &mut dx);
                    x += 1e-6 * dx;
                }
                black_box(&x);
            }
        } else {
            for _ in 0..inner {
                for (x, tau) in xs {
                    p.derivative(0.0, black_box(x), black_box(tau), &mut dx);
                    black_box(&mut dx);
                }
            }
        }
    });
    let k = 1e9 / (inner * xs.len()) as f64;
    Wc { wall: w.wall * k, cpu: w.cpu * k }
}

/// Several contenders, one call each per repeat; the order rotates every repeat.
fn rotate(repeats: usize, fs: &mut [&mut dyn FnMut() -> Wc]) -> Vec<Vec<Wc>> {
    let n = fs.len();
    let mut out = vec![Vec::with_capacity(repeats); n];
    for r in 0..repeats {
        for i in 0..n {
            let j = (i + r) % n;
            out[j].push(fs[j]());
        }
    }
    out
}

/// (d) The hybrid 100 s run against the continuous one, both through simulate(), and the parts
/// of the hybrid run timed alone (plant + Dopri5, controller, plant RHS). Prints and fills `out`.
fn hybrid_section(sz: &Sizes, out: &mut Map<String, Value>) {
    let mut hy = avservo_bench::hybrid_config();
    let mut cont = Config::default_preset();
    hy.solver.duration = sz.hy_duration;
    cont.solver.duration = sz.hy_duration;
    let cl = ClosedLoop::new(&hy).expect("hybrid config");
    let grid = output_grid(&hy);
    let log = tick_log(&hy);
    let n_ticks = log.t_ns.len();
    let mut taus = vec![Vector2::zeros(); n_ticks];
    // one run of each for the statistics and the checks
    let th = simulate(&hy, &mut |_| true);
    let tc = simulate(&cont, &mut |_| true).expect("continuous run");
    let (hy_ok, hy_stats, hy_ticks, hy_frames, hy_events, hy_ec) = match &th {
        Ok(t) => {
            let n = t.t.len();
            let last = &t.signals[n - n / 10..];
            let ec = last.iter().map(|r| r[10].abs().max(r[11].abs())).fold(0.0, f64::max);
            (t.signals.iter().all(|r| r.iter().all(|v| v.is_finite())), t.stats, t.ticks, t.frames.len(), t.events.len(), ec)
        }
        Err(e) => die(&format!("hybrid run failed: {e}")),
    };
    let nc = tc.t.len();
    let cont_ec = tc.signals[nc - nc / 10..].iter().map(|r| r[10].abs().max(r[11].abs())).fold(0.0, f64::max);
    // plant RHS cost over the run's tick states
    let plant = ArmPlant { arm: cl.arm, singular_tol: hy.solver.singular_tol };
    let step = (n_ticks / 1024).max(1);
    let xs: Vec<(Vector4<f64>, Vector2<f64>)> = (0..n_ticks)
        .step_by(step)
        .map(|k| (Vector4::new(log.q[k][0], log.q[k][1], log.qdot[k][0], log.qdot[k][1]), log.tau[k]))
        .collect();
    let probe = plant_rhs_pass(&plant, &xs, 1, false).cpu.max(1.0);
    let inner = ((sz.rhs_min_pass_s * 1e9 / (probe * xs.len() as f64)).ceil() as usize).max(1);
    plant_rhs_pass(&plant, &xs, inner, false);
    plant_rhs_pass(&plant, &xs, inner, true);
    let (mut v_thr, mut v_chn) = (Vec::new(), Vec::new());
    for _ in 0..sz.rhs_repeats {
        v_thr.push(plant_rhs_pass(&plant, &xs, inner, false).cpu);
        v_chn.push(plant_rhs_pass(&plant, &xs, inner, true).cpu);
    }
    let (rhs_thr, rhs_chn) = (summary(&v_thr), summary(&v_chn));

    let (mut replay_rhs, mut replay_rhs_lin, mut identical) = (0usize, 0usize, true);
    let mut f_cont = || timed(|| black_box(simulate(&cont, &mut |_| true).expect("continuous run"))).1;
    let mut f_hy = || timed(|| black_box(simulate(&hy, &mut |_| true).expect("hybrid run"))).1;
    let hy_sys = resolve(&hy).expect("hybrid config");
    let mut f_norec = || hybrid_norecord(&hy, &hy_sys, &grid);
    let mut f_plant = || {
        let (n, w) = plant_replay(&hy, plant, &log);
        replay_rhs = n;
        w
    };
    let mut f_lin = || {
        let (n, w) = plant_replay(&hy, LinearPlant, &log);
        replay_rhs_lin = n;
        w
    };
    let mut f_ctrl = || {
        let (same, w) = ctrl_replay(&hy, &log, &mut taus);
        identical &= same;
        w
    };
    // warm-up, then the measured rounds
    rotate(1, &mut [&mut f_cont, &mut f_hy, &mut f_norec, &mut f_plant, &mut f_ctrl, &mut f_lin]);
    let m = rotate(sz.hy_repeats, &mut [&mut f_cont, &mut f_hy, &mut f_norec, &mut f_plant, &mut f_ctrl, &mut f_lin]);
    let cpu = |v: &[Wc]| v.iter().map(|w| w.cpu).collect::<Vec<_>>();
    let wall = |v: &[Wc]| v.iter().map(|w| w.wall).collect::<Vec<_>>();
    let names = ["continuous", "hybrid", "hybrid_norecord", "plant_replay", "ctrl_replay", "linear_plant_replay"];
    let sc: Vec<Summary> = m.iter().map(|v| summary(&cpu(v))).collect();
    let sw: Vec<Summary> = m.iter().map(|v| summary(&wall(v))).collect();
    let paired_cpu = summary(&m[1].iter().zip(&m[0]).map(|(h, c)| h.cpu / c.cpu).collect::<Vec<_>>());
    let paired_wall = summary(&m[1].iter().zip(&m[0]).map(|(h, c)| h.wall / c.wall).collect::<Vec<_>>());
    let (r_cpu, r_wall) = (sc[1].median / sc[0].median, sw[1].median / sw[0].median);
    for (i, n) in names.iter().enumerate() {
        put_summary(out, &format!("{n}_cpu_s"), &sc[i]);
        put_summary(out, &format!("{n}_s"), &sw[i]);
    }
    out.insert("hybrid_duration_s".into(), json!(hy.solver.duration));
    out.insert("hybrid_ratio_cpu".into(), json!(r_cpu));
    out.insert("hybrid_ratio_wall".into(), json!(r_wall));
    put_summary(out, "hybrid_ratio_cpu_paired", &paired_cpu);
    put_summary(out, "hybrid_ratio_wall_paired", &paired_wall);
    out.insert("target_hybrid_ratio".into(), json!(HYBRID_RATIO_TARGET));
    out.insert("target_hybrid_ratio_met".into(), json!(r_cpu <= HYBRID_RATIO_TARGET && r_wall <= HYBRID_RATIO_TARGET));
    out.insert("hybrid_completed".into(), json!(hy_ok));
    out.insert("hybrid_n_rhs".into(), json!(hy_stats.n_rhs));
    out.insert("hybrid_n_accepted".into(), json!(hy_stats.n_accepted));
    out.insert("hybrid_n_rejected".into(), json!(hy_stats.n_rejected));
    out.insert("hybrid_ticks".into(), json!(hy_ticks));
    out.insert("hybrid_frames".into(), json!(hy_frames));
    out.insert("hybrid_events".into(), json!(hy_events));
    out.insert("hybrid_max_abs_e_c_last_tenth".into(), json!(hy_ec));
    out.insert("continuous_n_rhs".into(), json!(tc.stats.n_rhs));
    out.insert("continuous_max_abs_e_c_last_tenth".into(), json!(cont_ec));
    out.insert("hybrid_plant_replay_n_rhs".into(), json!(replay_rhs));
    out.insert("hybrid_linear_plant_replay_n_rhs".into(), json!(replay_rhs_lin));
    out.insert("hybrid_ctrl_replay_identical".into(), json!(identical));
    put_summary(out, "hybrid_plant_rhs_ns", &rhs_thr);
    put_summary(out, "hybrid_plant_rhs_chained_ns", &rhs_chn);
    let ms = |s: &Summary| s.median * 1e3;
    let p_rhs = sc[3].median - sc[5].median;
    let parts = [
        ("plant", p_rhs),
        ("dopri5", sc[5].median),
        ("controller", sc[4].median),
        ("sensors_events", sc[2].median - sc[3].median - sc[4].median),
        ("recording", sc[1].median - sc[2].median),
    ];
    for (k, v) in parts {
        out.insert(format!("hybrid_part_{k}_cpu_s"), json!(v));
    }

    let row = |name: &str, s: &Summary| {
        println!(
            "{name:<44} {:>8.3} ms [min {:>8.3}, q1 {:>8.3}, q3 {:>8.3}, max {:>8.3}]  n={}",
            ms(s), s.min * 1e3, s.q1 * 1e3, s.q3 * 1e3, s.max * 1e3, s.n
        )
    };
    let tot = sc[1].median;
    println!(
        "(d) hybrid loop, {} s: preset default, sampling.mode = sampled ({} Hz controller, {} Hz camera), noise_std {} px, quantization {} px",
        hy.solver.duration, hy.sampling.controller_rate, hy.vision.rate, hy.vision.noise_std, hy.vision.quantization
    );
    println!(
        "  hybrid: {} ({} output rows all finite: {}), n_rhs {} ({} steps, {} rejected), {} ticks, {} exposures, {} supervisor events; max |e_c| over the last tenth {:.3} px",
        if hy_ok { "completed" } else { "NOT FINITE" }, grid.len(), hy_ok, hy_stats.n_rhs, hy_stats.n_accepted, hy_stats.n_rejected, hy_ticks, hy_frames, hy_events, hy_ec
    );
    println!("  continuous: n_rhs {} ({} steps); max |e_c| over the last tenth {:.3} px", tc.stats.n_rhs, tc.stats.n_accepted, cont_ec);
    println!("  thread CPU time, {} rounds in rotating order:", sz.hy_repeats);
    row("  simulate() continuous", &sc[0]);
    row("  simulate() hybrid", &sc[1]);
    row("  hybrid loop without recording", &sc[2]);
    row("  plant + Dopri5 alone (replayed torques)", &sc[3]);
    row("  Supervised<SampledPaper>::step, all ticks", &sc[4]);
    row("  Dopri5 alone (same events, trivial plant)", &sc[5]);
    println!("  wall time: continuous {:.3} ms, hybrid {:.3} ms", ms(&sw[0]), ms(&sw[1]));
    println!(
        "  ratio hybrid/continuous: CPU {:.2} (paired {:.2} [{:.2} - {:.2}]), wall {:.2} (paired {:.2}); target <= {HYBRID_RATIO_TARGET}: {}",
        r_cpu, paired_cpu.median, paired_cpu.min, paired_cpu.max, r_wall, paired_wall.median,
        if r_cpu <= HYBRID_RATIO_TARGET && r_wall <= HYBRID_RATIO_TARGET { "met" } else { "MISSED" }
    );
    println!("  where the hybrid run's CPU time goes (medians; parts timed alone):");
    let pr = |name: &str, v: f64, how: String| println!("    {name:<38} {:>7.3} ms {:>5.1} %  {how}", v * 1e3, 100.0 * v / tot);
    pr("plant (ArmPlant RHS and check)", p_rhs, format!(
        "arm replay - trivial-plant replay = {:.1} ns per RHS; alone {:.1} ns (independent states), {:.1} ns (chained)",
        p_rhs * 1e9 / hy_stats.n_rhs as f64, rhs_thr.median, rhs_chn.median));
    pr("Dopri5 (stages, error, step control)", sc[5].median, format!(
        "{} steps, {:.1} ns per step; n_rhs of the replays: arm {} (the run's: {}), trivial plant {}",
        hy_stats.n_accepted + hy_stats.n_rejected, sc[5].median * 1e9 / (hy_stats.n_accepted + hy_stats.n_rejected) as f64,
        replay_rhs, if replay_rhs == hy_stats.n_rhs { "identical" } else { "DIFFERENT" }, replay_rhs_lin));
    pr("controller (supervisor, SampledPaper)", sc[4].median, format!("{} ticks x {:.1} ns; torques bit-identical to the run: {}", n_ticks, sc[4].median * 1e9 / n_ticks as f64, identical));
    pr("sensors, schedule, events (rest of run)", sc[2].median - sc[3].median - sc[4].median, "run without recording - plant+Dopri5 - controller".into());
    pr("recording rows + Trajectory", sc[1].median - sc[2].median, format!("simulate() - run without recording; {} rows", grid.len()));
    println!(
        "  continuous for comparison: {} RHS of the 26-state loop in {:.3} ms = {:.1} ns per RHS with integrator and output",
        tc.stats.n_rhs, ms(&sc[0]), sc[0].median * 1e9 / tc.stats.n_rhs as f64
    );
}

fn pct(r: f64) -> String {
    format!("{:+.1}%", 100.0 * (r - 1.0))
}

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let mut quick = false;
    let mut json_out: Option<String> = None;
    let mut i = 0;
    while i < args.len() {
        match args[i].as_str() {
            "--quick" => quick = true,
            "--json" => {
                i += 1;
                json_out = Some(args.get(i).cloned().unwrap_or_else(|| die("--json needs a path")));
            }
            "-h" | "--help" => {
                println!("usage: avservo-bench [--quick] [--json out.json]");
                println!("  (a) RHS core vs fused, (b) 100 s run core vs fused, (c) controller step, (d) hybrid vs continuous 100 s run");
                println!("  --quick: small sizes (10 s hybrid/continuous runs); numbers not meaningful");
                return;
            }
            a => die(&format!("unknown argument {a:?}; usage: avservo-bench [--quick] [--json out.json]")),
        }
        i += 1;
    }
    let sz = if quick { &QUICK } else { &FULL };
    let cfg = Config::default_preset();
    let cl = ClosedLoop::new(&cfg).expect("default preset");
    let (fu, x0) = Fused::new(&cfg).expect("default preset");
    let grid = output_grid(&cfg);
    let traj = trajectory_states(&cfg);
    let states = states_near(&traj, sz.rhs_states, 1e-2, 4);
    let mut out = Map::new();
    out.insert("quick".into(), json!(quick));
    out.insert("preset".into(), json!("default"));
    out.insert("rtol".into(), json!(cfg.solver.rtol));
    out.insert("atol".into(), json!(cfg.solver.atol));
    out.insert("duration_s".into(), json!(cfg.solver.duration));
    out.insert("cpus".into(), json!(std::thread::available_parallelism().map(|n| n.get()).unwrap_or(0)));
    if let Ok(l) = std::fs::read_to_string("/proc/loadavg") {
        out.insert("loadavg_at_start".into(), json!(l.split_whitespace().next().unwrap_or("")));
    }

    // (a) per-RHS evaluation over a fixed state set
    let probe = rhs_pass(&fu, &states, 1).cpu.max(1.0);
    let inner = ((sz.rhs_min_pass_s * 1e9 / (probe * states.len() as f64)).ceil() as usize).max(1);
    for _ in 0..3 {
        rhs_pass(&cl, &states, inner);
        rhs_pass(&fu, &states, inner);
    }
    let (rc, rf) = alternate(sz.rhs_repeats, || rhs_pass(&cl, &states, inner), || rhs_pass(&fu, &states, inner));
    let cpu = |v: &[Wc]| v.iter().map(|w| w.cpu).collect::<Vec<_>>();
    let wall = |v: &[Wc]| v.iter().map(|w| w.wall).collect::<Vec<_>>();
    let paired = |c: &[f64], f: &[f64]| c.iter().zip(f).map(|(c, f)| c / f).collect::<Vec<_>>();
    let (sc, sf) = (summary(&cpu(&rc)), summary(&cpu(&rf)));
    let sr = summary(&paired(&cpu(&rc), &cpu(&rf)));
    let (scw, sfw) = (summary(&wall(&rc)), summary(&wall(&rf)));
    let srw = summary(&paired(&wall(&rc), &wall(&rf)));
    put_summary(&mut out, "rhs_ns_core", &sc);
    put_summary(&mut out, "rhs_ns_fused", &sf);
    out.insert("rhs_ratio".into(), json!(sc.median / sf.median));
    put_summary(&mut out, "rhs_ratio_paired", &sr);
    put_summary(&mut out, "rhs_ns_core_wall", &scw);
    put_summary(&mut out, "rhs_ns_fused_wall", &sfw);
    out.insert("rhs_ratio_wall".into(), json!(scw.median / sfw.median));
    put_summary(&mut out, "rhs_ratio_wall_paired", &srw);
    out.insert("rhs_clock".into(), json!("thread_cpu"));
    out.insert("rhs_states".into(), json!(states.len()));
    out.insert("rhs_evals_per_repeat".into(), json!(inner * states.len()));

    // (b) the whole 100 s Dopri5 run, and simulate() with its recorded signals for context
    let (mut st_core, mut st_fused) = (Stats::default(), Stats::default());
    run_pass(&cl, &cfg, &x0, &grid);
    run_pass(&fu, &cfg, &x0, &grid);
    let (wc, wf) = alternate(
        sz.run_repeats,
        || {
            let (s, w) = timed(|| run_pass(&cl, &cfg, &x0, &grid));
            st_core = s;
            w
        },
        || {
            let (s, w) = timed(|| run_pass(&fu, &cfg, &x0, &grid));
            st_fused = s;
            w
        },
    );
    let wsim: Vec<Wc> = (0..sz.run_repeats.min(5))
        .map(|_| timed(|| black_box(simulate(&cfg, &mut |_| true).expect("simulate"))).1)
        .collect();
    let (swc, swf, sws) = (summary(&wall(&wc)), summary(&wall(&wf)), summary(&wall(&wsim)));
    let (swcc, swfc, swsc) = (summary(&cpu(&wc)), summary(&cpu(&wf)), summary(&cpu(&wsim)));
    put_summary(&mut out, "run100_s_core", &swc);
    put_summary(&mut out, "run100_s_fused", &swf);
    put_summary(&mut out, "run100_s_simulate", &sws);
    put_summary(&mut out, "run100_cpu_s_core", &swcc);
    put_summary(&mut out, "run100_cpu_s_fused", &swfc);
    put_summary(&mut out, "run100_cpu_s_simulate", &swsc);
    out.insert("run100_ratio".into(), json!(swc.median / swf.median));
    out.insert("run100_cpu_ratio".into(), json!(swcc.median / swfc.median));
    out.insert("run100_n_rhs_core".into(), json!(st_core.n_rhs));
    out.insert("run100_n_rhs_fused".into(), json!(st_fused.n_rhs));
    out.insert("run100_n_accepted".into(), json!(st_core.n_accepted));
    out.insert("run100_n_rejected".into(), json!(st_core.n_rejected));
    let ns_rc = swc.median * 1e9 / st_core.n_rhs as f64;
    let ns_rf = swf.median * 1e9 / st_fused.n_rhs as f64;
    let ns_rcc = swcc.median * 1e9 / st_core.n_rhs as f64;
    let ns_rfc = swfc.median * 1e9 / st_fused.n_rhs as f64;
    out.insert("run100_ns_per_rhs_core".into(), json!(ns_rc));
    out.insert("run100_ns_per_rhs_fused".into(), json!(ns_rf));
    out.insert("run100_cpu_ns_per_rhs_core".into(), json!(ns_rcc));
    out.insert("run100_cpu_ns_per_rhs_fused".into(), json!(ns_rfc));

    // (c) one step of the supervised sampled controller (what avservo.Controller.step runs):
    // measured (q, qdot, y_c or no frame) -> tau, ticks 1 ms apart, a frame every 16 ticks
    let inputs: Vec<CtrlInput> = states
        .iter()
        .map(|(t, x)| {
            let q = Vector2::new(x[0], x[1]);
            let y_c = cl.camera.project(&cl.arm.forward_kinematics(&q));
            (*t, CtrlState::from_column_slice(&x.as_slice()[4..]), q, Vector2::new(x[2], x[3]), y_c)
        })
        .collect();
    let dt = 1e-3;
    let mut per_call = Vec::with_capacity(sz.ctrl_calls * sz.ctrl_repeats);
    let mut overhead = Vec::with_capacity(sz.ctrl_calls);
    let mut batch = Vec::new();
    for _ in 0..sz.ctrl_repeats {
        let mut ctrl = avservo::paper_sampled::supervised_paper(&cfg).expect("default preset");
        for k in 0..sz.ctrl_calls {
            let (_, _, q, qd, yc) = &inputs[k % inputs.len()];
            let frame = (k % 16 == 0).then_some(yc);
            let t0 = Instant::now();
            let tau = ctrl.step(black_box(k as u64 * 1_000_000), black_box(q), black_box(qd), black_box(frame));
            let el = t0.elapsed();
            black_box(tau);
            per_call.push(el.as_nanos() as f64);
        }
        for _ in 0..sz.ctrl_calls / 10 {
            let t0 = Instant::now();
            let el = t0.elapsed();
            overhead.push(black_box(el).as_nanos() as f64);
        }
        // the same calls timed as a batch (thread CPU time), no timer in the loop
        let mut ctrl = avservo::paper_sampled::supervised_paper(&cfg).expect("default preset");
        let n = sz.ctrl_calls;
        let ((), w) = timed(|| {
            for k in 0..n {
                let (_, _, q, qd, yc) = &inputs[k % inputs.len()];
                let frame = (k % 16 == 0).then_some(yc);
                black_box(ctrl.step(black_box(k as u64 * 1_000_000), black_box(q), black_box(qd), black_box(frame)));
            }
        });
        batch.push(w.cpu * 1e9 / n as f64);
    }
    let (spc, sov, sb) = (summary(&per_call), summary(&overhead), summary(&batch));
    out.insert("ctrl_step_ns_median".into(), json!(spc.median));
    out.insert("ctrl_step_ns_p90".into(), json!(spc.p90));
    out.insert("ctrl_step_ns_p99".into(), json!(spc.p99));
    for (k, v) in [("min", spc.min), ("max", spc.max), ("q1", spc.q1), ("q3", spc.q3), ("iqr", spc.q3 - spc.q1)] {
        out.insert(format!("ctrl_step_ns_{k}"), json!(v));
    }
    out.insert("ctrl_step_calls".into(), json!(spc.n));
    out.insert("ctrl_step_ns_timer_overhead_median".into(), json!(sov.median));
    put_summary(&mut out, "ctrl_step_ns_batch", &sb);

    let rhs_ratio = sc.median / sf.median;
    out.insert("target_rhs_ratio".into(), json!(RHS_RATIO_TARGET));
    out.insert("target_rhs_ratio_met".into(), json!(rhs_ratio <= RHS_RATIO_TARGET));
    out.insert("target_ctrl_step_ns".into(), json!(CTRL_STEP_TARGET_NS));
    out.insert("target_ctrl_step_met".into(), json!(spc.median <= CTRL_STEP_TARGET_NS));

    // human table
    let row = |name: &str, s: &Summary, unit: &str, scale: f64| {
        println!(
            "{name:<34} {:>10.3} {unit:<3} [min {:>9.3}, q1 {:>9.3}, q3 {:>9.3}, max {:>9.3}]  n={}",
            s.median * scale, s.min * scale, s.q1 * scale, s.q3 * scale, s.max * scale, s.n
        )
    };
    println!("avservo-bench{}: default preset, dopri5 rtol = atol = {:e}", if quick { " --quick" } else { "" }, cfg.solver.rtol);
    println!("(a) one RHS evaluation, {} states near the paper trajectory, {} evals per repeat", states.len(), inner * states.len());
    println!("  thread CPU time:");
    row("  ClosedLoop::rhs (core)", &sc, "ns", 1.0);
    row("  fused (the limit)", &sf, "ns", 1.0);
    row("  ratio core/fused, paired", &sr, "", 1.0);
    println!("  wall time:");
    row("  ClosedLoop::rhs (core)", &scw, "ns", 1.0);
    row("  fused (the limit)", &sfw, "ns", 1.0);
    row("  ratio core/fused, paired", &srw, "", 1.0);
    println!(
        "  CPU ratio of medians {:.3} ({}); target <= {RHS_RATIO_TARGET}: {}",
        rhs_ratio,
        pct(rhs_ratio),
        if rhs_ratio <= RHS_RATIO_TARGET { "met" } else { "MISSED" }
    );
    println!(
        "(b) whole {} s dopri5 run, no-op observer: {} RHS ({} accepted, {} rejected steps)",
        cfg.solver.duration, st_core.n_rhs, st_core.n_accepted, st_core.n_rejected
    );
    row("  core, wall", &swc, "ms", 1e3);
    row("  fused, wall", &swf, "ms", 1e3);
    row("  simulate() with signals, wall", &sws, "ms", 1e3);
    row("  core, CPU", &swcc, "ms", 1e3);
    row("  fused, CPU", &swfc, "ms", 1e3);
    row("  simulate() with signals, CPU", &swsc, "ms", 1e3);
    println!(
        "  ns per RHS in the run (whole run / n_rhs): wall core {ns_rc:.1}, fused {ns_rf:.1}; CPU core {ns_rcc:.1}, fused {ns_rfc:.1}"
    );
    println!(
        "  ratio core/fused: wall {:.3}, CPU {:.3}; fused n_rhs {}",
        swc.median / swf.median,
        swcc.median / swfc.median,
        st_fused.n_rhs
    );
    println!("(c) Supervised<SampledPaper>::step (q, qdot, y_c or none -> tau, ticks {dt} s apart)");
    println!(
        "  per call (timer included)         median {:.0} ns, p90 {:.0}, p99 {:.0}, min {:.0}, max {:.0}  n={}",
        spc.median, spc.p90, spc.p99, spc.min, spc.max, spc.n
    );
    println!("  empty timer pair                  median {:.0} ns", sov.median);
    row("  batched, per call, CPU", &sb, "ns", 1.0);
    println!(
        "  target median <= {CTRL_STEP_TARGET_NS} ns: {}",
        if spc.median <= CTRL_STEP_TARGET_NS { "met" } else { "MISSED" }
    );

    hybrid_section(sz, &mut out);

    if let Some(path) = json_out {
        let s = serde_json::to_string_pretty(&Value::Object(out)).expect("json");
        std::fs::write(&path, s + "\n").unwrap_or_else(|e| die(&format!("cannot write {path}: {e}")));
        println!("wrote {path}");
    }
}

fn die(msg: &str) -> ! {
    eprintln!("avservo-bench: {msg}");
    std::process::exit(2);
}
