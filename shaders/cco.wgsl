// CCO membership and first flagged interval per velocity sample (paper eqs 59-63 with the
// soundness bound of src/guidance/cco.rs). CPU twin: CcoTables::time_to_collision.
// Each invocation tests INVOCATION_SAMPLES samples of one problem, as groups of four held in vec4
// components, against every table row it loads. Part of the `evaluate` kernel (sampler.wgsl).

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

fn load_four(s: u32, n_steps: u32) -> Four {
    let a = velocity[s];
    let b = velocity[s + 1u];
    let c = velocity[s + 2u];
    let d = velocity[s + 3u];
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
fn test_interval(f: ptr<function, Four>, g: vec4<f32>, row: ObstacleRow, step: f32, k: u32) {
    let m = margin(*f, g.x, row);
    let reach = (row.slope.x + g.y * (*f).speed) * step;
    let flagged = 0.5 * ((*f).m_prev + m) - 0.5 * reach <= vec4<f32>(0.0);
    let kk = vec4<u32>(k);
    (*f).first = select((*f).first, kk, flagged & (kk < (*f).first));
    (*f).m_prev = m;
}

fn latest(a: vec4<u32>, b: vec4<u32>) -> u32 {
    let m = max(a, b);
    return max(max(m.x, m.y), max(m.z, m.w));
}

// The CCO test of samples s0 ... s0 + 15 of problem `pr`.
fn cco(s0: u32, pr: ProblemRow) {
    let n_obstacles = pr.counts.y;
    let n_steps = pr.counts.z;
    let step = pr.consts.x;
    var lo = load_four(s0, n_steps);
    var hi = load_four(s0 + 4u, n_steps);
    var lo2 = load_four(s0 + 8u, n_steps);
    var hi2 = load_four(s0 + 12u, n_steps);
    for (var i = 0u; i < n_obstacles; i = i + 1u) {
        let start = obstacle_start[pr.samples.w + i];
        // Past the last sample's first flagged interval nothing can change.
        var limit = max(latest(lo.first, hi.first), latest(lo2.first, hi2.first));
        if (start >= limit) {
            continue;
        }
        let rows = pr.bases.y + i * n_steps;
        let g_prev = grid[pr.bases.x + start - 1u];
        let row_prev = obstacles[rows + start - 1u];
        lo.m_prev = margin(lo, g_prev.x, row_prev);
        hi.m_prev = margin(hi, g_prev.x, row_prev);
        lo2.m_prev = margin(lo2, g_prev.x, row_prev);
        hi2.m_prev = margin(hi2, g_prev.x, row_prev);
        for (var k = start; k < limit; k = k + 1u) {
            let g = grid[pr.bases.x + k];
            let row = obstacles[rows + k];
            test_interval(&lo, g, row, step, k);
            test_interval(&hi, g, row, step, k);
            test_interval(&lo2, g, row, step, k);
            test_interval(&hi2, g, row, step, k);
            limit = max(latest(lo.first, hi.first), latest(lo2.first, hi2.first));
        }
    }
    let n = vec4<u32>(n_steps);
    let none = vec4<u32>(NONE);
    store_four(s0, select(none, lo.first, lo.first < n));
    store_four(s0 + 4u, select(none, hi.first, hi.first < n));
    store_four(s0 + 8u, select(none, lo2.first, lo2.first < n));
    store_four(s0 + 12u, select(none, hi2.first, hi2.first < n));
}

fn store_four(s: u32, first: vec4<u32>) {
    atomicStore(&results[first_interval_slot(s)], first.x);
    atomicStore(&results[first_interval_slot(s + 1u)], first.y);
    atomicStore(&results[first_interval_slot(s + 2u)], first.z);
    atomicStore(&results[first_interval_slot(s + 3u)], first.w);
}
