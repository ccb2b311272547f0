// Shared types and bindings of the sampler kernels: keep in sync with src/compute/layout.rs.
// f32 only (lavapipe advertises f64, but its f64 sin and exp return wrong values).
//
// One dispatch evaluates a batch of independent problems: every velocity sample names its
// problem (sample_problem), and each problem's tables sit at its own offsets in shared arrays.

struct Params {
    n_samples: u32,      // velocity samples of every problem (each padded to INVOCATION_SAMPLES)
    n_problems: u32,
    capacity: u32,       // entries the survivor list holds
    groups: u32,         // workgroups of the early exit's phase 1 (early.wgsl)
    cache_steps: u32,    // velocity steps cached per invocation of the early exit
    cco_rows: u32,       // rows of the batch's CCO-first lists (early.wgsl, cco_first)
    unused_1: u32,
    unused_2: u32,
};

// One problem of the batch.
struct ProblemRow {
    counts: vec4<u32>,   // n_heading, n_obstacles, n_steps (grid points K + 1), rotor rows
    bases: vec4<u32>,    // first grid/prediction row, first obstacle row, first heading row, first rotor
    samples: vec4<u32>,  // first sample, samples, thrust test (THRUST_*), first obstacle
    consts: vec4<f32>,   // grid step [s], gravity [m/s^2], mass [kg], unused
    inertia: array<vec4<f32>, 3>,  // rows of J_b (w unused) [kg m^2]
    early: vec4<u32>,    // early exit: first phase-1 workgroup, its workgroups, rank bits,
                         // heading bits packed into BEST1/BEST2 (or HEADING_UNPACKED, early.wgsl)
    cco: vec4<u32>,      // early exit: first row of its CCO-first list, its rows (0: phase 1
                         // runs the CCO test); t_col's sub-steps S per interval (1: the grid
                         // value, cco.wgsl), unused
};

// ProblemRow.samples.z: no thrust test (every pair feasible), the thrust test, or the thrust
// test with tightened bounds no pair can meet (the exhaustive kernels run it; the early exit
// knows the answer).
const THRUST_NONE: u32 = 0u;
const THRUST_TEST: u32 = 1u;
const THRUST_IMPOSSIBLE: u32 = 2u;

// One obstacle at one grid point: (d, rho+) with p = g0 v + d, and slope.x = L_k - g1 |v|.
// slope.yz: the CCO test's skip bound C_k, E_k [m] (guidance::cco::CcoTables::skip_bound).
struct ObstacleRow {
    offset_radius: vec4<f32>,
    slope: vec4<f32>,
};

// The prediction at one grid point: xyz free response, w gain to the target velocity.
struct PredRow {
    accel: vec4<f32>,
    jerk: vec4<f32>,
    snap: vec4<f32>,
};

// One rotor: its row of the inverse allocation and its tightened bounds (lo, hi).
struct RotorRow {
    alloc: vec4<f32>,
    bounds: vec4<f32>,
};

const NONE: u32 = 0xffffffffu;
// Velocity samples per invocation of the `evaluate` kernel, as four groups of four in vec4
// components: they share every table row the invocation loads (a row load costs more than the
// arithmetic on a CPU driver such as lavapipe). Each problem's samples are padded to a
// multiple of it, so that no invocation mixes problems.
const INVOCATION_SAMPLES: u32 = 16u;
// The most rotors the thrust kernels take (their rows live in registers; see ROTORS).
const MAX_ROTORS: u32 = 8u;
// sin(85 degrees): the largest pitch command the controller accepts (control::command::MAX_PITCH).
const SIN_MAX_PITCH: f32 = 0.9961947;

// Invocations per workgroup, set when the pipeline is created (src/compute/shape.rs says why
// each value): 64 on GPUs; on a CPU driver (lavapipe) one SIMD group, so that small problems
// still spread over every core.
override WORKGROUP: u32 = 64u;

// The invocation index of a 1-D job spread over a 2-D grid of workgroups.
fn invocation(gid: vec3<u32>, groups: vec3<u32>) -> u32 {
    return gid.y * groups.x * WORKGROUP + gid.x;
}

// Bindings every kernel shares.
@group(0) @binding(0) var<uniform> params: Params;
@group(0) @binding(1) var<storage, read> problems: array<ProblemRow>;
// Per sample: its problem (the exhaustive kernels); the early exit: the CCO-first lists
// (ProblemRow.cco), ranks in a spatial order (NONE: padding).
@group(0) @binding(2) var<storage, read> sample_problem: array<u32>;
@group(0) @binding(3) var<storage, read> velocity: array<vec4<f32>>;      // (v, |v|)
// Every result, read back in one copy: [0] survivor entries, [RESULTS_HEAD + s] the collision
// key k S + j of sample s (cco.wgsl; NONE: outside), [RESULTS_HEAD + n + s] NONE minus the first
// feasible heading rank (0: none; a maximum, so that the buffer starts cleared to zero),
// [RESULTS_HEAD + 2n + p] the feasible pairs of problem p, then two words per problem: the
// pair-steps of its survivors past grid step 0 (low, high; step 0 is every pair's).
@group(0) @binding(11) var<storage, read_write> results: array<atomic<u32>>;

const RESULTS_HEAD: u32 = 4u;

fn first_interval_slot(s: u32) -> u32 {
    return RESULTS_HEAD + s;
}

fn first_heading_slot(s: u32) -> u32 {
    return RESULTS_HEAD + params.n_samples + s;
}

fn feasible_slot(p: u32) -> u32 {
    return RESULTS_HEAD + 2u * params.n_samples + p;
}

// The pair-steps of problem p (low word, high word).
fn steps_slot(p: u32) -> u32 {
    return RESULTS_HEAD + 2u * params.n_samples + params.n_problems + 2u * p;
}

// Whether adding x to a low word that held `old` carries into the high word.
fn carries(old: u32, x: u32) -> bool {
    return old > 0xffffffffu - x;
}
