//! One 100 s run of the benchmark's hybrid (sampled) or continuous loop, for a profiler:
//!   cargo build --release -p avservo-bench --example profile_hybrid
//!   valgrind --tool=callgrind --callgrind-out-file=/tmp/cg.hybrid target/release/examples/profile_hybrid hybrid
//!   callgrind_annotate --inclusive=yes /tmp/cg.hybrid | head -60
//! Modes: `hybrid` (simulate() of the sampled loop, signals recorded), `hybrid-norecord`
//! (HybridLoop::run with a no-op recorder), `continuous` (simulate() of the continuous loop),
//! and the parts of the hybrid run replayed alone (avservo_bench::hybrid): `plant-replay`
//! (Integrated<ArmPlant> over the run's events and torques), `linear-replay` (the same with a
//! nearly free plant: Dopri5 itself), `ctrl-replay` (Supervised<SampledPaper>::step over the
//! run's tick inputs). The replays first log one run (subtract `log-only`).
//! The hybrid config is avservo_bench::hybrid_config (noise 0.3 px, quantization 0.1 px).

use avservo::blocks::SteppedPlant;
use avservo::config::Config;
use avservo::simulate::{hybrid_loop, output_grid};
use avservo::{simulate, ClosedLoop};
use std::hint::black_box;

fn main() {
    let who = std::env::args().nth(1).unwrap_or_else(|| "hybrid".into());
    let cont = Config::default_preset();
    let hy = avservo_bench::hybrid_config();
    match who.as_str() {
        "hybrid" | "continuous" => {
            let cfg = if who == "hybrid" { &hy } else { &cont };
            let tr = simulate(black_box(cfg), &mut |_| true).expect("100 s run");
            eprintln!("{who}: n_rhs {}, steps {} (+{} rejected), ticks {}, rows {}, frames {}, events {}",
                tr.stats.n_rhs, tr.stats.n_accepted, tr.stats.n_rejected, tr.ticks, tr.t.len(), tr.frames.len(), tr.events.len());
        }
        "hybrid-norecord" => {
            let mut lp = hybrid_loop(&hy, &avservo::resolve::resolve(&hy).unwrap());
            let grid = output_grid(&hy);
            let t_end = (hy.solver.duration * 1e9).round() as u64;
            lp.run(t_end, &grid, &mut |r| { black_box(r.q); }, &mut |_| true).expect("100 s run");
            eprintln!("{who}: n_rhs {}, ticks {}", lp.plant.stats().n_rhs, lp.ticks);
        }
        "log-only" | "plant-replay" | "linear-replay" | "ctrl-replay" => {
            let log = avservo_bench::hybrid::tick_log(&hy);
            match who.as_str() {
                "plant-replay" => {
                    let cl = ClosedLoop::new(&hy).unwrap();
                    let p = avservo::plant::ArmPlant { arm: cl.arm, singular_tol: hy.solver.singular_tol };
                    eprintln!("{who}: {:?}", avservo_bench::hybrid::replay_plant(&hy, p, &log));
                }
                "linear-replay" => eprintln!("{who}: {:?}", avservo_bench::hybrid::replay_plant(&hy, avservo_bench::hybrid::LinearPlant, &log)),
                "ctrl-replay" => {
                    let mut taus = vec![nalgebra::Vector2::zeros(); log.t_ns.len()];
                    eprintln!("{who}: identical {}", avservo_bench::hybrid::replay_ctrl(&hy, &log, &mut taus));
                }
                _ => eprintln!("{who}: {} ticks", log.t_ns.len()),
            }
        }
        _ => panic!("hybrid, hybrid-norecord, continuous, log-only, plant-replay, linear-replay or ctrl-replay"),
    }
}
