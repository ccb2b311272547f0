// CCO membership and the collision key per velocity sample (paper eqs 59-63 with the
// soundness bound of src/guidance/cco.rs): k S + j, k the first flagged interval, j the
// sub-step of t_col inside it (substep), S = ProblemRow.cco.z (1: the grid value). CPU twin:
// CcoTables::collision_key.
// An invocation tests up to 16 samples of one problem, as groups of four held in vec4
// components, against every table row it loads: INVOCATION_SAMPLES in the exhaustive `evaluate`
// kernel (sampler.wgsl), SAMPLES in the early exit's phase 1 (early.wgsl).

@group(0) @binding(4) var<storage, read> grid: array<vec4<f32>>;          // (g0, g1, 0, 0) per k
@group(0) @binding(5) var<storage, read> obstacles: array<ObstacleRow>;   // obstacle-major
@group(0) @binding(6) var<storage, read> obstacle_start: array<u32>;      // per obstacle

// Larger than any margin [m].
const BIG: f32 = 3.0e38;
// What the membership test's jumps (cco_groups) leave in hand for f32 rounding [m]: the
// margins, C and E are each within about 1e-5 m of their f64 values at the 100 m scale of a
// horizon (f32 keeps 24 bits), so 1e-3 m is a hundredfold reserve, and a jump costs at most
// 1e-3 m of the distance it could skip.
const CCO_SKIP_SLACK: f32 = 1e-3;

// Four samples, one per vec4 component.
struct Four {
    vx: vec4<f32>,
    vy: vec4<f32>,
    vz: vec4<f32>,
    speed: vec4<f32>,
    m_prev: vec4<f32>,    // margin |g0 v + d| - rho+ at the previous grid point [m]
    first: vec4<u32>,     // smallest collision key so far (no_key: none)
};

// The collision key of "outside the CCO" for problem pr: n_steps S, above every key.
fn no_key(pr: ProblemRow) -> u32 {
    return pr.counts.z * pr.cco.z;
}

// The intervals (k < limit) that can still lower a collision key `key` of a problem with S =
// `subs`: those before its interval, and its interval too unless its sub-step is 0.
fn key_limit(key: u32, subs: u32) -> u32 {
    return key / subs + select(0u, 1u, key % subs != 0u);
}

// The sub-step j in [0, S - 1] at which the sound bound may first reach the obstacle in a
// flagged interval (margin m_prev at its start, reach L_k Delta): floor(S m_prev / reach),
// capped, 0 when m_prev <= 0 or S = 1. CPU twin: guidance::cco::substep (f64).
fn substep(m_prev: vec4<f32>, reach: vec4<f32>, subs: u32) -> vec4<u32> {
    let s = f32(subs);
    let top = vec4<u32>(subs - 1u);
    // The division only where 0 < m_prev < reach (so reach > 0 there).
    let safe = select(vec4<f32>(1.0), reach, m_prev < reach);
    let j = min(vec4<u32>(max(s * m_prev / safe, vec4<f32>(0.0))), top);
    let capped = select(j, top, m_prev >= reach);
    return select(capped, vec4<u32>(0u), m_prev <= vec4<f32>(0.0) | vec4<bool>(subs <= 1u));
}

// Samples s, s + stride, s + 2 stride, s + 3 stride.
fn load_four(s: u32, stride: u32, none: u32) -> Four {
    return four(velocity[s], velocity[s + stride], velocity[s + 2u * stride], velocity[s + 3u * stride], none);
}

// Four samples (v, |v|) before their test (`none`: the problem's no_key).
fn four(a: vec4<f32>, b: vec4<f32>, c: vec4<f32>, d: vec4<f32>, none: u32) -> Four {
    return Four(
        vec4<f32>(a.x, b.x, c.x, d.x),
        vec4<f32>(a.y, b.y, c.y, d.y),
        vec4<f32>(a.z, b.z, c.z, d.z),
        vec4<f32>(a.w, b.w, c.w, d.w),
        vec4<f32>(0.0),
        vec4<u32>(none),
    );
}

// The margin |g0 v + d| - rho+ of the four samples at one grid point [m].
fn margin(f: Four, g0: f32, row: ObstacleRow) -> vec4<f32> {
    let px = g0 * f.vx + row.offset_radius.x;
    let py = g0 * f.vy + row.offset_radius.y;
    let pz = g0 * f.vz + row.offset_radius.z;
    return sqrt(px * px + py * py + pz * pz) - row.offset_radius.w;
}

// The sound interval test of interval k (grid points k-1, k) for the four samples, keeping
// the smaller collision key; each grid point's margin is computed once and carried to the
// next interval. (The CPU twin first rules out intervals with both margins above L_k Delta
// without a square root; such an interval cannot pass the test below, so the decision is the
// same.)
fn test_interval(f: Four, g: vec4<f32>, row: ObstacleRow, step: f32, k: u32, subs: u32) -> Four {
    var out = f;
    let m = margin(f, g.x, row);
    let reach = (row.slope.x + g.y * f.speed) * step;
    let flagged = 0.5 * (f.m_prev + m) - 0.5 * reach <= vec4<f32>(0.0);
    let key = vec4<u32>(k * subs) + substep(f.m_prev, reach, subs);
    out.first = select(f.first, min(f.first, key), flagged);
    out.m_prev = m;
    return out;
}

// The largest collision key of four samples.
fn latest(a: vec4<u32>) -> u32 {
    return max(max(a.x, a.y), max(a.z, a.w));
}

// Up to sixteen samples as four groups of four. Members, not an indexed array looped over: with
// the array the early exit took 53.0 against 42.5 ms at 16 384 x 64 with 16 obstacles on
// lavapipe, 28.0 against 27.7 ms with 5 (`cargo bench --bench sampler -- 'sampler/gpu/16384'`,
// 2026-12-17, one run each).
struct Groups {
    a: Four,
    b: Four,
    c: Four,
    d: Four,
};

// The largest collision key of the first `n` groups.
fn latest_of(g: ptr<function, Groups>, n: u32) -> u32 {
    var l = latest((*g).a.first);
    if (n > 1u) {
        l = max(l, latest((*g).b.first));
    }
    if (n > 2u) {
        l = max(l, latest((*g).c.first));
    }
    if (n > 3u) {
        l = max(l, latest((*g).d.first));
    }
    return l;
}

// The smallest margin at the current grid point of the first `n` groups' samples whose
// collision key so far interval k can still lower (key > k S; the others cannot change), +inf
// if none.
fn nearest_open(g: ptr<function, Groups>, n: u32, k: u32, subs: u32) -> f32 {
    let far = vec4<f32>(BIG);
    let kk = vec4<u32>(k * subs);
    var m = select(far, (*g).a.m_prev, (*g).a.first > kk);
    if (n > 1u) {
        m = min(m, select(far, (*g).b.m_prev, (*g).b.first > kk));
    }
    if (n > 2u) {
        m = min(m, select(far, (*g).c.m_prev, (*g).c.first > kk));
    }
    if (n > 3u) {
        m = min(m, select(far, (*g).d.m_prev, (*g).d.first > kk));
    }
    return min(min(m.x, m.y), min(m.z, m.w));
}

// The margins of the first `n` groups at the grid point of grid row `gk` and obstacle row `row`.
fn margins_at(g: ptr<function, Groups>, n: u32, gk: vec4<f32>, row: ObstacleRow) {
    (*g).a.m_prev = margin((*g).a, gk.x, row);
    if (n > 1u) {
        (*g).b.m_prev = margin((*g).b, gk.x, row);
    }
    if (n > 2u) {
        (*g).c.m_prev = margin((*g).c, gk.x, row);
    }
    if (n > 3u) {
        (*g).d.m_prev = margin((*g).d, gk.x, row);
    }
}

// The CCO test of the first `n` (1 to 4) groups of four samples of problem `pr`, every table row
// loaded once for all of them; each group's `first` ends as its collision keys (no_key:
// outside the CCO). `n` is a constant where it is called, so its branches fold. An obstacle's
// scan ends where it can no longer lower any key (key_limit of the largest).
//
// Per obstacle, before each interval k the test jumps past the intervals that no open sample
// can flag: with m the smallest margin at grid point k - 1 and C, E the obstacle's skip bound
// (ObstacleRow.slope.yz; guidance::cco::CcoTables::skip_bound), every interval j >= k with
// E_j < m + C_{k-1} is unflagged for every sample of the groups, and E is nondecreasing. The
// slack CCO_SKIP_SLACK keeps the jump short of any interval whose f32 test could still flag.
fn cco_groups(g: ptr<function, Groups>, n: u32, pr: ProblemRow) {
    let n_obstacles = pr.counts.y;
    let n_steps = pr.counts.z;
    let step = pr.consts.x;
    let subs = pr.cco.z;
    for (var i = 0u; i < n_obstacles; i = i + 1u) {
        let start = obstacle_start[pr.samples.w + i];
        // Past the intervals that can lower the largest key nothing can change.
        var limit = key_limit(latest_of(g, n), subs);
        if (start >= limit) {
            continue;
        }
        let rows = pr.bases.y + i * n_steps;
        let row_prev = obstacles[rows + start - 1u];
        margins_at(g, n, grid[pr.bases.x + start - 1u], row_prev);
        var c_prev = row_prev.slope.y;
        var k = start;
        while (k < limit) {
            // The first interval from k on that an open sample may flag. (The scan reads E_j
            // alone and the row is loaded again below: on lavapipe a loaded row costs a
            // gather per member.)
            let bound = nearest_open(g, n, k, subs) + c_prev - CCO_SKIP_SLACK;
            var j = k;
            while (j < limit && obstacles[rows + j].slope.z < bound) {
                j = j + 1u;
            }
            if (j >= limit) {
                break;
            }
            if (j > k) {
                margins_at(g, n, grid[pr.bases.x + j - 1u], obstacles[rows + j - 1u]);
            }
            k = j;
            let gk = grid[pr.bases.x + k];
            let row = obstacles[rows + k];
            (*g).a = test_interval((*g).a, gk, row, step, k, subs);
            if (n > 1u) {
                (*g).b = test_interval((*g).b, gk, row, step, k, subs);
            }
            if (n > 2u) {
                (*g).c = test_interval((*g).c, gk, row, step, k, subs);
            }
            if (n > 3u) {
                (*g).d = test_interval((*g).d, gk, row, step, k, subs);
            }
            c_prev = row.slope.y;
            limit = key_limit(latest_of(g, n), subs);
            k = k + 1u;
        }
    }
}

// The CCO test of samples s0 ... s0 + 15 of problem `pr` (the exhaustive `evaluate` kernel).
fn cco(s0: u32, pr: ProblemRow) {
    let outside = no_key(pr);
    var g = Groups(
        load_four(s0, 1u, outside),
        load_four(s0 + 4u, 1u, outside),
        load_four(s0 + 8u, 1u, outside),
        load_four(s0 + 12u, 1u, outside),
    );
    cco_groups(&g, 4u, pr);
    let n = vec4<u32>(outside);
    let none = vec4<u32>(NONE);
    store_four(s0, select(none, g.a.first, g.a.first < n));
    store_four(s0 + 4u, select(none, g.b.first, g.b.first < n));
    store_four(s0 + 8u, select(none, g.c.first, g.c.first < n));
    store_four(s0 + 12u, select(none, g.d.first, g.d.first < n));
}

fn store_four(s: u32, first: vec4<u32>) {
    atomicStore(&results[first_interval_slot(s)], first.x);
    atomicStore(&results[first_interval_slot(s + 1u)], first.y);
    atomicStore(&results[first_interval_slot(s + 2u)], first.z);
    atomicStore(&results[first_interval_slot(s + 3u)], first.w);
}
