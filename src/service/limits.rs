//! What keeps a slow or oversized client from holding the service (README, *Deploying*):
//!
//! - **connections**: at most [`Limits::max_connections`] at once; past it a new connection is
//!   closed as soon as it is accepted (refused, not queued), counted as `connection_cap`
//!   ([`super::server`]);
//! - **headers**: a request head not complete within [`Limits::header_timeout`] closes the
//!   connection (hyper's header-read timeout, `header_timeout`). Hyper starts that clock
//!   whenever the connection waits for a request head, so it is also the keep-alive idle
//!   timeout: a connection idle that long between requests is closed;
//! - **body size**: a body over the limit is refused with 413 — a declared `content-length`
//!   before any of the body is read (tower-http's `RequestBodyLimitLayer`), a chunked one as
//!   soon as it passes the limit;
//! - **body rate**: a body must keep arriving at [`Limits::min_body_rate`] bytes/s on average
//!   after a grace of [`Limits::header_timeout`] ([`MinRateBody`]; no tower or hyper layer
//!   bounds a rate: tower-http's body timeout only bounds the gap between two chunks, which a
//!   client sending a byte a second never trips). A slower body is answered 408 and its
//!   connection closed, counted as `slow_body`;
//! - **time**: the request timeout of the service bounds the whole request, evaluation included.

use std::pin::Pin;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::task::{Context, Poll};
use std::time::Duration;

use axum::body::Bytes;
use http_body::{Body, Frame, SizeHint};
use tokio::time::{Instant, Sleep};

/// Connection and body limits of the server.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Limits {
    /// Longest wait for a complete request head, and longest idle time of a kept-alive
    /// connection.
    pub header_timeout: Duration,
    /// Most connections open at once.
    pub max_connections: usize,
    /// Slowest average rate a request body may arrive at after the grace \[bytes/s\].
    pub min_body_rate: u64,
}

impl Default for Limits {
    /// 5 s, 4 096 connections, 64 KiB/s (an 8 MiB body then has 128 s; a tick's 1 kB arrives in
    /// one segment).
    fn default() -> Self {
        Self {
            header_timeout: Duration::from_secs(5),
            max_connections: 4096,
            min_body_rate: 64 << 10,
        }
    }
}

/// Set on a request whose body [`MinRateBody`] cut off (the extractor then answers 408).
#[derive(Clone, Debug, Default)]
pub struct SlowBodyFlag(Arc<AtomicBool>);

impl SlowBodyFlag {
    /// Whether the body was cut off for arriving too slowly.
    #[must_use]
    pub fn is_set(&self) -> bool {
        self.0.load(Ordering::Acquire)
    }
}

/// The error a too-slow body ends with.
#[derive(Debug, thiserror::Error)]
#[error("request body arrived slower than {0} bytes/s")]
pub struct SlowBody(pub u64);

/// A request body that must arrive at `rate` bytes/s on average after `grace`: the `n`-th byte
/// is due by `start + grace + n / rate`; if the next frame has not come by then, the body ends
/// with [`SlowBody`] (and the request's [`SlowBodyFlag`] is set).
pub struct MinRateBody<B> {
    inner: B,
    deadline: Pin<Box<Sleep>>,
    start: Instant,
    grace: Duration,
    rate: u64,
    received: u64,
    flag: SlowBodyFlag,
}

impl<B> MinRateBody<B> {
    /// Wraps `inner`, starting the clock now.
    pub fn new(inner: B, rate: u64, grace: Duration, flag: SlowBodyFlag) -> Self {
        let start = Instant::now();
        Self {
            inner,
            deadline: Box::pin(tokio::time::sleep_until(start + grace)),
            start,
            grace,
            rate: rate.max(1),
            received: 0,
            flag,
        }
    }

    fn due(&self) -> Instant {
        self.start + self.grace + Duration::from_secs_f64(self.received as f64 / self.rate as f64)
    }
}

impl<B> Body for MinRateBody<B>
where
    B: Body<Data = Bytes> + Unpin,
    B::Error: Into<axum::BoxError>,
{
    type Data = Bytes;
    type Error = axum::BoxError;

    fn poll_frame(
        mut self: Pin<&mut Self>,
        cx: &mut Context<'_>,
    ) -> Poll<Option<Result<Frame<Bytes>, Self::Error>>> {
        match Pin::new(&mut self.inner).poll_frame(cx) {
            Poll::Ready(Some(Ok(frame))) => {
                if let Some(data) = frame.data_ref() {
                    self.received += data.len() as u64;
                    let due = self.due();
                    self.deadline.as_mut().reset(due);
                }
                Poll::Ready(Some(Ok(frame)))
            }
            Poll::Ready(Some(Err(e))) => Poll::Ready(Some(Err(e.into()))),
            Poll::Ready(None) => Poll::Ready(None),
            Poll::Pending => match self.deadline.as_mut().poll(cx) {
                Poll::Ready(()) => {
                    self.flag.0.store(true, Ordering::Release);
                    Poll::Ready(Some(Err(Box::new(SlowBody(self.rate)))))
                }
                Poll::Pending => Poll::Pending,
            },
        }
    }

    fn is_end_stream(&self) -> bool {
        self.inner.is_end_stream()
    }

    fn size_hint(&self) -> SizeHint {
        self.inner.size_hint()
    }
}
