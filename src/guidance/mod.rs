//! The robust CCO guidance of paper §4 (eqs (45)–(77), Algorithm 1) on the CPU, the reference
//! the GPU sampler is held to, and its GPU path.
//!
//! - [`params`]: parameters and the three modes of SPEC §3;
//! - [`plausible`]: bounds on reported states and obstacles beyond finiteness;
//! - [`prediction`]: the reference filters' closed-form prediction on the time grid;
//! - [`obstacles`]: obstacle acceleration-bound estimation (56)–(58);
//! - [`cco`]: CCO membership with a sound time discretization, t_col;
//! - [`thrust`]: the rotor-thrust test (64)–(72) with the exact tightening;
//! - [`samples`]: sample sets and their cost order;
//! - [`solver`]: one tick, Algorithm 1 (early exit) or exhaustive, same selection;
//! - [`backend`]: the same tick with every pair on the GPU sampler, and the evaluator that picks
//!   the GPU or the CPU (auto/cpu/gpu, falling back to the CPU);
//! - [`session`]: one vehicle's state between ticks (filters, obstacle trackers, samples);
//! - [`preferred`]: v_pref and heading unwrapping.

pub mod backend;
pub mod cco;
pub mod obstacles;
pub mod params;
pub mod plausible;
pub mod prediction;
pub mod preferred;
pub mod samples;
pub mod session;
pub mod solver;
pub mod thrust;

pub use backend::{Backend, BackendKind, CcoFirst, Evaluator, Used, solve_gpu_batch};
pub use params::{Fallback, GuidanceParams, Mode};
pub use solver::{EvalJob, GuidanceTables};
pub use solver::{Guidance, Outcome, OwnedProblem, Problem, Solution, Target, solve_batch};
