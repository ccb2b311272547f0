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

// Eq. (72) at grid step k for target velocity v and heading rank r.
fn step_feasible(v: vec3<f32>, k: u32, r: u32) -> bool {
    let row = pred[k];
    let f = row.accel.xyz + row.accel.w * v + vec3<f32>(0.0, 0.0, params.gravity);
    let fd = row.jerk.xyz + row.jerk.w * v;
    let fdd = row.snap.xyz + row.snap.w * v;
    let big_f = length(f);
    if (big_f <= 1e-6 || f.z <= 0.0 || abs(f.x) >= big_f * SIN_MAX_PITCH) {
        return false;  // the controller's validity test: upright force, pitch below 85 degrees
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
    let thrust = params.mass * big_f;
    for (var i = 0u; i < params.n_rotors; i = i + 1u) {
        let rr = rotors[i];
        let fi = rr.alloc.x * thrust + dot(rr.alloc.yzw, tau);
        if (fi < rr.bounds.x || fi > rr.bounds.y) {
            return false;
        }
    }
    return true;
}

@compute @workgroup_size(64)
fn thrust(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) groups: vec3<u32>) {
    let id = gid.y * groups.x * 64u + gid.x;
    if (id >= params.n_velocity * params.n_heading) {
        return;
    }
    let s = id / params.n_heading;
    let r = id % params.n_heading;
    let v = velocity[s].xyz;
    for (var k = 0u; k < params.n_steps; k = k + 1u) {
        if (!step_feasible(v, k, r)) {
            return;
        }
    }
    atomicMin(&first_heading[s], r);
    atomicAdd(&feasible_pairs[0], 1u);
}
