// Shared types of the sampler kernels: keep in sync with src/compute/layout.rs.
// f32 only (lavapipe advertises f64, but its f64 sin and exp return wrong values).

struct Params {
    n_velocity: u32,
    n_heading: u32,
    n_obstacles: u32,
    n_steps: u32,        // grid points K + 1
    step: f32,           // grid step [s]
    gravity: f32,        // [m/s^2]
    mass: f32,           // [kg]
    n_rotors: u32,
    inertia: array<vec4<f32>, 3>,  // rows of J_b (w unused) [kg m^2]
};

// One obstacle at one grid point: (d, rho+) with p = g0 v + d, and slope.x = L_k - g1 |v|.
struct ObstacleRow {
    offset_radius: vec4<f32>,
    slope: vec4<f32>,
};

// The prediction at one grid point: xyz free response, w gain to the target velocity.
struct PredRow {
    accel: vec4<f32>,
    jerk: vec4<f32>,
    snap: vec4<f32>,
};

// One rotor: its row of the inverse allocation and its tightened bounds (lo, hi).
struct RotorRow {
    alloc: vec4<f32>,
    bounds: vec4<f32>,
};

const NONE: u32 = 0xffffffffu;
// sin(85 degrees): the largest pitch command the controller accepts (control::command::MAX_PITCH).
const SIN_MAX_PITCH: f32 = 0.9961947;
