//! Data layouts shared with the WGSL kernels — **keep in sync with `shaders/types.wgsl`**.
//!
//! Every struct is `#[repr(C)]`, `Pod`, made of `f32`/`u32` and `[f32; 4]` (no bare `vec3` in
//! storage: it would hide padding), so its size and field offsets equal the WGSL struct's; the
//! sizes are pinned below and checked against naga's layout of the shaders in
//! `tests/shaders.rs`. The per-tick tables are computed on the CPU in f64 (the guidance's own
//! tables) and converted to f32 here.

use bytemuck::{Pod, Zeroable};

/// "No value" in u32 outputs (no flagged interval, no feasible heading).
pub const NONE: u32 = u32::MAX;

/// Per-dispatch constants (`Params` in WGSL, a uniform).
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq, Pod, Zeroable)]
pub struct GpuParams {
    /// Velocity samples.
    pub n_velocity: u32,
    /// Heading samples.
    pub n_heading: u32,
    /// Obstacles.
    pub n_obstacles: u32,
    /// Grid points K + 1.
    pub n_steps: u32,
    /// Grid step Δ [s].
    pub step: f32,
    /// Gravity g [m/s²].
    pub gravity: f32,
    /// Mass m [kg].
    pub mass: f32,
    /// Rotors n_r.
    pub n_rotors: u32,
    /// Inertia J_b rows (w unused) [kg·m²].
    pub inertia: [[f32; 4]; 3],
}

/// One obstacle at one grid point (`ObstacleRow`): `offset_radius` = (d = r̂_free − r_i − δ v_i,
/// ρ⁺) [m], `slope.x` = L_k without the g1‖v‖ term [m/s].
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq, Pod, Zeroable)]
pub struct ObstacleRow {
    /// (d.x, d.y, d.z, ρ⁺) [m].
    pub offset_radius: [f32; 4],
    /// (L_k, 0, 0, 0) [m/s].
    pub slope: [f32; 4],
}

/// The prediction at one grid point (`PredRow`): xyz the free response, w the gain, of the
/// acceleration [m/s²], jerk [m/s³] and snap [m/s⁴].
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq, Pod, Zeroable)]
pub struct PredRow {
    /// Acceleration (free, gain).
    pub accel: [f32; 4],
    /// Jerk (free, gain).
    pub jerk: [f32; 4],
    /// Snap (free, gain).
    pub snap: [f32; 4],
}

/// One rotor (`RotorRow`): its row of Γ⁻¹ and its tightened bounds (lo, hi, 0, 0) [N].
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq, Pod, Zeroable)]
pub struct RotorRow {
    /// Row of Γ⁻¹ (or Γ⁺): (f, τx, τy, τz) coefficients.
    pub alloc: [f32; 4],
    /// (f_i⁻ + m_i, f_i⁺ − m_i, 0, 0) [N].
    pub bounds: [f32; 4],
}

const _: () = assert!(size_of::<GpuParams>() == 80);
const _: () = assert!(size_of::<ObstacleRow>() == 32);
const _: () = assert!(size_of::<PredRow>() == 48);
const _: () = assert!(size_of::<RotorRow>() == 32);

/// The WGSL struct names and the Rust sizes they must have (for the naga layout test).
pub const LAYOUTS: [(&str, usize); 4] = [
    ("Params", size_of::<GpuParams>()),
    ("ObstacleRow", size_of::<ObstacleRow>()),
    ("PredRow", size_of::<PredRow>()),
    ("RotorRow", size_of::<RotorRow>()),
];
