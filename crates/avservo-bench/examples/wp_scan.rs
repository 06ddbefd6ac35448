//! The avservo side of the work-precision scan (bench/work_precision.py's loop: preset `paper`,
//! gamma_1 = gamma_2 = 1e-5, steady-state filters, 100 s, output every 0.01 s) at a few
//! tolerances: RHS evaluations and the median wall time of `simulate`. Uses only the root API, so
//! the same file builds against an older core for before/after comparisons.
//!
//!   cargo run --release -p avservo-bench --example wp_scan [repeats]

use avservo::config::{FilterInit, Method};
use avservo::{simulate, Config};
use std::time::Instant;

fn main() {
    let reps: usize = std::env::args().nth(1).and_then(|a| a.parse().ok()).unwrap_or(5);
    let mut base = Config::preset("paper").unwrap();
    base.control.gamma_1 = 1e-5;
    base.control.gamma_2 = 1e-5;
    base.initial.filters = FilterInit::SteadyState;
    base.solver.duration = 100.0;
    base.solver.output_dt = 0.01;
    println!("method tol n_rhs median_ms min_ms");
    for (name, m) in [("dopri5", Method::Dopri5), ("tsit5", Method::Tsit5), ("dop853", Method::Dop853)] {
        for tol in [1e-3, 1e-5, 1e-7, 1e-9] {
            let mut c = base.clone();
            c.solver.method = m;
            c.solver.rtol = tol;
            c.solver.atol = tol;
            let mut walls = Vec::new();
            let mut n_rhs = 0;
            for _ in 0..reps {
                let t0 = Instant::now();
                let tr = simulate(&c, &mut |_| true).expect("run");
                walls.push(t0.elapsed().as_secs_f64() * 1e3);
                n_rhs = tr.stats.n_rhs;
            }
            walls.sort_by(f64::total_cmp);
            println!("{name} {tol:e} {n_rhs} {:.2} {:.2}", walls[walls.len() / 2], walls[0]);
        }
    }
}
