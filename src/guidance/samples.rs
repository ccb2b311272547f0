//! Sample sets of Algorithm 1 and their cost order (SPEC §2, §4).
//!
//! A tick's velocity samples are built by one function, [`SampleSpec::tick_samples`], in three
//! parts (SPEC §4 *Sample sets*): `velocity` uniform in the sample ball V ⊖ B(0, ε^v) (or V),
//! `local` uniform in the ball of radius `local_radius` around the held target (clipped to the
//! sample ball), and the `bridge` toward v_pref; the headings are the `heading` set plus the
//! heading bridge toward ψ̌. Any sample inside the sample ball is admissible to Algorithm 1, so
//! where they lie is a design choice, not part of the method; the presets ([`SamplePreset`])
//! name the measured choices.

use std::f64::consts::PI;

use nalgebra::Vector3;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

use super::preferred::wrap_angle;
use super::solver::Target;
use crate::error::ParamError;

/// Most velocity samples a problem may have (explicit lists included).
pub const MAX_VELOCITY_SAMPLES: usize = 1 << 20;
/// Most heading samples a problem may have.
pub const MAX_HEADING_SAMPLES: usize = 4096;

/// Most bridge steps a sample set may have.
pub const MAX_BRIDGE: usize = 64;

/// `n` velocities uniform in the ball ‖v‖ ≤ `radius` [m/s], reproducible from `seed`
/// (ChaCha8; rejection from the enclosing cube, so exactly uniform): the first `n` candidates
/// of [`CubeDraws`] inside the unit ball, scaled by `radius`.
#[must_use]
pub fn velocity_ball(n: usize, radius: f64, seed: u64) -> Vec<Vector3<f64>> {
    CubeDraws::new(ChaCha8Rng::seed_from_u64(seed))
        .first(n, |p| (p * radius, p.norm_squared() <= 1.0))
}

/// Candidates [`CubeDraws`] makes at a time.
const CUBE_BATCH: usize = 32;

/// Candidate points uniform in the cube [−1, 1)³ from a ChaCha8 stream, [`CUBE_BATCH`] at a
/// time, for the rejection to a ball: three 64-bit words of the stream per point, in stream
/// order, each made into a coordinate by [`cube_coordinate`], so that the points are exactly
/// those of three `rng.random_range(-1.0..1.0)` calls each (the samples' definition, on which
/// every recorded run and Monte Carlo figure rests; the test
/// `the_cube_draws_are_three_random_range_calls_per_point` holds it bit for bit). The words are
/// read in bulk (`fill_bytes` continues the same word stream `next_u64` reads) and the callers
/// keep candidates by a count instead of a branch on each coin flip of the rejection: a
/// `dense` tick's draws took 148 µs against 272 µs one call at a time (`cargo bench --bench
/// guidance -- tick_samples`, one core, 2026-12-24), of which ChaCha8's block function alone,
/// for the same bytes, is about 95 µs (a scratch test, not kept: `fill_bytes` of 423 kB, the
/// words a `dense` tick's draws take, 200 times). A batch may overrun what the caller keeps:
/// the stream is dropped with the draws, so that changes no sample.
struct CubeDraws {
    rng: ChaCha8Rng,
    words: [u64; 3 * CUBE_BATCH],
}

impl CubeDraws {
    fn new(rng: ChaCha8Rng) -> Self {
        Self {
            rng,
            words: [0; 3 * CUBE_BATCH],
        }
    }

    /// The first `n` of the candidates' images `map(p).0` whose `map(p).1` holds, in stream
    /// order. Every image is written and the next one written over it unless it is kept: a
    /// count, not a branch on the coin flip that each rejection is.
    fn first(
        &mut self,
        n: usize,
        map: impl Fn(&Vector3<f64>) -> (Vector3<f64>, bool),
    ) -> Vec<Vector3<f64>> {
        let mut out = Vec::with_capacity(n + CUBE_BATCH);
        while out.len() < n {
            let mut kept = out.len();
            out.resize(kept + CUBE_BATCH, Vector3::zeros());
            for p in self.next_batch() {
                let (v, keep) = map(&p);
                out[kept] = v;
                kept += usize::from(keep);
            }
            out.truncate(kept);
        }
        out.truncate(n);
        out
    }

    /// The next [`CUBE_BATCH`] candidates, in stream order.
    fn next_batch(&mut self) -> [Vector3<f64>; CUBE_BATCH] {
        self.rng
            .fill_bytes(bytemuck::cast_slice_mut(&mut self.words));
        let w = &self.words;
        std::array::from_fn(|i| {
            Vector3::new(
                cube_coordinate(w[3 * i]),
                cube_coordinate(w[3 * i + 1]),
                cube_coordinate(w[3 * i + 2]),
            )
        })
    }
}

/// The coordinate in [−1, 1) that `random_range(-1.0..1.0)` makes of the stream word `word`
/// (as `fill_bytes` wrote it: little-endian) — rand 0.10's `UniformFloat`: the word's top 52
/// bits as the mantissa of a value in [1, 2), less 1, times the range's width 2, plus its low
/// end −1 (two roundings, as there: no fused multiply-add).
fn cube_coordinate(word: u64) -> f64 {
    let value1_2 = f64::from_bits((u64::from_le(word) >> 12) | (1023 << 52));
    (value1_2 - 1.0) * 2.0 + -1.0
}

/// `n` velocities uniform in the intersection of the ball of radius `local_radius` around
/// `center` with the sample ball ‖v‖ ≤ `radius` [m/s], reproducible from `seed` (ChaCha8 on
/// stream 1, so that they never repeat the uniform set's draws of the same seed). `center`
/// lies in the sample ball and `local_radius` ≤ 2 `radius`, so at least 1/8 of the local ball
/// is kept and the rejection ends; with `local_radius` = 0 every sample is `center`.
#[must_use]
pub fn velocity_local(
    n: usize,
    center: &Vector3<f64>,
    local_radius: f64,
    radius: f64,
    seed: u64,
) -> Vec<Vector3<f64>> {
    if local_radius <= 0.0 {
        return vec![*center; n];
    }
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    rng.set_stream(1);
    CubeDraws::new(rng).first(n, |p| {
        let v = center + p * local_radius;
        (v, (p.norm_squared() <= 1.0) & (v.norm() <= radius))
    })
}

/// `n` headings equally spaced in (−π, π]: ψ_j = −π + 2π (j + 1)/n \[rad\].
#[must_use]
pub fn headings(n: usize) -> Vec<f64> {
    (0..n)
        .map(|j| -PI + 2.0 * PI * (j + 1) as f64 / n as f64)
        .collect()
}

/// A sample set given by a count or an explicit list.
#[derive(Clone, Debug, PartialEq)]
pub enum SampleSet<T> {
    /// This many samples (velocity: uniform in the ball, seeded; heading: equally spaced).
    Count(usize),
    /// Exactly these samples.
    List(Vec<T>),
}

impl<T> SampleSet<T> {
    /// Number of samples.
    #[must_use]
    pub fn len(&self) -> usize {
        match self {
            Self::Count(n) => *n,
            Self::List(v) => v.len(),
        }
    }

    /// Whether there are no samples.
    #[must_use]
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }
}

/// Named sample sets (SPEC §4 *Sample sets*; `samples.preset` in JSON, `--samples` on the CLI).
#[derive(
    Clone, Copy, Debug, Default, PartialEq, Eq, Hash, Serialize, Deserialize, clap::ValueEnum,
)]
#[serde(rename_all = "lowercase")]
pub enum SamplePreset {
    /// The paper's Algorithm 1 set-up: 800 uniform velocity samples, 50 headings, plus the
    /// bridge (8 steps).
    Paper,
    /// The product's choice: 800 uniform + 400 local in a 0.5 m/s ball around the held target,
    /// 50 headings, bridge 8, escalation 4× (the scenario suite's Monte Carlo: docs/fallback.md).
    #[default]
    Default,
    /// The GPU's size: 8 192 uniform + 1 024 local (0.5 m/s), 64 headings, bridge 8.
    Dense,
}

impl SamplePreset {
    /// Every preset.
    pub const ALL: [SamplePreset; 3] = [Self::Paper, Self::Default, Self::Dense];

    /// The JSON and CLI name.
    #[must_use]
    pub fn name(self) -> &'static str {
        match self {
            Self::Paper => "paper",
            Self::Default => "default",
            Self::Dense => "dense",
        }
    }

    /// The preset's sample sets (seed 7, Δ = 0.05 s).
    #[must_use]
    pub fn spec(self) -> SampleSpec {
        let (velocity, local, heading) = match self {
            Self::Paper => (800, 0, 50),
            Self::Default => (800, 400, 50),
            Self::Dense => (8192, 1024, 64),
        };
        SampleSpec {
            preset: self,
            velocity: SampleSet::Count(velocity),
            local,
            local_radius: 0.5,
            heading: SampleSet::Count(heading),
            seed: 7,
            time_step: 0.05,
            bridge: DEFAULT_BRIDGE,
            escalate: match self {
                Self::Default => DEFAULT_ESCALATE,
                Self::Paper | Self::Dense => 0,
            },
        }
    }
}

/// The sampling configuration of a session or request (SPEC §4 *Sample sets*).
#[derive(Clone, Debug, PartialEq)]
pub struct SampleSpec {
    /// The preset the sets started from (reported; the fields below are what counts).
    pub preset: SamplePreset,
    /// Uniform velocity samples in the sample ball (v_pref is always added).
    pub velocity: SampleSet<Vector3<f64>>,
    /// Velocity samples uniform in the ball of radius `local_radius` around the held target,
    /// clipped to the sample ball.
    pub local: usize,
    /// Radius of the local ball [m/s] (at most twice the sample ball's).
    pub local_radius: f64,
    /// Heading samples.
    pub heading: SampleSet<f64>,
    /// Seed of the velocity samples.
    pub seed: u64,
    /// Guidance grid step Δ \[s\].
    pub time_step: f64,
    /// Bridge steps (see [`super::samples::bridge_velocities`]): each tick adds the held target
    /// and `bridge` points toward v_pref (and toward ψ̌ for the heading); 0 disables.
    pub bridge: usize,
    /// Adaptive escalation: a tick whose samples certify nothing (no velocity outside the CCO
    /// with a feasible heading) draws `escalate` times its uniform and local counts more
    /// ([`Escalation`]) and is solved again over both sets before it falls back; 0 disables.
    pub escalate: usize,
}

/// Default bridge steps: α down to 2^−8 (a step of v_pref − v_hold over 256).
pub const DEFAULT_BRIDGE: usize = 8;

/// The `default` preset's escalation factor ([`SampleSpec::escalate`]): a tick that certifies
/// nothing looks again among 4 × (800 + 400) more samples (docs/fallback.md, "Goal reach").
pub const DEFAULT_ESCALATE: usize = 4;

/// The most escalation factor a request may ask for.
pub const MAX_ESCALATE: usize = 64;

/// What a tick adds to its samples when they certify nothing ([`SampleSpec::escalate`]):
/// `velocity` more uniform samples in the sample ball and `local` more in the ball of radius
/// `local_radius` around `center` (the held target, clipped to the sample ball), drawn from
/// `seed` (the tick's seed on a stream of its own, so the tick's own samples are unchanged).
/// Drawn only when needed ([`Self::draw`]).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Escalation {
    /// Extra uniform samples.
    pub velocity: usize,
    /// Extra local samples.
    pub local: usize,
    /// The local ball's radius [m/s].
    pub local_radius: f64,
    /// The local ball's centre [m/s].
    pub center: Vector3<f64>,
    /// The sample ball's radius [m/s].
    pub speed_limit: f64,
    /// Seed of the extra samples.
    pub seed: u64,
}

impl Escalation {
    /// Appends the extra samples to `samples`.
    pub fn draw(&self, samples: &mut Vec<Vector3<f64>>) {
        samples.extend(velocity_ball(self.velocity, self.speed_limit, self.seed));
        samples.extend(velocity_local(
            self.local,
            &self.center,
            self.local_radius,
            self.speed_limit,
            self.seed,
        ));
    }
}

impl Default for SampleSpec {
    /// The `default` preset.
    fn default() -> Self {
        SamplePreset::Default.spec()
    }
}

/// The seed of tick `tick`'s velocity samples: SplitMix64 of (seed, tick), so that every tick
/// of a session draws a fresh set (Algorithm 1 draws its samples each time it runs) and any tick
/// replays alone. Tick 0 uses `seed` itself, so a one-tick solve and a session's first tick
/// agree.
#[must_use]
pub fn tick_seed(seed: u64, tick: u64) -> u64 {
    if tick == 0 {
        return seed;
    }
    let mut z = seed ^ tick.wrapping_mul(0x9E37_79B9_7F4A_7C15);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

impl SampleSpec {
    /// Checks the counts and sizes for a sample ball of radius `speed_limit` [m/s]: uniform +
    /// local velocity samples ≤ [`MAX_VELOCITY_SAMPLES`], 1 to [`MAX_HEADING_SAMPLES`]
    /// headings, bridge ≤ [`MAX_BRIDGE`], `local_radius` in [0, 2 `speed_limit`], Δ > 0, listed
    /// samples finite and (velocities) inside the ball.
    pub fn validate(&self, speed_limit: f64) -> Result<(), ParamError> {
        let n_v = self.velocity.len().saturating_add(self.local);
        ParamError::check_range(
            "samples.velocity",
            n_v as f64,
            0.0,
            MAX_VELOCITY_SAMPLES as f64,
        )?;
        ParamError::check_range(
            "samples.heading",
            self.heading.len() as f64,
            1.0,
            MAX_HEADING_SAMPLES as f64,
        )?;
        ParamError::check_range("samples.bridge", self.bridge as f64, 0.0, MAX_BRIDGE as f64)?;
        ParamError::check_range(
            "samples.escalate",
            self.escalate as f64,
            0.0,
            MAX_ESCALATE as f64,
        )?;
        ParamError::check_range(
            "samples.local_radius",
            self.local_radius,
            0.0,
            2.0 * speed_limit,
        )?;
        ParamError::check_positive("samples.time_step", self.time_step)?;
        if let SampleSet::List(vs) = &self.velocity
            && let Some(i) = vs.iter().position(|v| {
                !(v.iter().all(|x| x.is_finite()) && v.norm() <= speed_limit * (1.0 + 1e-9))
            })
        {
            return Err(ParamError::invalid(
                &format!("samples.velocity[{i}]"),
                format!("must be finite and inside the sample ball of radius {speed_limit} m/s"),
            ));
        }
        if let SampleSet::List(hs) = &self.heading
            && let Some(i) = hs.iter().position(|h| !h.is_finite())
        {
            return Err(ParamError::invalid(
                &format!("samples.heading[{i}]"),
                "must be a finite number",
            ));
        }
        Ok(())
    }

    /// The samples of tick `tick` (SPEC §4 *Sample sets*), the one construction every caller
    /// uses (sessions, `solve`, the service, tests, benches): velocities = the uniform set
    /// (drawn from [`tick_seed`], or the list), then `local` samples around the held target
    /// `hold` (drawn from the same seed on another stream), then the bridge from `hold` toward
    /// `v_pref`; headings = the heading set, then the bridge from `hold`'s heading toward
    /// `desired_heading`. `speed_limit` is the sample ball's radius [m/s]. The tick's
    /// escalation is [`Self::tick_escalation`].
    #[must_use]
    pub fn tick_samples(
        &self,
        tick: u64,
        speed_limit: f64,
        hold: &Target,
        v_pref: &Vector3<f64>,
        desired_heading: f64,
    ) -> (Vec<Vector3<f64>>, Vec<f64>) {
        let seed = tick_seed(self.seed, tick);
        let mut velocity = match &self.velocity {
            SampleSet::Count(n) => velocity_ball(*n, speed_limit, seed),
            SampleSet::List(v) => v.clone(),
        };
        let center = local_center(hold, speed_limit);
        velocity.extend(velocity_local(
            self.local,
            &center,
            self.local_radius,
            speed_limit,
            seed,
        ));
        let mut heading = match &self.heading {
            SampleSet::Count(n) => headings(*n),
            SampleSet::List(h) => h.clone(),
        };
        if self.bridge > 0 {
            velocity.extend(bridge_velocities(
                &hold.velocity_r,
                v_pref,
                self.bridge,
                speed_limit,
            ));
            heading.extend(bridge_headings(hold.heading, desired_heading, self.bridge));
        }
        (velocity, heading)
    }

    /// What tick `tick` adds when its samples certify nothing (None without escalation):
    /// `escalate` times the drawn counts — the uniform count (none for an explicit list) and
    /// the local count — around the same centre as the tick's local samples, from the tick's
    /// seed on the stream `b"escalate"`.
    #[must_use]
    pub fn tick_escalation(
        &self,
        tick: u64,
        speed_limit: f64,
        hold: &Target,
    ) -> Option<Escalation> {
        let uniform = match &self.velocity {
            SampleSet::Count(n) => *n,
            SampleSet::List(_) => 0,
        };
        if self.escalate == 0 || uniform + self.local == 0 {
            return None;
        }
        Some(Escalation {
            velocity: self.escalate * uniform,
            local: self.escalate * self.local,
            local_radius: self.local_radius,
            center: local_center(hold, speed_limit),
            speed_limit,
            seed: tick_seed(tick_seed(self.seed, tick), u64::from_be_bytes(*b"escalate")),
        })
    }

    /// The velocity samples a tick of this spec draws or lists, with its escalation's (the
    /// bridge and v_pref aside): what the request limits bound.
    #[must_use]
    pub fn escalated_velocity_samples(&self) -> usize {
        let (listed, drawn) = match &self.velocity {
            SampleSet::Count(n) => (0, *n),
            SampleSet::List(v) => (v.len(), 0),
        };
        listed.saturating_add(
            (drawn.saturating_add(self.local)).saturating_mul(self.escalate.saturating_add(1)),
        )
    }
}

/// The centre of the local samples: the held target, or its projection into the sample ball
/// when it lies outside (a reference velocity above the limit).
fn local_center(hold: &Target, speed_limit: f64) -> Vector3<f64> {
    if hold.velocity_r.norm() > speed_limit {
        hold.velocity_r * (speed_limit / hold.velocity_r.norm())
    } else {
        hold.velocity_r
    }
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

/// Indices of `samples` in ascending cost ‖v_pref − v‖, ties by index ([`CostOrder`]).
#[must_use]
pub fn velocity_order(samples: &[Vector3<f64>], v_pref: &Vector3<f64>) -> Vec<usize> {
    CostOrder::default()
        .sort(samples, v_pref)
        .iter()
        .map(|&(_, i)| i as usize)
        .collect()
}

/// The cost order of SPEC §2 (ascending ‖v_pref − v‖, ties by index), with buffers that can be
/// kept between ticks. Exact; linear in the samples while the buckets stay small, as on every
/// tick's samples: a counting sort into `n` buckets of equal cost width, then each bucket
/// sorted by (cost bits, index).
///
/// Why it is exact: the bucket of a cost c is ⌊(c − c_min) · n / (c_max − c_min)⌋ (the last
/// bucket takes c_max), and subtracting a constant, multiplying by a non-negative one and
/// truncating are each monotone in f64 (IEEE rounding is), so c₁ ≤ c₂ puts c₁ in the same
/// bucket or an earlier one; the scatter is stable, and each bucket is then ordered by the
/// exact key. Costs are ≥ 0, so their bit patterns order as their values (the key is the
/// bits, as the GPU's rank is the position in this order; a NaN cost, which validated samples
/// cannot give, would sort by its bits). When every cost is equal, or the range is not finite
/// or so small that n / range overflows, the scale is 0: every key lands in one bucket and
/// that bucket's sort gives the order alone.
///
/// Why it is fast: a tick's costs spread over [c_min, c_max] (the samples fill a ball), so
/// buckets hold a few keys each; a bucket of at most [`Self::INSERTION`] keys is
/// insertion-sorted, a larger one (clustered costs, an outlier stretching c_max) sorted by
/// comparison, n log n at worst. The one sort of the CPU's scans and the GPU's upload (both
/// keep their buffers).
#[derive(Clone, Debug, Default)]
pub struct CostOrder {
    keys: Vec<(u64, u32)>,
    spare: Vec<(u64, u32)>,
    /// Per key (in index order), its bucket.
    bucket: Vec<u32>,
    /// Per bucket, its first position (then, during the scatter, the next free one).
    starts: Vec<u32>,
}

impl CostOrder {
    /// The largest bucket sorted by insertion (above it, a comparison sort).
    const INSERTION: usize = 16;

    /// (cost bits, sample index) of `samples` in the cost order (fewer than 2³² samples).
    pub fn sort(&mut self, samples: &[Vector3<f64>], v_pref: &Vector3<f64>) -> &[(u64, u32)] {
        self.spare.clear();
        self.spare.extend(
            samples
                .iter()
                .enumerate()
                .map(|(i, v)| ((v_pref - v).norm().to_bits(), i as u32)),
        );
        let n = self.spare.len();
        if n < 2 {
            std::mem::swap(&mut self.keys, &mut self.spare);
            return &self.keys;
        }
        let (lo, hi) = self
            .spare
            .iter()
            .fold((u64::MAX, 0), |(lo, hi), &(k, _)| (lo.min(k), hi.max(k)));
        let c_min = f64::from_bits(lo);
        let scale = n as f64 / (f64::from_bits(hi) - c_min);
        let scale = if scale.is_finite() { scale } else { 0.0 };
        let bucket = |k: u64| (((f64::from_bits(k) - c_min) * scale) as usize).min(n - 1) as u32;
        self.bucket.clear();
        self.bucket
            .extend(self.spare.iter().map(|&(k, _)| bucket(k)));
        self.starts.clear();
        self.starts.resize(n + 1, 0);
        for &b in &self.bucket {
            self.starts[b as usize + 1] += 1;
        }
        for b in 1..=n {
            self.starts[b] += self.starts[b - 1];
        }
        self.keys.clear();
        self.keys.resize(n, (0, 0));
        for (&key, &b) in self.spare.iter().zip(&self.bucket) {
            let at = &mut self.starts[b as usize];
            self.keys[*at as usize] = key;
            *at += 1;
        }
        // Each bucket now ends where the next begins: starts[b] is bucket b's end.
        let mut from = 0;
        for &end in &self.starts[..n] {
            let run = &mut self.keys[from..end as usize];
            if run.len() > Self::INSERTION {
                run.sort_unstable();
            } else {
                for j in 1..run.len() {
                    let x = run[j];
                    let mut m = j;
                    while m > 0 && run[m - 1] > x {
                        run[m] = run[m - 1];
                        m -= 1;
                    }
                    run[m] = x;
                }
            }
            from = end as usize;
        }
        &self.keys
    }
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

#[cfg(test)]
mod tests {
    use super::*;

    /// The samples' definition, one `random_range` call per coordinate: a point of the unit
    /// ball by rejection from the enclosing cube.
    fn reference_unit_point(rng: &mut ChaCha8Rng) -> Vector3<f64> {
        use rand::RngExt;
        loop {
            let v = Vector3::new(
                rng.random_range(-1.0..1.0),
                rng.random_range(-1.0..1.0),
                rng.random_range(-1.0..1.0),
            );
            if v.norm_squared() <= 1.0 {
                return v;
            }
        }
    }

    fn bits(v: &[Vector3<f64>]) -> Vec<[u64; 3]> {
        v.iter()
            .map(|p| [p.x.to_bits(), p.y.to_bits(), p.z.to_bits()])
            .collect()
    }

    #[test]
    fn the_cube_draws_are_three_random_range_calls_per_point() {
        // Bit for bit against the one-call-per-coordinate definition, for counts below, at and
        // past a batch of candidates and the presets' sizes, on many seeds; the local set on
        // stream 1 around centres inside, near the rim of and at the centre of the ball, with
        // local radii from a small cluster to the whole ball.
        for seed in 0..40_u64 {
            for n in [0, 1, 2, 16, 31, 32, 33, 64, 200, 1_000] {
                let mut rng = ChaCha8Rng::seed_from_u64(seed);
                let want: Vec<Vector3<f64>> = (0..n)
                    .map(|_| reference_unit_point(&mut rng) * 4.9)
                    .collect();
                assert_eq!(
                    bits(&velocity_ball(n, 4.9, seed)),
                    bits(&want),
                    "seed {seed}, {n}"
                );
            }
        }
        for seed in [7_u64, 11, u64::MAX] {
            let mut rng = ChaCha8Rng::seed_from_u64(seed);
            let want: Vec<Vector3<f64>> = (0..8_192)
                .map(|_| reference_unit_point(&mut rng) * 4.9)
                .collect();
            assert_eq!(
                bits(&velocity_ball(8_192, 4.9, seed)),
                bits(&want),
                "seed {seed}"
            );
        }
        let centres = [
            Vector3::new(0.0, 0.0, 0.0),
            Vector3::new(2.0, 1.0, 0.3),
            Vector3::new(4.8, 0.0, 0.5).normalize() * 4.85,
        ];
        for seed in 0..10_u64 {
            for c in &centres {
                for local_radius in [0.5, 3.0, 9.8] {
                    for n in [1, 33, 1_024] {
                        let mut rng = ChaCha8Rng::seed_from_u64(seed);
                        rng.set_stream(1);
                        let mut want = Vec::new();
                        while want.len() < n {
                            let v = c + reference_unit_point(&mut rng) * local_radius;
                            if v.norm() <= 4.9 {
                                want.push(v);
                            }
                        }
                        assert_eq!(
                            bits(&velocity_local(n, c, local_radius, 4.9, seed)),
                            bits(&want),
                            "seed {seed}, centre {c:?}, radius {local_radius}, {n}"
                        );
                    }
                }
            }
        }
    }

    #[test]
    fn the_cost_order_is_the_cost_then_index_order() {
        // Against a comparison sort of (cost, index), exact: random samples, repeated ones
        // (ties), samples at v_pref (cost 0), one sample and none; an outlier that stretches
        // c_max so that almost every key shares the first bucket (the comparison sort of a
        // large bucket); every sample alike (one bucket of ties); an infinite sample (c_max not
        // finite: one bucket).
        let v_pref = Vector3::new(1.0, -0.5, 0.25);
        let mut ball = velocity_ball(3_000, 4.0, 11);
        let copies: Vec<Vector3<f64>> = ball[..500].to_vec();
        ball.extend(copies);
        ball.extend([v_pref, v_pref]);
        let mut outlier = ball.clone();
        outlier.push(Vector3::new(1.0e9, 0.0, 0.0));
        let alike = vec![Vector3::new(0.5, 0.5, 0.0); 100];
        let mut infinite = ball[..200].to_vec();
        infinite.insert(50, Vector3::new(f64::INFINITY, 0.0, 0.0));
        let mut order = CostOrder::default();
        for samples in [
            &ball[..],
            &ball[..1],
            &ball[..0],
            &outlier[..],
            &alike[..],
            &infinite[..],
        ] {
            let mut want: Vec<(f64, usize)> = samples
                .iter()
                .enumerate()
                .map(|(i, v)| ((v_pref - v).norm(), i))
                .collect();
            want.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
            let got: Vec<usize> = order
                .sort(samples, &v_pref)
                .iter()
                .map(|&(_, i)| i as usize)
                .collect();
            let want: Vec<usize> = want.into_iter().map(|(_, i)| i).collect();
            assert_eq!(got, want, "{} samples", samples.len());
        }
    }
}
