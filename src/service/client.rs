//! Clients of the session API, the guidance interface of the simulator: one trait,
//! [`GuidanceClient`], with two transports that answer alike — [`HttpClient`] (a real HTTP
//! client, `ureq`, one keep-alive connection, the bearer token of [`super::auth::TOKEN_FILE_ENV`]
//! when set) and [`InProcess`] (the session host the handlers run, called directly, with the
//! caller's own evaluator).

use super::dispatch::evaluate;
use super::error::{ErrorBody, RequestError};
use super::host::{HostedSession, SessionHost};
use super::wire::{CreateSessionRequest, SessionCreated, SessionTickRequest, TickResponse};
use crate::guidance::backend::{BackendKind, Evaluator};

/// Why a call failed.
#[derive(Debug, thiserror::Error)]
pub enum ClientError {
    /// The service refused the request (its JSON error).
    #[error("HTTP {status} {}: {}", body.error.code, body.error.message)]
    Refused {
        /// HTTP status.
        status: u16,
        /// The error body.
        body: ErrorBody,
    },
    /// The request never got an answer (connection, protocol, a body that is not JSON).
    #[error("transport: {0}")]
    Transport(String),
    /// The in-process transport refused the request.
    #[error("bad request: {0}")]
    Request(#[from] RequestError),
    /// The in-process transport refused the session: a robust one whose tightened rotor band
    /// is empty (over HTTP: 422 `empty_rotor_band`).
    #[error("empty rotor band: {0}")]
    EmptyRotorBand(crate::guidance::thrust::EmptyRotorBand),
    /// A call out of order (a tick before the session exists).
    #[error("{0}")]
    State(&'static str),
    /// The token file of `CCOGUIDE_TOKEN_FILE` could not be read.
    #[error("{0}")]
    Token(#[from] super::auth::TokenError),
}

impl From<super::host::OpenError> for ClientError {
    fn from(e: super::host::OpenError) -> Self {
        match e {
            super::host::OpenError::Request(r) => Self::Request(r),
            super::host::OpenError::EmptyRotorBand(b) => Self::EmptyRotorBand(b),
        }
    }
}

/// One vehicle's guidance over the session API.
pub trait GuidanceClient {
    /// `POST /v1/sessions`.
    fn start(&mut self, req: &CreateSessionRequest) -> Result<SessionCreated, ClientError>;
    /// `POST /v1/sessions/{id}/tick`.
    fn tick(&mut self, req: &SessionTickRequest) -> Result<TickResponse, ClientError>;
    /// Ends the session (`DELETE /v1/sessions/{id}`); a session never ended expires after
    /// the service's TTL.
    fn finish(&mut self) -> Result<(), ClientError>;
}

/// The session API over HTTP.
pub struct HttpClient {
    agent: ureq::Agent,
    base: String,
    id: Option<String>,
    /// `Authorization` header value (never printed).
    authorization: Option<String>,
}

impl std::fmt::Debug for HttpClient {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("HttpClient")
            .field("base", &self.base)
            .field("id", &self.id)
            .field("token", &self.authorization.is_some())
            .finish_non_exhaustive()
    }
}

impl HttpClient {
    /// A client of the service at `base` (`http://host:port`), keeping its connection alive,
    /// sending the bearer token of the file [`super::auth::TOKEN_FILE_ENV`] names when set.
    pub fn new(base: &str) -> Result<Self, ClientError> {
        Ok(Self::with_authorization(
            base,
            super::auth::client_authorization()?,
        ))
    }

    /// A client sending `authorization` (an `Authorization` header value) with every request.
    #[must_use]
    pub fn with_authorization(base: &str, authorization: Option<String>) -> Self {
        let agent: ureq::Agent = ureq::Agent::config_builder()
            .http_status_as_error(false)
            .build()
            .into();
        Self {
            agent,
            base: base.trim_end_matches('/').to_owned(),
            id: None,
            authorization,
        }
    }

    /// POSTs `body` as JSON to `path` and parses the answer (or its JSON error).
    pub fn post<B: serde::Serialize, R: serde::de::DeserializeOwned>(
        &self,
        path: &str,
        body: &B,
    ) -> Result<R, ClientError> {
        let text = serde_json::to_string(body).expect("a request serializes");
        let mut req = self
            .agent
            .post(format!("{}{path}", self.base))
            .header("content-type", "application/json");
        if let Some(a) = &self.authorization {
            req = req.header("authorization", a);
        }
        let mut resp = req
            .send(text)
            .map_err(|e| ClientError::Transport(e.to_string()))?;
        let status = resp.status().as_u16();
        let text = resp
            .body_mut()
            .read_to_string()
            .map_err(|e| ClientError::Transport(e.to_string()))?;
        if (200..300).contains(&status) {
            serde_json::from_str(&text).map_err(|e| ClientError::Transport(e.to_string()))
        } else {
            let body = serde_json::from_str(&text).map_err(|e| {
                ClientError::Transport(format!("HTTP {status} without a JSON error ({e})"))
            })?;
            Err(ClientError::Refused { status, body })
        }
    }
}

impl GuidanceClient for HttpClient {
    fn start(&mut self, req: &CreateSessionRequest) -> Result<SessionCreated, ClientError> {
        let created: SessionCreated = self.post("/v1/sessions", req)?;
        self.id = Some(created.id.clone());
        Ok(created)
    }

    fn tick(&mut self, req: &SessionTickRequest) -> Result<TickResponse, ClientError> {
        let id = self
            .id
            .as_ref()
            .ok_or(ClientError::State("tick before the session was started"))?;
        self.post(&format!("/v1/sessions/{id}/tick"), req)
    }

    fn finish(&mut self) -> Result<(), ClientError> {
        let Some(id) = self.id.take() else {
            return Ok(());
        };
        let mut req = self.agent.delete(format!("{}/v1/sessions/{id}", self.base));
        if let Some(a) = &self.authorization {
            req = req.header("authorization", a);
        }
        let mut resp = req
            .call()
            .map_err(|e| ClientError::Transport(e.to_string()))?;
        let status = resp.status().as_u16();
        if status == 204 {
            return Ok(());
        }
        let text = resp.body_mut().read_to_string().unwrap_or_default();
        let body = serde_json::from_str(&text)
            .map_err(|e| ClientError::Transport(format!("HTTP {status} ({e})")))?;
        Err(ClientError::Refused { status, body })
    }
}

/// The session API called in this process: the session host the handlers run, without HTTP
/// and JSON, on the caller's evaluator.
#[derive(Debug)]
pub struct InProcess {
    evaluator: Evaluator,
    host: SessionHost,
    session: Option<HostedSession>,
    record: bool,
}

impl InProcess {
    /// With an evaluator of `backend`.
    pub fn new(backend: BackendKind) -> Result<Self, crate::compute::GpuError> {
        Ok(Self {
            evaluator: Evaluator::new(backend)?,
            host: SessionHost::new(),
            session: None,
            record: false,
        })
    }

    /// Records every tick's problem (to replay them on another backend).
    pub fn record_problems(&mut self) {
        self.record = true;
        if let Some(s) = &mut self.session {
            s.record_problems();
        }
    }

    /// The recorded problems (emptied).
    pub fn take_recorded(&mut self) -> Vec<crate::guidance::OwnedProblem> {
        self.session
            .as_mut()
            .map(HostedSession::take_recorded)
            .unwrap_or_default()
    }
}

impl GuidanceClient for InProcess {
    fn start(&mut self, req: &CreateSessionRequest) -> Result<SessionCreated, ClientError> {
        let (mut session, created) = self.host.open(req)?;
        if self.record {
            session.record_problems();
        }
        self.session = Some(session);
        Ok(SessionCreated {
            id: "in-process".into(),
            ..created
        })
    }

    fn tick(&mut self, req: &SessionTickRequest) -> Result<TickResponse, ClientError> {
        let session = self
            .session
            .as_mut()
            .ok_or(ClientError::State("tick before the session was started"))?;
        let (item, pending) = self.host.begin(session, req)?;
        let answer = evaluate(&mut self.evaluator, vec![item])
            .pop()
            .expect("one answer per item");
        Ok(self.host.finish(session, pending, answer))
    }

    fn finish(&mut self) -> Result<(), ClientError> {
        Ok(())
    }
}
