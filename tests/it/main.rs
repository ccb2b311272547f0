//! The integration tests, one binary (each file under `tests/` would link the whole crate again):
//! one module per area, mirroring `src/`. Select a module with `cargo test --release --test it
//! -- service::`.
//!
//! Tests that take over 10 s each (end-to-end Monte Carlo and GPU replays) are named `slow_…`:
//! `cargo test --release -- --skip ::slow_` runs the quick part, `cargo test --release --test it
//! -- ::slow_` the slow one. GPU tests ask `common::gpu_available` first: without an adapter
//! they fail unless `CCOGUIDE_ALLOW_NO_GPU=1` (README, *Tests and CI*).

mod common;

mod cli;
mod closed_loop;
mod closed_loop_guidance;
mod control;
mod cpu_gpu_equivalence;
mod deploy;
mod gpu_adapter;
mod gpu_early_exit;
mod guidance_obstacles;
mod guidance_prediction;
mod guidance_select;
mod guidance_thrust;
mod hindsight;
mod math_differentiator;
mod math_filter;
mod math_so3;
mod model_plant;
mod model_vehicle;
mod montecarlo;
mod scenario;
mod service;
mod shaders;
mod sim_plots;
mod viz;
