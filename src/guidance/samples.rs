//! Sample sets of Algorithm 1 and their cost order (SPEC §2, §4).

use std::f64::consts::PI;

use nalgebra::Vector3;
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;

use super::preferred::wrap_angle;

/// Most velocity samples a problem may have (explicit lists included).
pub const MAX_VELOCITY_SAMPLES: usize = 1 << 20;
/// Most heading samples a problem may have.
pub const MAX_HEADING_SAMPLES: usize = 4096;

/// `n` velocities uniform in the ball ‖v‖ ≤ `radius` [m/s], reproducible from `seed`
/// (ChaCha8; rejection from the enclosing cube, so exactly uniform).
#[must_use]
pub fn velocity_ball(n: usize, radius: f64, seed: u64) -> Vec<Vector3<f64>> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut out = Vec::with_capacity(n);
    while out.len() < n {
        let v = Vector3::new(
            rng.random_range(-1.0..1.0),
            rng.random_range(-1.0..1.0),
            rng.random_range(-1.0..1.0),
        );
        if v.norm_squared() <= 1.0 {
            out.push(v * radius);
        }
    }
    out
}

/// `n` headings equally spaced in (−π, π]: ψ_j = −π + 2π (j + 1)/n \[rad\].
#[must_use]
pub fn headings(n: usize) -> Vec<f64> {
    (0..n)
        .map(|j| -PI + 2.0 * PI * (j + 1) as f64 / n as f64)
        .collect()
}

/// Bridge samples (a project extension to Algorithm 1's uniform sets): `from + α (to − from)` for
/// α = 0, 2^−steps, …, 1/4, 1/2. With `from` the held target and `to` v_pref they give the
/// sampler small steps toward the goal next to the held target, where the thrust test allows
/// them: with quad-x's narrow tightened rotor band only jumps of a few tenths of a m/s are
/// feasible from cruise, which 800 samples spread over the 4.9 m/s ball rarely offer (about
/// 0.2 samples within 0.3 m/s), and the hold fallback would cruise on past the goal.
///
/// Points outside the sample ball ‖v‖ ≤ `radius` (a held reference velocity above the speed
/// limit) are dropped, so every sample stays in V ⊖ B(0, ε^v) as (62) requires.
#[must_use]
pub fn bridge_velocities(
    from: &Vector3<f64>,
    to: &Vector3<f64>,
    steps: usize,
    radius: f64,
) -> Vec<Vector3<f64>> {
    std::iter::once(*from)
        .chain(
            (1..=steps)
                .rev()
                .map(|k| from + (to - from) * 0.5f64.powi(k as i32)),
        )
        .filter(|v| v.norm() <= radius)
        .collect()
}

/// Bridge headings: `from + α wrap(to − from)` for α = 0, 2^−steps, …, 1/2 (wrapped to
/// (−π, π]); the heading analogue of [`bridge_velocities`] (a 7.2° heading step of 50 equally
/// spaced samples needs more yaw torque than quad-x's tightened band allows).
#[must_use]
pub fn bridge_headings(from: f64, to: f64, steps: usize) -> Vec<f64> {
    let d = wrap_angle(to - from);
    let mut out = Vec::with_capacity(steps + 1);
    out.push(wrap_angle(from));
    out.extend(
        (1..=steps)
            .rev()
            .map(|k| wrap_angle(from + d * 0.5f64.powi(k as i32))),
    );
    out
}

/// Indices of `samples` in ascending cost ‖v_pref − v‖, ties by index (a stable sort).
#[must_use]
pub fn velocity_order(samples: &[Vector3<f64>], v_pref: &Vector3<f64>) -> Vec<usize> {
    let mut idx: Vec<usize> = (0..samples.len()).collect();
    let cost: Vec<f64> = samples.iter().map(|v| (v_pref - v).norm()).collect();
    idx.sort_by(|&a, &b| cost[a].total_cmp(&cost[b]));
    idx
}

/// Indices of `headings` in ascending angular distance |wrap(ψ_j − ψ̌)| to the desired heading,
/// ties by index.
#[must_use]
pub fn heading_order(headings: &[f64], desired: f64) -> Vec<usize> {
    let mut idx: Vec<usize> = (0..headings.len()).collect();
    let cost: Vec<f64> = headings
        .iter()
        .map(|&h| wrap_angle(h - desired).abs())
        .collect();
    idx.sort_by(|&a, &b| cost[a].total_cmp(&cost[b]));
    idx
}
