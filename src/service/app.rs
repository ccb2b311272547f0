//! The HTTP service (SPEC §5): [`app()`] builds the router over an [`AppState`], testable without
//! a socket (`tower::ServiceExt::oneshot`) or served by [`super::server::serve`].
//!
//! Every route answers JSON; errors have the one shape of [`super::error`]. Bodies must be
//! `application/json` (415 otherwise), at most `body_limit` bytes (413, a declared length
//! before any of the body is read) and arrive at the minimum rate of [`super::limits`] (408).
//! With a token ([`super::auth`]) every `/v1/*` route needs it (401). Each request is logged at
//! info (route, status, latency; never a header) and counted in the metrics; a request that
//! takes longer than `request_timeout` is answered 503 `timeout` (a session tick cut short this
//! way leaves its session unchanged: ticks commit only after their answer). A panic in a
//! handler becomes a logged 500 and the server goes on.
//!
//! The handlers only adapt HTTP to the [`SessionHost`], which runs every session step, and to
//! the [`Dispatcher`], which evaluates.

use std::sync::Arc;
use std::time::{Duration, Instant};

use axum::Router;
use axum::body::{Body, Bytes};
use axum::extract::{DefaultBodyLimit, FromRequest, MatchedPath, Path, Request, State};
use axum::http::{StatusCode, header};
use axum::middleware::{self, Next};
use axum::response::{IntoResponse, Response};
use axum::routing::{get, post};
use serde::de::DeserializeOwned;
use tracing::{error, info};

use super::auth::{BearerToken, protected};
use super::convert::solve_response;
use super::dispatch::{DispatchConfig, Dispatcher};
use super::error::{ApiError, ErrorBody, RequestError};
use super::host::{SessionHost, SolveJob};
use super::limits::{Limits, MinRateBody, SlowBodyFlag};
use super::metrics::{Metrics, RouteLabel, RouteStatus};
use super::sessions::SessionStore;
use super::validate::{MAX_REQUEST_HEADINGS, MAX_REQUEST_OBSTACLES, MAX_REQUEST_VELOCITIES};
use super::wire::{
    BatchItem, CreateSessionRequest, Health, InfoResponse, LimitsDto, QueueDto, SessionCreated,
    SessionTickRequest, SessionView, SessionsDto, SolveRequest, SolveResponse, TickResponse,
};
use crate::guidance::backend::{BackendKind, Evaluator};
use crate::guidance::prediction::MAX_GRID_STEPS;
use crate::guidance::samples::MAX_BRIDGE;
use crate::viz::live::LiveView;

/// Work in a handler (obstacle differentiator steps, samples drawn) above which it runs under
/// `block_in_place`, so that the async worker's other connections move to another thread.
const BLOCKING_WORK: f64 = 100_000.0;

/// Whether preparing `req` draws enough samples to count as blocking work.
fn large(req: &SolveRequest) -> bool {
    let count = |c: &Option<super::wire::CountOrList<[f64; 3]>>| {
        c.as_ref().map_or(0, |c| match c {
            super::wire::CountOrList::Count(n) => *n,
            super::wire::CountOrList::List(v) => v.len(),
        })
    };
    let preset = req.samples.preset.unwrap_or_default().spec();
    let drawn = req
        .samples
        .velocity
        .as_ref()
        .map_or(preset.velocity.len(), |_| count(&req.samples.velocity))
        + req.samples.local.unwrap_or(preset.local);
    drawn as f64 > BLOCKING_WORK / 10.0
}

/// Most requests in one `/v1/solve/batch`.
pub const MAX_BATCH_REQUESTS: usize = 256;
/// Most pair-steps of one `/v1/solve/batch` (four times one request's
/// [`super::validate::MAX_PAIR_STEPS`]).
pub const MAX_BATCH_PAIR_STEPS: u64 = 4 * super::validate::MAX_PAIR_STEPS;

/// The service's settings (`ccoguide serve` flags).
#[derive(Clone, Debug)]
pub struct ServiceConfig {
    /// Evaluator: `auto` (GPU when an adapter exists), `cpu` or `gpu`.
    pub backend: BackendKind,
    /// Queue and batching of the evaluator.
    pub dispatch: DispatchConfig,
    /// Idle time after which a session expires.
    pub session_ttl: Duration,
    /// Most live sessions.
    pub max_sessions: usize,
    /// Largest request body \[bytes\].
    pub body_limit: usize,
    /// Longest a request may take.
    pub request_timeout: Duration,
    /// Connection, header and body-rate limits ([`super::limits`]).
    pub limits: Limits,
    /// The bearer token every `/v1/*` route needs ([`super::auth`]); None: no authentication.
    pub token: Option<BearerToken>,
    /// Whether `/metrics` needs the token too.
    pub protect_metrics: bool,
    /// Stream every session to Foxglove over a WebSocket server on this address
    /// ([`crate::viz::live`]); None: no live view.
    pub foxglove: Option<std::net::SocketAddr>,
    /// Log each request at info (else at debug: the loopback service of `sim`).
    pub log_requests: bool,
}

impl Default for ServiceConfig {
    fn default() -> Self {
        Self {
            backend: BackendKind::Auto,
            dispatch: DispatchConfig::default(),
            session_ttl: Duration::from_secs(300),
            max_sessions: 1024,
            body_limit: 8 << 20,
            request_timeout: Duration::from_secs(30),
            limits: Limits::default(),
            token: None,
            protect_metrics: false,
            foxglove: None,
            log_requests: true,
        }
    }
}

/// What every handler shares.
#[derive(Debug)]
pub struct Inner {
    /// Settings.
    pub config: ServiceConfig,
    /// The evaluator's queue.
    pub dispatcher: Dispatcher,
    /// Live sessions.
    pub sessions: SessionStore,
    /// The session host (tables cache, session steps).
    pub host: SessionHost,
    /// The live Foxglove view (`config.foxglove`).
    pub live: Option<LiveView>,
    /// Metrics.
    pub metrics: Arc<Metrics>,
}

/// The shared state of the router.
#[derive(Clone, Debug)]
pub struct AppState(pub Arc<Inner>);

impl AppState {
    /// Opens the evaluator of `config.backend` (`gpu` fails without an adapter), starts its
    /// worker, and the live view when `config.foxglove` asks for it.
    pub fn new(config: ServiceConfig) -> Result<Self, super::server::ServeError> {
        let evaluator = Evaluator::new(config.backend)?;
        Self::with_evaluator(config, evaluator)
    }

    /// The service over an evaluator the caller opened (`config.backend` is then not used):
    /// how an embedding program, or a test, hands the service its own. Fails only when the
    /// live view cannot bind its address.
    pub fn with_evaluator(
        config: ServiceConfig,
        evaluator: Evaluator,
    ) -> Result<Self, super::server::ServeError> {
        let live = match config.foxglove {
            Some(addr) => Some(LiveView::start_blocking(addr)?),
            None => None,
        };
        let metrics = Arc::new(Metrics::default());
        let dispatcher = Dispatcher::start(evaluator, config.dispatch, Arc::clone(&metrics));
        let sessions = SessionStore::new(
            config.session_ttl,
            config.max_sessions,
            Arc::clone(&metrics),
        );
        info!(
            backend = dispatcher.backend().name(),
            adapter = dispatcher.adapter().unwrap_or("-"),
            queue = config.dispatch.queue_capacity,
            max_batch = config.dispatch.max_batch,
            authentication = config.token.is_some(),
            foxglove = live
                .as_ref()
                .map(|l| l.addr().to_string())
                .unwrap_or_default(),
            "guidance service ready"
        );
        Ok(Self(Arc::new(Inner {
            config,
            dispatcher,
            sessions,
            host: SessionHost::new(),
            live,
            metrics,
        })))
    }
}

/// A JSON body: `application/json`, within the body limit and the body rate, parsed with the
/// field named on error (the `solve` CLI's messages).
pub struct JsonBody<T>(pub T);

impl<T: DeserializeOwned> FromRequest<AppState> for JsonBody<T> {
    type Rejection = ApiError;

    async fn from_request(req: Request, state: &AppState) -> Result<Self, ApiError> {
        let ct = req
            .headers()
            .get(header::CONTENT_TYPE)
            .map(|v| String::from_utf8_lossy(v.as_bytes()).into_owned());
        let is_json = ct.as_deref().is_some_and(|ct| {
            ct.split(';')
                .next()
                .is_some_and(|m| m.trim().eq_ignore_ascii_case("application/json"))
        });
        if !is_json {
            return Err(ApiError::unsupported_media_type(
                ct.map_or_else(|| "missing".to_owned(), |c| format!("{c:?}")),
            ));
        }
        let slow = req.extensions().get::<SlowBodyFlag>().cloned();
        let bytes = Bytes::from_request(req, state).await.map_err(|r| {
            if slow.as_ref().is_some_and(SlowBodyFlag::is_set) {
                ApiError::request_timeout(state.0.config.limits.min_body_rate)
            } else if r.status() == StatusCode::PAYLOAD_TOO_LARGE {
                ApiError::payload_too_large(state.0.config.body_limit)
            } else {
                ApiError::bad_request(format!("request: {}", r.body_text()))
            }
        })?;
        let text = std::str::from_utf8(&bytes)
            .map_err(|e| ApiError::bad_request(format!("request: body is not UTF-8 ({e})")))?;
        Ok(Self(super::validate::parse(text)?))
    }
}

/// A session id from the path; any id the router cannot decode (not UTF-8) is an unknown
/// session, answered as JSON like every error.
pub struct SessionId(pub String);

impl<S: Send + Sync> axum::extract::FromRequestParts<S> for SessionId {
    type Rejection = ApiError;

    async fn from_request_parts(
        parts: &mut axum::http::request::Parts,
        state: &S,
    ) -> Result<Self, ApiError> {
        match Path::<String>::from_request_parts(parts, state).await {
            Ok(Path(id)) => Ok(Self(id)),
            Err(_) => Err(ApiError::not_found(
                "unknown or expired session (the id in the path is not valid UTF-8)",
            )),
        }
    }
}

/// The router of SPEC §5 over `state`: [`routes`] with the service's layers ([`layered`]).
pub fn app(state: AppState) -> Router {
    layered(routes(&state), state)
}

/// The SPEC §5 routes, without the layers (a program embedding the service, or a test, may add
/// routes before [`layered`] wraps them all).
pub fn routes(state: &AppState) -> Router<AppState> {
    // The routes that need the evaluator refuse at once when its queue is full.
    let evaluating = Router::new()
        .route("/v1/solve", post(solve))
        .route("/v1/solve/batch", post(solve_batch))
        .route("/v1/sessions/{id}/tick", post(tick_session))
        .route_layer(middleware::from_fn_with_state(state.clone(), admit));
    evaluating
        .route("/v1/sessions", post(create_session))
        .route("/v1/sessions/{id}", get(get_session).delete(delete_session))
        .route("/healthz", get(healthz))
        .route("/v1/info", get(info_route))
        .route("/metrics", get(metrics_route))
        .route("/openapi.json", get(openapi_route))
}

/// `router` with the service's fallbacks and layers, outermost first: panics caught (500),
/// each request observed (log, metrics, timeout), the bearer token checked, an oversized body
/// refused (413, a declared one before it is read), the body's rate bounded (408).
pub fn layered(router: Router<AppState>, state: AppState) -> Router {
    let limit = state.0.config.body_limit;
    router
        .fallback(not_found)
        .method_not_allowed_fallback(method_not_allowed)
        .layer(middleware::from_fn_with_state(state.clone(), min_rate))
        .layer(tower_http::limit::RequestBodyLimitLayer::new(limit))
        .layer(middleware::map_response_with_state(state.clone(), json_413))
        .layer(middleware::from_fn_with_state(state.clone(), authorize))
        .layer(middleware::from_fn_with_state(state.clone(), observe))
        .layer(DefaultBodyLimit::max(limit))
        .layer(tower_http::catch_panic::CatchPanicLayer::custom(on_panic))
        .with_state(state)
}

/// Every request body arrives at the minimum rate or ends (408, [`super::limits`]).
async fn min_rate(State(state): State<AppState>, mut req: Request, next: Next) -> Response {
    let l = state.0.config.limits;
    let flag = SlowBodyFlag::default();
    req.extensions_mut().insert(flag.clone());
    let req = req.map(|b| Body::new(MinRateBody::new(b, l.min_body_rate, l.header_timeout, flag)));
    next.run(req).await
}

/// tower-http's 413 (a declared length over the limit, refused before the body is read) in the
/// service's JSON error shape.
async fn json_413(State(state): State<AppState>, resp: Response) -> Response {
    let json = resp
        .headers()
        .get(header::CONTENT_TYPE)
        .is_some_and(|v| v.as_bytes().starts_with(b"application/json"));
    if resp.status() == StatusCode::PAYLOAD_TOO_LARGE && !json {
        ApiError::payload_too_large(state.0.config.body_limit).into_response()
    } else {
        resp
    }
}

/// The bearer token on every protected route ([`super::auth`]); 401 before anything else runs.
async fn authorize(State(state): State<AppState>, req: Request, next: Next) -> Response {
    let config = &state.0.config;
    if let Some(token) = &config.token
        && protected(req.uri().path(), config.protect_metrics)
    {
        let why = match req.headers().get(header::AUTHORIZATION) {
            None => Some("missing bearer token (Authorization: Bearer <token>)"),
            Some(v) if !token.admits(v.as_bytes()) => Some("invalid bearer token"),
            Some(_) => None,
        };
        if let Some(why) = why {
            return ApiError::unauthorized(why).into_response();
        }
    }
    next.run(req).await
}

/// Admission: 503 before the body is parsed when the evaluator's queue is full (the body is
/// still read, unparsed, so that the connection stays usable for the client's next request).
async fn admit(State(state): State<AppState>, req: Request, next: Next) -> Response {
    match state.0.dispatcher.admit() {
        Ok(()) => next.run(req).await,
        Err(e) => {
            let _ = axum::body::to_bytes(req.into_body(), state.0.config.body_limit).await;
            e.into_response()
        }
    }
}

/// Logs and counts each request, and applies the timeout.
async fn observe(State(state): State<AppState>, req: Request, next: Next) -> Response {
    let started = Instant::now();
    let route = req
        .extensions()
        .get::<MatchedPath>()
        .map_or_else(|| "unmatched".to_owned(), |p| p.as_str().to_owned());
    let method = req.method().clone();
    let limit = state.0.config.request_timeout;
    let resp = match tokio::time::timeout(limit, next.run(req)).await {
        Ok(r) => r,
        Err(_) => {
            state.0.metrics.reject("timeout");
            ApiError::timeout(limit).into_response()
        }
    };
    let status = resp.status();
    let m = &state.0.metrics;
    match status.as_u16() {
        400 => m.reject("bad_request"),
        401 => m.reject("unauthorized"),
        408 => m.reject("slow_body"),
        413 => m.reject("payload_too_large"),
        415 => m.reject("unsupported_media_type"),
        422 => m.reject("empty_rotor_band"),
        _ => {}
    }
    m.requests
        .get_or_create(&RouteStatus {
            route: route.clone(),
            status: status.as_u16(),
        })
        .inc();
    let latency = started.elapsed();
    m.latency
        .get_or_create(&RouteLabel {
            route: route.clone(),
        })
        .observe(latency.as_secs_f64());
    if state.0.config.log_requests {
        info!(%method, route, status = status.as_u16(), latency_us = latency.as_micros() as u64, "request");
    } else {
        tracing::debug!(%method, route, status = status.as_u16(), latency_us = latency.as_micros() as u64, "request");
    }
    resp
}

fn on_panic(panic: Box<dyn std::any::Any + Send + 'static>) -> Response {
    let why = super::error::panic_message(panic.as_ref());
    error!("a handler panicked: {why}");
    ApiError::internal().into_response()
}

async fn not_found() -> ApiError {
    ApiError::not_found("no such route")
}

async fn method_not_allowed() -> ApiError {
    ApiError::method_not_allowed()
}

fn json<T: serde::Serialize>(status: StatusCode, body: &T) -> Response {
    (status, axum::Json(body)).into_response()
}

/// One tick without state: the SPEC §5 solve.
#[utoipa::path(post, path = "/v1/solve", request_body = SolveRequest,
    responses((status = 200, body = SolveResponse), (status = 400, body = ErrorBody),
              (status = 401, body = ErrorBody), (status = 408, body = ErrorBody),
              (status = 413, body = ErrorBody), (status = 415, body = ErrorBody),
              (status = 503, body = ErrorBody)))]
async fn solve(
    State(state): State<AppState>,
    JsonBody(req): JsonBody<SolveRequest>,
) -> Result<Response, ApiError> {
    let s = &state.0;
    // Validation draws the samples: blocking work for large requests.
    let prepare = || s.host.solve_job(&req);
    let SolveJob {
        item,
        headings,
        diagnostics,
        ..
    } = if large(&req) {
        tokio::task::block_in_place(prepare)
    } else {
        prepare()
    }?;
    let mut out = s.dispatcher.evaluate(vec![item]).await?;
    let r = out.pop().ok_or_else(ApiError::internal)?;
    Ok(json(
        StatusCode::OK,
        &solve_response(&r.solution, &headings, &r.used, diagnostics),
    ))
}

/// Many solves in one backend call; each bad element answered with its own error.
#[utoipa::path(post, path = "/v1/solve/batch", request_body = Vec<SolveRequest>,
    responses((status = 200, body = Vec<BatchItem>), (status = 400, body = ErrorBody),
              (status = 401, body = ErrorBody), (status = 503, body = ErrorBody)))]
async fn solve_batch(
    State(state): State<AppState>,
    JsonBody(reqs): JsonBody<Vec<serde_json::Value>>,
) -> Result<Response, ApiError> {
    let s = &state.0;
    if reqs.len() > MAX_BATCH_REQUESTS {
        return Err(ApiError::bad_request(format!(
            "request: {} elements, at most {MAX_BATCH_REQUESTS} allowed",
            reqs.len()
        )));
    }
    let mut slots: Vec<Result<(Vec<f64>, bool), ApiError>> = Vec::with_capacity(reqs.len());
    let mut items = Vec::new();
    let mut work = 0u64;
    tokio::task::block_in_place(|| {
        for (i, value) in reqs.into_iter().enumerate() {
            let at = format!("[{i}]");
            let job = super::validate::from_value::<SolveRequest>(value, &at).and_then(|r| {
                s.host
                    .solve_job(&r)
                    .map_err(|e| RequestError::new(format!("{at}.{}", e.field), e.problem))
            });
            match job {
                Ok(job) => {
                    work += job.work;
                    items.push(job.item);
                    slots.push(Ok((job.headings, job.diagnostics)));
                }
                Err(e) => slots.push(Err(ApiError::from(e))),
            }
        }
    });
    if work > MAX_BATCH_PAIR_STEPS {
        return Err(ApiError::bad_request(format!(
            "request: the elements add up to {work} pair-steps, at most {MAX_BATCH_PAIR_STEPS} per batch"
        )));
    }
    let mut results = if items.is_empty() {
        Vec::new()
    } else {
        s.dispatcher.evaluate(items).await?
    }
    .into_iter();
    let out: Vec<BatchItem> = slots
        .into_iter()
        .map(|slot| match slot {
            Ok((headings, diagnostics)) => {
                let r = results.next().expect("one result per valid element");
                BatchItem::Ok(Box::new(solve_response(
                    &r.solution,
                    &headings,
                    &r.used,
                    diagnostics,
                )))
            }
            Err(e) => BatchItem::Err(e.body()),
        })
        .collect();
    Ok(json(StatusCode::OK, &out))
}

/// Starts a session.
#[utoipa::path(post, path = "/v1/sessions", request_body = CreateSessionRequest,
    responses((status = 201, body = SessionCreated), (status = 400, body = ErrorBody),
              (status = 401, body = ErrorBody),
              (status = 422, description = "empty_rotor_band: a robust session whose tightened rotor band is empty for some rotor", body = ErrorBody),
              (status = 503, body = ErrorBody)))]
async fn create_session(
    State(state): State<AppState>,
    JsonBody(req): JsonBody<CreateSessionRequest>,
) -> Result<Response, ApiError> {
    let s = &state.0;
    let (mut hosted, created) = s.host.open(&req)?;
    let id = s.sessions.insert(|id| {
        if let Some(live) = &s.live {
            hosted.watch(live.session(id));
        }
        hosted
    })?;
    Ok(json(
        StatusCode::CREATED,
        &SessionCreated {
            id,
            ttl_s: s.sessions.ttl().as_secs_f64(),
            ..created
        },
    ))
}

/// One guidance tick of a session (all or nothing).
#[utoipa::path(post, path = "/v1/sessions/{id}/tick", request_body = SessionTickRequest,
    params(("id" = String, Path, description = "session id")),
    responses((status = 200, body = TickResponse), (status = 400, body = ErrorBody),
              (status = 401, body = ErrorBody), (status = 404, body = ErrorBody),
              (status = 503, body = ErrorBody)))]
async fn tick_session(
    State(state): State<AppState>,
    SessionId(id): SessionId,
    JsonBody(req): JsonBody<SessionTickRequest>,
) -> Result<Response, ApiError> {
    let s = &state.0;
    let slot = s.sessions.get(&id)?;
    let mut hosted = slot.entry.lock().await;
    // The obstacle differentiators integrate the time since the last tick at the control
    // step: after a long gap with many obstacles that is blocking work (a typical 20 ms tick
    // with a few obstacles is a few tens of µs, cheaper than handing the thread over).
    let blocking = hosted.tracker_steps(req.t, req.obstacles.len()) > BLOCKING_WORK;
    let mut begin = || s.host.begin(&mut hosted, &req);
    let (item, pending) = if blocking {
        tokio::task::block_in_place(begin)
    } else {
        begin()
    }?;
    let mut out = s.dispatcher.evaluate(vec![item]).await?;
    let r = out.pop().ok_or_else(ApiError::internal)?;
    if slot.removed() {
        // Deleted (or expired) while this tick was evaluated: it answers for no session.
        return Err(ApiError::not_found(format!(
            "session {id:?} was deleted while this tick was evaluated"
        )));
    }
    let resp = s.host.finish(&mut hosted, pending, r);
    slot.touch();
    Ok(json(StatusCode::OK, &resp))
}

/// What a session holds now.
#[utoipa::path(get, path = "/v1/sessions/{id}",
    params(("id" = String, Path, description = "session id")),
    responses((status = 200, body = SessionView), (status = 401, body = ErrorBody),
              (status = 404, body = ErrorBody)))]
async fn get_session(
    State(state): State<AppState>,
    SessionId(id): SessionId,
) -> Result<Response, ApiError> {
    let s = &state.0;
    let (slot, idle) = s.sessions.get_idle(&id)?;
    let hosted = slot.entry.lock().await;
    Ok(json(
        StatusCode::OK,
        &hosted.view(id, idle, s.sessions.ttl()),
    ))
}

/// Ends a session.
#[utoipa::path(delete, path = "/v1/sessions/{id}",
    params(("id" = String, Path, description = "session id")),
    responses((status = 204), (status = 401, body = ErrorBody), (status = 404, body = ErrorBody)))]
async fn delete_session(
    State(state): State<AppState>,
    SessionId(id): SessionId,
) -> Result<Response, ApiError> {
    state.0.sessions.remove(&id)?;
    Ok(StatusCode::NO_CONTENT.into_response())
}

/// Liveness.
#[utoipa::path(get, path = "/healthz", responses((status = 200, body = Health)))]
async fn healthz() -> Response {
    json(
        StatusCode::OK,
        &Health {
            status: "ok".into(),
        },
    )
}

/// Version, evaluator, limits, queue and sessions.
#[utoipa::path(get, path = "/v1/info", responses((status = 200, body = InfoResponse),
              (status = 401, body = ErrorBody)))]
async fn info_route(State(state): State<AppState>) -> Response {
    let s = &state.0;
    let d = &s.dispatcher;
    let cfg = d.config();
    json(
        StatusCode::OK,
        &InfoResponse {
            version: env!("CARGO_PKG_VERSION").to_owned(),
            backend: d.backend(),
            adapter: d.adapter().map(str::to_owned),
            auto_crossover: d.crossover().cloned(),
            limits: LimitsDto {
                velocity_samples: MAX_REQUEST_VELOCITIES,
                heading_samples: MAX_REQUEST_HEADINGS,
                obstacles: MAX_REQUEST_OBSTACLES,
                grid_steps: MAX_GRID_STEPS,
                bridge_steps: MAX_BRIDGE,
                batch_requests: MAX_BATCH_REQUESTS,
                body_bytes: s.config.body_limit,
                timeout_ms: s.config.request_timeout.as_millis() as u64,
                header_timeout_ms: s.config.limits.header_timeout.as_millis() as u64,
                max_connections: s.config.limits.max_connections,
                min_body_rate: s.config.limits.min_body_rate,
            },
            queue: QueueDto {
                capacity: cfg.queue_capacity,
                depth: d.depth(),
                max_batch: cfg.max_batch,
                batch_window_us: cfg.batch_window.as_micros() as u64,
            },
            sessions: SessionsDto {
                live: s.sessions.live(),
                max: s.sessions.cap(),
                ttl_s: s.sessions.ttl().as_secs_f64(),
            },
        },
    )
}

/// Prometheus / OpenMetrics text (needs the token with `--protect-metrics`).
#[utoipa::path(get, path = "/metrics", responses((status = 200, content_type = "application/openmetrics-text", body = String),
              (status = 401, body = ErrorBody)))]
async fn metrics_route(State(state): State<AppState>) -> Response {
    (
        [(
            header::CONTENT_TYPE,
            "application/openmetrics-text; version=1.0.0; charset=utf-8",
        )],
        state.0.metrics.encode(),
    )
        .into_response()
}

/// This document.
#[utoipa::path(get, path = "/openapi.json", responses((status = 200, body = Object)))]
async fn openapi_route() -> Response {
    (
        [(header::CONTENT_TYPE, "application/json")],
        super::openapi::document(),
    )
        .into_response()
}

/// The OpenAPI description of every route, generated from the handlers and wire types.
#[derive(utoipa::OpenApi)]
#[openapi(
    info(
        title = "ccoguide",
        description = "Robust CCO guidance over HTTP (SPEC §5)"
    ),
    paths(
        solve,
        solve_batch,
        create_session,
        tick_session,
        get_session,
        delete_session,
        healthz,
        info_route,
        metrics_route,
        openapi_route
    )
)]
pub struct ApiDoc;
