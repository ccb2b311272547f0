//! The service's one error type and its JSON shape `{"error": {"code", "message"}}` (SPEC §5).
//!
//! | status | code | when |
//! | --- | --- | --- |
//! | 400 | `bad_request` | a body that does not parse, or a field out of range (the message names it) |
//! | 404 | `not_found` | an unknown (or expired) session, or an unknown route |
//! | 405 | `method_not_allowed` | a known route with the wrong method |
//! | 413 | `payload_too_large` | a body over the size limit |
//! | 415 | `unsupported_media_type` | a body that is not `application/json` |
//! | 503 | `overloaded` | the evaluator's queue or the session table is full (`Retry-After` set) |
//! | 503 | `timeout` | the request took longer than the request timeout |
//! | 500 | `internal` | a bug (a panic in a handler or in the evaluator); logged, the server goes on |
//!
//! Internal details are logged, never sent: a 500 says only that the error was logged.

use axum::http::{HeaderValue, StatusCode, header};
use axum::response::{IntoResponse, Response};
use serde::{Deserialize, Serialize};

use super::validate::RequestError;

/// The body of every error response.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, utoipa::ToSchema)]
pub struct ErrorBody {
    /// The error.
    pub error: ErrorDetail,
}

/// What went wrong.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, utoipa::ToSchema)]
pub struct ErrorDetail {
    /// Machine-readable code (`bad_request`, `not_found`, `method_not_allowed`,
    /// `payload_too_large`, `unsupported_media_type`, `overloaded`, `timeout`, `internal`).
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

impl IntoResponse for ApiError {
    fn into_response(self) -> Response {
        let mut resp = (self.status, axum::Json(self.body())).into_response();
        if let Some(s) = self.retry_after_s {
            resp.headers_mut()
                .insert(header::RETRY_AFTER, HeaderValue::from(s));
        }
        resp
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
