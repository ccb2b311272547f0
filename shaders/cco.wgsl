// CCO membership and first flagged interval per velocity sample (paper eqs 59-63 with the
// soundness bound of src/guidance/cco.rs). CPU twin: CcoTables::time_to_collision.
// Each invocation tests CCO_SAMPLES samples of one problem, as groups of four held in vec4
// components, against every table row it loads. Prepended with types.wgsl.

@group(0) @binding(0) var<uniform> params: Params;
@group(0) @binding(1) var<storage, read> problems: array<ProblemRow>;
@group(0) @binding(2) var<storage, read> sample_problem: array<u32>;     // per sample
@group(0) @binding(3) var<storage, read> velocity: array<vec4<f32>>;      // (v, |v|)
@group(0) @binding(4) var<storage, read> grid: array<vec4<f32>>;          // (g0, g1, 0, 0) per k
@group(0) @binding(5) var<storage, read> obstacles: array<ObstacleRow>;   // obstacle-major
@group(0) @binding(6) var<storage, read> obstacle_start: array<u32>;      // per obstacle
@group(0) @binding(7) var<storage, read_write> first_interval: array<u32>; // per sample, NONE: outside

// Four samples, one per vec4 component.
struct Four {
    vx: vec4<f32>,
    vy: vec4<f32>,
    vz: vec4<f32>,
    speed: vec4<f32>,
    d2_prev: vec4<f32>,   // |g0 v + d|^2 at the previous grid point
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

// |g0 v + d|^2 for the four samples.
fn dist2(f: Four, g0: f32, d: vec3<f32>) -> vec4<f32> {
    let px = g0 * f.vx + d.x;
    let py = g0 * f.vy + d.y;
    let pz = g0 * f.vz + d.z;
    return px * px + py * py + pz * pz;
}

// The sound interval test of interval k (grid points k-1, k) for the four samples.
fn test_interval(f: ptr<function, Four>, g: vec4<f32>, row: ObstacleRow, rad_prev: f32, step: f32, k: u32) {
    let d2 = dist2(*f, g.x, row.offset_radius.xyz);
    let rad = row.offset_radius.w;
    let reach = (row.slope.x + g.y * (*f).speed) * step;
    let far_prev = rad_prev + reach;
    let far = rad + reach;
    let d2_prev = (*f).d2_prev;
    let near = !((d2_prev > far_prev * far_prev) & (d2 > far * far));
    let m_prev = sqrt(d2_prev) - rad_prev;
    let m = sqrt(d2) - rad;
    let flagged = near & (0.5 * (m_prev + m) - 0.5 * reach <= vec4<f32>(0.0));
    let kk = vec4<u32>(k);
    (*f).first = select((*f).first, kk, flagged & (kk < (*f).first));
    (*f).d2_prev = d2;
}

fn latest(a: vec4<u32>, b: vec4<u32>) -> u32 {
    let m = max(a, b);
    return max(max(m.x, m.y), max(m.z, m.w));
}

@compute @workgroup_size(WORKGROUP)
fn cco(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) groups: vec3<u32>) {
    let s0 = invocation(gid, groups) * CCO_SAMPLES;
    if (s0 >= params.n_samples) {
        return;
    }
    let pr = problems[sample_problem[s0]];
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
        lo.d2_prev = dist2(lo, g_prev.x, row_prev.offset_radius.xyz);
        hi.d2_prev = dist2(hi, g_prev.x, row_prev.offset_radius.xyz);
        lo2.d2_prev = dist2(lo2, g_prev.x, row_prev.offset_radius.xyz);
        hi2.d2_prev = dist2(hi2, g_prev.x, row_prev.offset_radius.xyz);
        var rad_prev = row_prev.offset_radius.w;
        for (var k = start; k < limit; k = k + 1u) {
            let g = grid[pr.bases.x + k];
            let row = obstacles[rows + k];
            test_interval(&lo, g, row, rad_prev, step, k);
            test_interval(&hi, g, row, rad_prev, step, k);
            test_interval(&lo2, g, row, rad_prev, step, k);
            test_interval(&hi2, g, row, rad_prev, step, k);
            rad_prev = row.offset_radius.w;
            limit = max(latest(lo.first, hi.first), latest(lo2.first, hi2.first));
        }
    }
    let n = vec4<u32>(n_steps);
    let none = vec4<u32>(NONE);
    let a = select(none, lo.first, lo.first < n);
    let b = select(none, hi.first, hi.first < n);
    first_interval[s0] = a.x;
    first_interval[s0 + 1u] = a.y;
    first_interval[s0 + 2u] = a.z;
    first_interval[s0 + 3u] = a.w;
    first_interval[s0 + 4u] = b.x;
    first_interval[s0 + 5u] = b.y;
    first_interval[s0 + 6u] = b.z;
    first_interval[s0 + 7u] = b.w;
    let c = select(none, lo2.first, lo2.first < n);
    let e = select(none, hi2.first, hi2.first < n);
    first_interval[s0 + 8u] = c.x;
    first_interval[s0 + 9u] = c.y;
    first_interval[s0 + 10u] = c.z;
    first_interval[s0 + 11u] = c.w;
    first_interval[s0 + 12u] = e.x;
    first_interval[s0 + 13u] = e.y;
    first_interval[s0 + 14u] = e.z;
    first_interval[s0 + 15u] = e.w;
}
