//! The batch layout of the sampler: one problem's per-tick tables in f32 ([`GpuInput`]), what an
//! evaluation returns for it ([`GpuOutput`]: two u32 per velocity sample, the first flagged
//! interval and the first feasible heading rank, and a pair count), and a batch of problems
//! concatenated into the shared arrays the kernels bind (each problem's velocity samples in a
//! spatial order, with its row in the shared arrays).

use super::context::GpuError;
use super::layout::{INVOCATION_SAMPLES, MAX_ROTORS, ObstacleRow, PredRow, ProblemRow, RotorRow};

/// One problem of an evaluation: the per-tick tables in f32.
#[derive(Clone, Copy, Debug)]
pub struct GpuInput<'a> {
    /// Heading samples.
    pub n_heading: u32,
    /// Grid step Δ \[s\].
    pub step: f32,
    /// Gravity g [m/s²].
    pub gravity: f32,
    /// Mass m \[kg\].
    pub mass: f32,
    /// Inertia J_b rows (w unused) [kg·m²].
    pub inertia: [[f32; 4]; 3],
    /// Velocity samples (v, ‖v‖).
    pub velocity: &'a [[f32; 4]],
    /// (g0, g1, 0, 0) per grid point (K + 1 of them).
    pub grid: &'a [[f32; 4]],
    /// Obstacle rows, obstacle-major (K + 1 per obstacle).
    pub obstacles: &'a [ObstacleRow],
    /// First interval any sample can flag, per obstacle.
    pub obstacle_start: &'a [u32],
    /// Prediction rows per grid point (may be empty without the thrust test).
    pub pred: &'a [PredRow],
    /// Heading rows (cos, sin, rate, accel), rank-major (rank · (K + 1) + k).
    pub heading: &'a [[f32; 4]],
    /// Rotor rows.
    pub rotors: &'a [RotorRow],
    /// Whether to run the thrust test (else every pair counts as feasible).
    pub check_thrust: bool,
}

/// What an evaluation returns for one problem.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct GpuOutput {
    /// Per velocity sample: the first flagged interval k, [`NONE`](super::layout::NONE) outside
    /// the CCO.
    pub first_interval: Vec<u32>,
    /// Per velocity sample: the smallest feasible heading rank, [`NONE`](super::layout::NONE) if
    /// none.
    pub first_heading_rank: Vec<u32>,
    /// Feasible pairs.
    pub feasible_pairs: u32,
}

/// A batch's tables concatenated, with each problem's row in the shared arrays.
#[derive(Default)]
pub(super) struct Batch {
    pub(super) problems: Vec<ProblemRow>,
    pub(super) sample_problem: Vec<u32>,
    pub(super) velocity: Vec<[f32; 4]>,
    pub(super) grid: Vec<[f32; 4]>,
    pub(super) obstacles: Vec<ObstacleRow>,
    pub(super) obstacle_start: Vec<u32>,
    pub(super) pred: Vec<PredRow>,
    pub(super) heading: Vec<[f32; 4]>,
    pub(super) rotors: Vec<RotorRow>,
    /// Survivor entries the thrust kernels may append: (sample, chunk of 32 headings); 0 when
    /// no problem has pairs to test for thrust.
    pub(super) chunks: u64,
    /// Per problem: the input sample at each of its uploaded positions.
    pub(super) order: Vec<Vec<u32>>,
    /// Rotor rows per problem (the thrust pipelines' `ROTORS`).
    pub(super) rotor_rows: usize,
}

/// Cells per axis of the spatial order.
const CELLS: usize = 16;

/// An order of the velocity samples in which neighbours in the list are neighbours in velocity
/// space: a counting sort by the Morton code of a 16³ grid over the samples' bounding box.
///
/// The kernels process samples in SIMD groups that run until their slowest member is done (the
/// CCO scan until the latest first flagged interval, the thrust scan until the longest
/// survivor); samples drawn uniformly at random put far-apart velocities in one group, sorted
/// ones put similar velocities there, which decide after similar numbers of steps.
fn spatial_order(velocity: &[[f32; 4]]) -> Vec<u32> {
    let mut lo = [f32::INFINITY; 3];
    let mut hi = [f32::NEG_INFINITY; 3];
    for v in velocity {
        for a in 0..3 {
            lo[a] = lo[a].min(v[a]);
            hi[a] = hi[a].max(v[a]);
        }
    }
    let scale: [f32; 3] = std::array::from_fn(|a| {
        if hi[a] > lo[a] {
            CELLS as f32 / (hi[a] - lo[a])
        } else {
            0.0
        }
    });
    let cell = |v: &[f32; 4]| -> usize {
        let c: [usize; 3] =
            std::array::from_fn(|a| (((v[a] - lo[a]) * scale[a]) as usize).min(CELLS - 1));
        // Interleave the 4 bits of each axis.
        (0..4).fold(0, |m, bit| {
            m | (0..3).fold(0, |acc, a| acc | (((c[a] >> bit) & 1) << (3 * bit + a)))
        })
    };
    let keys: Vec<usize> = velocity.iter().map(cell).collect();
    let mut start = vec![0u32; CELLS * CELLS * CELLS + 1];
    for &k in &keys {
        start[k + 1] += 1;
    }
    for i in 1..start.len() {
        start[i] += start[i - 1];
    }
    let mut order = vec![0u32; velocity.len()];
    for (i, &k) in keys.iter().enumerate() {
        order[start[k] as usize] = i as u32;
        start[k] += 1;
    }
    order
}

fn index(n: usize, what: &str) -> Result<u32, GpuError> {
    u32::try_from(n).map_err(|_| GpuError::Unsupported(format!("{what} past u32 indices")))
}

impl Batch {
    pub(super) fn new(inputs: &[GpuInput]) -> Result<Self, GpuError> {
        let mut b = Self {
            // Rotor rows per problem: the most of any problem with the thrust test.
            rotor_rows: inputs
                .iter()
                .filter(|i| i.check_thrust)
                .map(|i| i.rotors.len())
                .max()
                .unwrap_or(0),
            ..Self::default()
        };
        for (p, inp) in inputs.iter().enumerate() {
            let n_steps = inp.grid.len();
            let n_h = inp.n_heading as usize;
            let n_obs = inp.obstacle_start.len();
            let shape_ok = n_steps >= 1
                && inp.obstacles.len() == n_obs * n_steps
                && (!inp.check_thrust
                    || (inp.pred.len() == n_steps && inp.heading.len() == n_h * n_steps));
            if !shape_ok {
                return Err(GpuError::Unsupported(format!(
                    "problem {p}: table lengths do not match its grid of {n_steps} points"
                )));
            }
            if inp.check_thrust && inp.rotors.len() > MAX_ROTORS {
                return Err(GpuError::Unsupported(format!(
                    "problem {p}: {} rotors, the kernels take at most {MAX_ROTORS}",
                    inp.rotors.len()
                )));
            }
            let n_v = inp.velocity.len();
            if (n_v as u64) * (n_h as u64) > u64::from(u32::MAX) {
                return Err(GpuError::Unsupported(format!(
                    "problem {p}: {n_v} x {n_h} pairs, past the kernels' u32 pair counts"
                )));
            }
            let sample_base = b.velocity.len();
            let order = spatial_order(inp.velocity);
            b.velocity
                .extend(order.iter().map(|&i| inp.velocity[i as usize]));
            b.order.push(order);
            // Padding repeats the last sample (it costs the CCO test no extra intervals).
            let padded = n_v.next_multiple_of(INVOCATION_SAMPLES);
            if let Some(last) = b.velocity.last().copied()
                && n_v > 0
            {
                b.velocity.resize(sample_base + padded, last);
            }
            b.sample_problem
                .resize(sample_base + padded, index(p, "problems")?);
            let step_base = b.grid.len();
            b.grid.extend_from_slice(inp.grid);
            if inp.pred.len() == n_steps {
                b.pred.extend_from_slice(inp.pred);
            } else {
                b.pred.resize(step_base + n_steps, PredRow::default());
            }
            let problem = ProblemRow {
                counts: [
                    inp.n_heading,
                    index(n_obs, "obstacles")?,
                    index(n_steps, "grid points")?,
                    index(b.rotor_rows, "rotors")?,
                ],
                bases: [
                    index(step_base, "grid rows")?,
                    index(b.obstacles.len(), "obstacle rows")?,
                    index(b.heading.len(), "heading rows")?,
                    index(b.rotors.len(), "rotor rows")?,
                ],
                samples: [
                    index(sample_base, "samples")?,
                    index(n_v, "samples")?,
                    u32::from(inp.check_thrust),
                    index(b.obstacle_start.len(), "obstacles")?,
                ],
                consts: [inp.step, inp.gravity, inp.mass, 0.0],
                inertia: inp.inertia,
            };
            b.obstacles.extend_from_slice(inp.obstacles);
            b.obstacle_start.extend_from_slice(inp.obstacle_start);
            b.heading.extend_from_slice(inp.heading);
            if inp.check_thrust {
                // Rows past the vehicle's rotors always pass (f = 0 within ±f32::MAX).
                let always = RotorRow {
                    alloc: [0.0; 4],
                    bounds: [-f32::MAX, f32::MAX, 0.0, 0.0],
                };
                b.rotors.extend_from_slice(inp.rotors);
                b.rotors
                    .resize(b.rotors.len() + b.rotor_rows - inp.rotors.len(), always);
            }
            b.problems.push(problem);
            if inp.check_thrust {
                b.chunks += (n_v * n_h.div_ceil(32)) as u64;
            }
        }
        index(b.velocity.len(), "samples")?;
        if b.chunks > 0 && b.rotor_rows == 0 {
            return Err(GpuError::Unsupported(
                "a thrust test without rotor rows".into(),
            ));
        }
        Ok(b)
    }
}
