//! Rust-side bench: core ClosedLoop vs the fused limit, and the sampled controller step.
//!
//!   cargo run --release -p avservo-bench -- [--quick] [--json out.json]
//!
//! Contenders run in one process, alternating (the order flips every repeat); every figure is a
//! median over repeats with its min, max and quartiles. Nothing here asserts a speed.
//!
//! JSON (--json): rhs_ns_core, rhs_ns_fused [ns per RHS, thread CPU time], rhs_ratio (ratio of
//! medians); run100_s_core, run100_s_fused [s, wall] and run100_cpu_s_* [s, thread CPU] for the
//! 100 s dopri5 run; ctrl_step_ns_median, ctrl_step_ns_p90, ctrl_step_ns_p99 [ns per call, timer
//! included]. Each median X has X_min, X_max, X_q1, X_q3, X_iqr, X_n; *_wall and *_paired
//! variants and run metadata sit beside them. Thread CPU time leaves out the time a shared
//! machine makes the thread wait for a core.

use avservo::config::Config;
use avservo::controller::CtrlState;
use avservo::integrate::{Dopri5, Integrator, OdeSystem, Stats};
use avservo::simulate::output_grid;
use avservo::{simulate, ClosedLoop, State, N_STATE};
use avservo_bench::fused::Fused;
use avservo_bench::{states_near, trajectory_states};
use nalgebra::Vector2;
use serde_json::{json, Map, Value};
use std::hint::black_box;
use std::time::Instant;

/// Target of issue 4: core at most this many times the fused time per RHS.
const RHS_RATIO_TARGET: f64 = 1.3;
/// Target of issue 4: controller step median [ns].
const CTRL_STEP_TARGET_NS: f64 = 1000.0;

/// (t, controller state, q, qdot, y_c)
type CtrlInput = (f64, CtrlState, Vector2<f64>, Vector2<f64>, Vector2<f64>);

struct Sizes {
    rhs_states: usize,
    rhs_repeats: usize,
    rhs_min_pass_s: f64,
    run_repeats: usize,
    ctrl_calls: usize,
    ctrl_repeats: usize,
}

const FULL: Sizes = Sizes { rhs_states: 1024, rhs_repeats: 41, rhs_min_pass_s: 0.02, run_repeats: 21, ctrl_calls: 200_000, ctrl_repeats: 5 };
const QUICK: Sizes = Sizes { rhs_states: 256, rhs_repeats: 7, rhs_min_pass_s: 0.003, run_repeats: 3, ctrl_calls: 20_000, ctrl_repeats: 2 };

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
    let mut integ = Dopri5 { rtol: cfg.solver.rtol, atol: cfg.solver.atol, max_steps: cfg.solver.max_steps, h0: None };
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
        let mut ctrl = avservo::sampled::supervised_paper(&cfg).expect("default preset");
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
        let mut ctrl = avservo::sampled::supervised_paper(&cfg).expect("default preset");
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
