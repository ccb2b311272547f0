//! Optional bearer-token authentication (SPEC §5 *Deployment*). `serve --token-file PATH` (or
//! [`TOKEN_FILE_ENV`]) makes every `/v1/*` route, and `/metrics` with `--protect-metrics`,
//! require `Authorization: Bearer <token>`, the token being the file's content with surrounding
//! whitespace (a trailing newline) trimmed. A missing or wrong token is answered 401 with the
//! JSON error shape and `WWW-Authenticate: Bearer realm="ccoguide"`. `/healthz` and
//! `/openapi.json` stay open.
//!
//! Tokens are compared in constant time (`subtle`) and never logged: [`BearerToken`]'s `Debug`
//! prints no part of it. The clients of this project (`sim --service`, the load example) read the
//! same variable and send the token ([`client_authorization`]).

use std::path::Path;

use subtle::ConstantTimeEq;

/// The environment variable naming the token file, read by `serve` (when `--token-file` is
/// absent) and by this project's clients.
pub const TOKEN_FILE_ENV: &str = "CCOGUIDE_TOKEN_FILE";

/// Why a token could not be read.
#[derive(Debug, thiserror::Error)]
pub enum TokenError {
    /// The file could not be read.
    #[error("token file {path}: {source}")]
    Read {
        /// The file.
        path: String,
        /// The cause.
        source: std::io::Error,
    },
    /// The file holds no token (only whitespace), or one HTTP cannot carry.
    #[error("token file {0}: {1}")]
    Invalid(String, &'static str),
}

/// A bearer token.
#[derive(Clone)]
pub struct BearerToken(Vec<u8>);

impl std::fmt::Debug for BearerToken {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str("BearerToken(<redacted>)")
    }
}

impl BearerToken {
    /// The token in file `path`: its content, surrounding whitespace trimmed; refused when empty
    /// or when it holds characters a header value cannot (control characters, non-ASCII).
    pub fn from_file(path: &Path) -> Result<Self, TokenError> {
        let shown = path.display().to_string();
        let text = std::fs::read_to_string(path).map_err(|source| TokenError::Read {
            path: shown.clone(),
            source,
        })?;
        let token = text.trim();
        if token.is_empty() {
            return Err(TokenError::Invalid(shown, "is empty"));
        }
        if !token.bytes().all(|b| b.is_ascii_graphic()) {
            return Err(TokenError::Invalid(
                shown,
                "holds whitespace inside, control or non-ASCII characters (a bearer token is printable ASCII)",
            ));
        }
        Ok(Self(token.as_bytes().to_vec()))
    }

    /// The token of the file [`TOKEN_FILE_ENV`] names, None when the variable is unset or empty.
    pub fn from_env() -> Result<Option<Self>, TokenError> {
        match std::env::var_os(TOKEN_FILE_ENV) {
            Some(p) if !p.is_empty() => Self::from_file(Path::new(&p)).map(Some),
            _ => Ok(None),
        }
    }

    /// Whether an `Authorization` header value carries this token (`Bearer <token>`, the scheme
    /// case-insensitive); the token bytes are compared in constant time.
    #[must_use]
    pub fn admits(&self, authorization: &[u8]) -> bool {
        let Some((scheme, given)) = split_scheme(authorization) else {
            return false;
        };
        scheme.eq_ignore_ascii_case(b"bearer") && bool::from(given.ct_eq(&self.0))
    }

    /// The `Authorization` header value a client sends.
    #[must_use]
    pub fn header_value(&self) -> String {
        format!("Bearer {}", String::from_utf8_lossy(&self.0))
    }
}

fn split_scheme(v: &[u8]) -> Option<(&[u8], &[u8])> {
    let i = v.iter().position(|&b| b == b' ')?;
    let rest = &v[i + 1..];
    let start = rest.iter().position(|&b| b != b' ')?;
    Some((&v[..i], &rest[start..]))
}

/// The `Authorization` header this project's clients send: from the token file
/// [`TOKEN_FILE_ENV`] names, when set.
pub fn client_authorization() -> Result<Option<String>, TokenError> {
    Ok(BearerToken::from_env()?.map(|t| t.header_value()))
}

/// Whether `path` needs the token (every `/v1/*` route; `/metrics` when protected).
#[must_use]
pub fn protected(path: &str, protect_metrics: bool) -> bool {
    path == "/v1" || path.starts_with("/v1/") || (protect_metrics && path == "/metrics")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn only_the_exact_bearer_token_is_admitted() {
        let t = BearerToken(b"s3cret-T0ken".to_vec());
        assert!(t.admits(b"Bearer s3cret-T0ken"));
        assert!(t.admits(b"bearer  s3cret-T0ken"));
        assert!(!t.admits(b"Bearer s3cret-T0ke"));
        assert!(!t.admits(b"Bearer s3cret-T0ken2"));
        assert!(!t.admits(b"Basic s3cret-T0ken"));
        assert!(!t.admits(b"s3cret-T0ken"));
        assert!(!t.admits(b""));
        assert!(!format!("{t:?}").contains("s3cret"));
    }

    #[test]
    fn the_v1_routes_are_protected_and_health_is_not() {
        assert!(protected("/v1/solve", false));
        assert!(protected("/v1/sessions/abc/tick", false));
        assert!(protected("/v1/unknown", false));
        assert!(!protected("/healthz", true));
        assert!(!protected("/v10", false));
        assert!(!protected("/metrics", false));
        assert!(protected("/metrics", true));
        assert!(!protected("/openapi.json", true));
    }
}
