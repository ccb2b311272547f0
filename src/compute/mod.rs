//! The sampler's evaluators: the shared data layouts, the WGSL kernels and their wgpu host code.
//! The CPU twins of the kernels are the guidance's own functions
//! ([`crate::guidance::cco::CcoTables::time_to_collision`], [`crate::guidance::thrust`]).

pub mod backend;
pub mod gpu;
pub mod layout;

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
