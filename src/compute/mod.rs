//! The GPU sampler: the shared data layouts, the WGSL kernels and their wgpu host code.
//! A leaf module: it knows tables of f32 rows, not the guidance that fills them (the guidance's
//! `backend` module packs a tick's tables into a [`GpuInput`] and selects from the
//! [`GpuOutput`]; the CPU twins of the kernels are the guidance's CCO test and thrust test).
//!
//! - [`layout`]: the `#[repr(C)]` rows shared with the WGSL kernels;
//! - [`context`]: the wgpu instance, the adapters and the choice among them, [`GpuError`];
//! - [`batch`]: one problem's tables, its results, and a batch's tables concatenated;
//! - [`sampler`]: the device, pipelines and buffers, one submission per batch ([`GpuSampler`]).

pub mod batch;
pub mod context;
pub mod layout;
pub mod sampler;

pub use batch::{GpuInput, GpuOutput};
pub use context::{AdapterReport, GpuError, Info, LimitsReport, adapters, auto_adapter, info};
pub use sampler::GpuSampler;

/// WGSL source of the sampler: the shared types and bindings, the CCO test, the thrust test
/// and the kernels' entry points (`evaluate`: CCO and thrust step 0; `thrust_rest`).
pub const SAMPLER_WGSL: &str = concat!(
    include_str!("../../shaders/types.wgsl"),
    include_str!("../../shaders/cco.wgsl"),
    include_str!("../../shaders/thrust.wgsl"),
    include_str!("../../shaders/sampler.wgsl")
);

/// Every kernel: (name, entry point, source).
pub const KERNELS: [(&str, &str, &str); 2] = [
    ("evaluate", "evaluate", SAMPLER_WGSL),
    ("thrust_rest", "thrust_rest", SAMPLER_WGSL),
];
