//! Serving [`super::app()`]: `ccoguide serve` ([`serve`]: bind, log the address, answer until
//! SIGINT or SIGTERM, then let the requests in flight finish and return) and a loopback server
//! inside the calling process ([`Loopback`], what `sim` talks HTTP to by default).

use std::net::SocketAddr;
use std::time::Duration;

use tokio::net::TcpListener;
use tracing::info;

use super::app::{AppState, ServiceConfig, app};

/// Why the server could not start or stopped with an error.
#[derive(Debug, thiserror::Error)]
pub enum ServeError {
    /// The evaluator asked for cannot open.
    #[error("backend: {0}")]
    Backend(#[from] crate::compute::GpuError),
    /// Binding or serving failed.
    #[error("{0}")]
    Io(#[from] std::io::Error),
}

/// Drops expired sessions every second while the server runs.
fn spawn_sweeper(state: &AppState) {
    let state = state.clone();
    tokio::spawn(async move {
        let mut every = tokio::time::interval(Duration::from_secs(1));
        loop {
            every.tick().await;
            state.0.sessions.sweep();
        }
    });
}

async fn shutdown_signal() {
    let ctrl_c = async {
        let _ = tokio::signal::ctrl_c().await;
    };
    #[cfg(unix)]
    let term = async {
        match tokio::signal::unix::signal(tokio::signal::unix::SignalKind::terminate()) {
            Ok(mut s) => {
                s.recv().await;
            }
            Err(_) => std::future::pending::<()>().await,
        }
    };
    #[cfg(not(unix))]
    let term = std::future::pending::<()>();
    tokio::select! {
        () = ctrl_c => info!("SIGINT: finishing the requests in flight"),
        () = term => info!("SIGTERM: finishing the requests in flight"),
    }
}

/// `ccoguide serve`: binds `addr`, calls `on_bound` with the bound address (port 0 picks a
/// free one), serves until SIGINT or SIGTERM, then waits for the requests in flight and stops
/// the evaluator.
pub fn serve(
    addr: SocketAddr,
    config: ServiceConfig,
    on_bound: impl FnOnce(SocketAddr),
) -> Result<(), ServeError> {
    let state = AppState::new(config)?;
    let rt = tokio::runtime::Builder::new_multi_thread()
        .enable_all()
        .thread_name("ccoguide-http")
        .build()?;
    rt.block_on(async {
        let listener = TcpListener::bind(addr).await?;
        let bound = listener.local_addr()?;
        info!(addr = %bound, "listening");
        on_bound(bound);
        spawn_sweeper(&state);
        axum::serve(listener, app(state.clone()))
            .with_graceful_shutdown(shutdown_signal())
            .await?;
        Ok::<(), std::io::Error>(())
    })?;
    state.0.dispatcher.shutdown();
    info!("stopped");
    Ok(())
}

/// A service on a loopback port inside this process, on its own threads; stopped (in-flight
/// requests finished) when dropped.
#[derive(Debug)]
pub struct Loopback {
    addr: SocketAddr,
    stop: Option<tokio::sync::oneshot::Sender<()>>,
    thread: Option<std::thread::JoinHandle<()>>,
}

impl Loopback {
    /// Starts the service on 127.0.0.1 (a free port).
    pub fn start(config: ServiceConfig) -> Result<Self, ServeError> {
        let state = AppState::new(config)?;
        let rt = tokio::runtime::Builder::new_multi_thread()
            .worker_threads(2)
            .enable_all()
            .thread_name("ccoguide-loopback")
            .build()?;
        let listener = rt.block_on(TcpListener::bind(("127.0.0.1", 0)))?;
        let addr = listener.local_addr()?;
        let (stop, stopped) = tokio::sync::oneshot::channel::<()>();
        let thread = std::thread::Builder::new()
            .name("ccoguide-loopback".into())
            .spawn(move || {
                rt.block_on(async move {
                    spawn_sweeper(&state);
                    let _ = axum::serve(listener, app(state))
                        .with_graceful_shutdown(async {
                            let _ = stopped.await;
                        })
                        .await;
                });
            })?;
        Ok(Self {
            addr,
            stop: Some(stop),
            thread: Some(thread),
        })
    }

    /// The bound address.
    #[must_use]
    pub fn addr(&self) -> SocketAddr {
        self.addr
    }

    /// `http://127.0.0.1:PORT`.
    #[must_use]
    pub fn url(&self) -> String {
        format!("http://{}", self.addr)
    }
}

impl Drop for Loopback {
    fn drop(&mut self) {
        if let Some(s) = self.stop.take() {
            let _ = s.send(());
        }
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}
