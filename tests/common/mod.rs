//! Shared seeded generators for the tests (one strategy module, as nalgebra's tests do).
#![allow(dead_code, reason = "each test binary uses a different subset")]

use nalgebra::Vector3;
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// The tests' RNG, always seeded.
pub fn rng(seed: u64) -> ChaCha8Rng {
    ChaCha8Rng::seed_from_u64(seed)
}

/// Uniform in [lo, hi).
pub fn uniform(rng: &mut ChaCha8Rng, lo: f64, hi: f64) -> f64 {
    rng.random_range(lo..hi)
}

/// A vector with components uniform in [−a, a).
pub fn vector(rng: &mut ChaCha8Rng, a: f64) -> Vector3<f64> {
    Vector3::new(
        uniform(rng, -a, a),
        uniform(rng, -a, a),
        uniform(rng, -a, a),
    )
}

/// A unit vector, uniform on the sphere.
pub fn unit_vector(rng: &mut ChaCha8Rng) -> Vector3<f64> {
    loop {
        let v = vector(rng, 1.0);
        let n = v.norm();
        if n > 1e-3 && n <= 1.0 {
            return v / n;
        }
    }
}
