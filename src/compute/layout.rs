//! Data layouts shared with the WGSL kernels — **keep in sync with `shaders/types.wgsl`**.
//!
//! Every struct is `#[repr(C)]`, `Pod`, made of `f32`/`u32` and `[f32; 4]` (no bare `vec3` in
//! storage: it would hide padding), so its size and field offsets equal the WGSL struct's; the
//! sizes are pinned below and checked against naga's layout of the shaders in
//! `tests/it/shaders.rs`. The per-tick tables are computed on the CPU in f64 (the guidance's own
//! tables) and converted to f32 here.

use bytemuck::{Pod, Zeroable};

/// "No value" in u32 outputs (no flagged interval, no feasible heading).
pub const NONE: u32 = u32::MAX;

/// Per-dispatch constants (`Params` in WGSL, a uniform).
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Pod, Zeroable)]
pub struct GpuParams {
    /// Velocity samples of every problem of the batch (each problem padded to
    /// [`INVOCATION_SAMPLES`]).
    pub n_samples: u32,
    /// Problems in the batch.
    pub n_problems: u32,
    /// Entries the survivor list of the thrust kernels holds (one per velocity sample and chunk
    /// of 32 headings).
    pub capacity: u32,
    /// Workgroups of the early exit's phase 1 (`shaders/early.wgsl`).
    pub groups: u32,
    /// Velocity steps the early exit caches per invocation (at most [`CACHE_STEPS`]).
    pub cache_steps: u32,
    /// Rows of the batch's CCO-first lists (`ProblemRow::cco`; the `cco_first` kernel's
    /// invocations take `SAMPLES` rows each).
    pub cco_rows: u32,
    /// Unused (padding to 32 bytes).
    pub unused_1: u32,
    /// Unused.
    pub unused_2: u32,
}

/// One problem of a batch (`ProblemRow` in WGSL): its sizes, where its rows start in the
/// batch's shared arrays, and its vehicle constants.
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq, Pod, Zeroable)]
pub struct ProblemRow {
    /// (n_heading, n_obstacles, n_steps = K + 1, rotor rows: the batch's most rotors).
    pub counts: [u32; 4],
    /// First (grid and prediction row, obstacle row, heading row, rotor row).
    pub bases: [u32; 4],
    /// (first sample, samples, thrust test ([`THRUST_NONE`], [`THRUST_TEST`],
    /// [`THRUST_IMPOSSIBLE`]), first obstacle).
    pub samples: [u32; 4],
    /// (grid step Δ \[s\], gravity g [m/s²], mass m \[kg\], unused).
    pub consts: [f32; 4],
    /// Inertia J_b rows (w unused) [kg·m²].
    pub inertia: [[f32; 4]; 3],
    /// The early exit's (first phase-1 workgroup, phase-1 workgroups, rank bits of the fallback
    /// key, heading bits packed below BEST1's rank and BEST2's key or [`HEADING_UNPACKED`]).
    pub early: [u32; 4],
    /// The CCO test's words: the early exit's CCO-first list (its first row, its rows — 0 when
    /// phase 1 runs the problem's CCO test), then the sub-steps S of the collision key k·S + j
    /// on every path (1: the grid value; `guidance::cco`), unused. The list's rows are the
    /// problem's ranks in a spatial order, padded with [`NONE`] to a multiple of the shape's
    /// samples per invocation.
    pub cco: [u32; 4],
}

/// `ProblemRow.early[3]` when a problem's heading rank does not fit below the rank in BEST1 and
/// the fallback key in BEST2 (`HEADING_UNPACKED` in WGSL): the `finish` kernel then writes
/// HEAD1 and HEAD2 (`compute::batch::heading_bits` says when it fits).
pub const HEADING_UNPACKED: u32 = u32::MAX;

/// `ProblemRow.samples[2]`: no thrust test (every pair is feasible).
pub const THRUST_NONE: u32 = 0;
/// `ProblemRow.samples[2]`: the thrust test.
pub const THRUST_TEST: u32 = 1;
/// `ProblemRow.samples[2]`: the thrust test with tightened bounds no pair can meet.
pub const THRUST_IMPOSSIBLE: u32 = 2;

/// Words per problem of the early exit's state (`STATE_WORDS` in WGSL): uploaded with their
/// initial values, updated by the kernels, read back as the answer ([`EarlyState`]).
pub const STATE_WORDS: usize = 8;

/// One problem's early-exit state (`ST_*` in `shaders/early.wgsl`), as uploaded and read back.
#[repr(C)]
#[derive(Clone, Copy, Debug, PartialEq, Eq, Pod, Zeroable)]
pub struct EarlyState {
    /// The smallest rank outside the CCO with a feasible heading ([`NONE`]: none).
    pub best1: u32,
    /// The largest fallback key `collision key << rank_bits | (rank mask − rank)` (0: none).
    pub best2: u32,
    /// Pairs whose thrust test began (low, high word).
    pub pairs: [u32; 2],
    /// Pair-steps evaluated (low, high word).
    pub steps: [u32; 2],
    /// First feasible heading rank of `best1`'s sample.
    pub head1: u32,
    /// First feasible heading rank of `best2`'s sample.
    pub head2: u32,
}

impl EarlyState {
    /// The state before the kernels run.
    pub const INITIAL: Self = Self {
        best1: NONE,
        best2: 0,
        pairs: [0; 2],
        steps: [0; 2],
        head1: NONE,
        head2: NONE,
    };
}

/// Words at the head of the phase-2 plan buffer before its list (`PLAN_LIST` in WGSL): the x of
/// the fallback's indirect dispatch, two unused, the workgroups, the problems listed.
pub const PLAN_LIST: usize = 5;

/// Words per listed problem in the phase-2 plan (`PLAN_ENTRY` in WGSL): the problem, its first
/// workgroup, its samples inside the CCO.
pub const PLAN_ENTRY: usize = 3;

/// The most velocity steps an invocation of the early exit caches (`CACHE_STEPS` in WGSL).
pub const CACHE_STEPS: usize = 128;

/// The budget of the early exit's velocity-step cache \[bytes\]: past it an invocation caches
/// fewer steps (and recomputes the later ones in each window that reaches them).
pub const CACHE_BUDGET: u64 = 64 << 20;

/// Velocity samples per invocation of the `evaluate` kernel (`INVOCATION_SAMPLES` in WGSL, four
/// groups of four); each problem's samples are padded to a multiple of it.
pub const INVOCATION_SAMPLES: usize = 16;

/// Words before the per-sample results in the results buffer (`RESULTS_HEAD` in WGSL).
pub const RESULTS_HEAD: u64 = 4;

/// The most rotors the thrust kernels take (`MAX_ROTORS` in WGSL).
pub const MAX_ROTORS: usize = 8;

/// One obstacle at one grid point (`ObstacleRow`): `offset_radius` = (d = r̂_free − r_i − δ v_i,
/// ρ⁺) \[m\], `slope` = (L_k without the g1‖v‖ term [m/s], the skip bound's C_k and E_k \[m\]:
/// `guidance::cco::CcoTables::skip_bound`).
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq, Pod, Zeroable)]
pub struct ObstacleRow {
    /// (d.x, d.y, d.z, ρ⁺) \[m\].
    pub offset_radius: [f32; 4],
    /// (L_k [m/s], C_k \[m\], E_k \[m\], 0).
    pub slope: [f32; 4],
}

/// The prediction at one grid point (`PredRow`): xyz the free response, w the gain, of the
/// acceleration [m/s²], jerk [m/s³] and snap [m/s⁴].
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq, Pod, Zeroable)]
pub struct PredRow {
    /// Acceleration (free, gain).
    pub accel: [f32; 4],
    /// Jerk (free, gain).
    pub jerk: [f32; 4],
    /// Snap (free, gain).
    pub snap: [f32; 4],
}

/// One rotor (`RotorRow`): its row of Γ⁻¹ and its tightened bounds (lo, hi, 0, 0) \[N\].
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq, Pod, Zeroable)]
pub struct RotorRow {
    /// Row of Γ⁻¹ (or Γ⁺): (f, τx, τy, τz) coefficients.
    pub alloc: [f32; 4],
    /// (f_i⁻ + m_i, f_i⁺ − m_i, 0, 0) \[N\].
    pub bounds: [f32; 4],
}

const _: () = assert!(size_of::<GpuParams>() == 32);
const _: () = assert!(size_of::<ProblemRow>() == 144);
const _: () = assert!(size_of::<EarlyState>() == 4 * STATE_WORDS);
const _: () = assert!(size_of::<ObstacleRow>() == 32);
const _: () = assert!(size_of::<PredRow>() == 48);
const _: () = assert!(size_of::<RotorRow>() == 32);

/// The WGSL struct names and the Rust sizes they must have (for the naga layout test).
pub const LAYOUTS: [(&str, usize); 5] = [
    ("Params", size_of::<GpuParams>()),
    ("ProblemRow", size_of::<ProblemRow>()),
    ("ObstacleRow", size_of::<ObstacleRow>()),
    ("PredRow", size_of::<PredRow>()),
    ("RotorRow", size_of::<RotorRow>()),
];
