//! The GPU sampler: the shared data layouts, the WGSL kernels and their wgpu host code.
//! A leaf module: it knows tables of f32 rows, not the guidance that fills them (the guidance's
//! `backend` module packs a tick's tables into a [`GpuInput`] and selects from the
//! [`GpuOutput`]; the CPU twins of the kernels are the guidance's CCO test and thrust test).
//!
//! - [`layout`]: the `#[repr(C)]` rows shared with the WGSL kernels;
//! - [`context`]: the wgpu instance, the adapters and the choice among them, [`GpuError`];
//! - [`batch`]: one problem's tables, its results, and a batch's layout;
//! - [`shape`]: the kernels' workgroup size and samples per invocation per adapter type;
//! - [`sampler`]: the device, pipelines and buffers, one submission per batch ([`GpuSampler`]):
//!   the early exit ([`GpuSampler::select_batch`]) or every pair
//!   ([`GpuSampler::evaluate_batch`]).

pub mod batch;
pub mod context;
pub mod layout;
pub mod sampler;
pub mod shape;

pub use batch::{EarlyAnswer, EarlyChoice, GpuInput, GpuOutput, ThrustTest};
pub use context::{
    AdapterReport, Crossover, CrossoverPoint, GpuError, Info, LimitsReport, adapters, auto_adapter,
    info,
};
pub use sampler::{GpuSampler, Timing};
pub use shape::{Shape, ShapeKind};

/// WGSL source of the sampler, one module for every kernel: the shared types and bindings, the
/// CCO test, the thrust test, the exhaustive entry points (`evaluate`: CCO and thrust step 0;
/// `thrust_rest`) and the early exit's (`phase1`, `plan_fallback`, `phase2`, `finish`).
pub const SAMPLER_WGSL: &str = concat!(
    include_str!("../../shaders/types.wgsl"),
    include_str!("../../shaders/cco.wgsl"),
    include_str!("../../shaders/thrust.wgsl"),
    include_str!("../../shaders/sampler.wgsl"),
    include_str!("../../shaders/early.wgsl")
);

/// Every kernel: (name, entry point, source).
pub const KERNELS: [(&str, &str, &str); 8] = [
    ("evaluate", "evaluate", SAMPLER_WGSL),
    ("thrust_rest", "thrust_rest", SAMPLER_WGSL),
    ("cco_first", "cco_first", SAMPLER_WGSL),
    ("phase1", "phase1", SAMPLER_WGSL),
    ("plan_fallback", "plan_fallback", SAMPLER_WGSL),
    ("fallback_order", "fallback_order", SAMPLER_WGSL),
    ("phase2", "phase2", SAMPLER_WGSL),
    ("finish", "finish", SAMPLER_WGSL),
];
