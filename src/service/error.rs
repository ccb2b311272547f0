//! The service's one error type and its JSON shape `{"error": {"code", "message"}}` (SPEC §5).
//!
//! | status | code | when |
//! | --- | --- | --- |
//! | 400 | `bad_request` | a body that does not parse, or a field out of range (the message names it) |
//! | 401 | `unauthorized` | a `/v1/*` route without the bearer token the server was started with (`WWW-Authenticate` set) |
//! | 404 | `not_found` | an unknown (or expired) session, or an unknown route |
//! | 405 | `method_not_allowed` | a known route with the wrong method |
//! | 408 | `request_timeout` | a body that arrived slower than the minimum rate (the connection is closed) |
//! | 413 | `payload_too_large` | a body over the size limit (a declared one is refused before any of it is read) |
//! | 415 | `unsupported_media_type` | a body that is not `application/json` |
//! | 422 | `empty_rotor_band` | a robust session whose tightened rotor band [f⁻ + m, f⁺ − m] is empty for some rotor (no target could pass the thrust test (72)); the message names the rotor, its band and the margins that emptied it |
//! | 503 | `overloaded` | the evaluator's queue or the session table is full (`Retry-After` set) |
//! | 503 | `timeout` | the request took longer than the request timeout |
//! | 500 | `internal` | a bug (a panic in a handler or in the evaluator); logged, the server goes on |
//!
//! Internal details are logged, never sent: a 500 says only that the error was logged.

use axum::http::{HeaderValue, StatusCode, header};
use axum::response::{IntoResponse, Response};
use serde::{Deserialize, Serialize};

use crate::error::ParamError;

/// The body of every error response.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, utoipa::ToSchema)]
pub struct ErrorBody {
    /// The error.
    pub error: ErrorDetail,
}

/// What went wrong.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, utoipa::ToSchema)]
pub struct ErrorDetail {
    /// Machine-readable code (`bad_request`, `unauthorized`, `not_found`, `method_not_allowed`,
    /// `request_timeout`, `payload_too_large`, `unsupported_media_type`, `empty_rotor_band`,
    /// `overloaded`, `timeout`, `internal`).
    pub code: String,
    /// One line for a person; for bad input it names the field (`samples.time_step: ...`).
    pub message: String,
}

/// An error answered as JSON with its status.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
#[error("{status} {code}: {message}")]
pub struct ApiError {
    /// HTTP status.
    pub status: StatusCode,
    /// Machine-readable code.
    pub code: &'static str,
    /// One-line message.
    pub message: String,
    /// Seconds for `Retry-After` (503s).
    pub retry_after_s: Option<u32>,
}

impl ApiError {
    fn new(status: StatusCode, code: &'static str, message: impl Into<String>) -> Self {
        Self {
            status,
            code,
            message: message.into(),
            retry_after_s: None,
        }
    }

    /// 400: bad input (the message names the field).
    pub fn bad_request(message: impl Into<String>) -> Self {
        Self::new(StatusCode::BAD_REQUEST, "bad_request", message)
    }

    /// 401 with `WWW-Authenticate`: a missing or wrong bearer token (`why` says which; never
    /// the token).
    pub fn unauthorized(why: impl Into<String>) -> Self {
        Self::new(StatusCode::UNAUTHORIZED, "unauthorized", why)
    }

    /// 408: the body arrived slower than `min_rate` bytes/s (the connection is closed).
    #[must_use]
    pub fn request_timeout(min_rate: u64) -> Self {
        Self::new(
            StatusCode::REQUEST_TIMEOUT,
            "request_timeout",
            format!("request body arrived slower than {min_rate} bytes/s"),
        )
    }

    /// 404: an unknown or expired session, or an unknown route.
    pub fn not_found(message: impl Into<String>) -> Self {
        Self::new(StatusCode::NOT_FOUND, "not_found", message)
    }

    /// 405.
    #[must_use]
    pub fn method_not_allowed() -> Self {
        Self::new(
            StatusCode::METHOD_NOT_ALLOWED,
            "method_not_allowed",
            "method not allowed on this route",
        )
    }

    /// 413 with the limit.
    #[must_use]
    pub fn payload_too_large(limit_bytes: usize) -> Self {
        Self::new(
            StatusCode::PAYLOAD_TOO_LARGE,
            "payload_too_large",
            format!("request body over the {limit_bytes} byte limit"),
        )
    }

    /// 415.
    pub fn unsupported_media_type(got: impl Into<String>) -> Self {
        Self::new(
            StatusCode::UNSUPPORTED_MEDIA_TYPE,
            "unsupported_media_type",
            format!("content-type {}: expected application/json", got.into()),
        )
    }

    /// 422: a robust session whose tightened rotor band is empty (`e` names the rotor, the band
    /// and the bounds).
    #[must_use]
    pub fn empty_rotor_band(e: &crate::guidance::thrust::EmptyRotorBand) -> Self {
        Self::new(
            StatusCode::UNPROCESSABLE_ENTITY,
            "empty_rotor_band",
            e.to_string(),
        )
    }

    /// 503 with `Retry-After`: a bounded queue or table is full.
    pub fn overloaded(message: impl Into<String>, retry_after_s: u32) -> Self {
        Self {
            retry_after_s: Some(retry_after_s),
            ..Self::new(StatusCode::SERVICE_UNAVAILABLE, "overloaded", message)
        }
    }

    /// 503: the request took longer than the timeout.
    #[must_use]
    pub fn timeout(limit: std::time::Duration) -> Self {
        Self {
            retry_after_s: Some(1),
            ..Self::new(
                StatusCode::SERVICE_UNAVAILABLE,
                "timeout",
                format!("request took longer than {} ms", limit.as_millis()),
            )
        }
    }

    /// 500: a bug, logged; the message says no more.
    #[must_use]
    pub fn internal() -> Self {
        Self::new(
            StatusCode::INTERNAL_SERVER_ERROR,
            "internal",
            "internal error (logged)",
        )
    }

    /// The JSON body.
    #[must_use]
    pub fn body(&self) -> ErrorBody {
        ErrorBody {
            error: ErrorDetail {
                code: self.code.to_owned(),
                message: self.message.clone(),
            },
        }
    }
}

impl From<RequestError> for ApiError {
    fn from(e: RequestError) -> Self {
        Self::bad_request(e.to_string())
    }
}

impl From<super::host::OpenError> for ApiError {
    /// 400 for bad input, 422 for an empty rotor band.
    fn from(e: super::host::OpenError) -> Self {
        match e {
            super::host::OpenError::Request(r) => r.into(),
            super::host::OpenError::EmptyRotorBand(b) => Self::empty_rotor_band(&b),
        }
    }
}

impl IntoResponse for ApiError {
    fn into_response(self) -> Response {
        let mut resp = (self.status, axum::Json(self.body())).into_response();
        let headers = resp.headers_mut();
        if let Some(s) = self.retry_after_s {
            headers.insert(header::RETRY_AFTER, HeaderValue::from(s));
        }
        match self.status {
            StatusCode::UNAUTHORIZED => {
                headers.insert(
                    header::WWW_AUTHENTICATE,
                    HeaderValue::from_static(r#"Bearer realm="ccoguide""#),
                );
            }
            // The rest of the body is never read: the connection cannot serve another request.
            StatusCode::REQUEST_TIMEOUT | StatusCode::PAYLOAD_TOO_LARGE => {
                headers.insert(header::CONNECTION, HeaderValue::from_static("close"));
            }
            _ => {}
        }
        resp
    }
}

/// A request's bad input: the field (as a JSON path) and the problem.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
#[error("{field}: {problem}")]
pub struct RequestError {
    /// JSON path of the field, e.g. `samples.time_step` or `obstacles[2].radius`.
    pub field: String,
    /// What is wrong with it.
    pub problem: String,
}

impl RequestError {
    /// An error of `field`.
    pub fn new(field: impl Into<String>, problem: impl Into<String>) -> Self {
        Self {
            field: field.into(),
            problem: problem.into(),
        }
    }

    /// The same error under `p` (`vehicle` + `mass` → `vehicle.mass`).
    #[must_use]
    pub fn prefixed(self, p: &str) -> Self {
        Self::new(format!("{p}.{}", self.field), self.problem)
    }
}

impl From<ParamError> for RequestError {
    /// The field is the parameter's name; the problem says the rest (not the name again).
    fn from(e: ParamError) -> Self {
        match e {
            ParamError::OutOfRange {
                name,
                value,
                allowed,
            } => Self::new(name, format!("is {value}, out of range: allowed {allowed}")),
            ParamError::Length {
                name,
                expected,
                got,
            } => Self::new(name, format!("has {got} entries, expected {expected}")),
            ParamError::Invalid { name, reason } => Self::new(name, reason),
        }
    }
}

/// The message of a caught panic (a `&str` or `String` payload; else a placeholder).
#[must_use]
pub fn panic_message(panic: &(dyn std::any::Any + Send)) -> String {
    panic
        .downcast_ref::<&str>()
        .map(|s| (*s).to_owned())
        .or_else(|| panic.downcast_ref::<String>().cloned())
        .unwrap_or_else(|| "unknown panic".into())
}
