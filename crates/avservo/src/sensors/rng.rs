//! The run's random streams: ChaCha8 seeded from the run seed, one stream per component, and a
//! pinned Box-Muller normal (rand's distributions may change between versions; this cannot).

use rand_chacha::rand_core::{RngCore, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// Stream ids of the components that draw random numbers.
pub const STREAM_CAMERA: u64 = 1;

#[derive(Debug, Clone)]
pub struct Stream(ChaCha8Rng);

impl Stream {
    pub fn new(seed: u64, stream: u64) -> Self {
        let mut r = ChaCha8Rng::seed_from_u64(seed);
        r.set_stream(stream);
        Stream(r)
    }

    /// Uniform in [0, 1): (next_u64 >> 11) 2^-53.
    #[inline]
    pub fn uniform(&mut self) -> f64 {
        (self.0.next_u64() >> 11) as f64 * (1.0 / (1u64 << 53) as f64)
    }
}

/// Two standard normals from two uniforms (Box-Muller): rho = sqrt(-2 ln(1 - u1)),
/// (rho cos(2 pi u2), rho sin(2 pi u2)).
#[inline]
pub fn box_muller(u1: f64, u2: f64) -> (f64, f64) {
    let rho = (-2.0 * (1.0 - u1).ln()).sqrt();
    let (s, c) = (std::f64::consts::TAU * u2).sin_cos();
    (rho * c, rho * s)
}
