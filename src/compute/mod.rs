//! The sampler's evaluators: the shared data layouts, the WGSL kernels and their wgpu host code.
//! The CPU twins of the kernels are the guidance's own functions
//! ([`crate::guidance::cco::CcoTables::time_to_collision`], [`crate::guidance::thrust`]).

pub mod backend;
pub mod gpu;
pub mod layout;

/// WGSL source of the CCO kernel (types prepended).
pub const CCO_WGSL: &str = concat!(
    include_str!("../../shaders/types.wgsl"),
    include_str!("../../shaders/cco.wgsl")
);

/// WGSL source of the thrust kernel (types prepended).
pub const THRUST_WGSL: &str = concat!(
    include_str!("../../shaders/types.wgsl"),
    include_str!("../../shaders/thrust.wgsl")
);

/// Every kernel: (name, entry point, source).
pub const KERNELS: [(&str, &str, &str); 4] = [
    ("cco", "cco", CCO_WGSL),
    ("thrust_first", "thrust_first", THRUST_WGSL),
    ("survivor_args", "survivor_args", THRUST_WGSL),
    ("thrust_rest", "thrust_rest", THRUST_WGSL),
];
