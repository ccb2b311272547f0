//! Live sessions in Foxglove (`serve --foxglove ADDR`): the SDK's WebSocket server next to the
//! HTTP one, on its own `foxglove::Context`; each session's ticks under `/sessions/{id}/…`, the
//! same messages as a run's file ([`super::scene`]). A session's channels close when it ends
//! or expires (clients see them unadvertised). With no client connected a tick costs one
//! check ([`SceneChannels::watched`]).

use std::net::SocketAddr;
use std::sync::Arc;

use foxglove::{Context, WebSocketServerHandle};

use super::scene::{SceneChannels, TickFrame};

/// Why the live view could not start.
#[derive(Debug, thiserror::Error)]
#[error("cannot start the Foxglove WebSocket server on {addr}: {reason}")]
pub struct LiveError {
    /// The address asked for.
    pub addr: String,
    /// The cause.
    pub reason: String,
}

/// The live view: the WebSocket server and the context every session's channels live in.
pub struct LiveView {
    context: Arc<Context>,
    server: Option<WebSocketServerHandle>,
    addr: SocketAddr,
}

impl std::fmt::Debug for LiveView {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("LiveView")
            .field("addr", &self.addr)
            .finish_non_exhaustive()
    }
}

impl LiveView {
    /// Starts the server on `addr` (port 0: a free one), on the SDK's own runtime (call it
    /// outside an async context).
    pub fn start_blocking(addr: SocketAddr) -> Result<Self, LiveError> {
        let context = Context::new();
        let server = context
            .websocket_server()
            .name("ccoguide")
            .bind(addr.ip().to_string(), addr.port())
            .start_blocking()
            .map_err(|e| LiveError {
                addr: addr.to_string(),
                reason: e.to_string(),
            })?;
        let bound = SocketAddr::new(addr.ip(), server.port());
        Ok(Self {
            context,
            server: Some(server),
            addr: bound,
        })
    }

    /// The bound address.
    #[must_use]
    pub fn addr(&self) -> SocketAddr {
        self.addr
    }

    /// Connected clients.
    #[must_use]
    pub fn clients(&self) -> usize {
        self.server
            .as_ref()
            .map_or(0, WebSocketServerHandle::client_count)
    }

    /// The channels of session `id`, closed when the returned scene is dropped.
    #[must_use]
    pub fn session(&self, id: &str) -> SessionScene {
        SessionScene(SceneChannels::new(
            &self.context,
            &format!("/sessions/{id}"),
        ))
    }
}

impl Drop for LiveView {
    fn drop(&mut self) {
        if let Some(s) = self.server.take() {
            // Stops accepting and closes the clients; the SDK finishes on its own runtime.
            drop(s.stop());
        }
    }
}

/// One live session's channels; dropping it closes them.
#[derive(Debug)]
pub struct SessionScene(SceneChannels);

impl SessionScene {
    /// Whether a connected client subscribed to any of them (else a tick costs nothing more).
    #[must_use]
    pub fn watched(&self) -> bool {
        self.0.watched()
    }

    /// Publishes one tick.
    pub fn tick(&mut self, frame: &TickFrame<'_>) {
        self.0.tick(frame);
    }
}

impl Drop for SessionScene {
    fn drop(&mut self) {
        self.0.close();
    }
}
