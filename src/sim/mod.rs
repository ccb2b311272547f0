//! Local closed-loop simulation: scenarios, the loop itself, what it records, and its outputs
//! (JSON summary, CSV time series, PNG figures).

pub mod calibrate;
pub mod closed_loop;
pub mod cloud_plot;
pub mod hindsight;
pub mod mc_plots;
pub mod montecarlo;
pub mod output;
pub mod plots;
pub mod record;
pub mod runner;
pub mod scenario;
pub mod scenario_file;
pub mod sensing;
pub mod suite;
