//! The guidance service (SPEC §5): the JSON interface and the HTTP server that flight stacks
//! and simulators call every tick.
//!
//! - [`wire`]: the JSON types (solve, sessions, reports);
//! - [`validate`]: what each field may hold, with messages that name the field; the solve and
//!   session requests turned into the library's validated types;
//! - [`convert`]: the library's types as they travel (responses, states, sample sets);
//! - [`host`]: the one session host — the tables cache and every step of a session's life,
//!   for the handlers, the in-process client and the lockstep Monte Carlo;
//! - [`mod@app`]: the axum router, its state and handlers;
//! - [`limits`]: connection, header, body-size and body-rate limits;
//! - [`auth`]: the optional bearer token;
//! - [`dispatch`]: the one evaluator of the server, behind a bounded queue that coalesces
//!   concurrent solves and ticks into one backend call;
//! - [`sessions`]: the session table (TTL, cap);
//! - [`metrics`]: Prometheus text;
//! - [`error`]: the one error shape;
//! - [`openapi`]: the OpenAPI document;
//! - [`server`]: `ccoguide serve` and the loopback server of `sim`;
//! - [`client`]: the session API as the simulator calls it (HTTP or in-process).

pub mod app;
pub mod auth;
pub mod client;
pub mod convert;
pub mod dispatch;
pub mod error;
pub mod host;
pub mod limits;
pub mod metrics;
pub mod openapi;
pub mod server;
pub mod sessions;
pub mod validate;
pub mod wire;

pub use app::{AppState, ServiceConfig, app};
