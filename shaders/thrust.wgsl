// Rotor-thrust feasibility of every (velocity, heading) pair over the horizon (paper eq. 72
// with U minus Delta U as per-rotor tightened bounds). CPU twin: guidance::thrust::pair_feasible
// with VelocitySteps (Tilt::from_force, RateParts::body_rates_cs, step_feasible).
// Headings arrive in cost order, so the smallest feasible rank is the first feasible heading.
// Prepended with types.wgsl.

@group(0) @binding(0) var<uniform> params: Params;
@group(0) @binding(1) var<storage, read> velocity: array<vec4<f32>>;       // (v, |v|)
@group(0) @binding(2) var<storage, read> pred: array<PredRow>;             // per k
@group(0) @binding(3) var<storage, read> heading: array<vec4<f32>>;        // rank * n_steps + k: (cos, sin, rate, accel)
@group(0) @binding(4) var<storage, read> rotors: array<RotorRow>;
@group(0) @binding(5) var<storage, read_write> first_heading: array<atomic<u32>>; // per sample: min feasible rank
@group(0) @binding(6) var<storage, read_write> feasible_pairs: array<atomic<u32>>; // [0]
@group(0) @binding(7) var<storage, read_write> early_steps: array<vec4<f32>>;     // 2 per (sample, early step)

// Grid steps whose heading-independent part pass 1 computes once per velocity sample.
const EARLY_STEPS: u32 = 4u;

// The heading-independent part of the predicted command at grid step k for target velocity v
// (CPU twin: guidance::thrust::velocity_step): (thrust, qx, qy, qdx) and (qdy, z, zd, valid).
fn velocity_step(v: vec3<f32>, k: u32) -> array<vec4<f32>, 2> {
    let row = pred[k];
    let f = row.accel.xyz + row.accel.w * v + vec3<f32>(0.0, 0.0, params.gravity);
    let fd = row.jerk.xyz + row.jerk.w * v;
    let fdd = row.snap.xyz + row.snap.w * v;
    let big_f = length(f);
    if (big_f <= 1e-6 || f.z <= 0.0 || abs(f.x) >= big_f * SIN_MAX_PITCH) {
        // The controller's validity test: upright force, pitch below 85 degrees.
        return array<vec4<f32>, 2>(vec4<f32>(0.0), vec4<f32>(0.0));
    }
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
    return array<vec4<f32>, 2>(vec4<f32>(params.mass * big_f, qx, qy, qdx), vec4<f32>(qdy, z, zd, 1.0));
}

// Eq. (72) at one grid step from the heading-independent part `p` and heading rank r.
fn step_feasible(p: array<vec4<f32>, 2>, k: u32, r: u32) -> bool {
    if (p[1].w == 0.0) {
        return false;
    }
    let thrust = p[0].x;
    let qx = p[0].y;
    let qy = p[0].z;
    let qdx = p[0].w;
    let qdy = p[1].x;
    let z = p[1].y;
    let zd = p[1].z;
    // RateParts::body_rates_cs
    let h = heading[r * params.n_steps + k];
    let cp = h.x;
    let sp = h.y;
    let omega = vec3<f32>(cp * qx + sp * qy, -sp * qx + cp * qy, z + h.z);
    let ux = qdx + h.z * qy;
    let uy = qdy - h.z * qx;
    let omega_dot = vec3<f32>(cp * ux + sp * uy, -sp * ux + cp * uy, zd + h.w);
    // step_feasible: tau = J w' - (J w) x w, rotor thrusts from the inverse allocation.
    let j0 = params.inertia[0].xyz;
    let j1 = params.inertia[1].xyz;
    let j2 = params.inertia[2].xyz;
    let h_b = vec3<f32>(dot(j0, omega), dot(j1, omega), dot(j2, omega));
    let tau = vec3<f32>(dot(j0, omega_dot), dot(j1, omega_dot), dot(j2, omega_dot)) - cross(h_b, omega);
    for (var i = 0u; i < params.n_rotors; i = i + 1u) {
        let rr = rotors[i];
        let fi = rr.alloc.x * thrust + dot(rr.alloc.yzw, tau);
        if (fi < rr.bounds.x || fi > rr.bounds.y) {
            return false;
        }
    }
    return true;
}

// Pass 1: the first EARLY_STEPS heading-independent parts of every velocity sample, shared by
// all its heading samples (most pairs fail within them: the snap and psi'' jump at 0+).
@compute @workgroup_size(64)
fn velocity_steps(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) groups: vec3<u32>) {
    let id = gid.y * groups.x * 64u + gid.x;
    let early = min(EARLY_STEPS, params.n_steps);
    if (id >= params.n_velocity * early) {
        return;
    }
    let s = id / early;
    let k = id % early;
    let p = velocity_step(velocity[s].xyz, k);
    early_steps[2u * id] = p[0];
    early_steps[2u * id + 1u] = p[1];
}

// Pass 2: every (velocity, heading rank) pair over the grid, stopping at its first violated
// step; the smallest feasible rank per velocity is its first feasible heading.
@compute @workgroup_size(64)
fn thrust(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) groups: vec3<u32>) {
    let id = gid.y * groups.x * 64u + gid.x;
    if (id >= params.n_velocity * params.n_heading) {
        return;
    }
    let s = id / params.n_heading;
    let r = id % params.n_heading;
    let v = velocity[s].xyz;
    let early = min(EARLY_STEPS, params.n_steps);
    for (var k = 0u; k < params.n_steps; k = k + 1u) {
        var p: array<vec4<f32>, 2>;
        if (k < early) {
            let e = 2u * (s * early + k);
            p = array<vec4<f32>, 2>(early_steps[e], early_steps[e + 1u]);
        } else {
            p = velocity_step(v, k);
        }
        if (!step_feasible(p, k, r)) {
            return;
        }
    }
    atomicMin(&first_heading[s], r);
    atomicAdd(&feasible_pairs[0], 1u);
}
