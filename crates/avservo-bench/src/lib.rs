//! Rust-side benchmarks of the avservo core: the fused-RHS limit ([`fused`]) and shared helpers
//! for the bench binary and the tests.

pub mod fused;
pub mod hybrid;

use avservo::{simulate, Config, State, N_STATE};

/// bench/work_precision.py's loop: preset `paper`, gamma_1 = gamma_2 = 1e-5, steady-state filters,
/// 100 s, output every 0.01 s (method and tolerances left at the preset's).
pub fn work_precision_loop() -> Config {
    let mut c = Config::preset("paper").unwrap();
    c.control.gamma_1 = 1e-5;
    c.control.gamma_2 = 1e-5;
    c.initial.filters = avservo::config::FilterInit::SteadyState;
    c.solver.duration = 100.0;
    c.solver.output_dt = 0.01;
    c
}

/// SplitMix64: a small deterministic generator, so benches and tests need no extra crate.
#[derive(Debug, Clone)]
pub struct SplitMix(pub u64);

impl SplitMix {
    pub fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }
    /// uniform in [0, 1)
    pub fn unit(&mut self) -> f64 {
        (self.next_u64() >> 11) as f64 * (1.0 / (1u64 << 53) as f64)
    }
    /// uniform in [-1, 1)
    pub fn sym(&mut self) -> f64 {
        2.0 * self.unit() - 1.0
    }
    pub fn below(&mut self, n: usize) -> usize {
        (self.unit() * n as f64) as usize
    }
}

/// (t, x) on the recorded trajectory of `cfg` (output grid of its solver settings).
pub fn trajectory_states(cfg: &Config) -> Vec<(f64, State)> {
    let tr = simulate(cfg, &mut |_| true).expect("reference run");
    tr.t.iter().copied().zip(tr.states.iter().map(|x| State::from(*x))).collect()
}

/// `n` states near the trajectory: a recorded (t, x), each component moved by up to `rel` of
/// (|x_i| + the component's rms over the run), t moved by up to 0.05 s.
pub fn states_near(traj: &[(f64, State)], n: usize, rel: f64, seed: u64) -> Vec<(f64, State)> {
    let mut rms = [0.0f64; N_STATE];
    for (_, x) in traj {
        for i in 0..N_STATE {
            rms[i] += x[i] * x[i];
        }
    }
    for v in rms.iter_mut() {
        *v = (*v / traj.len() as f64).sqrt();
    }
    let mut rng = SplitMix(seed);
    (0..n)
        .map(|_| {
            let (t, mut x) = traj[rng.below(traj.len())];
            for i in 0..N_STATE {
                x[i] += rel * (x[i].abs() + rms[i]) * rng.sym();
            }
            ((t + 0.05 * rng.sym()).max(0.0), x)
        })
        .collect()
}

/// The benchmark's hybrid run: preset default with `sampling.mode = "sampled"` (1 kHz
/// controller, 60 Hz camera), `vision.noise_std = 0.3` px and `vision.quantization = 0.1` px
/// (bench/run.py uses the same overrides).
pub fn hybrid_config() -> Config {
    let mut cfg = Config::default_preset();
    cfg.sampling.mode = avservo::config::LoopMode::Sampled;
    cfg.vision.noise_std = 0.3;
    cfg.vision.quantization = 0.1;
    cfg
}
