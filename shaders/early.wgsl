// The early exit on the device (SPEC §5, "Work counters, early exit on the GPU"): Algorithm 1
// as guidance::solver::Guidance::scan runs it, deciding as guidance::solver::select decides,
// without evaluating every pair. CPU twin: Guidance::scan (first_feasible_heading per sample).
//
// Each problem's velocity samples arrive in the CPU's exact f64 (cost, index) order, so that a
// sample's rank is its position (no f32 comparison of costs anywhere). Four kernels, one
// submission, nothing read back in between:
//
// - phase1: the CCO test, and the thrust test of the samples outside the CCO in rank order,
//   stopping at the first feasible heading; a success lowers the problem's BEST1 word with
//   atomicMin, and invocations and workgroups whose ranks lie past it return at once.
// - plan_fallback: lists the problems phase 1 left unanswered and writes phase 2's workgroup
//   counts for its indirect dispatch (0: nothing to do).
// - phase2: the fallback (77) of those problems: the samples inside the CCO, whose key
//   (first flagged interval k, then rank) can still beat BEST2, run the thrust test; a success
//   raises BEST2 with atomicMax.
// - finish: each problem's chosen heading next to its BEST words, for the readback.
//
// The thrust test of one sample: headings in chunks of 32 in heading-cost order; grid step 0
// of a chunk's headings four at a time (most pairs fail there, where the snap and psi'' jump),
// then the chunk's survivors in rank order, four at a time, each window walking steps 1 ... K
// until its pairs fail or one passes every step: the sample's first feasible heading (each pair
// stops at its first violated step; the scan stops at the first window with a feasible pair).
// The heading-independent velocity step is computed once per sample and grid step and kept in
// a per-invocation cache (Params.cache_steps of them, at most CACHE_STEPS; steps past it are
// recomputed by each window that reaches them). Every test is feasible_four (thrust.wgsl), the
// exhaustive kernels' own arithmetic.

// Samples per invocation (1 to 16), set per adapter type when the pipeline is created
// (src/compute/shape.rs says why). An invocation of workgroup g of a problem takes the ranks
// g WORKGROUP SAMPLES + lane + i WORKGROUP, i = 0 ... SAMPLES - 1: a workgroup's ranks are
// consecutive, and its lanes go through them in rank order.
override SAMPLES: u32 = 1u;
// Groups of four samples the CCO test of an invocation holds.
override FOURS: u32 = (SAMPLES + 3u) / 4u;

// Per-problem words (STATE_WORDS of them, uploaded with their initial values, read back).
const STATE_WORDS: u32 = 8u;
const ST_BEST1: u32 = 0u;   // smallest rank outside the CCO with a feasible heading (NONE: none)
const ST_BEST2: u32 = 1u;   // largest fallback key (k << rank bits | rank mask - rank; 0: none)
const ST_PAIRS: u32 = 2u;   // pairs whose thrust test began (low word, high word)
const ST_STEPS: u32 = 4u;   // pair-steps evaluated (low word, high word)
const ST_HEAD1: u32 = 6u;   // first feasible heading rank of BEST1's sample (written by finish)
const ST_HEAD2: u32 = 7u;   // first feasible heading rank of BEST2's sample (written by finish)

// The plan buffer: [0..3) unused, [PLAN_TOTAL] phase 2's workgroups, [PLAN_LISTED] problems
// listed, then (problem, first workgroup) per listed problem. Phase 2's dispatch (x, y, z) goes
// to its own buffer (`fallback_dispatch`): a buffer an indirect dispatch reads may not be bound
// for writing in that dispatch.
const PLAN_TOTAL: u32 = 3u;
const PLAN_LISTED: u32 = 4u;
const PLAN_LIST: u32 = 5u;

// The most velocity steps an invocation keeps (the paper's grid has 101 points); the host
// gives fewer (Params.cache_steps) when the cache would outgrow its budget.
const CACHE_STEPS: u32 = 128u;

@group(0) @binding(12) var<storage, read_write> state: array<atomic<u32>>;
// Per batch sample: (first flagged interval k, NONE outside; first feasible heading rank).
@group(0) @binding(13) var<storage, read_write> scratch: array<vec2<u32>>;
@group(0) @binding(14) var<storage, read_write> fallback_plan: array<u32>;
@group(0) @binding(15) var<storage, read_write> fallback_dispatch: array<u32, 3>;
// The velocity steps of each invocation's current sample, Params.cache_steps per invocation
// (global memory: a private array indexed by the step would be lowered to a select ladder).
@group(0) @binding(16) var<storage, read_write> vcache: array<array<vec4<f32>, 2>>;

// The mask of a rank field of `bits` bits.
fn rank_mask(bits: u32) -> u32 {
    return select(0xffffffffu, (1u << bits) - 1u, bits < 32u);
}

// The fallback key of a sample inside the CCO: a larger first flagged interval first (t_col of
// (77)), then the lower rank (the lower cost, ties by index), as guidance::solver::select.
fn fallback_key(k: u32, rank: u32, bits: u32) -> u32 {
    let m = rank_mask(bits);
    return (k << bits) | (m - rank);
}

// Adds x to the 64-bit counter at state[slot], state[slot + 1].
fn add_wide(slot: u32, x: u32) {
    if (x != 0u && carries(atomicAdd(&state[slot], x), x)) {
        atomicAdd(&state[slot + 1u], 1u);
    }
}

// The bit mask of the true components of `b`.
fn bits4(b: vec4<bool>) -> u32 {
    let m = select(vec4<u32>(0u), vec4<u32>(1u, 2u, 4u, 8u), b);
    return m.x | m.y | m.z | m.w;
}

// The lowest `n` set bits of `m`.
fn low_bits(m: u32, n: u32) -> u32 {
    var out = 0u;
    var left = m;
    for (var c = 0u; c < n && left != 0u; c = c + 1u) {
        out = out | (left & (~left + 1u));
        left = left & (left - 1u);
    }
    return out;
}

// Whether sample `i` of the lane is a candidate of `phase`: phase 1, outside the CCO; phase 2,
// inside with a key that can still beat BEST2.
fn candidate(phase: u32, p: u32, pr: ProblemRow, s: u32, rank: u32) -> bool {
    let k = scratch[s].x;
    if (phase == 1u) {
        return k == NONE;
    }
    return k != NONE
        && fallback_key(k, rank, pr.early.z) > atomicLoad(&state[p * STATE_WORDS + ST_BEST2]);
}

// Whether a sample of rank `rank` can still change the answer (checked at each chunk).
fn still_open(phase: u32, p: u32, pr: ProblemRow, s: u32, rank: u32) -> bool {
    if (phase == 1u) {
        return rank < atomicLoad(&state[p * STATE_WORDS + ST_BEST1]);
    }
    return candidate(2u, p, pr, s, rank);
}

// Records that sample s (rank `rank`) has first feasible heading rank `h`.
fn succeed(phase: u32, p: u32, pr: ProblemRow, s: u32, rank: u32, h: u32) {
    scratch[s].y = h;
    if (phase == 1u) {
        atomicMin(&state[p * STATE_WORDS + ST_BEST1], rank);
    } else {
        atomicMax(&state[p * STATE_WORDS + ST_BEST2], fallback_key(scratch[s].x, rank, pr.early.z));
    }
}

// The next candidate of the lane from sample `first` on (n: none). Phase 1 stops at the first
// success, so a lane past BEST1 has none.
fn next_candidate(phase: u32, p: u32, pr: ProblemRow, r0: u32, first: u32, n: u32) -> u32 {
    for (var i = first; i < n; i = i + 1u) {
        let rank = r0 + i * WORKGROUP;
        if (phase == 1u && rank >= atomicLoad(&state[p * STATE_WORDS + ST_BEST1])) {
            return n;
        }
        if (candidate(phase, p, pr, pr.samples.x + rank, rank)) {
            return i;
        }
    }
    return n;
}

// The thrust tests of the lane's `n` samples (ranks r0 + i WORKGROUP), in rank order, as one
// loop over (sample, chunk, window, step), so that the lanes of a SIMD group stay busy although
// their samples take different numbers of steps. Each helper has one call site (the kernel is
// inlined whole: a CPU driver's compile time grows with its size).
fn scan_lane(phase: u32, p: u32, pr: ProblemRow, r0: u32, n: u32, slot: u32) {
    let n_heading = pr.counts.x;
    let n_steps = pr.counts.z;
    // Tightened bounds no pair meets, or no heading: nothing is feasible, and no work is done
    // (as on the CPU).
    if (pr.samples.z == THRUST_IMPOSSIBLE || n_heading == 0u) {
        return;
    }
    let thrust = pr.samples.z == THRUST_TEST;
    if (thrust) {
        load_vehicle(pr);
    }
    var pairs = 0u;
    var steps = 0u;
    var i = 0u;       // the lane's current sample
    var next = 0u;    // where the search for the next candidate starts
    var rank = 0u;
    var s = 0u;
    var v = vec3<f32>(0.0);
    var chunk = 0u;   // first heading rank of the chunk of 32
    var j = 0u;       // next quad of the chunk's step-0 pass; 8: its survivors
    var mask = 0u;    // step-0 survivors of the chunk not scanned yet (bits from `chunk`)
    var win = 0u;     // the survivors being walked through the grid
    var k = 0u;       // the window's next grid step
    var reach = 0u;   // velocity steps computed for this sample
    var fresh = true; // a new candidate is due
    let cache = min(params.cache_steps, CACHE_STEPS);
    let cache_base = slot * cache;
    loop {
        if (fresh) {
            i = next_candidate(phase, p, pr, r0, next, n);
            if (i >= n) {
                break;
            }
            rank = r0 + i * WORKGROUP;
            s = pr.samples.x + rank;
            v = velocity[s].xyz;
            chunk = 0u;
            j = 0u;
            mask = 0u;
            win = 0u;
            reach = 0u;
            fresh = false;
            next = i + 1u;
            if (!thrust) {
                // No thrust test: every pair is feasible, the first heading first.
                succeed(phase, p, pr, s, rank, 0u);
                if (phase == 1u) {
                    break;
                }
                fresh = true;
                continue;
            }
        }
        if (j == 0u && !still_open(phase, p, pr, s, rank)) {
            // Another lane made this sample irrelevant: on to the next candidate.
            fresh = true;
            continue;
        }
        // Four pairs at one grid step: step 0 of the next four headings, or the window.
        var kk = 0u;
        var h = vec4<u32>(chunk + 4u * j) + vec4<u32>(0u, 1u, 2u, 3u);
        var act = h < vec4<u32>(n_heading);
        if (j >= 8u) {
            kk = k;
            var left = win;
            h = vec4<u32>(firstTrailingBit(left));
            left = left & (left - 1u);
            act = vec4<bool>(true, false, false, false);
            for (var c = 1u; c < 4u; c = c + 1u) {
                if (left != 0u) {
                    h[c] = firstTrailingBit(left);
                    act[c] = true;
                    left = left & (left - 1u);
                }
            }
            h = h + vec4<u32>(chunk);
        }
        h = min(h, vec4<u32>(n_heading - 1u));
        var st: array<vec4<f32>, 2>;
        if (kk < min(reach, cache)) {
            st = vcache[cache_base + kk];
        } else {
            st = velocity_step(pr, v, pr.bases.x + kk);
            if (kk < cache) {
                vcache[cache_base + kk] = st;
            }
            reach = max(reach, kk + 1u);
        }
        let rows = pr.bases.z + kk;
        let h0 = heading[rows + h.x * n_steps];
        let h1 = heading[rows + h.y * n_steps];
        let h2 = heading[rows + h.z * n_steps];
        let h3 = heading[rows + h.w * n_steps];
        let ok = feasible_four(step_splat(st), HeadingFour(
            vec4<f32>(h0.x, h1.x, h2.x, h3.x),
            vec4<f32>(h0.y, h1.y, h2.y, h3.y),
            vec4<f32>(h0.z, h1.z, h2.z, h3.z),
            vec4<f32>(h0.w, h1.w, h2.w, h3.w),
        )) & act;
        let tested = countOneBits(bits4(act));
        steps = steps + tested;
        if (j < 8u) {
            pairs = pairs + tested;
            mask = mask | (bits4(ok) << (4u * j));
            j = j + 1u;
            if (chunk + 4u * j >= n_heading) {
                j = 8u;
            }
            if (j == 8u) {
                win = low_bits(mask, 4u);
                mask = mask & ~win;
                k = 1u;
            }
        } else {
            let failed = select(vec4<u32>(1u) << (h - vec4<u32>(chunk)), vec4<u32>(0u), ok | !act);
            win = win & ~(failed.x | failed.y | failed.z | failed.w);
            k = k + 1u;
        }
        if (j < 8u) {
            continue;
        }
        if (win != 0u && k >= n_steps) {
            // The window's lowest pair passed every step: the sample's first feasible heading.
            succeed(phase, p, pr, s, rank, chunk + firstTrailingBit(win));
            // Phase 1 stops at its first success (its later samples rank higher).
            if (phase == 1u) {
                break;
            }
            fresh = true;
        } else if (win == 0u) {
            if (mask != 0u) {
                win = low_bits(mask, 4u);
                mask = mask & ~win;
                k = 1u;
            } else {
                chunk = chunk + 32u;
                j = 0u;
                fresh = chunk >= n_heading;
            }
        }
    }
    add_wide(p * STATE_WORDS + ST_PAIRS, pairs);
    add_wide(p * STATE_WORDS + ST_STEPS, steps);
}

// Samples of the lane with first rank r0 (0 when r0 is past the problem's samples).
fn lane_samples(pr: ProblemRow, r0: u32) -> u32 {
    let n_v = pr.samples.y;
    if (r0 >= n_v) {
        return 0u;
    }
    return min(SAMPLES, (n_v - r0 + WORKGROUP - 1u) / WORKGROUP);
}

// The problem whose phase-1 workgroups hold workgroup g (the last with first workgroup <= g).
fn problem_of_group(g: u32) -> u32 {
    var lo = 0u;
    var hi = params.n_problems;
    while (hi - lo > 1u) {
        let mid = (lo + hi) / 2u;
        if (problems[mid].early.x <= g) {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    return lo;
}

@compute @workgroup_size(WORKGROUP)
fn phase1(
    @builtin(workgroup_id) wid: vec3<u32>,
    @builtin(num_workgroups) groups: vec3<u32>,
    @builtin(local_invocation_index) lane: u32,
) {
    let g = wid.y * groups.x + wid.x;
    let slot = g * WORKGROUP + lane;
    if (g >= params.groups) {
        return;
    }
    let p = problem_of_group(g);
    let pr = problems[p];
    let base = (g - pr.early.x) * WORKGROUP * SAMPLES;
    // A workgroup past the best collision-free rank returns at once.
    if (base >= atomicLoad(&state[p * STATE_WORDS + ST_BEST1])) {
        return;
    }
    let r0 = base + lane;
    let n = lane_samples(pr, r0);
    if (n == 0u) {
        return;
    }
    // The CCO test of the lane's samples, FOURS groups of four (the last ones repeated).
    let n_steps = pr.counts.z;
    var g4: array<Four, 4>;
    for (var q = 0u; q < FOURS; q = q + 1u) {
        let i = min(vec4<u32>(4u * q) + vec4<u32>(0u, 1u, 2u, 3u), vec4<u32>(n - 1u));
        let s = vec4<u32>(pr.samples.x + r0) + i * WORKGROUP;
        g4[q] = four(velocity[s.x], velocity[s.y], velocity[s.z], velocity[s.w], n_steps);
    }
    cco_groups(&g4, FOURS, pr);
    for (var q = 0u; q < FOURS; q = q + 1u) {
        for (var c = 0u; c < 4u; c = c + 1u) {
            let i = 4u * q + c;
            if (i < n) {
                let k = g4[q].first[c];
                scratch[pr.samples.x + r0 + i * WORKGROUP].x = select(NONE, k, k < n_steps);
            }
        }
    }
    scan_lane(1u, p, pr, r0, n, slot);
}

@compute @workgroup_size(1)
fn plan_fallback() {
    var total = 0u;
    var listed = 0u;
    for (var p = 0u; p < params.n_problems; p = p + 1u) {
        let pr = problems[p];
        let open = atomicLoad(&state[p * STATE_WORDS + ST_BEST1]) == NONE;
        // Without a heading, or with bounds no pair meets, there is nothing to find.
        let possible = pr.counts.x > 0u && pr.samples.z != THRUST_IMPOSSIBLE;
        if (open && possible && pr.early.y > 0u) {
            fallback_plan[PLAN_LIST + 2u * listed] = p;
            fallback_plan[PLAN_LIST + 2u * listed + 1u] = total;
            total = total + pr.early.y;
            listed = listed + 1u;
        }
    }
    fallback_plan[PLAN_TOTAL] = total;
    fallback_plan[PLAN_LISTED] = listed;
    let x = min(total, 65535u);
    fallback_dispatch[0] = x;
    fallback_dispatch[1] = select(0u, (total + x - 1u) / max(x, 1u), x > 0u);
    fallback_dispatch[2] = 1u;
}

@compute @workgroup_size(WORKGROUP)
fn phase2(
    @builtin(workgroup_id) wid: vec3<u32>,
    @builtin(num_workgroups) groups: vec3<u32>,
    @builtin(local_invocation_index) lane: u32,
) {
    let g = wid.y * groups.x + wid.x;
    if (g >= fallback_plan[PLAN_TOTAL]) {
        return;
    }
    // Phase 2 has at most phase 1's invocations: their cache slots are free again.
    let slot = g * WORKGROUP + lane;
    // The listed problem holding workgroup g (the last whose first workgroup is <= g).
    var lo = 0u;
    var hi = fallback_plan[PLAN_LISTED];
    while (hi - lo > 1u) {
        let mid = (lo + hi) / 2u;
        if (fallback_plan[PLAN_LIST + 2u * mid + 1u] <= g) {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    let p = fallback_plan[PLAN_LIST + 2u * lo];
    let pr = problems[p];
    let r0 = (g - fallback_plan[PLAN_LIST + 2u * lo + 1u]) * WORKGROUP * SAMPLES + lane;
    scan_lane(2u, p, pr, r0, lane_samples(pr, r0), slot);
}

@compute @workgroup_size(WORKGROUP)
fn finish(@builtin(global_invocation_id) gid: vec3<u32>) {
    let p = gid.x;
    if (p >= params.n_problems) {
        return;
    }
    let pr = problems[p];
    let w = p * STATE_WORDS;
    let best1 = atomicLoad(&state[w + ST_BEST1]);
    if (best1 != NONE) {
        atomicStore(&state[w + ST_HEAD1], scratch[pr.samples.x + best1].y);
    }
    let best2 = atomicLoad(&state[w + ST_BEST2]);
    if (best2 != 0u) {
        let m = rank_mask(pr.early.z);
        atomicStore(&state[w + ST_HEAD2], scratch[pr.samples.x + (m - (best2 & m))].y);
    }
}
