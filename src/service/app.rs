//! The HTTP service (SPEC §5): [`app()`] builds the router over an [`AppState`], testable without
//! a socket (`tower::ServiceExt::oneshot`) or served by [`super::server::serve`].
//!
//! Every route answers JSON; errors have the one shape of [`super::error`]. Bodies must be
//! `application/json` (415 otherwise) and at most `body_limit` bytes (413). Each request is
//! logged at info (route, status, latency) and counted in the metrics; a request that takes
//! longer than `request_timeout` is answered 503 `timeout` (a session tick cut short this way
//! leaves its session unchanged: ticks commit only after their answer). A panic in a handler
//! becomes a logged 500 and the server goes on.

use std::collections::HashMap;
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use axum::Router;
use axum::body::Bytes;
use axum::extract::{DefaultBodyLimit, FromRequest, MatchedPath, Path, Request, State};
use axum::http::{StatusCode, header};
use axum::middleware::{self, Next};
use axum::response::{IntoResponse, Response};
use axum::routing::{get, post};
use serde::de::DeserializeOwned;
use tracing::{error, info};

use super::dispatch::{DispatchConfig, Dispatcher, EvalItem};
use super::error::{ApiError, ErrorBody};
use super::metrics::{Metrics, RouteLabel, RouteStatus};
use super::sessions::{Entry, SessionStore};
use super::validate::{
    MAX_REQUEST_HEADINGS, MAX_REQUEST_OBSTACLES, MAX_REQUEST_VELOCITIES, RequestError,
    reference_dto, resolved_samples, solve_response, state_dto, tick_response,
};
use super::wire::{
    BatchItem, CreateSessionRequest, DesiredDto, Health, InfoResponse, LimitsDto, QueueDto,
    SessionCreated, SessionTickRequest, SessionView, SessionsDto, SolveRequest, SolveResponse,
    TargetDto, TickResponse, TrackedObstacleDto,
};
use crate::guidance::backend::{BackendKind, Evaluator};
use crate::guidance::prediction::MAX_GRID_STEPS;
use crate::guidance::samples::MAX_BRIDGE;
use crate::guidance::{Guidance, GuidanceTables};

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
#[derive(Clone, Debug, PartialEq)]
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
    /// Test hook: every GPU dispatch fails (the evaluator answers on the CPU and counts a
    /// fallback).
    pub inject_gpu_failures: bool,
    /// Test hook: `GET /v1/debug/panic` panics in its handler.
    pub test_routes: bool,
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
            inject_gpu_failures: false,
            test_routes: false,
            log_requests: true,
        }
    }
}

/// Guidance tables by (mode, parameters, vehicle, grid step), built once each.
#[derive(Debug, Default)]
struct TablesCache {
    map: Mutex<HashMap<String, Arc<GuidanceTables>>>,
}

/// Distinct table sets kept; past it the cache starts over.
const TABLES_CACHED: usize = 256;

impl TablesCache {
    fn get(
        &self,
        mode: crate::guidance::Mode,
        params: &crate::guidance::GuidanceParams,
        vehicle: &crate::model::vehicle::Vehicle,
        time_step: f64,
    ) -> Result<Arc<GuidanceTables>, RequestError> {
        let key = format!(
            "{}|{}|{}|{:x}",
            mode.name(),
            serde_json::to_string(params).expect("params serialize"),
            serde_json::to_string(vehicle).expect("a vehicle serializes"),
            time_step.to_bits()
        );
        if let Some(t) = self.map.lock().expect("tables lock").get(&key) {
            return Ok(Arc::clone(t));
        }
        let tables = GuidanceTables::new(mode, params.clone(), vehicle, time_step)
            .map_err(RequestError::from)?;
        let mut map = self.map.lock().expect("tables lock");
        if map.len() >= TABLES_CACHED {
            map.clear();
        }
        map.insert(key, Arc::clone(&tables));
        Ok(tables)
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
    /// Metrics.
    pub metrics: Arc<Metrics>,
    tables: TablesCache,
}

/// The shared state of the router.
#[derive(Clone, Debug)]
pub struct AppState(pub Arc<Inner>);

impl AppState {
    /// Opens the evaluator of `config.backend` (`gpu` fails without an adapter) and starts
    /// its worker.
    pub fn new(config: ServiceConfig) -> Result<Self, crate::compute::GpuError> {
        let mut evaluator = Evaluator::new(config.backend)?;
        if config.inject_gpu_failures {
            evaluator.inject_gpu_failures();
        }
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
            "guidance service ready"
        );
        Ok(Self(Arc::new(Inner {
            config,
            dispatcher,
            sessions,
            metrics,
            tables: TablesCache::default(),
        })))
    }
}

/// A JSON body: `application/json`, within the body limit, parsed with the field named on
/// error (the `solve` CLI's messages).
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
        let bytes = Bytes::from_request(req, state).await.map_err(|r| {
            if r.status() == StatusCode::PAYLOAD_TOO_LARGE {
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

/// The router of SPEC §5 over `state`.
pub fn app(state: AppState) -> Router {
    let inner = &state.0;
    // The routes that need the evaluator refuse at once when its queue is full.
    let evaluating = Router::new()
        .route("/v1/solve", post(solve))
        .route("/v1/solve/batch", post(solve_batch))
        .route("/v1/sessions/{id}/tick", post(tick_session))
        .route_layer(middleware::from_fn_with_state(state.clone(), admit));
    let mut router = evaluating
        .route("/v1/sessions", post(create_session))
        .route("/v1/sessions/{id}", get(get_session).delete(delete_session))
        .route("/healthz", get(healthz))
        .route("/v1/info", get(info_route))
        .route("/metrics", get(metrics_route))
        .route("/openapi.json", get(openapi_route));
    if inner.config.test_routes {
        router = router.route("/v1/debug/panic", get(panic_route));
    }
    let limit = inner.config.body_limit;
    router
        .fallback(not_found)
        .method_not_allowed_fallback(method_not_allowed)
        .layer(middleware::from_fn_with_state(state.clone(), observe))
        .layer(DefaultBodyLimit::max(limit))
        .layer(tower_http::catch_panic::CatchPanicLayer::custom(on_panic))
        .with_state(state)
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
        413 => m.reject("payload_too_large"),
        415 => m.reject("unsupported_media_type"),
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

async fn panic_route() -> &'static str {
    panic!("test hook: /v1/debug/panic")
}

fn json<T: serde::Serialize>(status: StatusCode, body: &T) -> Response {
    (status, axum::Json(body)).into_response()
}

/// One tick without state: the SPEC §5 solve.
#[utoipa::path(post, path = "/v1/solve", request_body = SolveRequest,
    responses((status = 200, body = SolveResponse), (status = 400, body = ErrorBody),
              (status = 413, body = ErrorBody), (status = 415, body = ErrorBody),
              (status = 503, body = ErrorBody)))]
async fn solve(
    State(state): State<AppState>,
    JsonBody(req): JsonBody<SolveRequest>,
) -> Result<Response, ApiError> {
    let s = &state.0;
    // Validation draws the samples: blocking work for large requests.
    let prepare = || solve_item(s, &req);
    let (item, headings, diagnostics, _) = if large(&req) {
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

/// A validated solve request as an evaluator job (with what its response needs).
/// (The job, the heading samples its diagnostics need, diagnostics, its work in pair-steps.)
fn solve_item(
    s: &Inner,
    req: &SolveRequest,
) -> Result<(EvalItem, Vec<f64>, bool, u64), RequestError> {
    let prepared = req.prepare()?;
    let tables = s.tables.get(
        prepared.mode,
        &prepared.params,
        &prepared.vehicle,
        prepared.samples.time_step,
    )?;
    let headings = if prepared.diagnostics {
        prepared.problem.heading_samples.clone()
    } else {
        Vec::new()
    };
    Ok((
        EvalItem {
            guidance: Guidance::from_tables(tables),
            problem: prepared.problem,
            exhaustive: prepared.diagnostics,
        },
        headings,
        prepared.diagnostics,
        prepared.work,
    ))
}

/// Many solves in one backend call; each bad element answered with its own error.
#[utoipa::path(post, path = "/v1/solve/batch", request_body = Vec<SolveRequest>,
    responses((status = 200, body = Vec<BatchItem>), (status = 400, body = ErrorBody),
              (status = 503, body = ErrorBody)))]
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
            let item = super::validate::from_value::<SolveRequest>(value, &at).and_then(|r| {
                solve_item(s, &r)
                    .map_err(|e| RequestError::new(format!("{at}.{}", e.field), e.problem))
            });
            match item {
                Ok((item, headings, diagnostics, w)) => {
                    work += w;
                    items.push(item);
                    slots.push(Ok((headings, diagnostics)));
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
              (status = 503, body = ErrorBody)))]
async fn create_session(
    State(state): State<AppState>,
    JsonBody(req): JsonBody<CreateSessionRequest>,
) -> Result<Response, ApiError> {
    let s = &state.0;
    let prepared = req.prepare()?;
    let tables = s.tables.get(
        prepared.mode,
        &prepared.params,
        &prepared.vehicle,
        prepared.samples.time_step,
    )?;
    let (session, created) = super::client::open_session(&prepared, tables)?;
    let body = SessionCreated {
        ttl_s: s.sessions.ttl().as_secs_f64(),
        ..created
    };
    let state_now = prepared.state;
    let id = s.sessions.insert(Entry {
        session,
        prepared,
        state: state_now,
        scratch: None,
    })?;
    Ok(json(StatusCode::CREATED, &SessionCreated { id, ..body }))
}

/// One guidance tick of a session (all or nothing).
#[utoipa::path(post, path = "/v1/sessions/{id}/tick", request_body = SessionTickRequest,
    params(("id" = String, Path, description = "session id")),
    responses((status = 200, body = TickResponse), (status = 400, body = ErrorBody),
              (status = 404, body = ErrorBody), (status = 503, body = ErrorBody)))]
async fn tick_session(
    State(state): State<AppState>,
    SessionId(id): SessionId,
    JsonBody(req): JsonBody<SessionTickRequest>,
) -> Result<Response, ApiError> {
    let s = &state.0;
    let slot = s.sessions.get(&id)?;
    let tick = req.prepare()?;
    let mut entry = slot.entry.lock().await;
    // The obstacle differentiators integrate the time since the last tick at the control
    // step: after a long gap with many obstacles that is blocking work (a typical 20 ms tick
    // with a few obstacles is a few tens of µs, cheaper than handing the thread over).
    let steps = tick.obstacles.len() as f64 * (tick.t - entry.session.time()).max(0.0)
        / entry.prepared.control_dt;
    let begin = || entry.session.begin_tick(&tick.input());
    let (problem, pending) = if steps > BLOCKING_WORK {
        tokio::task::block_in_place(begin)
    } else {
        begin()
    }
    .map_err(RequestError::from)?;
    let guidance = match entry.scratch.take() {
        Some(g) => g,
        None => entry.session.job_guidance(),
    };
    let item = EvalItem {
        guidance,
        problem,
        exhaustive: false,
    };
    let mut out = s.dispatcher.evaluate(vec![item]).await?;
    let r = out.pop().ok_or_else(ApiError::internal)?;
    if slot.removed() {
        // Deleted (or expired) while this tick was evaluated: it answers for no session.
        return Err(ApiError::not_found(format!(
            "session {id:?} was deleted while this tick was evaluated"
        )));
    }
    entry.scratch = Some(r.guidance);
    let output = entry.session.commit(pending, r.solution, r.used, None);
    entry.state = tick.state;
    slot.touch();
    Ok(json(StatusCode::OK, &tick_response(&output, tick.t)))
}

/// What a session holds now.
#[utoipa::path(get, path = "/v1/sessions/{id}",
    params(("id" = String, Path, description = "session id")),
    responses((status = 200, body = SessionView), (status = 404, body = ErrorBody)))]
async fn get_session(
    State(state): State<AppState>,
    SessionId(id): SessionId,
) -> Result<Response, ApiError> {
    let s = &state.0;
    let (slot, idle) = s.sessions.get_idle(&id)?;
    let entry = slot.entry.lock().await;
    let session = &entry.session;
    let target = session.target();
    let v = target.velocity_r;
    let g = session.goal();
    let view = SessionView {
        id,
        mode: session.mode(),
        t: session.time(),
        ticks: session.ticks(),
        target: TargetDto {
            velocity: [v.x, v.y, v.z],
            heading: target.heading,
        },
        reference: reference_dto(session.reference()),
        desired: DesiredDto {
            position: [g.x, g.y, g.z],
            heading: Some(session.desired_heading()),
        },
        obstacles: session
            .tracked()
            .into_iter()
            .map(|o| TrackedObstacleDto {
                id: o.id,
                accel_bound: o.accel_bound,
                converged: o.converged,
            })
            .collect(),
        state: state_dto(&entry.state, None),
        samples: resolved_samples(&entry.prepared.samples),
        idle_s: idle.as_secs_f64(),
        ttl_s: s.sessions.ttl().as_secs_f64(),
    };
    Ok(json(StatusCode::OK, &view))
}

/// Ends a session.
#[utoipa::path(delete, path = "/v1/sessions/{id}",
    params(("id" = String, Path, description = "session id")),
    responses((status = 204), (status = 404, body = ErrorBody)))]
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
#[utoipa::path(get, path = "/v1/info", responses((status = 200, body = InfoResponse)))]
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

/// Prometheus / OpenMetrics text.
#[utoipa::path(get, path = "/metrics", responses((status = 200, content_type = "application/openmetrics-text", body = String)))]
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
