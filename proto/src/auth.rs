//! The shared cluster token: every RPC carries `authorization: Bearer
//! <token>`; servers reject any other request before it reaches a handler.

use std::path::Path;

use tonic::metadata::MetadataValue;
use tonic::service::Interceptor;
use tonic::{Request, Status};

/// Environment variable that holds the token when no file is given.
pub const TOKEN_ENV: &str = "BTF_CLUSTER_TOKEN";
/// Shortest token accepted: a guessable token is no protection.
pub const MIN_TOKEN_LEN: usize = 16;
/// Fewest distinct characters accepted (16 random base64 characters have
/// about 14; `aaaaaaaaaaaaaaaa` has one).
pub const MIN_DISTINCT: usize = 8;

/// Why a cluster token could not be loaded, made or accepted.
#[derive(Debug, thiserror::Error)]
pub enum TokenError {
    /// The token file could not be read.
    #[error("reading the cluster token file {path}: {source}")]
    Read {
        /// The token file's path.
        path: String,
        /// The I/O error.
        source: std::io::Error,
    },
    /// No token file was given and [`TOKEN_ENV`] is not set.
    #[error("no cluster token: give --token-file <file> or set {TOKEN_ENV}")]
    Missing,
    /// The token from the given origin is shorter than [`MIN_TOKEN_LEN`] characters.
    #[error("the cluster token from {0} is shorter than {MIN_TOKEN_LEN} characters")]
    TooShort(String),
    /// The token from the given origin has a character outside visible ASCII (`!` to `~`).
    #[error("the cluster token from {0} contains characters not allowed in a gRPC header")]
    BadCharacters(String),
    /// The token from the given origin has fewer than [`MIN_DISTINCT`] distinct characters.
    #[error("the cluster token from {0} uses fewer than {MIN_DISTINCT} distinct characters: it is guessable (generate one, e.g. head -c 32 /dev/urandom | base64)")]
    Weak(String),
    /// The operating system's random number generator failed (with its message).
    #[error("the operating system's random number generator failed: {0}")]
    Random(String),
}

/// A validated shared secret.
#[derive(Clone)]
pub struct ClusterToken(String);

impl std::fmt::Debug for ClusterToken {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str("ClusterToken(<redacted>)")
    }
}

impl PartialEq for ClusterToken {
    fn eq(&self, other: &Self) -> bool {
        self.matches(other.0.as_bytes())
    }
}

impl ClusterToken {
    /// Validates a token (surrounding whitespace trimmed); `origin` (a file or
    /// variable name) goes into the error.
    pub fn new(token: impl Into<String>, origin: &str) -> Result<Self, TokenError> {
        let token = token.into().trim().to_string();
        if token.len() < MIN_TOKEN_LEN {
            return Err(TokenError::TooShort(origin.into()));
        }
        if !token.bytes().all(|b| b.is_ascii_graphic()) {
            return Err(TokenError::BadCharacters(origin.into()));
        }
        let distinct = token.bytes().collect::<std::collections::HashSet<u8>>().len();
        if distinct < MIN_DISTINCT {
            return Err(TokenError::Weak(origin.into()));
        }
        Ok(Self(token))
    }

    /// From a file (its first line) if given, else from `BTF_CLUSTER_TOKEN`.
    pub fn load(file: Option<&Path>) -> Result<Self, TokenError> {
        match file {
            Some(path) => {
                let text = std::fs::read_to_string(path).map_err(|source| TokenError::Read {
                    path: path.display().to_string(),
                    source,
                })?;
                Self::new(text.lines().next().unwrap_or(""), &path.display().to_string())
            }
            None => match std::env::var(TOKEN_ENV) {
                Ok(t) => Self::new(t, TOKEN_ENV),
                Err(_) => Err(TokenError::Missing),
            },
        }
    }

    /// A fresh random token (256 bits from the operating system's CSPRNG,
    /// as hex) for an embedded cluster that lives in one process.
    pub fn random() -> Result<Self, TokenError> {
        let mut bytes = [0u8; 32];
        getrandom::fill(&mut bytes).map_err(|e| TokenError::Random(e.to_string()))?;
        Ok(Self(bytes.iter().map(|b| format!("{b:02x}")).collect()))
    }

    fn matches(&self, presented: &[u8]) -> bool {
        // Constant time in the token's length (subtle's comparison has no
        // early exit and is not optimised into one).
        use subtle::ConstantTimeEq;
        self.0.as_bytes().ct_eq(presented).into()
    }
}

/// Client side: adds the token to every request.
#[derive(Clone)]
pub struct TokenInterceptor {
    header: MetadataValue<tonic::metadata::Ascii>,
}

impl TokenInterceptor {
    /// An interceptor that presents `token`.
    pub fn new(token: &ClusterToken) -> Self {
        let header = format!("Bearer {}", token.0)
            .parse()
            .expect("token characters were validated");
        Self { header }
    }
}

impl Interceptor for TokenInterceptor {
    fn call(&mut self, mut req: Request<()>) -> Result<Request<()>, Status> {
        req.metadata_mut().insert("authorization", self.header.clone());
        Ok(req)
    }
}

/// What a presented token lets its holder do.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Role {
    /// Register, heartbeat, lease and report tiles.
    Worker,
    /// Submit, watch and cancel jobs.
    Client,
    /// Both (a cluster with one shared token).
    Both,
}

impl Role {
    /// Whether the role may make worker calls (register, heartbeat, lease, report).
    pub fn may_work(self) -> bool {
        matches!(self, Role::Worker | Role::Both)
    }
    /// Whether the role may make client calls (submit, watch and cancel jobs).
    pub fn may_submit(self) -> bool {
        matches!(self, Role::Client | Role::Both)
    }
}

/// Server side: rejects requests without a known token, and tags the
/// others with the token's [`Role`] (a request extension the handlers
/// check). With a client token the cluster token is the workers' only.
#[derive(Clone)]
pub struct TokenCheck {
    token: ClusterToken,
    client: Option<ClusterToken>,
}

impl TokenCheck {
    /// One token for workers and clients alike (requests get [`Role::Both`]).
    pub fn new(token: ClusterToken) -> Self {
        Self { token, client: None }
    }

    /// Workers present `worker`, clients `client`.
    pub fn with_roles(worker: ClusterToken, client: ClusterToken) -> Self {
        Self {
            token: worker,
            client: Some(client),
        }
    }
}

impl Interceptor for TokenCheck {
    fn call(&mut self, mut req: Request<()>) -> Result<Request<()>, Status> {
        let presented = req
            .metadata()
            .get("authorization")
            .and_then(|v| v.as_bytes().strip_prefix(b"Bearer "))
            .map(|t| t.to_vec());
        let role = presented.and_then(|t| match &self.client {
            None => self.token.matches(&t).then_some(Role::Both),
            Some(c) if c.matches(&t) => Some(Role::Client),
            Some(_) => self.token.matches(&t).then_some(Role::Worker),
        });
        match role {
            Some(r) => {
                req.extensions_mut().insert(r);
                Ok(req)
            }
            None => Err(Status::unauthenticated("missing or wrong cluster token")),
        }
    }
}

impl From<ClusterToken> for TokenCheck {
    fn from(token: ClusterToken) -> Self {
        TokenCheck::new(token)
    }
}

/// The role a request was let in with (requests that reach a handler
/// without the interceptor, as in unit tests, count as `Both`).
pub fn role_of<T>(req: &Request<T>) -> Role {
    req.extensions().get::<Role>().copied().unwrap_or(Role::Both)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn token_round_trip_and_rejection() {
        let token = ClusterToken::new("0123456789abcdef-token", "test").unwrap();
        let mut add = TokenInterceptor::new(&token);
        let mut check = TokenCheck::new(token);
        let req = add.call(Request::new(())).unwrap();
        assert!(check.call(req).is_ok());
        assert_eq!(
            check.call(Request::new(())).unwrap_err().code(),
            tonic::Code::Unauthenticated
        );
        let other = ClusterToken::new("fedcba9876543210-token", "test").unwrap();
        let req = TokenInterceptor::new(&other).call(Request::new(())).unwrap();
        assert!(check.call(req).is_err());
    }

    #[test]
    fn short_or_odd_tokens_are_refused() {
        assert!(matches!(ClusterToken::new("short", "t"), Err(TokenError::TooShort(_))));
        assert!(matches!(
            ClusterToken::new("aaaaaaaaaaaaaaaaaaaa", "t"),
            Err(TokenError::Weak(_))
        ));
        assert!(matches!(
            ClusterToken::new("0123456789abcdef ghi", "t"),
            Err(TokenError::BadCharacters(_))
        ));
        let (a, b) = (ClusterToken::random().unwrap(), ClusterToken::random().unwrap());
        assert_ne!(a.0, b.0);
        assert_eq!(a.0.len(), 64);
        assert!(
            ClusterToken::new(a.0.clone(), "test").is_ok(),
            "a random token passes the checks"
        );
    }
}
