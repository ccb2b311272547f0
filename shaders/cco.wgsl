// CCO membership and first flagged interval per velocity sample (paper eqs 59-63 with the
// soundness bound of src/guidance/cco.rs). CPU twin: CcoTables::time_to_collision.
// An invocation tests up to 16 samples of one problem, as groups of four held in vec4
// components, against every table row it loads: INVOCATION_SAMPLES in the exhaustive `evaluate`
// kernel (sampler.wgsl), SAMPLES in the early exit's phase 1 (early.wgsl).

@group(0) @binding(4) var<storage, read> grid: array<vec4<f32>>;          // (g0, g1, 0, 0) per k
@group(0) @binding(5) var<storage, read> obstacles: array<ObstacleRow>;   // obstacle-major
@group(0) @binding(6) var<storage, read> obstacle_start: array<u32>;      // per obstacle

// Four samples, one per vec4 component.
struct Four {
    vx: vec4<f32>,
    vy: vec4<f32>,
    vz: vec4<f32>,
    speed: vec4<f32>,
    m_prev: vec4<f32>,    // margin |g0 v + d| - rho+ at the previous grid point [m]
    first: vec4<u32>,     // first flagged interval so far (n_steps: none)
};

// Samples s, s + stride, s + 2 stride, s + 3 stride.
fn load_four(s: u32, stride: u32, n_steps: u32) -> Four {
    return four(velocity[s], velocity[s + stride], velocity[s + 2u * stride], velocity[s + 3u * stride], n_steps);
}

// Four samples (v, |v|) before their test.
fn four(a: vec4<f32>, b: vec4<f32>, c: vec4<f32>, d: vec4<f32>, n_steps: u32) -> Four {
    return Four(
        vec4<f32>(a.x, b.x, c.x, d.x),
        vec4<f32>(a.y, b.y, c.y, d.y),
        vec4<f32>(a.z, b.z, c.z, d.z),
        vec4<f32>(a.w, b.w, c.w, d.w),
        vec4<f32>(0.0),
        vec4<u32>(n_steps),
    );
}

// The margin |g0 v + d| - rho+ of the four samples at one grid point [m].
fn margin(f: Four, g0: f32, row: ObstacleRow) -> vec4<f32> {
    let px = g0 * f.vx + row.offset_radius.x;
    let py = g0 * f.vy + row.offset_radius.y;
    let pz = g0 * f.vz + row.offset_radius.z;
    return sqrt(px * px + py * py + pz * pz) - row.offset_radius.w;
}

// The sound interval test of interval k (grid points k-1, k) for the four samples; each
// grid point's margin is computed once and carried to the next interval. (The CPU twin first
// rules out intervals with both margins above L_k Delta without a square root; such an
// interval cannot pass the test below, so the decision is the same.)
fn test_interval(f: Four, g: vec4<f32>, row: ObstacleRow, step: f32, k: u32) -> Four {
    var out = f;
    let m = margin(f, g.x, row);
    let reach = (row.slope.x + g.y * f.speed) * step;
    let flagged = 0.5 * (f.m_prev + m) - 0.5 * reach <= vec4<f32>(0.0);
    let kk = vec4<u32>(k);
    out.first = select(f.first, kk, flagged & (kk < f.first));
    out.m_prev = m;
    return out;
}

// The largest first flagged interval of four samples.
fn latest(a: vec4<u32>) -> u32 {
    return max(max(a.x, a.y), max(a.z, a.w));
}

// The largest first flagged interval of the first `n` groups.
fn latest_of(g: ptr<function, array<Four, 4>>, n: u32) -> u32 {
    var l = 0u;
    for (var q = 0u; q < n; q = q + 1u) {
        l = max(l, latest((*g)[q].first));
    }
    return l;
}

// The CCO test of the first `n` (1 to 4) groups of four samples of problem `pr`, every table row
// loaded once for all of them; each group's `first` ends as its first flagged intervals
// (n_steps: outside the CCO).
fn cco_groups(g: ptr<function, array<Four, 4>>, n: u32, pr: ProblemRow) {
    let n_obstacles = pr.counts.y;
    let n_steps = pr.counts.z;
    let step = pr.consts.x;
    for (var i = 0u; i < n_obstacles; i = i + 1u) {
        let start = obstacle_start[pr.samples.w + i];
        // Past the last sample's first flagged interval nothing can change.
        var limit = latest_of(g, n);
        if (start >= limit) {
            continue;
        }
        let rows = pr.bases.y + i * n_steps;
        let g_prev = grid[pr.bases.x + start - 1u];
        let row_prev = obstacles[rows + start - 1u];
        for (var q = 0u; q < n; q = q + 1u) {
            (*g)[q].m_prev = margin((*g)[q], g_prev.x, row_prev);
        }
        for (var k = start; k < limit; k = k + 1u) {
            let gk = grid[pr.bases.x + k];
            let row = obstacles[rows + k];
            for (var q = 0u; q < n; q = q + 1u) {
                (*g)[q] = test_interval((*g)[q], gk, row, step, k);
            }
            limit = latest_of(g, n);
        }
    }
}

// The CCO test of samples s0 ... s0 + 15 of problem `pr` (the exhaustive `evaluate` kernel).
fn cco(s0: u32, pr: ProblemRow) {
    let n_steps = pr.counts.z;
    var g = array<Four, 4>(
        load_four(s0, 1u, n_steps),
        load_four(s0 + 4u, 1u, n_steps),
        load_four(s0 + 8u, 1u, n_steps),
        load_four(s0 + 12u, 1u, n_steps),
    );
    cco_groups(&g, 4u, pr);
    let n = vec4<u32>(n_steps);
    let none = vec4<u32>(NONE);
    for (var q = 0u; q < 4u; q = q + 1u) {
        store_four(s0 + 4u * q, select(none, g[q].first, g[q].first < n));
    }
}

fn store_four(s: u32, first: vec4<u32>) {
    atomicStore(&results[first_interval_slot(s)], first.x);
    atomicStore(&results[first_interval_slot(s + 1u)], first.y);
    atomicStore(&results[first_interval_slot(s + 2u)], first.z);
    atomicStore(&results[first_interval_slot(s + 3u)], first.w);
}
