//! The guidance service (SPEC §5): the JSON interface and the HTTP server that flight stacks
//! and simulators call every tick.
//!
//! - [`wire`]: the JSON types (solve, sessions, reports);
//! - [`validate`]: what each field may hold, with messages that name the field; the solve and
//!   session requests turned into the library's problems;
//! - [`mod@app`]: the axum router, its state and handlers;
//! - [`dispatch`]: the one evaluator of the server, behind a bounded queue that coalesces
//!   concurrent solves and ticks into one backend call;
//! - [`sessions`]: the session table (TTL, cap);
//! - [`metrics`]: Prometheus text;
//! - [`error`]: the one error shape;
//! - [`openapi`]: the OpenAPI document;
//! - [`server`]: `ccoguide serve` and the loopback server of `sim`;
//! - [`client`]: the session API as the simulator calls it (HTTP or in-process).

pub mod app;
pub mod client;
pub mod dispatch;
pub mod error;
pub mod metrics;
pub mod openapi;
pub mod server;
pub mod sessions;
pub mod validate;
pub mod wire;

pub use app::{AppState, ServiceConfig, app};
