//! The service's metrics in the Prometheus / OpenMetrics text exposition (`GET /metrics`),
//! through the `prometheus-client` crate:
//!
//! | name | type | labels | what |
//! | --- | --- | --- | --- |
//! | `ccoguide_requests_total` | counter | `route`, `status` | requests answered |
//! | `ccoguide_request_duration_seconds` | histogram | `route` | time from request to response |
//! | `ccoguide_batch_size` | histogram | | problems per backend call |
//! | `ccoguide_backend_calls_total` | counter | `backend` | backend calls (`cpu`, `gpu`) |
//! | `ccoguide_queue_depth` | gauge | | jobs waiting for the evaluator |
//! | `ccoguide_sessions_live` | gauge | | live sessions |
//! | `ccoguide_rejections_total` | counter | `reason` | `queue_full`, `session_cap`, `bad_request`, `payload_too_large`, `unsupported_media_type`, `empty_rotor_band`, `timeout`, `internal` |
//! | `ccoguide_gpu_fallbacks_total` | counter | | backend calls answered on the CPU although a GPU is configured |
//! | `ccoguide_sessions_expired_total` | counter | | sessions dropped after their TTL |

use prometheus_client::encoding::EncodeLabelSet;
use prometheus_client::metrics::counter::Counter;
use prometheus_client::metrics::family::Family;
use prometheus_client::metrics::gauge::Gauge;
use prometheus_client::metrics::histogram::{Histogram, exponential_buckets};
use prometheus_client::registry::Registry;

/// Labels of a request.
#[derive(Clone, Debug, Hash, PartialEq, Eq, EncodeLabelSet)]
pub struct RouteStatus {
    /// The matched route (`/v1/solve`, `/v1/sessions/{id}/tick`, …; `unmatched` otherwise).
    pub route: String,
    /// HTTP status code.
    pub status: u16,
}

/// Labels by route.
#[derive(Clone, Debug, Hash, PartialEq, Eq, EncodeLabelSet)]
pub struct RouteLabel {
    /// The matched route.
    pub route: String,
}

/// Labels by reason.
#[derive(Clone, Debug, Hash, PartialEq, Eq, EncodeLabelSet)]
pub struct ReasonLabel {
    /// Why a request was refused.
    pub reason: String,
}

/// Labels by outcome.
#[derive(Clone, Debug, Hash, PartialEq, Eq, EncodeLabelSet)]
pub struct OutcomeLabel {
    /// `collision_free`, `max_time_to_collision` or `no_feasible_sample`.
    pub outcome: String,
}

/// Labels by backend.
#[derive(Clone, Debug, Hash, PartialEq, Eq, EncodeLabelSet)]
pub struct BackendLabel {
    /// `cpu` or `gpu`.
    pub backend: String,
}

type HistogramFamily<L> = Family<L, Histogram, fn() -> Histogram>;

fn latency_histogram() -> Histogram {
    // 50 µs … 13 s in factors of 2.
    Histogram::new(exponential_buckets(5e-5, 2.0, 19))
}

/// Every metric of the service, registered once.
#[derive(Debug)]
pub struct Metrics {
    registry: Registry,
    /// Requests by route and status.
    pub requests: Family<RouteStatus, Counter>,
    /// Request latency by route \[s\].
    pub latency: HistogramFamily<RouteLabel>,
    /// Problems per backend call.
    pub batch_size: Histogram,
    /// Backend calls by backend.
    pub backend_calls: Family<BackendLabel, Counter>,
    /// Jobs waiting for the evaluator.
    pub queue_depth: Gauge,
    /// Live sessions.
    pub sessions_live: Gauge,
    /// Refusals by reason.
    pub rejections: Family<ReasonLabel, Counter>,
    /// Backend calls answered on the CPU although a GPU is configured.
    pub gpu_fallbacks: Counter,
    /// Sessions dropped after their TTL.
    pub sessions_expired: Counter,
    /// Problems answered (solves and ticks), by outcome.
    pub outcomes: Family<OutcomeLabel, Counter>,
    /// Problems whose samples certified nothing and that were solved again with their
    /// escalation (`samples.escalate`).
    pub escalations: Counter,
}

impl Default for Metrics {
    fn default() -> Self {
        let mut registry = Registry::with_prefix("ccoguide");
        let requests = Family::<RouteStatus, Counter>::default();
        let latency: HistogramFamily<RouteLabel> = Family::new_with_constructor(latency_histogram);
        let batch_size = Histogram::new(exponential_buckets(1.0, 2.0, 11));
        let backend_calls = Family::<BackendLabel, Counter>::default();
        let queue_depth = Gauge::default();
        let sessions_live = Gauge::default();
        let rejections = Family::<ReasonLabel, Counter>::default();
        let gpu_fallbacks = Counter::default();
        let sessions_expired = Counter::default();
        let outcomes = Family::<OutcomeLabel, Counter>::default();
        let escalations = Counter::default();
        registry.register(
            "requests",
            "Requests answered, by route and status",
            requests.clone(),
        );
        registry.register(
            "request_duration_seconds",
            "Time from request to response, by route",
            latency.clone(),
        );
        registry.register(
            "batch_size",
            "Problems per backend call (coalesced solves and ticks)",
            batch_size.clone(),
        );
        registry.register(
            "backend_calls",
            "Backend calls, by backend",
            backend_calls.clone(),
        );
        registry.register(
            "queue_depth",
            "Jobs waiting for the evaluator",
            queue_depth.clone(),
        );
        registry.register("sessions_live", "Live sessions", sessions_live.clone());
        registry.register(
            "rejections",
            "Requests refused, by reason",
            rejections.clone(),
        );
        registry.register(
            "gpu_fallbacks",
            "Backend calls answered on the CPU although a GPU is configured",
            gpu_fallbacks.clone(),
        );
        registry.register(
            "sessions_expired",
            "Sessions dropped after their idle TTL",
            sessions_expired.clone(),
        );
        registry.register(
            "outcomes",
            "Problems answered (solves and ticks), by outcome",
            outcomes.clone(),
        );
        registry.register(
            "escalations",
            "Problems whose samples certified nothing and that were solved again with samples.escalate times more",
            escalations.clone(),
        );
        Self {
            registry,
            requests,
            latency,
            batch_size,
            backend_calls,
            queue_depth,
            sessions_live,
            rejections,
            gpu_fallbacks,
            sessions_expired,
            outcomes,
            escalations,
        }
    }
}

impl Metrics {
    /// Counts an answer: its outcome, and whether it was escalated.
    pub fn count_answer(&self, solution: &crate::guidance::Solution) {
        self.outcomes
            .get_or_create(&OutcomeLabel {
                outcome: solution.outcome.name().to_owned(),
            })
            .inc();
        if solution.escalated {
            self.escalations.inc();
        }
    }

    /// Counts a refusal.
    pub fn reject(&self, reason: &str) {
        self.rejections
            .get_or_create(&ReasonLabel {
                reason: reason.to_owned(),
            })
            .inc();
    }

    /// The text exposition.
    #[must_use]
    pub fn encode(&self) -> String {
        let mut out = String::new();
        prometheus_client::encoding::text::encode(&mut out, &self.registry)
            .expect("writing to a String cannot fail");
        out
    }
}
