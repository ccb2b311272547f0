//! Serving [`super::app()`]: `ccoguide serve` ([`serve`]: bind, log the address, answer until
//! SIGINT or SIGTERM, then let the requests in flight finish and return) and a loopback server
//! inside the calling process ([`Loopback`], what `sim` talks HTTP to by default).
//!
//! Both run one accept loop ([`accept_loop`]) over hyper's HTTP/1.1 connection builder, because
//! `axum::serve` exposes none of the limits a network needs ([`super::limits`]): the connection
//! cap is taken at accept (a connection past it is closed at once, counted as
//! `connection_cap`), hyper's header-read timeout closes a connection whose request head does
//! not arrive in time, or that idles that long between requests (counted as `header_timeout`),
//! and every connection is watched for a graceful shutdown.

use std::future::Future;
use std::net::SocketAddr;
use std::sync::Arc;
use std::time::Duration;

use axum::Router;
use hyper_util::rt::{TokioIo, TokioTimer};
use hyper_util::server::graceful::GracefulShutdown;
use hyper_util::service::TowerToHyperService;
use tokio::net::TcpListener;
use tokio::sync::Semaphore;
use tracing::{debug, info, warn};

use super::app::{AppState, ServiceConfig, app};
use super::limits::Limits;
use super::metrics::Metrics;
use crate::viz::live::LiveView;

/// Why the server could not start or stopped with an error.
#[derive(Debug, thiserror::Error)]
pub enum ServeError {
    /// The evaluator asked for cannot open.
    #[error("backend: {0}")]
    Backend(#[from] crate::compute::GpuError),
    /// Binding or serving failed.
    #[error("{0}")]
    Io(#[from] std::io::Error),
    /// The live Foxglove view could not start.
    #[error("{0}")]
    Live(#[from] crate::viz::live::LiveError),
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

/// Whether hyper closed a connection for its header-read timeout.
fn is_header_timeout(e: &hyper::Error) -> bool {
    e.is_timeout()
}

/// Serves `router` on `listener` under `limits` until `shutdown` resolves, then stops
/// accepting, closes idle connections and waits for the requests in flight.
pub async fn accept_loop(
    listener: TcpListener,
    router: Router,
    limits: Limits,
    metrics: Arc<Metrics>,
    shutdown: impl Future<Output = ()>,
) {
    let permits = Arc::new(Semaphore::new(limits.max_connections));
    let graceful = GracefulShutdown::new();
    let mut http = hyper::server::conn::http1::Builder::new();
    http.timer(TokioTimer::new())
        .header_read_timeout(limits.header_timeout);
    tokio::pin!(shutdown);
    loop {
        let accepted = tokio::select! {
            a = listener.accept() => a,
            () = &mut shutdown => break,
        };
        let (stream, peer) = match accepted {
            Ok(a) => a,
            Err(e) => {
                // Out of file descriptors and the like: back off instead of spinning.
                warn!("accept failed: {e}");
                tokio::time::sleep(Duration::from_millis(10)).await;
                continue;
            }
        };
        let Ok(permit) = Arc::clone(&permits).try_acquire_owned() else {
            metrics.reject("connection_cap");
            debug!(%peer, "connection refused: {} open", limits.max_connections);
            drop(stream);
            continue;
        };
        let _ = stream.set_nodelay(true);
        let service = TowerToHyperService::new(router.clone());
        let conn = http.serve_connection(TokioIo::new(stream), service);
        let conn = graceful.watch(conn);
        let metrics = Arc::clone(&metrics);
        tokio::spawn(async move {
            if let Err(e) = conn.await {
                if is_header_timeout(&e) {
                    metrics.reject("header_timeout");
                }
                debug!(%peer, "connection ended: {e}");
            }
            drop(permit);
        });
    }
    drop(listener);
    graceful.shutdown().await;
}

/// Logs a warning when `addr` is reachable from other hosts and no token guards the routes.
fn warn_if_open(addr: &SocketAddr, config: &ServiceConfig) {
    if !addr.ip().is_loopback() && config.token.is_none() {
        warn!(
            %addr,
            "serving on a non-loopback address without authentication: anyone who can reach it can open sessions (use --token-file or CCOGUIDE_TOKEN_FILE, and a TLS reverse proxy)"
        );
    }
}

/// `ccoguide serve`: binds `addr`, calls `on_bound` with the bound address (port 0 picks a
/// free one) and the live view's, serves until SIGINT or SIGTERM, then waits for the requests
/// in flight and stops the evaluator.
pub fn serve(
    addr: SocketAddr,
    config: ServiceConfig,
    on_bound: impl FnOnce(SocketAddr, Option<SocketAddr>),
) -> Result<(), ServeError> {
    warn_if_open(&addr, &config);
    let limits = config.limits;
    let state = AppState::new(config)?;
    let rt = tokio::runtime::Builder::new_multi_thread()
        .enable_all()
        .thread_name("ccoguide-http")
        .build()?;
    rt.block_on(async {
        let listener = TcpListener::bind(addr).await?;
        let bound = listener.local_addr()?;
        info!(addr = %bound, "listening");
        on_bound(bound, state.0.live.as_ref().map(LiveView::addr));
        spawn_sweeper(&state);
        let metrics = Arc::clone(&state.0.metrics);
        accept_loop(
            listener,
            app(state.clone()),
            limits,
            metrics,
            shutdown_signal(),
        )
        .await;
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
        Self::start_with(AppState::new(config)?, app)
    }

    /// Starts the service over `state` with the router `router` builds from it (a test's
    /// extra routes, an embedding program's own), on 127.0.0.1 (a free port).
    pub fn start_with(
        state: AppState,
        router: impl FnOnce(AppState) -> Router,
    ) -> Result<Self, ServeError> {
        let rt = tokio::runtime::Builder::new_multi_thread()
            .worker_threads(2)
            .enable_all()
            .thread_name("ccoguide-loopback")
            .build()?;
        let listener = rt.block_on(TcpListener::bind(("127.0.0.1", 0)))?;
        let addr = listener.local_addr()?;
        let (stop, stopped) = tokio::sync::oneshot::channel::<()>();
        let limits = state.0.config.limits;
        let metrics = Arc::clone(&state.0.metrics);
        let router = router(state.clone());
        let thread = std::thread::Builder::new()
            .name("ccoguide-loopback".into())
            .spawn(move || {
                rt.block_on(async move {
                    spawn_sweeper(&state);
                    accept_loop(listener, router, limits, metrics, async {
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
