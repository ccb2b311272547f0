//! The vehicle and its environment: parameters and presets, the 6-DOF rigid-body plant and its
//! integrator, and the disturbances (paper §2.1).

pub mod disturbance;
pub mod plant;
pub mod vehicle;
