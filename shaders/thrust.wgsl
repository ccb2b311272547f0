// Rotor-thrust feasibility of every (velocity, heading) pair over the horizon (paper eq. 72
// with U minus Delta U as per-rotor tightened bounds). CPU twin: guidance::thrust::pair_feasible
// with VelocitySteps (Tilt::from_force, RateParts::body_rates_cs, step_feasible).
// Headings arrive in cost order, so the smallest feasible rank is the first feasible heading.
//
// Three passes: `thrust_first` tests grid step 0 (where the snap and psi'' jump and most pairs
// fail) for every pair, one invocation per THRUST_SAMPLES velocity samples, computing each
// sample's heading-independent part once for all its headings and loading each heading row once
// for all its samples; for every (sample, chunk of 32 headings) with pairs left it appends the
// chunk's bit mask to a survivor list. `survivor_args` sizes the indirect dispatch of
// `thrust_rest`, which scans a survivor's remaining steps, once per step for all the pairs of
// its mask. Results and atomics stay out of the inner loops: on a CPU driver such as lavapipe
// every memory access in a branch costs a loop over the SIMD lanes, taken or not.
// Prepended with types.wgsl.

@group(0) @binding(0) var<uniform> params: Params;
@group(0) @binding(1) var<storage, read> problems: array<ProblemRow>;
@group(0) @binding(2) var<storage, read> sample_problem: array<u32>;       // per sample
@group(0) @binding(3) var<storage, read> velocity: array<vec4<f32>>;       // (v, |v|)
@group(0) @binding(4) var<storage, read> pred: array<PredRow>;             // per grid point
@group(0) @binding(5) var<storage, read> heading: array<vec4<f32>>;        // rank * n_steps + k: (cos, sin, rate, accel)
@group(0) @binding(6) var<storage, read> rotors: array<RotorRow>;
@group(0) @binding(7) var<storage, read_write> first_heading: array<atomic<u32>>; // per sample: min feasible rank
@group(0) @binding(8) var<storage, read_write> feasible_pairs: array<atomic<u32>>; // per problem
@group(0) @binding(9) var<storage, read_write> survivors: array<vec4<u32>>;       // (sample, first rank, mask, 0)
@group(0) @binding(10) var<storage, read_write> counters: array<atomic<u32>>;     // [0] survivors
@group(0) @binding(11) var<storage, read_write> dispatch: array<u32>;             // indirect args (x, y, z)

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
    atomicMin(&first_heading[s], base + firstTrailingBit(mask));
    atomicAdd(&feasible_pairs[p], countOneBits(mask));
}

// Pass 1: grid step 0 of every pair, one invocation per THRUST_SAMPLES velocity samples of one
// problem.
@compute @workgroup_size(WORKGROUP)
fn thrust_first(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) groups: vec3<u32>) {
    let s0 = invocation(gid, groups) * THRUST_SAMPLES;
    if (s0 >= params.n_samples) {
        return;
    }
    let p = sample_problem[s0];
    let pr = problems[p];
    // A problem without the thrust test.
    if (pr.samples.z == 0u) {
        return;
    }
    load_vehicle(pr);
    var step0: array<array<vec4<f32>, 2>, THRUST_SAMPLES>;
    var live: array<bool, THRUST_SAMPLES>;
    for (var j = 0u; j < THRUST_SAMPLES; j = j + 1u) {
        step0[j] = velocity_step(pr, velocity[s0 + j].xyz, pr.bases.x);
        // Padding past the problem's samples takes no part.
        live[j] = step0[j][1].w != 0.0 && s0 + j < pr.samples.x + pr.samples.y;
    }
    let n_heading = pr.counts.x;
    let n_steps = pr.counts.z;
    for (var base = 0u; base < n_heading; base = base + 32u) {
        var mask: array<u32, THRUST_SAMPLES>;
        let end = min(base + 32u, n_heading);
        for (var r = base; r < end; r = r + 1u) {
            let h = heading[pr.bases.z + r * n_steps];
            let bit = 1u << (r - base);
            for (var j = 0u; j < THRUST_SAMPLES; j = j + 1u) {
                mask[j] = select(mask[j], mask[j] | bit, step_feasible(step0[j], h));
            }
        }
        for (var j = 0u; j < THRUST_SAMPLES; j = j + 1u) {
            if (live[j] && mask[j] != 0u) {
                let slot = atomicAdd(&counters[0], 1u);
                if (slot < params.capacity) {
                    survivors[slot] = vec4<u32>(s0 + j, base, mask[j], 0u);
                }
            }
        }
    }
}

// Pass 2: the indirect dispatch size of pass 3 (workgroups of 64 over x and y).
@compute @workgroup_size(1)
fn survivor_args() {
    let n = min(atomicLoad(&counters[0]), params.capacity);
    let g = (n + WORKGROUP - 1u) / WORKGROUP;
    let x = min(g, 65535u);
    dispatch[0] = x;
    dispatch[1] = select(1u, (g + x - 1u) / x, x > 0u);
    dispatch[2] = 1u;
}

// Pass 3: grid steps 1 ... K of a survivor's pairs, the heading-independent part once per step
// for all of them, until none is left.
@compute @workgroup_size(WORKGROUP)
fn thrust_rest(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) groups: vec3<u32>) {
    let id = invocation(gid, groups);
    if (id >= min(atomicLoad(&counters[0]), params.capacity)) {
        return;
    }
    let entry = survivors[id];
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
