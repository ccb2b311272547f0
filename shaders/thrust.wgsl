// Rotor-thrust feasibility of every (velocity, heading) pair over the horizon (paper eq. 72
// with U minus Delta U as per-rotor tightened bounds). CPU twin: guidance::thrust::pair_feasible
// with VelocitySteps (Tilt::from_force, RateParts::body_rates_cs, step_feasible).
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

// Eq. (72) at one grid step from the heading-independent part `p` and the heading row `h`.
fn step_feasible(p: array<vec4<f32>, 2>, h: vec4<f32>) -> bool {
    let thrust = p[0].x;
    let qx = p[0].y;
    let qy = p[0].z;
    let qdx = p[0].w;
    let qdy = p[1].x;
    let z = p[1].y;
    let zd = p[1].z;
    // RateParts::body_rates_cs
    let cp = h.x;
    let sp = h.y;
    let omega = vec3<f32>(cp * qx + sp * qy, -sp * qx + cp * qy, z + h.z);
    let ux = qdx + h.z * qy;
    let uy = qdy - h.z * qx;
    let omega_dot = vec3<f32>(cp * ux + sp * uy, -sp * ux + cp * uy, zd + h.w);
    // step_feasible: tau = J w' - (J w) x w, rotor thrusts from the inverse allocation.
    let h_b = vec3<f32>(dot(inertia[0], omega), dot(inertia[1], omega), dot(inertia[2], omega));
    let tau = vec3<f32>(dot(inertia[0], omega_dot), dot(inertia[1], omega_dot), dot(inertia[2], omega_dot)) - cross(h_b, omega);
    var ok = p[1].w != 0.0;
    for (var i = 0u; i < ROTORS; i = i + 1u) {
        let fi = rotor_alloc[i].x * thrust + dot(rotor_alloc[i].yzw, tau);
        ok = ok && fi >= rotor_bounds[i].x && fi <= rotor_bounds[i].y;
    }
    return ok;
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

fn step_four(pr: ProblemRow, s: u32) -> StepFour {
    let a = velocity_step(pr, velocity[s].xyz, pr.bases.x);
    let b = velocity_step(pr, velocity[s + 1u].xyz, pr.bases.x);
    let c = velocity_step(pr, velocity[s + 2u].xyz, pr.bases.x);
    let d = velocity_step(pr, velocity[s + 3u].xyz, pr.bases.x);
    // Padding past the problem's samples takes no part.
    let end = pr.samples.x + pr.samples.y;
    let inside = vec4<u32>(s, s + 1u, s + 2u, s + 3u) < vec4<u32>(end);
    return StepFour(
        vec4<f32>(a[0].x, b[0].x, c[0].x, d[0].x),
        vec4<f32>(a[0].y, b[0].y, c[0].y, d[0].y),
        vec4<f32>(a[0].z, b[0].z, c[0].z, d[0].z),
        vec4<f32>(a[0].w, b[0].w, c[0].w, d[0].w),
        vec4<f32>(a[1].x, b[1].x, c[1].x, d[1].x),
        vec4<f32>(a[1].y, b[1].y, c[1].y, d[1].y),
        vec4<f32>(a[1].z, b[1].z, c[1].z, d[1].z),
        (vec4<f32>(a[1].w, b[1].w, c[1].w, d[1].w) != vec4<f32>(0.0)) & inside,
    );
}

// step_feasible for four samples and one heading row (the same arithmetic, per component).
fn feasible_four(p: StepFour, h: vec4<f32>) -> vec4<bool> {
    let cp = h.x;
    let sp = h.y;
    let wx = cp * p.qx + sp * p.qy;
    let wy = -sp * p.qx + cp * p.qy;
    let wz = p.z + h.z;
    let ux = p.qdx + h.z * p.qy;
    let uy = p.qdy - h.z * p.qx;
    let dx = cp * ux + sp * uy;
    let dy = -sp * ux + cp * uy;
    let dz = p.zd + h.w;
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
    let q0 = step_four(pr, s0);
    let q1 = step_four(pr, s0 + 4u);
    let q2 = step_four(pr, s0 + 8u);
    let q3 = step_four(pr, s0 + 12u);
    let n_heading = pr.counts.x;
    let n_steps = pr.counts.z;
    for (var base = 0u; base < n_heading; base = base + 32u) {
        var m0 = vec4<u32>(0u);
        var m1 = vec4<u32>(0u);
        var m2 = vec4<u32>(0u);
        var m3 = vec4<u32>(0u);
        let end = min(base + 32u, n_heading);
        for (var r = base; r < end; r = r + 1u) {
            let h = heading[pr.bases.z + r * n_steps];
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
    for (var k = 1u; k < n_steps && alive != 0u; k = k + 1u) {
        let step = velocity_step(pr, v, pr.bases.x + k);
        var left = alive;
        while (left != 0u) {
            let b = firstTrailingBit(left);
            left = left & (left - 1u);
            let h = heading[pr.bases.z + (base + b) * n_steps + k];
            alive = select(alive & ~(1u << b), alive, step_feasible(step, h));
        }
    }
    if (alive != 0u) {
        record(s, p, base, alive);
    }
}
