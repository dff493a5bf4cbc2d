//! The HTTP API (DESIGN §5): jobs, sweeps, results, the worker protocol, health and metrics.
//!
//! Every handler takes its role and its body through the extractors of `extract` (so every
//! malformed, mistyped or invalid input gets the JSON error of the table below and touches
//! nothing), makes one store call and answers with a typed body of [`openapi`]. Errors are
//! `{"error": {"code", "message", "field"?}}`: 400 malformed, 401 no or bad token, 403 wrong
//! role, 404 unknown id or route, 405 wrong method, 409 state conflict or lost lease, 413 body too
//! large, 414 URI too long, 415 not JSON, 422 invalid spec (with the field), 431 head too large,
//! 503 not ready or timeout.
//!
//! By resource: `jobs`, `sweeps`, `leases` (the workers' side), `ops` (health, metrics,
//! the document), `admin` (backups); [`openapi`] is the one table of routes that the router and
//! the document are built from, and [`wire`] the connections under axum.

use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::sync::Arc;
use std::sync::atomic::{AtomicU64, Ordering};
use std::time::{Duration, Instant};

use axum::Router;
use axum::body::Bytes;
use axum::extract::rejection::BytesRejection;
use axum::extract::{DefaultBodyLimit, Query, Request, State};
use axum::http::{HeaderMap, HeaderValue, StatusCode, header};
use axum::middleware::{self, Next};
use axum::response::{IntoResponse, Response};
use serde::Deserialize;
use serde_json::{Value, json};
use tokio::sync::Notify;
use tracing::Instrument;

use crate::config::{Config, Role, hash_secret};
use overtop_runner::protocol::{
    ClaimRequest, CompleteRequest, FailRequest, HeartbeatRequest, MAX_WAIT_SECONDS, base64_decode,
};
use overtop_runner::spec::CheckedSpec;
use overtop_runner::store::{Job, JobState, NewJob, Store, StoreError, Submitted};

mod admin;
mod dashboard;
mod extract;
mod jobs;
mod leases;
pub mod openapi;
mod ops;
mod sweeps;
use extract::{Allowed, Caller, JsonBody, Path, ToRead, ToSubmit, ToWork};
pub mod wire;

/// A JSON error reply.
#[derive(Debug)]
pub struct ApiError {
    status: StatusCode,
    code: &'static str,
    message: String,
    field: Option<String>,
}

impl ApiError {
    fn new(status: StatusCode, code: &'static str, message: impl Into<String>) -> Self {
        Self {
            status,
            code,
            message: message.into(),
            field: None,
        }
    }

    fn field(mut self, field: Option<String>) -> Self {
        self.field = field;
        self
    }
}

impl IntoResponse for ApiError {
    fn into_response(self) -> Response {
        let mut error = json!({"code": self.code, "message": self.message});
        if let Some(f) = self.field {
            error["field"] = json!(f);
        }
        (self.status, axum::Json(json!({ "error": error }))).into_response()
    }
}

impl From<StoreError> for ApiError {
    fn from(e: StoreError) -> Self {
        match e {
            StoreError::NotFound(what) => Self::new(
                StatusCode::NOT_FOUND,
                "not_found",
                format!("{what} not found"),
            ),
            StoreError::Conflict(m) => Self::new(StatusCode::CONFLICT, "conflict", m),
            StoreError::Fenced(m) => Self::new(StatusCode::CONFLICT, "lease_lost", m),
            other => {
                tracing::error!(error = %other, "store failure");
                Self::new(
                    StatusCode::INTERNAL_SERVER_ERROR,
                    "internal",
                    "internal error; it has been logged with this request's id",
                )
            }
        }
    }
}

impl From<overtop_runner::SpecError> for ApiError {
    fn from(e: overtop_runner::SpecError) -> Self {
        Self::new(StatusCode::UNPROCESSABLE_ENTITY, "invalid_spec", e.message).field(e.field)
    }
}

type ApiResult = Result<Response, ApiError>;

/// Counters behind `/metrics`.
#[derive(Debug, Default)]
pub struct Metrics {
    requests: [AtomicU64; 5],
    latency_micros: AtomicU64,
    claims: AtomicU64,
    empty_claims: AtomicU64,
    completions: AtomicU64,
    failures: AtomicU64,
    run_micros: AtomicU64,
    runs: AtomicU64,
}

/// What every handler shares.
#[derive(Debug, Clone)]
pub struct AppState {
    /// The queue.
    pub store: Store,
    /// Configuration.
    pub config: Arc<Config>,
    /// (sha256, name, roles) of every configured token (and of the local workers' one).
    pub tokens: Arc<Vec<(String, String, Vec<Role>)>>,
    /// Whether requests need a token: decided at start, on when any token is configured or
    /// stored (`overtop admin tokens create`); it stays on when they are all revoked later.
    pub auth: bool,
    /// Woken when jobs are queued (long-polling claims wait on it).
    pub queued: Arc<Notify>,
    /// Counters.
    pub metrics: Arc<Metrics>,
}

impl AppState {
    /// State over `store` with `config`'s tokens plus `extra` (name, secret, role) ones, and
    /// those stored in `store`: auth is on when there is any.
    pub async fn open(
        store: Store,
        config: Config,
        extra: &[(String, String, Role)],
    ) -> Result<Self, StoreError> {
        let stored = store.live_tokens().await?;
        Ok(Self::with_stored_tokens(store, config, extra, stored > 0))
    }

    /// State over `store` with `config`'s tokens plus `extra` (name, secret, role) ones; the
    /// tokens stored in `store` are not looked at (auth is on only with configured ones).
    pub fn new(store: Store, config: Config, extra: &[(String, String, Role)]) -> Self {
        Self::with_stored_tokens(store, config, extra, false)
    }

    fn with_stored_tokens(
        store: Store,
        config: Config,
        extra: &[(String, String, Role)],
        stored: bool,
    ) -> Self {
        let mut tokens: Vec<(String, String, Vec<Role>)> = config
            .tokens
            .iter()
            .map(|t| (t.sha256.to_lowercase(), t.name.clone(), t.roles.clone()))
            .collect();
        let auth = stored || !tokens.is_empty();
        if auth {
            for (name, secret, role) in extra {
                tokens.push((hash_secret(secret), name.clone(), vec![*role]));
            }
        }
        Self {
            store,
            config: Arc::new(config),
            tokens: Arc::new(tokens),
            auth,
            queued: Arc::new(Notify::new()),
            metrics: Arc::new(Metrics::default()),
        }
    }

    fn lease_ms(&self) -> i64 {
        (self.config.server.lease_seconds * 1000.0) as i64
    }

    /// The name and roles of the bearer token `headers` carry (None: no bearer token), a
    /// configured one or a live one of the store (looked up on every request, so that a
    /// revocation holds from the next one on); 401 for a token that is neither.
    async fn identify(&self, headers: &HeaderMap) -> Result<Option<(String, Vec<Role>)>, ApiError> {
        // The scheme's name is case-insensitive (RFC 7235, §2.1).
        let bearer = headers
            .get(header::AUTHORIZATION)
            .and_then(|v| v.to_str().ok())
            .and_then(|v| v.trim_start().split_once(' '))
            .filter(|(scheme, _)| scheme.eq_ignore_ascii_case("bearer"))
            .map(|(_, secret)| secret);
        let Some(secret) = bearer else {
            return Ok(None);
        };
        let hash = hash_secret(secret.trim());
        match self.tokens.iter().find(|(h, _, _)| *h == hash) {
            Some((_, name, roles)) => Ok(Some((name.clone(), roles.clone()))),
            None => match self.store.token_by_hash(&hash).await? {
                Some((name, role)) => Ok(Some((name, role_from_name(&role).into_iter().collect()))),
                None => Err(ApiError::new(
                    StatusCode::UNAUTHORIZED,
                    "unauthorized",
                    "unknown token",
                )),
            },
        }
    }

    /// Checks the bearer token for `need` (None: a read) ([`AppState::identify`]).
    async fn authorize(&self, headers: &HeaderMap, need: Option<Role>) -> Result<(), ApiError> {
        if !self.auth {
            return Ok(());
        }
        let Some((name, roles)) = self.identify(headers).await? else {
            if need.is_none() && self.config.server.read_without_token {
                return Ok(());
            }
            return Err(ApiError::new(
                StatusCode::UNAUTHORIZED,
                "unauthorized",
                "this request needs an `Authorization: Bearer <token>` header",
            ));
        };
        tracing::Span::current().record("client", name.as_str());
        match need {
            None => Ok(()),
            Some(role) if roles.contains(&role) || roles.contains(&Role::Admin) => Ok(()),
            Some(role) => Err(ApiError::new(
                StatusCode::FORBIDDEN,
                "forbidden",
                format!("token `{name}` lacks the `{}` role", role_name(role)),
            )),
        }
    }
}

/// The name of a role in the config, the store and the messages.
pub fn role_name(r: Role) -> &'static str {
    match r {
        Role::Submit => "submit",
        Role::Work => "work",
        Role::Admin => "admin",
    }
}

/// The role named `name` ([`role_name`]).
pub fn role_from_name(name: &str) -> Option<Role> {
    [Role::Submit, Role::Work, Role::Admin]
        .into_iter()
        .find(|&r| role_name(r) == name)
}

/// The router over `state`.
pub fn app(state: AppState) -> Router {
    let limit = state.config.limits.body_bytes;
    let mut router = Router::new();
    for route in openapi::routes() {
        router = router.route(&openapi::router_path(route.path), route.handler);
    }
    router
        .fallback(|| async { ApiError::new(StatusCode::NOT_FOUND, "not_found", "no such route") })
        .method_not_allowed_fallback(|| async {
            ApiError::new(
                StatusCode::METHOD_NOT_ALLOWED,
                "method_not_allowed",
                "this route does not take that method",
            )
        })
        .layer(DefaultBodyLimit::max(limit))
        .layer(middleware::from_fn_with_state(state.clone(), observe))
        .with_state(state)
}

static REQUEST_IDS: AtomicU64 = AtomicU64::new(1);

/// The route as logged: a lease's token is a bearer secret (whoever holds it may heartbeat and
/// complete the lease), so it is replaced by `{token}` (issue 18).
fn logged_route(path: &str) -> std::borrow::Cow<'_, str> {
    const LEASES: &str = "/api/v1/leases/";
    match path.strip_prefix(LEASES) {
        Some(rest) if !rest.is_empty() => {
            let tail = rest.find('/').map_or("", |k| &rest[k..]);
            format!("{LEASES}{{token}}{tail}").into()
        }
        _ => path.into(),
    }
}

/// A span per request (id, method, route), the timeout, metrics and the response log line.
async fn observe(State(state): State<AppState>, request: Request, next: Next) -> Response {
    let id = REQUEST_IDS.fetch_add(1, Ordering::Relaxed);
    let (method, path) = (request.method().clone(), request.uri().path().to_string());
    // `client` (the token's name), `job` and `worker` are filled in by the handlers that know them.
    let span = tracing::info_span!(
        "request",
        id,
        %method,
        route = %logged_route(&path),
        client = tracing::field::Empty,
        job = tracing::field::Empty,
        worker = tracing::field::Empty,
    );
    let long_poll = path == "/api/v1/leases";
    // A backup copies the whole database before it answers.
    let backup = path == "/api/v1/admin/backup";
    let limit = Duration::from_secs_f64(if long_poll {
        state
            .config
            .limits
            .request_timeout_seconds
            .max(MAX_WAIT_SECONDS + 5.0)
    } else if backup {
        state.config.limits.request_timeout_seconds.max(3600.0)
    } else {
        state.config.limits.request_timeout_seconds
    });
    let started = Instant::now();
    let uri_bytes = request
        .uri()
        .path_and_query()
        .map_or(0, |p| p.as_str().len());
    let mut response = if uri_bytes > wire::MAX_URI_BYTES {
        ApiError::new(
            StatusCode::URI_TOO_LONG,
            "uri_too_long",
            format!(
                "the URI has {uri_bytes} bytes; the API reads at most {}",
                wire::MAX_URI_BYTES
            ),
        )
        .into_response()
    } else {
        match tokio::time::timeout(limit, next.run(request).instrument(span.clone())).await {
            Ok(r) => r,
            Err(_) => ApiError::new(
                StatusCode::SERVICE_UNAVAILABLE,
                "timeout",
                "the request took too long",
            )
            .into_response(),
        }
    };
    let micros = started.elapsed().as_micros() as u64;
    let status = response.status().as_u16();
    let m = &state.metrics;
    m.requests[((status / 100) as usize).clamp(1, 5) - 1].fetch_add(1, Ordering::Relaxed);
    m.latency_micros.fetch_add(micros, Ordering::Relaxed);
    span.in_scope(|| tracing::debug!(status, latency_us = micros, "answered"));
    if let Ok(v) = HeaderValue::from_str(&id.to_string()) {
        response.headers_mut().insert("x-request-id", v);
    }
    response
}

/// Parses a JSON body: 413 too large, 415 not JSON, 400 not UTF-8 or malformed.
fn json_body(headers: &HeaderMap, body: Result<Bytes, BytesRejection>) -> Result<Value, ApiError> {
    let body = body.map_err(|e| {
        let status = e.status();
        if status == StatusCode::PAYLOAD_TOO_LARGE {
            ApiError::new(
                status,
                "payload_too_large",
                "the request body is larger than limits.body_bytes",
            )
        } else {
            ApiError::new(
                StatusCode::BAD_REQUEST,
                "bad_request",
                "the request body could not be read",
            )
        }
    })?;
    // The media type itself, parameters (`; charset=utf-8`) aside: not `application/jsonx`.
    let json_type = headers
        .get(header::CONTENT_TYPE)
        .and_then(|v| v.to_str().ok())
        .is_some_and(|v| {
            v.split(';')
                .next()
                .unwrap_or_default()
                .trim()
                .eq_ignore_ascii_case("application/json")
        });
    if !json_type {
        return Err(ApiError::new(
            StatusCode::UNSUPPORTED_MEDIA_TYPE,
            "unsupported_media_type",
            "the body must be JSON with `Content-Type: application/json`",
        ));
    }
    let text = std::str::from_utf8(&body).map_err(|_| {
        ApiError::new(
            StatusCode::BAD_REQUEST,
            "bad_request",
            "the body is not valid UTF-8",
        )
    })?;
    serde_json::from_str::<UniqueKeys>(text)
        .map(|v| v.0)
        .map_err(|e| {
            ApiError::new(
                StatusCode::BAD_REQUEST,
                "malformed_json",
                format!("malformed JSON: {e}"),
            )
        })
}

/// A JSON value whose objects repeat no key: serde_json keeps the last of two silently, so
/// `{"priority": 1, "priority": 1000}` would be read as one of them without a word (issue 18,
/// item 6). A repeated key is malformed JSON here (RFC 8259 §4: names SHOULD be unique).
struct UniqueKeys(Value);

impl<'de> Deserialize<'de> for UniqueKeys {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        d.deserialize_any(UniqueKeysVisitor).map(UniqueKeys)
    }
}

struct UniqueKeysVisitor;

impl<'de> serde::de::Visitor<'de> for UniqueKeysVisitor {
    type Value = Value;

    fn expecting(&self, f: &mut std::fmt::Formatter) -> std::fmt::Result {
        f.write_str("a JSON value")
    }

    fn visit_bool<E>(self, v: bool) -> Result<Value, E> {
        Ok(Value::Bool(v))
    }

    fn visit_i64<E>(self, v: i64) -> Result<Value, E> {
        Ok(Value::from(v))
    }

    fn visit_u64<E>(self, v: u64) -> Result<Value, E> {
        Ok(Value::from(v))
    }

    fn visit_f64<E>(self, v: f64) -> Result<Value, E> {
        Ok(Value::from(v))
    }

    fn visit_str<E>(self, v: &str) -> Result<Value, E> {
        Ok(Value::String(v.to_string()))
    }

    fn visit_string<E>(self, v: String) -> Result<Value, E> {
        Ok(Value::String(v))
    }

    fn visit_unit<E>(self) -> Result<Value, E> {
        Ok(Value::Null)
    }

    fn visit_seq<A: serde::de::SeqAccess<'de>>(self, mut seq: A) -> Result<Value, A::Error> {
        let mut items = Vec::new();
        while let Some(UniqueKeys(v)) = seq.next_element()? {
            items.push(v);
        }
        Ok(Value::Array(items))
    }

    fn visit_map<A: serde::de::MapAccess<'de>>(self, mut map: A) -> Result<Value, A::Error> {
        let mut object = serde_json::Map::new();
        while let Some(key) = map.next_key::<String>()? {
            if object.contains_key(&key) {
                return Err(serde::de::Error::custom(format!("duplicate key `{key}`")));
            }
            let UniqueKeys(v) = map.next_value()?;
            object.insert(key, v);
        }
        Ok(Value::Object(object))
    }
}

/// Deserialises a typed body from a parsed value: 422 naming the field.
fn typed<T: serde::de::DeserializeOwned>(value: Value) -> Result<T, ApiError> {
    serde_json::from_value(value).map_err(|e| {
        let message = e.to_string();
        let field = message.split('`').nth(1).map(str::to_string);
        ApiError::new(StatusCode::UNPROCESSABLE_ENTITY, "invalid_request", message).field(field)
    })
}

/// An id as the API writes it: decimal digits only (no sign, no leading zero), so that
/// `/jobs/+1` or `/jobs/01` is no other name for job 1 (issue 18, item 6).
fn parse_id(raw: &str, what: &str) -> Result<i64, ApiError> {
    let canonical = !raw.is_empty()
        && raw.bytes().all(|b| b.is_ascii_digit())
        && (raw == "0" || !raw.starts_with('0'));
    canonical
        .then(|| raw.parse::<i64>().ok())
        .flatten()
        .ok_or_else(|| {
            // A long id is not echoed whole.
            let shown = if raw.chars().count() > 40 {
                format!("{}…", raw.chars().take(40).collect::<String>())
            } else {
                raw.to_string()
            };
            ApiError::new(
                StatusCode::NOT_FOUND,
                "not_found",
                format!("{what} {shown} not found"),
            )
        })
}

/// Names the job and the worker of this request in its span (the log lines, `--log-format json`).
fn log_fields(job: Option<i64>, worker: Option<&str>) {
    let span = tracing::Span::current();
    if let Some(job) = job {
        span.record("job", job);
    }
    if let Some(worker) = worker {
        span.record("worker", worker);
    }
}

/// A typed body (one of [`openapi`]'s, whose schemas the document shows) with `status`.
fn reply<T: serde::Serialize>(status: StatusCode, body: &T) -> ApiResult {
    Ok((status, axum::Json(body)).into_response())
}

fn ok(status: StatusCode, v: Value) -> ApiResult {
    Ok((status, axum::Json(v)).into_response())
}

fn yes() -> bool {
    true
}

fn one() -> u32 {
    1
}

/// Refuses a job whose estimated work ([`CheckedSpec::estimated_work`]) exceeds `limit`
/// particle-steps (`limits.job_particle_steps`), saying the estimate.
fn check_work(spec: &CheckedSpec, limit: f64) -> Result<(), ApiError> {
    let (particles, steps) = spec.estimated_work();
    let work = particles * steps;
    if work <= limit {
        return Ok(());
    }
    Err(ApiError::new(
        StatusCode::UNPROCESSABLE_ENTITY,
        "invalid_spec",
        format!(
            "this job would take about {work:.1e} particle-steps ({particles:.0} particles × {steps:.0} \
             steps; about {:.0} hours at 1 M particle-steps/s), more than limits.job_particle_steps = \
             {limit:.1e}: shorten solver.end_time, coarsen solver.particle_spacing or lengthen the time step",
            work / 1e6 / 3600.0
        ),
    )
    .field(Some("solver".into())))
}

/// Bounds of request fields, checked by the handlers and stated by the schemas of [`openapi`].
pub(crate) mod bounds {
    /// A job's or a sweep's priority.
    pub const PRIORITY: (i64, i64) = (-1000, 1000);
    /// A job's attempts.
    pub const ATTEMPTS: (i64, i64) = (1, 100);
    /// Jobs per page of `GET /jobs`, and the default.
    pub const LIST_LIMIT: (u32, u32) = (1, 1000);
    /// Jobs per page when `limit` is not given.
    pub const LIST_DEFAULT: i64 = 100;
    /// Longest sweep name and artifact name (characters).
    pub const NAME_CHARS: usize = 200;
}

#[cfg(test)]
mod tests {
    use super::logged_route;

    #[test]
    fn lease_tokens_are_left_out_of_logged_routes() {
        assert_eq!(
            logged_route("/api/v1/leases/3f9a0c1e/result"),
            "/api/v1/leases/{token}/result"
        );
        assert_eq!(
            logged_route("/api/v1/leases/3f9a0c1e"),
            "/api/v1/leases/{token}"
        );
        assert_eq!(logged_route("/api/v1/leases"), "/api/v1/leases");
        assert_eq!(logged_route("/api/v1/jobs/7"), "/api/v1/jobs/7");
    }
}
