// The early exit on the device (SPEC §5, "Work counters, early exit on the GPU"): Algorithm 1
// as guidance::solver::Guidance::scan runs it, deciding as guidance::solver::select decides,
// without evaluating every pair. CPU twin: Guidance::scan (first_feasible_heading per sample).
//
// Each problem's velocity samples arrive in the CPU's exact f64 (cost, index) order, so that a
// sample's rank is its position (no f32 comparison of costs anywhere). Four kernels (five where
// a problem's headings do not pack or where a problem runs its CCO test first, six where both,
// below), one submission, nothing read back in between:
//
// - cco_first (only for a batch holding a problem with a CCO-first list, ProblemRow.cco): the
//   CCO test of each such problem's samples in a spatial order (the host's Morton order of the
//   ranks, sample_problem), so that the samples a SIMD group holds are neighbours in velocity
//   and leave the interval loop together; their first flagged intervals go to the scratch, and
//   phase 1 skips its own CCO test for them. The host lists a problem when it expects the
//   fallback (its guidance's last early-exit answer was not collision-free): then phase 1
//   returns early nowhere and would test every sample in rank order, where a SIMD group holds
//   a shell of equal cost scattered around v_pref. The decision is the same either way (the
//   CCO test gives each sample the same first flagged interval in any grouping).
// - phase1: the CCO test (unless cco_first ran it; either keeps each sample's collision key k S
//   + j, cco.wgsl, and counts the samples inside per first flagged interval k, hist_slot), and
//   the thrust test of the samples outside the CCO in rank
//   order, stopping at the first feasible heading; a success lowers the problem's BEST1 word
//   with atomicMin, and invocations and workgroups whose ranks lie past it return at once.
// - plan_fallback: lists the problems phase 1 left unanswered, turns each one's histogram into
//   the first position of each interval in the fallback's key order, and writes the fallback's
//   workgroup counts for its indirect dispatches (0: nothing to do).
// - fallback_order: each sample inside the CCO of a listed problem takes the next position of
//   its interval (scratch.z), so that the key order runs by first flagged interval, largest
//   first (within an interval in any order).
// - phase2: the fallback (77) of those problems in the key order: the samples inside the CCO
//   whose fallback key (collision key, then rank) can still beat BEST2 run the thrust test
//   (all of an invocation's samples at once where it holds four or more, fallback_lane); a
//   success raises BEST2 with atomicMax, and a workgroup whose largest key cannot beat BEST2
//   returns at once.
// - finish (only for a batch holding a problem whose heading bits do not fit, ProblemRow.early.w
//   == HEADING_UNPACKED): each such problem's chosen heading next to its BEST words, for the
//   readback. Otherwise the heading rank travels in the low early.w bits of BEST1 (below the
//   rank) and BEST2 (below the fallback key), and the host reads it there.
//
// The thrust tests of a lane in phase 1 (and in phase 2 with fewer than four samples per
// invocation, in the key order; fallback_lane otherwise): its samples in groups taken in the
// phase's order — four samples per group when the lane holds four or more (one per vec4
// component, so that each heading row loaded at grid step 0 serves four pairs, as in the exhaustive `evaluate`), else one sample
// with four headings per test. Per group and chunk of 32 headings (in heading-cost order):
// grid step 0 of every open sample against every heading of the chunk, in a loop whose bounds
// are the same in every lane (most pairs fail there, where the snap and psi'' jump, so this is
// where the work is and where a CPU driver must not diverge); then each sample's step-0
// survivors in windows of four, each window walking steps 1 ... K until its pairs fail or one
// passes every step: the sample's first feasible heading (each pair stops at its first
// violated step; the sample stops at the first window with a feasible pair). The
// heading-independent velocity step is computed once per sample and grid step and kept in a
// per-invocation cache (Params.cache_steps of them, at most CACHE_STEPS; steps past it are
// recomputed by each window that reaches them). Every test is feasible_four (thrust.wgsl), the
// exhaustive kernels' own arithmetic.

// Samples per invocation (1 to 16), set per adapter type when the pipeline is created
// (src/compute/shape.rs says why). An invocation of workgroup g of a problem takes the ranks
// g WORKGROUP SAMPLES + lane + i WORKGROUP, i = 0 ... SAMPLES - 1: a workgroup's ranks are
// consecutive, and its lanes go through them in rank order. fallback_order and phase 2 take
// positions of the key order the same way; cco_first takes SAMPLES consecutive list rows.
override SAMPLES: u32 = 1u;
// Groups of four samples the CCO test of an invocation holds.
override FOURS: u32 = (SAMPLES + 3u) / 4u;

// Per-problem words (STATE_WORDS of them, uploaded with their initial values, read back).
const STATE_WORDS: u32 = 8u;
const ST_BEST1: u32 = 0u;   // smallest rank outside the CCO with a feasible heading (NONE: none),
                            // << early.w | its heading rank when packed
const ST_BEST2: u32 = 1u;   // largest fallback key (collision key << rank bits | rank mask - rank;
                            // 0: none),
                            // << early.w | its heading rank when packed
const ST_PAIRS: u32 = 2u;   // pairs whose thrust test began (low word, high word)
const ST_STEPS: u32 = 4u;   // pair-steps evaluated (low word, high word)
const ST_HEAD1: u32 = 6u;   // first feasible heading rank of BEST1's sample (finish, unpacked)
const ST_HEAD2: u32 = 7u;   // first feasible heading rank of BEST2's sample (finish, unpacked)

// ProblemRow.early.w when the heading rank does not fit below BEST1's rank and BEST2's key.
const HEADING_UNPACKED: u32 = 0xffffffffu;

// The plan buffer: [PLAN_X] the x of the fallback's dispatch, [1..3) unused, [PLAN_TOTAL] the
// fallback's workgroups, [PLAN_LISTED] problems listed, then (problem, first workgroup, samples
// inside the CCO) per listed problem (PLAN_ENTRY words). The fallback's dispatch (x, y, z), the
// same for fallback_order and phase2, goes to its own buffer (`fallback_dispatch`): a buffer an
// indirect dispatch reads may not be bound for writing in that dispatch.
//
// wgpu's check of indirect arguments is off (compute::context::instance: it costs a dispatch
// per indirect dispatch), so these kernels must keep to the rules it enforced, and do:
// plan_fallback's x is at most 65 535 (WebGPU's least max_compute_workgroups_per_dimension),
// and its y, ceil(total / x), at most the y of the host's phase-1 dispatch, which the host
// splits the same way over at least as many workgroups. And they read the dispatch's x from
// the plan, not @builtin(num_workgroups), which D3D12 reports as 0 without that check.
const PLAN_X: u32 = 0u;
const PLAN_TOTAL: u32 = 3u;
const PLAN_LISTED: u32 = 4u;
const PLAN_LIST: u32 = 5u;
const PLAN_ENTRY: u32 = 3u;

// The most velocity steps an invocation keeps (the paper's grid has 101 points); the host
// gives fewer (Params.cache_steps) when the cache would outgrow its budget.
const CACHE_STEPS: u32 = 128u;

// STATE_WORDS per problem, then each problem's histogram of first flagged intervals (n_steps
// words from its grid row, hist_slot): counts after phase 1, then (plan_fallback) the first
// position of each interval in the fallback's key order, raised as fallback_order fills it.
@group(0) @binding(12) var<storage, read_write> state: array<atomic<u32>>;
// Per batch sample: (collision key k S + j, NONE outside; first feasible heading rank; the
// fallback's key order: the rank at this position of the problem's inside samples, by k
// descending; unused).
@group(0) @binding(13) var<storage, read_write> scratch: array<vec4<u32>>;
@group(0) @binding(14) var<storage, read_write> fallback_plan: array<u32>;
@group(0) @binding(15) var<storage, read_write> fallback_dispatch: array<u32, 3>;
// The velocity steps of each invocation's current sample, Params.cache_steps per invocation
// (global memory: a private array indexed by the step would be lowered to a select ladder).
@group(0) @binding(16) var<storage, read_write> vcache: array<array<vec4<f32>, 2>>;

// The mask of a rank field of `bits` bits.
fn rank_mask(bits: u32) -> u32 {
    return select(0xffffffffu, (1u << bits) - 1u, bits < 32u);
}

// The fallback key of a sample inside the CCO: a larger collision key first (t_col of (77)),
// then the lower rank (the lower cost, ties by index), as guidance::solver::select.
fn fallback_key(key: u32, rank: u32, bits: u32) -> u32 {
    let m = rank_mask(bits);
    return (key << bits) | (m - rank);
}

// The rank in a BEST1 word (NONE: none yet).
fn best1_rank(pr: ProblemRow, b: u32) -> u32 {
    if (b == NONE || pr.early.w == HEADING_UNPACKED) {
        return b;
    }
    return b >> pr.early.w;
}

// A BEST1 or BEST2 word from a rank or fallback key and the sample's heading rank h (packed
// below it when the problem packs headings). With h = 0 it is the smallest word of that rank
// or key: the one the open tests compare against.
fn best_word(pr: ProblemRow, key: u32, h: u32) -> u32 {
    if (pr.early.w == HEADING_UNPACKED) {
        return key;
    }
    return (key << pr.early.w) | h;
}

// The histogram word of first flagged interval k of problem pr.
fn hist_slot(pr: ProblemRow, k: u32) -> u32 {
    return params.n_problems * STATE_WORDS + pr.bases.x + k;
}

// Records sample s's collision key (no_key: outside the CCO), counting the samples inside per
// first flagged interval.
fn keep_interval(pr: ProblemRow, s: u32, key: u32) {
    let inside = key < no_key(pr);
    scratch[s].x = select(NONE, key, inside);
    if (inside) {
        atomicAdd(&state[hist_slot(pr, key / pr.cco.z)], 1u);
    }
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

// Whether sample s (rank `rank`) can still change the answer of `phase`: phase 1, outside the
// CCO and ranked before BEST1; phase 2, inside with a key that can still beat BEST2.
fn open_now(phase: u32, p: u32, pr: ProblemRow, s: u32, rank: u32) -> bool {
    let key = scratch[s].x;
    if (phase == 1u) {
        return key == NONE && rank < best1_rank(pr, atomicLoad(&state[p * STATE_WORDS + ST_BEST1]));
    }
    // Packed, the key beats BEST2's iff key << bits > BEST2 (BEST2's heading bits sit below).
    return key != NONE
        && best_word(pr, fallback_key(key, rank, pr.early.z), 0u)
            > atomicLoad(&state[p * STATE_WORDS + ST_BEST2]);
}

// Records that sample s (rank `rank`) has first feasible heading rank `h`.
fn succeed(phase: u32, p: u32, pr: ProblemRow, s: u32, rank: u32, h: u32) {
    scratch[s].y = h;
    if (phase == 1u) {
        atomicMin(&state[p * STATE_WORDS + ST_BEST1], best_word(pr, rank, h));
    } else {
        let key = fallback_key(scratch[s].x, rank, pr.early.z);
        atomicMax(&state[p * STATE_WORDS + ST_BEST2], best_word(pr, key, h));
    }
}

// The rank at position r of phase `phase`'s order: phase 1, the rank itself (the cost order);
// phase 2, the fallback's key order (fallback_order).
fn rank_at(phase: u32, pr: ProblemRow, r: u32) -> u32 {
    if (phase == 2u) {
        return scratch[pr.samples.x + r].z;
    }
    return r;
}

// No thrust test: every pair is feasible, the first heading first (phase 1: the lane's first
// open sample; phase 2: each one that can still beat BEST2).
fn no_thrust(phase: u32, p: u32, pr: ProblemRow, r0: u32, n: u32) {
    for (var i = 0u; i < n; i = i + 1u) {
        let rank = rank_at(phase, pr, r0 + i * WORKGROUP);
        if (open_now(phase, p, pr, pr.samples.x + rank, rank)) {
            succeed(phase, p, pr, pr.samples.x + rank, rank, 0u);
            if (phase == 1u) {
                break;
            }
        }
    }
}

// An invocation's velocity-step cache and the walks' pair-step count.
struct StepCache {
    base: u32,    // the invocation's first slot in vcache
    slots: u32,   // its slots (steps 0 ... slots - 1)
    sample: u32,  // the sample whose steps 1 ... reach - 1 it holds (NONE: none)
    reach: u32,
    steps: u32,   // pair-steps past grid step 0 so far
};

// The empty cache of the invocation with cache slot `slot`.
fn step_cache(slot: u32) -> StepCache {
    let slots = min(params.cache_steps, CACHE_STEPS);
    return StepCache(slot * slots, slots, NONE, 1u, 0u);
}

// The first feasible heading of sample s among its grid-step-0 survivors `mask` in the chunk
// of 32 headings from `chunk` (bit j: heading rank chunk + j), NONE if none: the survivors in
// windows of four, in heading-cost order, each window walking steps 1 ... K until its pairs
// fail or one passes every step. The sample's velocity steps go to the invocation's cache
// `sc`, which also counts the pair-steps.
fn walk(pr: ProblemRow, s: u32, chunk: u32, mask: u32, sc: ptr<function, StepCache>) -> u32 {
    let n_steps = pr.counts.z;
    if ((*sc).sample != s) {
        (*sc).sample = s;
        (*sc).reach = 1u;
    }
    let cache = (*sc).slots;
    let cache_base = (*sc).base;
    let v = velocity[s].xyz;
    var left = mask;
    while (left != 0u) {
        var win = bits_of(lowest_four(left));
        left = left & ~win;
        for (var k = 1u; k < n_steps && win != 0u; k = k + 1u) {
            var st: array<vec4<f32>, 2>;
            if (k < min((*sc).reach, cache)) {
                st = vcache[cache_base + k];
            } else {
                st = velocity_step(pr, v, pr.bases.x + k);
                if (k < cache) {
                    vcache[cache_base + k] = st;
                }
                (*sc).reach = max((*sc).reach, k + 1u);
            }
            // The window's pairs (at most four; a missing one repeats the first).
            let hb = lowest_four(win);
            let rows = (vec4<u32>(chunk) + hb) * n_steps;
            let ok = feasible_four(step_splat(st), heading_four(pr.bases.z + k, rows));
            (*sc).steps = (*sc).steps + countOneBits(win);
            let failed = select(vec4<u32>(1u) << hb, vec4<u32>(0u), ok);
            win = win & ~(failed.x | failed.y | failed.z | failed.w);
        }
        if (win != 0u) {
            return firstTrailingBit(win);
        }
    }
    return NONE;
}

// A group of a lane's samples (positions r0 + i WORKGROUP of `phase`'s order, i = i0 ... i0 +
// 3, one per component; past n, or past the `per` components the caller takes, closed): their
// samples, ranks, whether each can still change the answer (open_now), and their
// grid-step-0 masks of the current chunk.
struct LaneFour {
    s: vec4<u32>,
    rank: vec4<u32>,
    open: vec4<bool>,
    m: vec4<u32>,
};

fn lane_group(phase: u32, p: u32, pr: ProblemRow, r0: u32, n: u32, i0: u32, per: u32) -> LaneFour {
    let i = min(vec4<u32>(i0) + vec4<u32>(0u, 1u, 2u, 3u), vec4<u32>(n - 1u));
    let at = vec4<u32>(r0) + i * WORKGROUP;
    let rank = vec4<u32>(
        rank_at(phase, pr, at.x),
        rank_at(phase, pr, at.y),
        rank_at(phase, pr, at.z),
        rank_at(phase, pr, at.w),
    );
    let s = vec4<u32>(pr.samples.x) + rank;
    var open = vec4<bool>(false);
    for (var c = 0u; c < per; c = c + 1u) {
        open[c] = i0 + c < n && open_now(phase, p, pr, s[c], rank[c]);
    }
    return LaneFour(s, rank, open, vec4<u32>(0u));
}

// The thrust tests of the lane's `n` samples (positions r0 + i WORKGROUP of the phase's order,
// rank_at) for `phase`, as the header says. Each helper has one call site per entry point (the kernel is inlined whole: a
// CPU driver's compile time grows with its size).
fn scan_lane(phase: u32, p: u32, pr: ProblemRow, r0: u32, n: u32, slot: u32) {
    let n_heading = pr.counts.x;
    let n_steps = pr.counts.z;
    // Tightened bounds no pair meets, or no heading: nothing is feasible, and no work is done
    // (as on the CPU).
    if (pr.samples.z == THRUST_IMPOSSIBLE || n_heading == 0u || n == 0u) {
        return;
    }
    if (pr.samples.z == THRUST_NONE) {
        no_thrust(phase, p, pr, r0, n);
        return;
    }
    load_vehicle(pr);
    let per = select(1u, 4u, SAMPLES >= 4u);
    let lanes = vec4<u32>(0u, 1u, 2u, 3u);
    var pairs = 0u;   // pairs whose grid step 0 was tested
    var done = false; // phase 1: the lane has a success (its later samples rank higher)
    var sc = step_cache(slot);
    for (var i0 = 0u; i0 < n && !done; i0 = i0 + per) {
        let group = lane_group(phase, p, pr, r0, n, i0, per);
        let s = group.s;
        let rank = group.rank;
        var open = group.open;
        if (!any(open)) {
            continue;
        }
        // Grid step 0's heading-independent parts: four samples, or one in every component.
        var q: StepFour;
        if (per == 4u) {
            q = step_four(pr, s, open);
        } else {
            q = step_splat(velocity_step(pr, velocity[s.x].xyz, pr.bases.x));
        }
        for (var chunk = 0u; chunk < n_heading && any(open); chunk = chunk + 32u) {
            let end = min(chunk + 32u, n_heading);
            // Grid step 0 of the chunk: bit r - chunk of m[c] is heading r's pair with sample c.
            var m = vec4<u32>(0u);
            if (per == 4u) {
                for (var r = chunk; r < end; r = r + 1u) {
                    let h = heading_splat(heading[pr.bases.z + r * n_steps]);
                    let ok = feasible_four(q, h) & open;
                    m = select(m, m | vec4<u32>(1u << (r - chunk)), ok);
                }
                pairs = pairs + countOneBits(bits4(open)) * (end - chunk);
            } else {
                for (var r = chunk; r < end; r = r + 4u) {
                    let hr = vec4<u32>(r) + lanes;
                    let rows = min(hr, vec4<u32>(end - 1u)) * n_steps;
                    let ok = feasible_four(q, heading_four(pr.bases.z, rows)) & (hr < vec4<u32>(end));
                    m.x = m.x | (bits4(ok) << (r - chunk));
                }
                pairs = pairs + (end - chunk);
            }
            // Each open sample's step-0 survivors, in rank order.
            for (var c = 0u; c < per; c = c + 1u) {
                if (!open[c] || m[c] == 0u) {
                    continue;
                }
                let found = walk(pr, s[c], chunk, m[c], &sc);
                if (found != NONE) {
                    succeed(phase, p, pr, s[c], rank[c], chunk + found);
                    open[c] = false;
                    if (phase == 1u) {
                        // The group's later samples rank higher; its earlier ones go on.
                        open = open & (lanes < vec4<u32>(c));
                        done = true;
                    }
                }
            }
            // Another lane's success may have made a sample irrelevant.
            for (var c = 0u; c < per; c = c + 1u) {
                if (open[c]) {
                    open[c] = open_now(phase, p, pr, s[c], rank[c]);
                }
            }
        }
    }
    add_wide(p * STATE_WORDS + ST_PAIRS, pairs);
    add_wide(p * STATE_WORDS + ST_STEPS, pairs + sc.steps);
}

// Positions of the lane with first position r0 in an order of `total` (0 when r0 is past it).
fn lane_count(total: u32, r0: u32) -> u32 {
    if (r0 >= total) {
        return 0u;
    }
    return min(SAMPLES, (total - r0 + WORKGROUP - 1u) / WORKGROUP);
}

// The survivors of one group in the fallback: each open sample's first feasible heading in the
// chunk (walk), a success raising BEST2; then which samples can still beat BEST2.
fn fallback_survivors(
    p: u32,
    pr: ProblemRow,
    f: ptr<function, LaneFour>,
    chunk: u32,
    sc: ptr<function, StepCache>,
) {
    for (var c = 0u; c < 4u; c = c + 1u) {
        if ((*f).open[c] && (*f).m[c] != 0u) {
            let found = walk(pr, (*f).s[c], chunk, (*f).m[c], sc);
            if (found != NONE) {
                succeed(2u, p, pr, (*f).s[c], (*f).rank[c], chunk + found);
                (*f).open[c] = false;
            }
        }
    }
    for (var c = 0u; c < 4u; c = c + 1u) {
        if ((*f).open[c]) {
            (*f).open[c] = open_now(2u, p, pr, (*f).s[c], (*f).rank[c]);
        }
    }
}

// The fallback's thrust tests of the lane's `n` samples (positions r0 + i WORKGROUP of the key
// order) where an invocation holds four or more (SAMPLES >= 4; below, scan_lane): all of them
// at once, FOURS groups of four, so that each heading row of a chunk is loaded once for up to
// 16 samples, as in the exhaustive thrust_first (on lavapipe phase 2's step-0 loop, a row per
// four samples, held most of its time); then each group's survivors.
fn fallback_lane(p: u32, pr: ProblemRow, r0: u32, n: u32, slot: u32) {
    let n_heading = pr.counts.x;
    let n_steps = pr.counts.z;
    if (pr.samples.z == THRUST_IMPOSSIBLE || n_heading == 0u || n == 0u) {
        return;
    }
    if (pr.samples.z == THRUST_NONE) {
        no_thrust(2u, p, pr, r0, n);
        return;
    }
    load_vehicle(pr);
    var a = lane_group(2u, p, pr, r0, n, 0u, 4u);
    var b = a;
    var c = a;
    var d = a;
    if (FOURS > 1u) {
        b = lane_group(2u, p, pr, r0, n, 4u, 4u);
    }
    if (FOURS > 2u) {
        c = lane_group(2u, p, pr, r0, n, 8u, 4u);
    }
    if (FOURS > 3u) {
        d = lane_group(2u, p, pr, r0, n, 12u, 4u);
    }
    let qa = step_four(pr, a.s, a.open);
    var qb = qa;
    var qc = qa;
    var qd = qa;
    if (FOURS > 1u) {
        qb = step_four(pr, b.s, b.open);
    }
    if (FOURS > 2u) {
        qc = step_four(pr, c.s, c.open);
    }
    if (FOURS > 3u) {
        qd = step_four(pr, d.s, d.open);
    }
    var pairs = 0u;
    var sc = step_cache(slot);
    for (var chunk = 0u; chunk < n_heading; chunk = chunk + 32u) {
        var open = a.open;
        if (FOURS > 1u) {
            open = open | b.open;
        }
        if (FOURS > 2u) {
            open = open | c.open;
        }
        if (FOURS > 3u) {
            open = open | d.open;
        }
        if (!any(open)) {
            break;
        }
        let end = min(chunk + 32u, n_heading);
        a.m = vec4<u32>(0u);
        b.m = vec4<u32>(0u);
        c.m = vec4<u32>(0u);
        d.m = vec4<u32>(0u);
        for (var r = chunk; r < end; r = r + 1u) {
            let h = heading_splat(heading[pr.bases.z + r * n_steps]);
            let bit = vec4<u32>(1u << (r - chunk));
            a.m = select(a.m, a.m | bit, feasible_four(qa, h) & a.open);
            if (FOURS > 1u) {
                b.m = select(b.m, b.m | bit, feasible_four(qb, h) & b.open);
            }
            if (FOURS > 2u) {
                c.m = select(c.m, c.m | bit, feasible_four(qc, h) & c.open);
            }
            if (FOURS > 3u) {
                d.m = select(d.m, d.m | bit, feasible_four(qd, h) & d.open);
            }
        }
        var tested = countOneBits(bits4(a.open));
        if (FOURS > 1u) {
            tested = tested + countOneBits(bits4(b.open));
        }
        if (FOURS > 2u) {
            tested = tested + countOneBits(bits4(c.open));
        }
        if (FOURS > 3u) {
            tested = tested + countOneBits(bits4(d.open));
        }
        pairs = pairs + tested * (end - chunk);
        // The groups' survivors, one group at a time (one call site: the kernel is inlined
        // whole).
        for (var q = 0u; q < FOURS; q = q + 1u) {
            var f: LaneFour;
            switch q {
                case 0u: { f = a; }
                case 1u: { f = b; }
                case 2u: { f = c; }
                default: { f = d; }
            }
            fallback_survivors(p, pr, &f, chunk, &sc);
            switch q {
                case 0u: { a = f; }
                case 1u: { b = f; }
                case 2u: { c = f; }
                default: { d = f; }
            }
        }
    }
    add_wide(p * STATE_WORDS + ST_PAIRS, pairs);
    add_wide(p * STATE_WORDS + ST_STEPS, pairs + sc.steps);
}

// Samples of the lane with first rank r0 (0 when r0 is past the problem's samples).
fn lane_samples(pr: ProblemRow, r0: u32) -> u32 {
    return lane_count(pr.samples.y, r0);
}

// The last problem whose first phase-1 workgroup (`lists` false: ProblemRow.early.x) or first
// CCO-first row (`lists` true: ProblemRow.cco.x) is <= x: the problem holding workgroup or row x
// (the firsts do not decrease; a problem with none shares the next one's first).
fn problem_at(x: u32, lists: bool) -> u32 {
    var lo = 0u;
    var hi = params.n_problems;
    while (hi - lo > 1u) {
        let mid = (lo + hi) / 2u;
        if (select(problems[mid].early.x, problems[mid].cco.x, lists) <= x) {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    return lo;
}

// Group q of the lane's `n` samples (ranks r0 + i WORKGROUP, i = 4q ... 4q + 3; past n the
// last one repeated) before its CCO test.
fn lane_four(pr: ProblemRow, r0: u32, n: u32, q: u32) -> Four {
    let i = min(vec4<u32>(4u * q) + vec4<u32>(0u, 1u, 2u, 3u), vec4<u32>(n - 1u));
    let s = vec4<u32>(pr.samples.x + r0) + i * WORKGROUP;
    return four(velocity[s.x], velocity[s.y], velocity[s.z], velocity[s.w], no_key(pr));
}

// Keeps the collision keys of group q of the lane's samples (NONE: outside the CCO).
fn keep_four(pr: ProblemRow, r0: u32, n: u32, q: u32, first: vec4<u32>) {
    for (var c = 0u; c < 4u; c = c + 1u) {
        let i = 4u * q + c;
        if (i < n) {
            keep_interval(pr, pr.samples.x + r0 + i * WORKGROUP, first[c]);
        }
    }
}

// The rank in row r0 + i of a CCO-first list, i < SAMPLES (a padding row: the invocation's first
// rank, which is never padding).
fn listed_rank(r0: u32, i: u32) -> u32 {
    let rank = sample_problem[r0 + min(i, SAMPLES - 1u)];
    return select(rank, sample_problem[r0], rank == NONE);
}

// Group q of the samples in rows r0 ... r0 + SAMPLES - 1 of a CCO-first list before their CCO
// test.
fn listed_four(pr: ProblemRow, r0: u32, q: u32) -> Four {
    let s = vec4<u32>(pr.samples.x) + vec4<u32>(
        listed_rank(r0, 4u * q),
        listed_rank(r0, 4u * q + 1u),
        listed_rank(r0, 4u * q + 2u),
        listed_rank(r0, 4u * q + 3u),
    );
    return four(velocity[s.x], velocity[s.y], velocity[s.z], velocity[s.w], no_key(pr));
}

// Keeps the collision keys of group q of rows r0 ... of a CCO-first list (padding rows aside).
fn keep_listed(pr: ProblemRow, r0: u32, q: u32, first: vec4<u32>) {
    for (var c = 0u; c < 4u; c = c + 1u) {
        let i = 4u * q + c;
        if (i < SAMPLES) {
            let rank = sample_problem[r0 + i];
            if (rank != NONE) {
                keep_interval(pr, pr.samples.x + rank, first[c]);
            }
        }
    }
}

@compute @workgroup_size(WORKGROUP)
fn cco_first(
    @builtin(global_invocation_id) gid: vec3<u32>,
    @builtin(num_workgroups) groups: vec3<u32>,
) {
    let r0 = invocation(gid, groups) * SAMPLES;
    if (r0 >= params.cco_rows) {
        return;
    }
    let pr = problems[problem_at(r0, true)];
    var g4 = Groups(
        listed_four(pr, r0, 0u),
        listed_four(pr, r0, 1u),
        listed_four(pr, r0, 2u),
        listed_four(pr, r0, 3u),
    );
    cco_groups(&g4, FOURS, pr);
    keep_listed(pr, r0, 0u, g4.a.first);
    if (FOURS > 1u) {
        keep_listed(pr, r0, 1u, g4.b.first);
    }
    if (FOURS > 2u) {
        keep_listed(pr, r0, 2u, g4.c.first);
    }
    if (FOURS > 3u) {
        keep_listed(pr, r0, 3u, g4.d.first);
    }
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
    let p = problem_at(g, false);
    let pr = problems[p];
    let base = (g - pr.early.x) * WORKGROUP * SAMPLES;
    // A workgroup past the best collision-free rank returns at once.
    if (base >= best1_rank(pr, atomicLoad(&state[p * STATE_WORDS + ST_BEST1]))) {
        return;
    }
    let r0 = base + lane;
    let n = lane_samples(pr, r0);
    if (n == 0u) {
        return;
    }
    // The CCO test of the lane's samples, FOURS groups of four (the last ones repeated),
    // unless cco_first ran it.
    if (pr.cco.y == 0u) {
        var g4 = Groups(
            lane_four(pr, r0, n, 0u),
            lane_four(pr, r0, n, 1u),
            lane_four(pr, r0, n, 2u),
            lane_four(pr, r0, n, 3u),
        );
        cco_groups(&g4, FOURS, pr);
        keep_four(pr, r0, n, 0u, g4.a.first);
        if (FOURS > 1u) {
            keep_four(pr, r0, n, 1u, g4.b.first);
        }
        if (FOURS > 2u) {
            keep_four(pr, r0, n, 2u, g4.c.first);
        }
        if (FOURS > 3u) {
            keep_four(pr, r0, n, 3u, g4.d.first);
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
            // The histogram becomes each interval's first position in the key order (k
            // descending).
            var at = 0u;
            for (var k = pr.counts.z; k > 0u; k = k - 1u) {
                let n = atomicLoad(&state[hist_slot(pr, k - 1u)]);
                atomicStore(&state[hist_slot(pr, k - 1u)], at);
                at = at + n;
            }
            let e = PLAN_LIST + PLAN_ENTRY * listed;
            fallback_plan[e] = p;
            fallback_plan[e + 1u] = total;
            fallback_plan[e + 2u] = at;
            total = total + pr.early.y;
            listed = listed + 1u;
        }
    }
    fallback_plan[PLAN_TOTAL] = total;
    fallback_plan[PLAN_LISTED] = listed;
    let x = min(total, 65535u);
    fallback_plan[PLAN_X] = x;
    fallback_dispatch[0] = x;
    fallback_dispatch[1] = select(0u, (total + x - 1u) / max(x, 1u), x > 0u);
    fallback_dispatch[2] = 1u;
}

// The plan entry of the listed problem holding fallback workgroup g (the last whose first
// workgroup is <= g).
fn plan_entry(g: u32) -> u32 {
    var lo = 0u;
    var hi = fallback_plan[PLAN_LISTED];
    while (hi - lo > 1u) {
        let mid = (lo + hi) / 2u;
        if (fallback_plan[PLAN_LIST + PLAN_ENTRY * mid + 1u] <= g) {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    return PLAN_LIST + PLAN_ENTRY * lo;
}

// The fallback's workgroup of this invocation (NONE past the plan's workgroups).
fn fallback_workgroup(wid: vec3<u32>) -> u32 {
    let g = wid.y * fallback_plan[PLAN_X] + wid.x;
    return select(NONE, g, g < fallback_plan[PLAN_TOTAL]);
}

// The fallback's key order of each listed problem: every sample inside the CCO takes the next
// position of its interval (whose first position plan_fallback wrote), so that positions run
// by k descending (within one k in any order: the fallback key holds the rank, and the
// atomicMax on it decides exactly in any order). Its workgroups are phase 1's (ranks).
@compute @workgroup_size(WORKGROUP)
fn fallback_order(
    @builtin(workgroup_id) wid: vec3<u32>,
    @builtin(local_invocation_index) lane: u32,
) {
    let g = fallback_workgroup(wid);
    if (g == NONE) {
        return;
    }
    let e = plan_entry(g);
    let pr = problems[fallback_plan[e]];
    let r0 = (g - fallback_plan[e + 1u]) * WORKGROUP * SAMPLES + lane;
    let n = lane_samples(pr, r0);
    for (var i = 0u; i < n; i = i + 1u) {
        let rank = r0 + i * WORKGROUP;
        let key = scratch[pr.samples.x + rank].x;
        if (key != NONE) {
            let at = atomicAdd(&state[hist_slot(pr, key / pr.cco.z)], 1u);
            scratch[pr.samples.x + at].z = rank;
        }
    }
}

@compute @workgroup_size(WORKGROUP)
fn phase2(
    @builtin(workgroup_id) wid: vec3<u32>,
    @builtin(local_invocation_index) lane: u32,
) {
    let g = fallback_workgroup(wid);
    if (g == NONE) {
        return;
    }
    // Phase 2 has at most phase 1's invocations: their cache slots are free again.
    let slot = g * WORKGROUP + lane;
    let e = plan_entry(g);
    let p = fallback_plan[e];
    let pr = problems[p];
    // Positions in the key order (as many workgroups as phase 1's: the ones past the samples
    // inside return here).
    let inside = fallback_plan[e + 2u];
    let base = (g - fallback_plan[e + 1u]) * WORKGROUP * SAMPLES;
    if (base >= inside) {
        return;
    }
    // A workgroup whose first position (the largest interval k it holds) cannot beat BEST2 even
    // with the interval's largest collision key at rank 0 returns at once: nor can any of its
    // samples.
    let subs = pr.cco.z;
    let k_first = scratch[pr.samples.x + rank_at(2u, pr, base)].x / subs;
    let most = best_word(pr, fallback_key(k_first * subs + subs - 1u, 0u, pr.early.z), 0u);
    if (most <= atomicLoad(&state[p * STATE_WORDS + ST_BEST2])) {
        return;
    }
    let r0 = base + lane;
    if (SAMPLES >= 4u) {
        fallback_lane(p, pr, r0, lane_count(inside, r0), slot);
    } else {
        scan_lane(2u, p, pr, r0, lane_count(inside, r0), slot);
    }
}

@compute @workgroup_size(WORKGROUP)
fn finish(@builtin(global_invocation_id) gid: vec3<u32>) {
    let p = gid.x;
    if (p >= params.n_problems) {
        return;
    }
    let pr = problems[p];
    if (pr.early.w != HEADING_UNPACKED) {
        // Its headings are in its BEST words already.
        return;
    }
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
