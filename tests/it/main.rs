//! The integration tests, one binary (each file under `tests/` would link the whole crate again):
//! one module per area, mirroring `src/`. Select a module with `cargo test --release --test it
//! -- service::`.

mod common;

mod cli;
mod closed_loop;
mod closed_loop_guidance;
mod control;
mod cpu_gpu_equivalence;
mod guidance_obstacles;
mod guidance_prediction;
mod guidance_select;
mod guidance_thrust;
mod math_differentiator;
mod math_filter;
mod math_so3;
mod model_plant;
mod model_vehicle;
mod montecarlo;
mod scenario;
mod service;
mod shaders;
