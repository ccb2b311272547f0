//! Runs and live sessions for Foxglove (the viewer robotics engineers replay runs in): one scene
//! per guidance tick, in Foxglove SDK schemas, written to an MCAP file by `sim` and
//! `montecarlo`, or streamed over the Foxglove WebSocket by `serve --foxglove`.
//!
//! - [`scene`]: the topics, frames, colours and messages of one tick ([`scene::TickFrame`] →
//!   [`scene::SceneChannels`]), the same for files and live sessions;
//! - [`recording`]: a run as an MCAP file (its own `foxglove::Context`, LZ4 chunks, log time =
//!   simulation time);
//! - [`live`]: the WebSocket server and one channel set per live session;
//! - [`palette`]: the colours shared with the PNG figures (obstacle *i* looks the same in both).
//!
//! Below `sim` and `service`, above `guidance`: both use it, it uses neither.

pub mod live;
pub mod palette;
pub mod recording;
pub mod scene;

pub use recording::RunRecording;
pub use scene::{CloudClass, SampleCloud, SceneChannels, TickFrame};
