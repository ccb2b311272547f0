//! # ccoguide
//!
//! Robust Continuous Control Obstacles (CCO) guidance over an integral sliding-mode controller
//! for underactuated multirotors, after Ricardo Jr & Santos, *Drones* 2023, 7, 611 ("the paper";
//! equation numbers in the docs are the paper's).
//!
//! The crate is laid out as the flight stack is:
//!
//! - [`math`]: SO(3) representations, the reference filters with exact propagation, the
//!   sliding-mode differentiator;
//! - [`model`]: vehicle parameters and presets, the 6-DOF plant, disturbances;
//! - [`control`]: position law with disturbance observer → attitude command generator →
//!   integral sliding-mode attitude law → allocation;
//! - [`guidance`]: the robust CCO guidance (prediction, obstacles, CCO, thrust test, Algorithm 1,
//!   sessions);
//! - [`compute`]: data layouts and WGSL kernels of the GPU sampler;
//! - [`service`]: the JSON interface (solve request/response and their validation);
//! - [`sim`]: scenarios, the closed loop, its records and plots;
//! - [`viz`]: runs and live sessions as Foxglove scenes (MCAP files, the WebSocket).
//!
//! Units are SI throughout; frames are explicit in names (`_r` reference frame, `_b` body frame,
//! `d_br` for D^{b/r}).

#![warn(missing_docs)]

pub mod compute;
pub mod control;
pub mod error;
pub mod guidance;
pub mod math;
pub mod model;
pub mod service;
pub mod sim;
pub mod viz;
