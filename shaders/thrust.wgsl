// Rotor-thrust feasibility of every (velocity, heading) pair over the horizon (paper eq. 72
// with U minus Delta U as per-rotor tightened bounds). CPU twin: guidance::thrust::pair_feasible
// with VelocitySteps (Tilt::from_force, RateParts::body_rates_cs, step_feasible), all four
// pairs of a vec4 at once (feasible_four).
// Headings arrive in cost order, so the smallest feasible rank is the first feasible heading.
//
// Two passes: `thrust_first` (in the `evaluate` kernel, sampler.wgsl) tests grid step 0 (where
// the snap and psi'' jump and most pairs fail) for every pair, INVOCATION_SAMPLES velocity samples
// per invocation, computing each sample's heading-independent part once for all its headings
// and loading each heading row once for all its samples; for every (sample, chunk of 32
// headings) with pairs left it appends the chunk's bit mask to a survivor list. `thrust_rest`
// scans the survivors' remaining steps, once per step for all the pairs of a mask. Results and
// atomics stay out of the inner loops: on a CPU driver such as lavapipe every memory access in
// a branch costs a loop over the SIMD lanes, taken or not.

@group(0) @binding(7) var<storage, read> pred: array<PredRow>;             // per grid point
@group(0) @binding(8) var<storage, read> heading: array<vec4<f32>>;        // rank * n_steps + k: (cos, sin, rate, accel)
@group(0) @binding(9) var<storage, read> rotors: array<RotorRow>;
@group(0) @binding(10) var<storage, read_write> survivors: array<vec4<u32>>;  // (sample, first rank, mask, 0)

// Rotor rows per problem, set when the pipeline is created (the batch's most rotors; a vehicle
// with fewer has rows that always pass): the rotor loops then have a constant trip count.
override ROTORS: u32 = 4u;

// The problem's rotor rows and inertia, loaded once per invocation.
var<private> rotor_alloc: array<vec4<f32>, MAX_ROTORS>;
var<private> rotor_bounds: array<vec2<f32>, MAX_ROTORS>;
var<private> inertia: array<vec3<f32>, 3>;

fn load_vehicle(pr: ProblemRow) {
    for (var i = 0u; i < ROTORS; i = i + 1u) {
        let rr = rotors[pr.bases.w + i];
        rotor_alloc[i] = rr.alloc;
        rotor_bounds[i] = rr.bounds.xy;
    }
    inertia = array<vec3<f32>, 3>(pr.inertia[0].xyz, pr.inertia[1].xyz, pr.inertia[2].xyz);
}

// The heading-independent part of the predicted command at grid row `row` for target velocity
// v (CPU twin: guidance::thrust::velocity_step): (thrust, qx, qy, qdx) and (qdy, z, zd, valid).
fn velocity_step(pr: ProblemRow, v: vec3<f32>, row_index: u32) -> array<vec4<f32>, 2> {
    let row = pred[row_index];
    let f = row.accel.xyz + row.accel.w * v + vec3<f32>(0.0, 0.0, pr.consts.y);
    let fd = row.jerk.xyz + row.jerk.w * v;
    let fdd = row.snap.xyz + row.snap.w * v;
    let big_f = length(f);
    // The controller's validity test: upright force, pitch below 85 degrees.
    let valid = big_f > 1e-6 && f.z > 0.0 && abs(f.x) < big_f * SIN_MAX_PITCH;
    // Tilt::from_force
    let n = f / big_f;
    let big_f_dot = dot(n, fd);
    let n_dot = (fd - n * big_f_dot) / big_f;
    let big_f_ddot = dot(n_dot, fd) + dot(n, fdd);
    let n_ddot = (fdd - 2.0 * n_dot * big_f_dot - n * big_f_ddot) / big_f;
    let theta = asin(clamp(n.x, -1.0, 1.0));
    let st = sin(theta);
    let ct = cos(theta);
    let theta_dot = n_dot.x / ct;
    let theta_ddot = (n_ddot.x + st * theta_dot * theta_dot) / ct;
    let den = n.y * n.y + n.z * n.z;
    let num = n.y * n_dot.z - n.z * n_dot.y;
    let phi_dot = num / den;
    let num_dot = n.y * n_ddot.z - n.z * n_ddot.y;
    let den_dot = 2.0 * (n.y * n_dot.y + n.z * n_dot.z);
    let phi_ddot = (num_dot - phi_dot * den_dot) / den;
    // Tilt::rate_parts
    let qx = ct * phi_dot;
    let qy = theta_dot;
    let qdx = -st * theta_dot * phi_dot + ct * phi_ddot;
    let qdy = theta_ddot;
    let z = st * phi_dot;
    let zd = ct * theta_dot * phi_dot + st * phi_ddot;
    return array<vec4<f32>, 2>(
        vec4<f32>(pr.consts.z * big_f, qx, qy, qdx),
        vec4<f32>(qdy, z, zd, select(0.0, 1.0, valid)),
    );
}

// The pairs of sample s whose heading ranks are `base` + the set bits of `mask` passed every
// grid step: the first is its first feasible heading candidate.
fn record(s: u32, p: u32, base: u32, mask: u32) {
    atomicMax(&results[first_heading_slot(s)], NONE - (base + firstTrailingBit(mask)));
    atomicAdd(&results[feasible_slot(p)], countOneBits(mask));
}

// The heading-independent parts of four samples at one grid step, one per vec4 component.
struct StepFour {
    thrust: vec4<f32>,
    qx: vec4<f32>,
    qy: vec4<f32>,
    qdx: vec4<f32>,
    qdy: vec4<f32>,
    z: vec4<f32>,
    zd: vec4<f32>,
    live: vec4<bool>,   // an attitude command exists, and the sample is not padding
};

// Grid step 0's heading-independent parts of samples s.x ... s.w, one per component; a
// component not in `take` (padding, or a sample the caller leaves out) takes no part.
fn step_four(pr: ProblemRow, s: vec4<u32>, take: vec4<bool>) -> StepFour {
    let a = velocity_step(pr, velocity[s.x].xyz, pr.bases.x);
    let b = velocity_step(pr, velocity[s.y].xyz, pr.bases.x);
    let c = velocity_step(pr, velocity[s.z].xyz, pr.bases.x);
    let d = velocity_step(pr, velocity[s.w].xyz, pr.bases.x);
    return StepFour(
        vec4<f32>(a[0].x, b[0].x, c[0].x, d[0].x),
        vec4<f32>(a[0].y, b[0].y, c[0].y, d[0].y),
        vec4<f32>(a[0].z, b[0].z, c[0].z, d[0].z),
        vec4<f32>(a[0].w, b[0].w, c[0].w, d[0].w),
        vec4<f32>(a[1].x, b[1].x, c[1].x, d[1].x),
        vec4<f32>(a[1].y, b[1].y, c[1].y, d[1].y),
        vec4<f32>(a[1].z, b[1].z, c[1].z, d[1].z),
        (vec4<f32>(a[1].w, b[1].w, c[1].w, d[1].w) != vec4<f32>(0.0)) & take,
    );
}

// Four headings at one grid step, one per vec4 component: cos, sin, rate, acceleration of the
// predicted heading (rows of the heading table).
struct HeadingFour {
    c: vec4<f32>,
    s: vec4<f32>,
    rate: vec4<f32>,
    accel: vec4<f32>,
};

// One heading row for all four components.
fn heading_splat(h: vec4<f32>) -> HeadingFour {
    return HeadingFour(vec4<f32>(h.x), vec4<f32>(h.y), vec4<f32>(h.z), vec4<f32>(h.w));
}

// Heading rows base + i.x ... base + i.w, one per component.
fn heading_four(base: u32, i: vec4<u32>) -> HeadingFour {
    let h0 = heading[base + i.x];
    let h1 = heading[base + i.y];
    let h2 = heading[base + i.z];
    let h3 = heading[base + i.w];
    return HeadingFour(
        vec4<f32>(h0.x, h1.x, h2.x, h3.x),
        vec4<f32>(h0.y, h1.y, h2.y, h3.y),
        vec4<f32>(h0.z, h1.z, h2.z, h3.z),
        vec4<f32>(h0.w, h1.w, h2.w, h3.w),
    );
}

// One sample's heading-independent part for all four components.
fn step_splat(p: array<vec4<f32>, 2>) -> StepFour {
    return StepFour(
        vec4<f32>(p[0].x), vec4<f32>(p[0].y), vec4<f32>(p[0].z), vec4<f32>(p[0].w),
        vec4<f32>(p[1].x), vec4<f32>(p[1].y), vec4<f32>(p[1].z), vec4<bool>(p[1].w != 0.0),
    );
}

// Eq. (72) at one grid step for four (velocity, heading) pairs, one per component: the body
// rates of (75) (RateParts::body_rates_cs), tau = J w' - (J w) x w, and the rotor thrusts of
// the inverse allocation within their tightened bounds (CPU twin: guidance::thrust::
// step_feasible). Step 0 pairs four samples with one heading, the survivors pass one sample
// with four headings.
fn feasible_four(p: StepFour, h: HeadingFour) -> vec4<bool> {
    let cp = h.c;
    let sp = h.s;
    let wx = cp * p.qx + sp * p.qy;
    let wy = -sp * p.qx + cp * p.qy;
    let wz = p.z + h.rate;
    let ux = p.qdx + h.rate * p.qy;
    let uy = p.qdy - h.rate * p.qx;
    let dx = cp * ux + sp * uy;
    let dy = -sp * ux + cp * uy;
    let dz = p.zd + h.accel;
    let j0 = inertia[0];
    let j1 = inertia[1];
    let j2 = inertia[2];
    let hx = j0.x * wx + j0.y * wy + j0.z * wz;
    let hy = j1.x * wx + j1.y * wy + j1.z * wz;
    let hz = j2.x * wx + j2.y * wy + j2.z * wz;
    let tx = (j0.x * dx + j0.y * dy + j0.z * dz) - (hy * wz - hz * wy);
    let ty = (j1.x * dx + j1.y * dy + j1.z * dz) - (hz * wx - hx * wz);
    let tz = (j2.x * dx + j2.y * dy + j2.z * dz) - (hx * wy - hy * wx);
    var ok = p.live;
    for (var i = 0u; i < ROTORS; i = i + 1u) {
        let a = rotor_alloc[i];
        let fi = a.x * p.thrust + (a.y * tx + a.z * ty + a.w * tz);
        ok = ok & (fi >= vec4<f32>(rotor_bounds[i].x)) & (fi <= vec4<f32>(rotor_bounds[i].y));
    }
    return ok;
}

// The positions of the lowest four set bits of `m` (m != 0), one per component; with fewer
// set bits the lowest repeats (a repeated pair gives the same answer).
fn lowest_four(m: u32) -> vec4<u32> {
    var b = vec4<u32>(firstTrailingBit(m));
    var left = m & (m - 1u);
    for (var j = 1u; j < 4u; j = j + 1u) {
        if (left != 0u) {
            b[j] = firstTrailingBit(left);
            left = left & (left - 1u);
        }
    }
    return b;
}

// The bit mask of the positions in `b`.
fn bits_of(b: vec4<u32>) -> u32 {
    let m = vec4<u32>(1u) << b;
    return m.x | m.y | m.z | m.w;
}

// Appends the four samples' masks of the heading chunk at `base` that have pairs left.
fn push_four(s: u32, base: u32, mask: vec4<u32>) {
    for (var j = 0u; j < 4u; j = j + 1u) {
        if (mask[j] != 0u) {
            let slot = atomicAdd(&results[0], 1u);
            if (slot < params.capacity) {
                survivors[slot] = vec4<u32>(s + j, base, mask[j], 0u);
            }
        }
    }
}

// Grid step 0 of every pair of samples s0 ... s0 + 15 of problem p (= `pr`), as four groups
// of four.
fn thrust_first(s0: u32, p: u32, pr: ProblemRow) {
    load_vehicle(pr);
    // Padding past the problem's samples takes no part.
    let past = vec4<u32>(pr.samples.x + pr.samples.y);
    let i = vec4<u32>(s0) + vec4<u32>(0u, 1u, 2u, 3u);
    let q0 = step_four(pr, i, i < past);
    let q1 = step_four(pr, i + 4u, i + 4u < past);
    let q2 = step_four(pr, i + 8u, i + 8u < past);
    let q3 = step_four(pr, i + 12u, i + 12u < past);
    let n_heading = pr.counts.x;
    let n_steps = pr.counts.z;
    for (var base = 0u; base < n_heading; base = base + 32u) {
        var m0 = vec4<u32>(0u);
        var m1 = vec4<u32>(0u);
        var m2 = vec4<u32>(0u);
        var m3 = vec4<u32>(0u);
        let end = min(base + 32u, n_heading);
        for (var r = base; r < end; r = r + 1u) {
            let h = heading_splat(heading[pr.bases.z + r * n_steps]);
            let bit = vec4<u32>(1u << (r - base));
            m0 = select(m0, m0 | bit, feasible_four(q0, h));
            m1 = select(m1, m1 | bit, feasible_four(q1, h));
            m2 = select(m2, m2 | bit, feasible_four(q2, h));
            m3 = select(m3, m3 | bit, feasible_four(q3, h));
        }
        push_four(s0, base, m0);
        push_four(s0 + 4u, base, m1);
        push_four(s0 + 8u, base, m2);
        push_four(s0 + 12u, base, m3);
    }
}

// Pass 2: grid steps 1 ... K of the survivors' pairs, the heading-independent part once per
// step for all the pairs of an entry, until none is left; the invocations stride over the
// entries (their number is known only on the device).
@compute @workgroup_size(WORKGROUP)
fn thrust_rest(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) groups: vec3<u32>) {
    let n = min(atomicLoad(&results[0]), params.capacity);
    let stride = groups.x * groups.y * WORKGROUP;
    for (var id = invocation(gid, groups); id < n; id = id + stride) {
        rest(survivors[id]);
    }
}

fn rest(entry: vec4<u32>) {
    let s = entry.x;
    let base = entry.y;
    var alive = entry.z;
    let p = sample_problem[s];
    let pr = problems[p];
    load_vehicle(pr);
    let v = velocity[s].xyz;
    let n_steps = pr.counts.z;
    var steps = 0u;
    for (var k = 1u; k < n_steps && alive != 0u; k = k + 1u) {
        steps = steps + countOneBits(alive);
        let step = step_splat(velocity_step(pr, v, pr.bases.x + k));
        let rows = pr.bases.z + base * n_steps + k;
        // Four of the pairs left per test; a missing fourth repeats the first (same answer).
        var left = alive;
        while (left != 0u) {
            let b = lowest_four(left);
            left = left & ~bits_of(b);
            let ok = feasible_four(step, heading_four(rows, b * n_steps));
            let failed = select(vec4<u32>(1u) << b, vec4<u32>(0u), ok);
            alive = alive & ~(failed.x | failed.y | failed.z | failed.w);
        }
    }
    if (alive != 0u) {
        record(s, p, base, alive);
    }
    if (carries(atomicAdd(&results[steps_slot(p)], steps), steps)) {
        atomicAdd(&results[steps_slot(p) + 1u], 1u);
    }
}
