//! The batch layout of the sampler: one problem's per-tick tables in f32 ([`GpuInput`]), what the
//! exhaustive kernels return for it ([`GpuOutput`]: two u32 per velocity sample, the collision
//! key and the first feasible heading rank, a pair count and the pair-steps), what
//! the early exit returns ([`EarlyAnswer`]: a few words), and a batch of problems laid out in the
//! shared arrays the kernels bind ([`Packed`]: each problem's row, sizes and offsets, computed
//! into buffers kept between ticks).

use super::context::GpuError;
use super::layout::{
    EarlyState, HEADING_UNPACKED, INVOCATION_SAMPLES, MAX_ROTORS, NONE, ObstacleRow, PredRow,
    ProblemRow, RotorRow, THRUST_IMPOSSIBLE, THRUST_NONE, THRUST_TEST,
};
use super::shape::Shape;

/// Whether and how a problem runs the thrust test.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ThrustTest {
    /// No thrust test: every pair is feasible (`robust-no-thrust`, `original-cco`).
    Skip,
    /// The thrust test of eq. (72).
    Run,
    /// The thrust test with tightened bounds no pair can meet: nothing is feasible.
    Impossible,
}

impl ThrustTest {
    fn word(self) -> u32 {
        match self {
            Self::Skip => THRUST_NONE,
            Self::Run => THRUST_TEST,
            Self::Impossible => THRUST_IMPOSSIBLE,
        }
    }

    /// Whether the problem has heading, prediction and rotor rows.
    #[must_use]
    pub fn has_tables(self) -> bool {
        self != Self::Skip
    }
}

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
    /// Velocity samples (v, ‖v‖); for the early exit ([`GpuSampler::select_batch`]) in the
    /// cost order of SPEC §2, so that a sample's rank is its position.
    ///
    /// [`GpuSampler::select_batch`]: super::GpuSampler::select_batch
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
    /// Identifies the heading rows' content (0: unknown): a problem at the same place in the
    /// next batch with the same nonzero token has its rows uploaded once.
    pub heading_token: u64,
    /// Rotor rows.
    pub rotors: &'a [RotorRow],
    /// The thrust test.
    pub thrust: ThrustTest,
    /// Early exit: run the CCO test of every sample first, in a spatial order (the `cco_first`
    /// kernel), instead of in phase 1 in rank order. Worth it where the tick is expected to end
    /// in the fallback, which tests every sample; the answer is the same either way.
    pub cco_first: bool,
    /// Sub-steps S per grid interval of the collision key k·S + j
    /// ([`crate::guidance::Fallback::substeps`]; 1: the grid value).
    pub substeps: u32,
}

/// What the exhaustive kernels return for one problem.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct GpuOutput {
    /// Per velocity sample: the collision key k·S + j ([`crate::guidance::cco::CcoTables::collision_key`]),
    /// [`NONE`](super::layout::NONE) outside the CCO.
    pub collision_key: Vec<u32>,
    /// Per velocity sample: the smallest feasible heading rank, [`NONE`](super::layout::NONE) if
    /// none.
    pub first_heading_rank: Vec<u32>,
    /// Feasible pairs.
    pub feasible_pairs: u32,
    /// Pairs whose thrust test began (every pair with the thrust test).
    pub pairs_evaluated: u64,
    /// Pair-steps evaluated.
    pub pair_steps: u64,
}

/// The early exit's choice for one problem (ranks are positions in the uploaded cost order).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum EarlyChoice {
    /// The cheapest sample outside the CCO with a feasible heading.
    CollisionFree {
        /// Its rank.
        rank: u32,
        /// Its first feasible heading rank.
        heading_rank: u32,
    },
    /// Every sample with a feasible heading is inside: the one with the largest collision key,
    /// ties to the lower rank.
    MaxTimeToCollision {
        /// Its rank.
        rank: u32,
        /// Its first feasible heading rank.
        heading_rank: u32,
        /// Its collision key k·S + j (t_col = Δ (key − S)/S,
        /// [`crate::guidance::cco::t_col_seconds`]).
        key: u32,
    },
    /// No pair is feasible.
    NoFeasibleSample,
}

/// What the early exit returns for one problem.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct EarlyAnswer {
    /// The choice.
    pub choice: EarlyChoice,
    /// Pairs whose thrust test began.
    pub pairs_evaluated: u64,
    /// Pair-steps evaluated.
    pub pair_steps: u64,
}

impl EarlyAnswer {
    /// The answer in a problem's read-back state, whose fallback key has `rank_bits` rank bits
    /// and whose BEST words hold the heading rank in their low `heading_bits` bits (or, with
    /// [`HEADING_UNPACKED`], in HEAD1 and HEAD2).
    pub(super) fn decode(st: &EarlyState, rank_bits: u32, heading_bits: u32) -> Self {
        let wide = |w: [u32; 2]| u64::from(w[0]) | (u64::from(w[1]) << 32);
        let mask = if rank_bits >= 32 {
            u32::MAX
        } else {
            (1 << rank_bits) - 1
        };
        // (rank or key, heading rank) of a BEST word.
        let split = |word: u32, head: u32| {
            if heading_bits == HEADING_UNPACKED {
                (word, head)
            } else {
                (word >> heading_bits, word & ((1 << heading_bits) - 1))
            }
        };
        let choice = if st.best1 != NONE {
            let (rank, heading_rank) = split(st.best1, st.head1);
            EarlyChoice::CollisionFree { rank, heading_rank }
        } else if st.best2 != 0 {
            let (key, heading_rank) = split(st.best2, st.head2);
            EarlyChoice::MaxTimeToCollision {
                rank: mask - (key & mask),
                heading_rank,
                key: if rank_bits >= 32 { 0 } else { key >> rank_bits },
            }
        } else {
            EarlyChoice::NoFeasibleSample
        };
        Self {
            choice,
            pairs_evaluated: wide(st.pairs),
            pair_steps: wide(st.steps),
        }
    }
}

/// Which kernels a batch is laid out for.
#[derive(Clone, Copy, Debug)]
pub(super) enum Path {
    /// Every pair (diagnostics): samples in a spatial order, padded to [`INVOCATION_SAMPLES`].
    Exhaustive,
    /// The early exit: samples in the given (cost) order, in workgroups of this shape.
    Early(Shape),
}

/// A batch laid out: each problem's row and where its rows start in the shared arrays (row
/// counts of each array), kept between batches (no allocation once warm).
#[derive(Debug, Default)]
pub(super) struct Packed {
    pub(super) problems: Vec<ProblemRow>,
    /// Rows of each shared array: velocity (padded), grid and prediction, obstacles, obstacle
    /// starts, headings, rotors.
    pub(super) rows: Rows,
    /// Exhaustive path: survivor entries the thrust kernels may append, (sample, chunk of 32
    /// headings); 0 when no problem has pairs to test for thrust.
    pub(super) chunks: u64,
    /// Per problem, a spatial order of its samples (the input sample at each position): the
    /// exhaustive path's upload order; the early exit's CCO-first list (empty for a problem
    /// without one).
    pub(super) order: Vec<Vec<u32>>,
    /// The Morton cell of each sample while `spatial_order` sorts (kept: no allocation per tick).
    cells: Vec<u16>,
    /// Rotor rows per problem (the thrust pipelines' `ROTORS`).
    pub(super) rotor_rows: usize,
    /// Early exit: phase-1 workgroups of the batch.
    pub(super) groups: u32,
}

/// Row counts of the shared arrays.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub(super) struct Rows {
    pub(super) velocity: usize,
    pub(super) grid: usize,
    pub(super) obstacles: usize,
    pub(super) obstacle_start: usize,
    pub(super) heading: usize,
    pub(super) rotors: usize,
    /// Early exit: CCO-first list rows (each problem's padded to the samples per invocation).
    pub(super) cco: usize,
}

/// Cells per axis of the spatial order.
const CELLS: usize = 16;

/// The bits of a cell index (0 … 15) spread three apart, for interleaving three axes.
const SPREAD: [u16; CELLS] = {
    let mut t = [0u16; CELLS];
    let mut c = 0;
    while c < CELLS {
        let mut bit = 0;
        while bit < 4 {
            t[c] |= (((c >> bit) & 1) << (3 * bit)) as u16;
            bit += 1;
        }
        c += 1;
    }
    t
};

/// An order of the velocity samples in which neighbours in the list are neighbours in velocity
/// space: a counting sort by the Morton code of a 16³ grid over the samples' bounding box,
/// samples of one cell in input order (into `order`, with `cells` as scratch, both reusing
/// their allocations).
///
/// The exhaustive kernels and the early exit's `cco_first` process samples in SIMD groups that
/// run until their slowest member is done (the CCO scan until the latest first flagged
/// interval, the thrust scan until the longest survivor); samples drawn uniformly at random put
/// far-apart velocities in one group, sorted
/// ones put similar velocities there, which decide after similar numbers of steps.
///
/// Each sample's cell is computed once (kept in `cells`) and its code is a table look-up per
/// axis: computing it twice, bit by bit, took about 0.5 ms of a `dense` tick with the CCO test
/// first, this about 0.25 ms (`cargo run --release --example tick_work -- --presets dense
/// --seeds 3 --kernel-time --cco-first always`: upload p50 567 µs before, 308 µs after, 38 µs
/// with `--cco-first never`; 9 225 samples, 2026-12-17).
fn spatial_order(velocity: &[[f32; 4]], cells: &mut Vec<u16>, order: &mut Vec<u32>) {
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
    let axis = |v: &[f32; 4], a: usize| (((v[a] - lo[a]) * scale[a]) as usize).min(CELLS - 1);
    let mut start = [0u32; CELLS * CELLS * CELLS + 1];
    cells.clear();
    cells.extend(
        velocity
            .iter()
            .map(|v| SPREAD[axis(v, 0)] | (SPREAD[axis(v, 1)] << 1) | (SPREAD[axis(v, 2)] << 2)),
    );
    for &k in cells.iter() {
        start[usize::from(k) + 1] += 1;
    }
    for i in 1..start.len() {
        start[i] += start[i - 1];
    }
    order.clear();
    order.resize(velocity.len(), 0);
    for (i, &k) in cells.iter().enumerate() {
        let at = &mut start[usize::from(k)];
        order[*at as usize] = i as u32;
        *at += 1;
    }
}

fn index(n: usize, what: &str) -> Result<u32, GpuError> {
    u32::try_from(n).map_err(|_| GpuError::Unsupported(format!("{what} past u32 indices")))
}

/// Rank bits of the fallback key of a problem with `n_v` samples: enough for ranks 0 … n_v − 1.
#[must_use]
pub fn rank_bits(n_v: usize) -> u32 {
    if n_v <= 1 {
        0
    } else {
        usize::BITS - (n_v - 1).leading_zeros()
    }
}

/// The largest collision key k·S + j of a problem with `n_steps` grid points and `substeps` S
/// (k ≤ K = n_steps − 1, j ≤ S − 1).
fn largest_key(n_steps: usize, substeps: u32) -> u64 {
    (n_steps as u64 * u64::from(substeps.max(1))).saturating_sub(1)
}

/// Whether the fallback key `key << rank_bits | (mask − rank)` of a problem with `n_v` samples,
/// `n_steps` grid points and `substeps` S fits in 32 bits. The limits: ranks take ⌈log2 n_v⌉
/// bits and the collision key the rest. With the grid value (S = 1), 1 010 samples (10 bits)
/// leave 22 bits for K, 65 537 (17 bits) leave 15; the continuous t_col (S = 2⁸) takes 8 of
/// them, so the paper's grid (K = 100, 7 bits) takes 65 537 samples (17 bits: 32 in all), the
/// product's (K = 40) 262 144, and a finer grid or more samples go to the CPU.
#[must_use]
pub fn key_fits(n_v: usize, n_steps: usize, substeps: u32) -> bool {
    let bits = rank_bits(n_v);
    bits < 32 && (largest_key(n_steps, substeps) >> (32 - bits)) == 0
}

/// Heading bits packed below the rank in BEST1 and below the fallback key in BEST2 for a
/// problem of `n_v` samples, `n_h` headings, `n_steps` grid points and `substeps` S, when both
/// words fit in 32 bits (then the `finish` kernel has nothing to do for it); else
/// [`HEADING_UNPACKED`]. BEST1 is rank << h | heading (below 2^(rank bits + h) < NONE), BEST2 is
/// key << (rank bits + h) | (mask − rank) << h | heading: with the grid value (S = 1), the
/// paper's grid (K = 100, 7 bits) with 65 536 samples (16 bits) leaves 9 heading bits (512
/// headings); with the continuous t_col (8 bits more) the product's `default` samples (1 210,
/// 11 bits) on its grid (K = 40: 41 × 256 − 1 takes 14 bits) leave 7 (128 headings), the
/// `dense` ones (14 bits) leave 4, fewer than their 64 headings take.
#[must_use]
pub fn heading_bits(n_v: usize, n_h: usize, n_steps: usize, substeps: u32) -> u32 {
    let h = rank_bits(n_h);
    let used = rank_bits(n_v) + h;
    if used < 32 && (largest_key(n_steps, substeps) >> (32 - used)) == 0 {
        h
    } else {
        HEADING_UNPACKED
    }
}

impl Packed {
    /// Lays out `inputs` for `path` (no table is copied here: the sampler writes them into its
    /// upload buffer at the offsets these rows give).
    pub(super) fn pack(&mut self, inputs: &[GpuInput], path: Path) -> Result<(), GpuError> {
        self.problems.clear();
        self.rows = Rows::default();
        self.chunks = 0;
        self.groups = 0;
        // Rotor rows per problem: the most of any problem with the thrust test.
        self.rotor_rows = inputs
            .iter()
            .filter(|i| i.thrust.has_tables())
            .map(|i| i.rotors.len())
            .max()
            .unwrap_or(0);
        let exhaustive = matches!(path, Path::Exhaustive);
        self.order.resize_with(inputs.len(), Vec::new);
        for (p, inp) in inputs.iter().enumerate() {
            let n_steps = inp.grid.len();
            let n_h = inp.n_heading as usize;
            let n_obs = inp.obstacle_start.len();
            let tables = inp.thrust.has_tables();
            let shape_ok = n_steps >= 1
                && inp.obstacles.len() == n_obs * n_steps
                && (!tables || (inp.pred.len() == n_steps && inp.heading.len() == n_h * n_steps));
            if !shape_ok {
                return Err(GpuError::Unsupported(format!(
                    "problem {p}: table lengths do not match its grid of {n_steps} points"
                )));
            }
            if tables && inp.rotors.len() > MAX_ROTORS {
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
            let mut early = [0; 4];
            let mut cco = [0; 4];
            let padded = match path {
                Path::Exhaustive => {
                    spatial_order(inp.velocity, &mut self.cells, &mut self.order[p]);
                    n_v.next_multiple_of(INVOCATION_SAMPLES)
                }
                Path::Early(shape) => {
                    if !key_fits(n_v, n_steps, inp.substeps) {
                        return Err(GpuError::Unsupported(format!(
                            "problem {p}: the fallback key packs the collision key (up to K = {} intervals of {} sub-steps) with the rank of {n_v} samples ({} bits) in 32 bits, which does not fit; fewer samples, a coarser grid or `fallback: \"grid\"` fit",
                            n_steps - 1,
                            inp.substeps,
                            rank_bits(n_v)
                        )));
                    }
                    let groups = n_v.div_ceil(shape.ranks_per_group() as usize);
                    early = [
                        self.groups,
                        index(groups, "workgroups")?,
                        rank_bits(n_v),
                        heading_bits(n_v, n_h, n_steps, inp.substeps),
                    ];
                    self.groups = index(self.groups as usize + groups, "workgroups")?;
                    let listed = if inp.cco_first {
                        spatial_order(inp.velocity, &mut self.cells, &mut self.order[p]);
                        n_v.next_multiple_of(shape.samples as usize)
                    } else {
                        self.order[p].clear();
                        0
                    };
                    cco = [
                        index(self.rows.cco, "CCO-first rows")?,
                        index(listed, "CCO-first rows")?,
                        0,
                        0,
                    ];
                    self.rows.cco += listed;
                    n_v
                }
            };
            let thrust_rows = if tables { self.rotor_rows } else { 0 };
            let r = &mut self.rows;
            self.problems.push(ProblemRow {
                counts: [
                    inp.n_heading,
                    index(n_obs, "obstacles")?,
                    index(n_steps, "grid points")?,
                    index(self.rotor_rows, "rotors")?,
                ],
                bases: [
                    index(r.grid, "grid rows")?,
                    index(r.obstacles, "obstacle rows")?,
                    index(r.heading, "heading rows")?,
                    index(r.rotors, "rotor rows")?,
                ],
                samples: [
                    index(r.velocity, "samples")?,
                    index(n_v, "samples")?,
                    inp.thrust.word(),
                    index(r.obstacle_start, "obstacles")?,
                ],
                consts: [inp.step, inp.gravity, inp.mass, 0.0],
                inertia: inp.inertia,
                early,
                // Every path's CCO test keeps collision keys of S sub-steps.
                cco: [cco[0], cco[1], inp.substeps.max(1), 0],
            });
            r.velocity += padded;
            r.grid += n_steps;
            r.obstacles += inp.obstacles.len();
            r.obstacle_start += n_obs;
            if tables {
                r.heading += inp.heading.len();
            }
            r.rotors += thrust_rows;
            if exhaustive && tables {
                self.chunks += (n_v * n_h.div_ceil(32)) as u64;
            }
        }
        index(self.rows.velocity, "samples")?;
        index(self.rows.cco, "CCO-first rows")?;
        if self.chunks > 0 && self.rotor_rows == 0 {
            return Err(GpuError::Unsupported(
                "a thrust test without rotor rows".into(),
            ));
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::compute::shape::ShapeKind;

    #[test]
    fn a_cco_first_problem_gets_its_ranks_in_a_padded_list_and_the_others_none() {
        // Given four early-exit problems of 21 samples, the second and fourth asking for the CCO
        // test first, on lavapipe's shape (16 samples per invocation): each of those two gets
        // a list of 32 rows (21 ranks, a permutation, then padding) after the one before, the
        // others none.
        let velocity: Vec<[f32; 4]> = (0..21)
            .map(|i| {
                let x = i as f32;
                [x.sin(), x.cos(), 0.1 * x, 1.0]
            })
            .collect();
        let grid = vec![[0.0f32; 4]; 3];
        let input = |cco_first| GpuInput {
            n_heading: 0,
            step: 0.05,
            gravity: 9.81,
            mass: 1.0,
            inertia: [[0.0; 4]; 3],
            velocity: &velocity,
            grid: &grid,
            obstacles: &[],
            obstacle_start: &[],
            pred: &[],
            heading: &[],
            heading_token: 0,
            rotors: &[],
            thrust: ThrustTest::Skip,
            cco_first,
            substeps: 256,
        };
        let shape = Shape {
            kind: ShapeKind::CpuDriver,
            workgroup: 8,
            samples: 16,
            rest_invocations: 256,
        };
        let mut packed = Packed::default();
        let inputs = [input(false), input(true), input(false), input(true)];
        packed.pack(&inputs, Path::Early(shape)).unwrap();
        assert_eq!(packed.rows.cco, 64);
        let lists: Vec<[u32; 4]> = packed.problems.iter().map(|r| r.cco).collect();
        assert_eq!(
            lists,
            [
                [0, 0, 256, 0],
                [0, 32, 256, 0],
                [32, 0, 256, 0],
                [32, 32, 256, 0]
            ]
        );
        for p in [1, 3] {
            let mut ranks = packed.order[p].clone();
            ranks.sort_unstable();
            assert_eq!(ranks, (0..21).collect::<Vec<u32>>());
        }
        assert!(packed.order[0].is_empty() && packed.order[2].is_empty());
    }

    #[test]
    fn the_spatial_order_sorts_by_morton_cell_and_keeps_input_order_within_a_cell() {
        // Given 3 000 scattered samples (and a flat set: one axis without extent), the order is
        // a permutation that sorts them by the Morton code of their cell, ties in input order,
        // as a comparison sort by (code, index) with the code built bit by bit does. Exact:
        // both compute the same f32 cell coordinates.
        let scattered: Vec<[f32; 4]> = (0..3000)
            .map(|i| {
                let x = i as f32;
                [
                    7.0 * (0.37 * x).sin(),
                    5.0 * (0.11 * x).cos(),
                    (0.73 * x).sin(),
                    1.0,
                ]
            })
            .collect();
        let flat: Vec<[f32; 4]> = scattered.iter().map(|v| [v[0], v[1], 2.0, 1.0]).collect();
        let (mut cells, mut order) = (Vec::new(), Vec::new());
        spatial_order(&scattered, &mut cells, &mut order);
        // The scattered set spreads over many cells (the test would pass vacuously on one).
        assert!(cells.iter().collect::<std::collections::HashSet<_>>().len() > 100);
        for velocity in [&scattered, &flat] {
            spatial_order(velocity, &mut cells, &mut order);
            let lo: Vec<f32> = (0..3)
                .map(|a| velocity.iter().map(|v| v[a]).fold(f32::INFINITY, f32::min))
                .collect();
            let hi: Vec<f32> = (0..3)
                .map(|a| {
                    velocity
                        .iter()
                        .map(|v| v[a])
                        .fold(f32::NEG_INFINITY, f32::max)
                })
                .collect();
            let code = |v: &[f32; 4]| {
                let mut m = 0usize;
                for a in 0..3 {
                    let scale = if hi[a] > lo[a] {
                        CELLS as f32 / (hi[a] - lo[a])
                    } else {
                        0.0
                    };
                    let c = (((v[a] - lo[a]) * scale) as usize).min(CELLS - 1);
                    for bit in 0..4 {
                        m |= ((c >> bit) & 1) << (3 * bit + a);
                    }
                }
                m
            };
            let mut expected: Vec<u32> = (0..velocity.len() as u32).collect();
            expected.sort_by_key(|&i| (code(&velocity[i as usize]), i));
            assert_eq!(order, expected);
        }
    }
}
