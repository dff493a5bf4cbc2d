//! The HTTP API (DESIGN §5): jobs, sweeps, results, the worker protocol, health and metrics.
//!
//! Every handler checks its role, parses its own body (so every malformed, mistyped or invalid
//! input gets the JSON error of the table below and touches nothing), makes one store call and
//! answers. Errors are `{"error": {"code", "message", "field"?}}`: 400 malformed, 401 no or bad
//! token, 403 wrong role, 404 unknown id or route, 405 wrong method, 409 state conflict or lost
//! lease, 413 body too large, 415 not JSON, 422 invalid spec (with the field), 503 timeout.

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
use axum::routing::{get, post, put};
use serde::Deserialize;
use serde_json::{Value, json};
use tokio::sync::Notify;
use tracing::Instrument;

use crate::config::{Config, Role, hash_secret};
use overtop_runner::protocol::{
    ClaimRequest, CompleteRequest, FailRequest, HeartbeatRequest, MAX_WAIT_SECONDS, base64_decode,
};
use overtop_runner::spec::RunSpec;
use overtop_runner::store::{Job, JobState, NewJob, Store, StoreError, Submitted};

mod admin;
mod extract;
pub mod openapi;
use extract::{Allowed, JsonBody, Path, ToRead, ToSubmit, ToWork};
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

    /// Checks the bearer token for `need` (None: a read): a configured one, or a live one of the
    /// store (looked up on every request, so that a revocation holds from the next one on).
    async fn authorize(&self, headers: &HeaderMap, need: Option<Role>) -> Result<(), ApiError> {
        if !self.auth {
            return Ok(());
        }
        // The scheme's name is case-insensitive (RFC 7235, §2.1).
        let bearer = headers
            .get(header::AUTHORIZATION)
            .and_then(|v| v.to_str().ok())
            .and_then(|v| v.trim_start().split_once(' '))
            .filter(|(scheme, _)| scheme.eq_ignore_ascii_case("bearer"))
            .map(|(_, secret)| secret);
        let Some(secret) = bearer else {
            if need.is_none() && self.config.server.read_without_token {
                return Ok(());
            }
            return Err(ApiError::new(
                StatusCode::UNAUTHORIZED,
                "unauthorized",
                "this request needs an `Authorization: Bearer <token>` header",
            ));
        };
        let hash = hash_secret(secret.trim());
        let (name, roles) = match self.tokens.iter().find(|(h, _, _)| *h == hash) {
            Some((_, name, roles)) => (name.clone(), roles.clone()),
            None => match self.store.token_by_hash(&hash).await? {
                Some((name, role)) => (name, role_from_name(&role).into_iter().collect()),
                None => {
                    return Err(ApiError::new(
                        StatusCode::UNAUTHORIZED,
                        "unauthorized",
                        "unknown token",
                    ));
                }
            },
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

async fn readyz(State(s): State<AppState>) -> Response {
    if !s.store.ping().await {
        return ApiError::new(
            StatusCode::SERVICE_UNAVAILABLE,
            "unavailable",
            "the database does not answer",
        )
        .into_response();
    }
    match s.store.write_failure() {
        None => (
            StatusCode::OK,
            axum::Json(openapi::Status {
                status: "ready".into(),
            }),
        )
            .into_response(),
        Some(failure) => ApiError::new(
            StatusCode::SERVICE_UNAVAILABLE,
            "unavailable",
            format!("writes to the database fail ({failure}); ready again once one succeeds"),
        )
        .into_response(),
    }
}

/// A read like any other: open only where reads need no token.
async fn metrics(State(s): State<AppState>, _: Allowed<ToRead>) -> ApiResult {
    let m = &s.metrics;
    let mut out = String::new();
    out.push_str("# HELP overtop_jobs Jobs by state.\n# TYPE overtop_jobs gauge\n");
    let counts: BTreeMap<String, i64> = s.store.counts().await?.into_iter().collect();
    for st in JobState::ALL {
        let _ = writeln!(
            out,
            "overtop_jobs{{state=\"{}\"}} {}",
            st.as_str(),
            counts.get(st.as_str()).unwrap_or(&0)
        );
    }
    let c = |a: &AtomicU64| a.load(Ordering::Relaxed);
    let _ = writeln!(
        out,
        "# HELP overtop_claims_total Leases handed out.\n# TYPE overtop_claims_total counter\novertop_claims_total {}",
        c(&m.claims)
    );
    let _ = writeln!(
        out,
        "# HELP overtop_empty_claims_total Claims answered with no job.\n# TYPE overtop_empty_claims_total counter\novertop_empty_claims_total {}",
        c(&m.empty_claims)
    );
    let _ = writeln!(
        out,
        "# HELP overtop_completions_total Results stored.\n# TYPE overtop_completions_total counter\novertop_completions_total {}",
        c(&m.completions)
    );
    let _ = writeln!(
        out,
        "# HELP overtop_failures_total Failures reported by workers.\n# TYPE overtop_failures_total counter\novertop_failures_total {}",
        c(&m.failures)
    );
    let _ = writeln!(
        out,
        "# HELP overtop_run_seconds Solver wall time of stored results.\n# TYPE overtop_run_seconds summary\novertop_run_seconds_sum {}\novertop_run_seconds_count {}",
        c(&m.run_micros) as f64 / 1e6,
        c(&m.runs)
    );
    out.push_str("# HELP overtop_http_requests_total HTTP requests by status class.\n# TYPE overtop_http_requests_total counter\n");
    let mut total = 0;
    for (k, n) in m.requests.iter().enumerate() {
        total += c(n);
        let _ = writeln!(
            out,
            "overtop_http_requests_total{{class=\"{}xx\"}} {}",
            k + 1,
            c(n)
        );
    }
    let _ = writeln!(
        out,
        "# HELP overtop_http_request_seconds HTTP latency.\n# TYPE overtop_http_request_seconds summary\novertop_http_request_seconds_sum {}\novertop_http_request_seconds_count {total}",
        c(&m.latency_micros) as f64 / 1e6
    );
    Ok(([(header::CONTENT_TYPE, "text/plain; version=0.0.4")], out).into_response())
}

async fn openapi(_: Allowed<ToRead>) -> ApiResult {
    static DOCUMENT: std::sync::OnceLock<Value> = std::sync::OnceLock::new();
    ok(
        StatusCode::OK,
        DOCUMENT.get_or_init(openapi::document).clone(),
    )
}

async fn healthz() -> ApiResult {
    reply(
        StatusCode::OK,
        &openapi::Status {
            status: "ok".into(),
        },
    )
}

/// Options of a submission, beside the spec.
fn split_options(
    mut v: Value,
    keys: &[&str],
) -> Result<(Value, BTreeMap<String, Value>), ApiError> {
    let object = v.as_object_mut().ok_or_else(|| {
        ApiError::new(
            StatusCode::UNPROCESSABLE_ENTITY,
            "invalid_request",
            "the body must be a JSON object",
        )
    })?;
    let mut options = BTreeMap::new();
    for k in keys {
        if let Some(x) = object.remove(*k) {
            options.insert(k.to_string(), x);
        }
    }
    Ok((v, options))
}

fn bool_option(o: &BTreeMap<String, Value>, key: &str, default: bool) -> Result<bool, ApiError> {
    match o.get(key) {
        None => Ok(default),
        Some(Value::Bool(b)) => Ok(*b),
        Some(_) => Err(ApiError::new(
            StatusCode::UNPROCESSABLE_ENTITY,
            "invalid_request",
            format!("`{key}` must be true or false"),
        )
        .field(Some(key.to_string()))),
    }
}

fn int_option(
    o: &BTreeMap<String, Value>,
    key: &str,
    default: i64,
    lo: i64,
    hi: i64,
) -> Result<i64, ApiError> {
    match o.get(key) {
        None => Ok(default),
        Some(v) => v.as_i64().filter(|x| (lo..=hi).contains(x)).ok_or_else(|| {
            ApiError::new(
                StatusCode::UNPROCESSABLE_ENTITY,
                "invalid_request",
                format!("`{key}` must be an integer in [{lo}, {hi}]"),
            )
            .field(Some(key.to_string()))
        }),
    }
}

fn spec_from(value: Value) -> Result<RunSpec, ApiError> {
    let spec = RunSpec::from_value(value)?;
    spec.validate()?;
    Ok(spec)
}

async fn submit_job(
    State(s): State<AppState>,
    _: Allowed<ToSubmit>,
    JsonBody(body): JsonBody,
) -> ApiResult {
    let (value, options) = split_options(body, &["cache", "priority", "max_attempts"])?;
    let use_cache = bool_option(&options, "cache", true)?;
    let priority = int_option(&options, "priority", 0, -1000, 1000)?;
    let max_attempts = int_option(
        &options,
        "max_attempts",
        s.config.server.max_attempts,
        1,
        100,
    )?;
    let spec = spec_from(value)?;
    check_work(&spec, s.config.limits.job_particle_steps)?;
    let job = NewJob {
        spec,
        parameters: json!({}),
        priority,
        max_attempts,
    };
    match s.store.submit(job, use_cache).await? {
        Submitted::Queued(job) => {
            s.queued.notify_waiters();
            reply(
                StatusCode::CREATED,
                &openapi::Submission {
                    cache: openapi::CacheOutcome::Miss,
                    job,
                    result: None,
                },
            )
        }
        Submitted::CacheHit(job) => {
            let result = s.store.result(job.id).await?;
            reply(
                StatusCode::OK,
                &openapi::Submission {
                    cache: openapi::CacheOutcome::Hit,
                    job,
                    result: Some(openapi::StoredResult(result)),
                },
            )
        }
    }
}

#[derive(Debug, Deserialize)]
struct ListQuery {
    state: Option<String>,
    sweep: Option<String>,
    after: Option<String>,
    limit: Option<String>,
}

async fn list_jobs(
    State(s): State<AppState>,
    _: Allowed<ToRead>,
    q: Result<Query<ListQuery>, axum::extract::rejection::QueryRejection>,
) -> ApiResult {
    let Query(q) =
        q.map_err(|e| ApiError::new(StatusCode::BAD_REQUEST, "bad_request", e.body_text()))?;
    let bad = |field: &str, m: String| {
        ApiError::new(StatusCode::UNPROCESSABLE_ENTITY, "invalid_request", m)
            .field(Some(field.to_string()))
    };
    let state = q
        .state
        .as_deref()
        .map(str::parse::<JobState>)
        .transpose()
        .map_err(|e| bad("state", e))?;
    let sweep = q
        .sweep
        .as_deref()
        .map(str::parse::<i64>)
        .transpose()
        .map_err(|_| bad("sweep", "sweep must be an integer id".into()))?;
    let after = q
        .after
        .as_deref()
        .map(str::parse::<i64>)
        .transpose()
        .map_err(|_| {
            bad(
                "after",
                "after must be a job id (the previous page's next_cursor)".into(),
            )
        })?
        .unwrap_or(0);
    let limit = q
        .limit
        .as_deref()
        .map(str::parse::<i64>)
        .transpose()
        .ok()
        .flatten()
        .filter(|l| (1..=1000).contains(l));
    if q.limit.is_some() && limit.is_none() {
        return Err(bad("limit", "limit must be an integer in [1, 1000]".into()));
    }
    let limit = limit.unwrap_or(100);
    let jobs = s.store.jobs(state, sweep, after, limit).await?;
    let next = (jobs.len() as i64 == limit)
        .then(|| jobs.last().map(|j| j.id))
        .flatten();
    reply(
        StatusCode::OK,
        &openapi::JobList {
            jobs,
            next_cursor: next,
        },
    )
}

async fn get_job(
    State(s): State<AppState>,
    _: Allowed<ToRead>,
    Path(id): Path<String>,
) -> ApiResult {
    let job = s.store.job(parse_id(&id, "job")?).await?;
    log_fields(Some(job.id), None);
    let result = if job.state == JobState::Succeeded {
        Some(openapi::StoredResult(s.store.result(job.id).await?))
    } else {
        None
    };
    reply(StatusCode::OK, &openapi::JobView { job, result })
}

async fn get_result(
    State(s): State<AppState>,
    _: Allowed<ToRead>,
    Path(id): Path<String>,
) -> ApiResult {
    reply(
        StatusCode::OK,
        &openapi::StoredResult(s.store.result(parse_id(&id, "job")?).await?),
    )
}

async fn cancel_job(
    State(s): State<AppState>,
    _: Allowed<ToSubmit>,
    Path(id): Path<String>,
) -> ApiResult {
    let job = s
        .store
        .cancel(parse_id(&id, "job")?, "cancelled by a user")
        .await?;
    reply(StatusCode::OK, &openapi::JobOnly { job })
}

async fn job_events(
    State(s): State<AppState>,
    _: Allowed<ToRead>,
    Path(id): Path<String>,
) -> ApiResult {
    reply(
        StatusCode::OK,
        &openapi::Events {
            events: s.store.events(parse_id(&id, "job")?).await?,
        },
    )
}

async fn artifact_names(
    State(s): State<AppState>,
    _: Allowed<ToRead>,
    Path(id): Path<String>,
) -> ApiResult {
    let id = parse_id(&id, "job")?;
    s.store.job(id).await?;
    reply(
        StatusCode::OK,
        &openapi::ArtifactNames {
            artifacts: s.store.artifact_names(id).await?,
        },
    )
}

async fn artifact(
    State(s): State<AppState>,
    _: Allowed<ToRead>,
    Path((id, name)): Path<(String, String)>,
) -> ApiResult {
    let bytes = s.store.artifact(parse_id(&id, "job")?, &name).await?;
    let kind = if name.ends_with(".csv") {
        "text/csv"
    } else if name.ends_with(".png") {
        "image/png"
    } else if name.ends_with(".vtu") || name.ends_with(".pvd") {
        "application/xml"
    } else {
        "application/octet-stream"
    };
    Ok(([(header::CONTENT_TYPE, kind)], bytes).into_response())
}

fn yes() -> bool {
    true
}

fn one() -> u32 {
    1
}

async fn create_sweep(
    State(s): State<AppState>,
    _: Allowed<ToSubmit>,
    JsonBody(body): JsonBody,
) -> ApiResult {
    let request: openapi::SweepRequest = typed(body)?;
    if request.name.trim().is_empty() || request.name.len() > 200 {
        return Err(ApiError::new(
            StatusCode::UNPROCESSABLE_ENTITY,
            "invalid_request",
            "name must have 1 to 200 characters",
        )
        .field(Some("name".into())));
    }
    if !(-1000..=1000).contains(&request.priority) {
        return Err(ApiError::new(
            StatusCode::UNPROCESSABLE_ENTITY,
            "invalid_request",
            format!(
                "priority must be in [-1000, 1000], got {}",
                request.priority
            ),
        )
        .field(Some("priority".into())));
    }
    let grid = overtop_runner::sweep::with_replicates(&request.grid, request.replicates)?;
    let points = overtop_runner::sweep::expand(&request.base, &grid, s.config.limits.sweep_jobs)?;
    for point in &points {
        check_work(&point.spec, s.config.limits.job_particle_steps)?;
    }
    let jobs: Vec<NewJob> = points
        .into_iter()
        .map(|p| NewJob {
            spec: p.spec,
            parameters: p.parameters,
            priority: request.priority,
            max_attempts: s.config.server.max_attempts,
        })
        .collect();
    let grid = serde_json::to_value(&grid).unwrap_or(Value::Null);
    let (id, hits) = s
        .store
        .create_sweep(&request.name, &request.base, &grid, &jobs, request.cache)
        .await?;
    s.queued.notify_waiters();
    let sweep = s.store.sweep(id).await?;
    reply(
        StatusCode::CREATED,
        &openapi::SweepCreated {
            sweep,
            jobs: jobs.len(),
            cache_hits: hits,
        },
    )
}

async fn list_sweeps(State(s): State<AppState>, _: Allowed<ToRead>) -> ApiResult {
    reply(
        StatusCode::OK,
        &openapi::SweepList {
            sweeps: s.store.sweeps(1000).await?,
        },
    )
}

async fn get_sweep(
    State(s): State<AppState>,
    _: Allowed<ToRead>,
    Path(id): Path<String>,
) -> ApiResult {
    reply(
        StatusCode::OK,
        &openapi::SweepView {
            sweep: s.store.sweep(parse_id(&id, "sweep")?).await?,
        },
    )
}

async fn sweep_results(
    State(s): State<AppState>,
    _: Allowed<ToRead>,
    Path(id): Path<String>,
) -> ApiResult {
    let rows = s.store.sweep_results(parse_id(&id, "sweep")?).await?;
    let points = summarise(&rows);
    let results = rows
        .into_iter()
        .map(|(job, result)| openapi::SweepRow {
            job_id: job.id,
            state: job.state,
            parameters: job.parameters,
            result: result.map(openapi::StoredResult),
        })
        .collect();
    reply(StatusCode::OK, &openapi::SweepResults { results, points })
}

/// The sweep's points over their replicates ([`overtop_runner::sweep::summarise`]).
fn summarise(rows: &[(Job, Option<Value>)]) -> Vec<overtop_runner::sweep::PointSummary> {
    let rows: Vec<(i64, &Value, Option<&Value>)> = rows
        .iter()
        .map(|(job, result)| (job.id, &job.parameters, result.as_ref()))
        .collect();
    overtop_runner::sweep::summarise(&rows)
}

/// Result columns of the sweep CSV: (header, JSON pointer into the result).
pub const CSV_COLUMNS: &[(&str, &str)] = &[
    ("B", "/overtopping/B"),
    ("d", "/overtopping/d"),
    ("Q", "/overtopping/Q"),
    ("Q_over_HL", "/overtopping/Q_over_HL"),
    ("quantum_Q_over_HL", "/overtopping/quantum_Q_over_HL"),
    ("H", "/waves/H"),
    ("L", "/waves/L"),
    ("C", "/waves/C"),
    ("H_over_L", "/waves/steepness"),
    ("tan_theta", "/structure/tan_theta"),
    ("wall_seconds", "/run/wall_seconds"),
];

/// Columns added to the sweep CSV when a run measured waves one by one: the spread of Q and
/// Q/HL over its measured waves (the means are the Q and Q_over_HL columns).
pub const PER_WAVE_CSV_COLUMNS: &[(&str, &str)] = &[
    ("Q_wave_std", "/overtopping/per_wave/Q/std"),
    ("Q_wave_ci95_low", "/overtopping/per_wave/Q/ci95/0"),
    ("Q_wave_ci95_high", "/overtopping/per_wave/Q/ci95/1"),
    ("Q_over_HL_wave_std", "/overtopping/per_wave/Q_over_HL/std"),
    (
        "Q_over_HL_wave_ci95_low",
        "/overtopping/per_wave/Q_over_HL/ci95/0",
    ),
    (
        "Q_over_HL_wave_ci95_high",
        "/overtopping/per_wave/Q_over_HL/ci95/1",
    ),
];

fn csv_cell(v: &Value) -> String {
    let text = match v {
        Value::String(s) => s.clone(),
        Value::Null => String::new(),
        other => other.to_string(),
    };
    if text.contains([',', '"', '\n']) {
        format!("\"{}\"", text.replace('"', "\"\""))
    } else {
        text
    }
}

async fn sweep_results_csv(
    State(s): State<AppState>,
    _: Allowed<ToRead>,
    Path(id): Path<String>,
) -> ApiResult {
    let id = parse_id(&id, "sweep")?;
    let sweep = s.store.sweep(id).await?;
    let fields: Vec<String> = sweep
        .grid
        .as_object()
        .map(|g| g.keys().cloned().collect())
        .unwrap_or_default();
    let rows = s.store.sweep_results(id).await?;
    // With replicates, each row also carries its point's spread of the summarised values.
    let replicated = fields
        .iter()
        .any(|f| f == overtop_runner::sweep::REPLICATE_FIELD);
    let points = if replicated {
        summarise(&rows)
    } else {
        Vec::new()
    };
    let point_of: std::collections::HashMap<i64, &overtop_runner::sweep::PointSummary> = points
        .iter()
        .flat_map(|p| p.jobs.iter().map(move |&j| (j, p)))
        .collect();
    let per_wave = rows.iter().any(|(_, r)| {
        r.as_ref()
            .is_some_and(|r| r.pointer("/overtopping/per_wave").is_some())
    });
    let columns: Vec<(&str, &str)> = CSV_COLUMNS
        .iter()
        .chain(if per_wave { PER_WAVE_CSV_COLUMNS } else { &[] })
        .copied()
        .collect();
    let mut out = String::from("job_id");
    for f in &fields {
        let _ = write!(out, ",{f}");
    }
    for (h, _) in &columns {
        let _ = write!(out, ",{h}");
    }
    out.push_str(",state");
    if replicated {
        for (name, _) in overtop_runner::sweep::SUMMARISED {
            let _ = write!(
                out,
                ",{name}_n,{name}_mean,{name}_std,{name}_ci95_low,{name}_ci95_high"
            );
        }
    }
    out.push('\n');
    for (job, result) in &rows {
        let _ = write!(out, "{}", job.id);
        for f in &fields {
            let _ = write!(
                out,
                ",{}",
                csv_cell(job.parameters.get(f).unwrap_or(&Value::Null))
            );
        }
        for (_, pointer) in &columns {
            let v = result
                .as_ref()
                .and_then(|r| r.pointer(pointer))
                .cloned()
                .unwrap_or(Value::Null);
            let _ = write!(out, ",{}", csv_cell(&v));
        }
        let _ = write!(out, ",{}", job.state.as_str());
        if let Some(point) = point_of.get(&job.id) {
            for (name, _) in overtop_runner::sweep::SUMMARISED {
                let cells = match point.values.get(*name) {
                    Some(v) => {
                        // Numbers as JSON writes them, like the per-run columns.
                        let num = |x: Option<f64>| csv_cell(&json!(x));
                        let [lo, hi] = v.ci95.map_or([None, None], |[a, b]| [Some(a), Some(b)]);
                        let mean = num(Some(v.mean));
                        format!(",{},{mean},{},{},{}", v.n, num(v.std), num(lo), num(hi))
                    }
                    None => ",0,,,,".to_string(),
                };
                out.push_str(&cells);
            }
        }
        out.push('\n');
    }
    Ok(([(header::CONTENT_TYPE, "text/csv")], out).into_response())
}

async fn retry_sweep(
    State(s): State<AppState>,
    _: Allowed<ToSubmit>,
    Path(id): Path<String>,
) -> ApiResult {
    let n = s.store.retry_sweep(parse_id(&id, "sweep")?).await?;
    s.queued.notify_waiters();
    reply(StatusCode::OK, &openapi::Requeued { requeued: n })
}

async fn cancel_sweep(
    State(s): State<AppState>,
    _: Allowed<ToSubmit>,
    Path(id): Path<String>,
) -> ApiResult {
    reply(
        StatusCode::OK,
        &openapi::Cancelled {
            cancelled: s.store.cancel_sweep(parse_id(&id, "sweep")?).await?,
        },
    )
}

async fn claim(
    State(s): State<AppState>,
    _: Allowed<ToWork>,
    JsonBody(body): JsonBody,
) -> ApiResult {
    let request: ClaimRequest = typed(body)?;
    if !(0.0..=MAX_WAIT_SECONDS).contains(&request.wait_seconds) {
        return Err(ApiError::new(
            StatusCode::UNPROCESSABLE_ENTITY,
            "invalid_request",
            format!("wait_seconds must be in [0, {MAX_WAIT_SECONDS}]"),
        )
        .field(Some("wait_seconds".into())));
    }
    if let Some(failure) = s.store.write_failure() {
        // A job handed out now could not be handed back: its result would not fit either.
        return Err(ApiError::new(
            StatusCode::SERVICE_UNAVAILABLE,
            "unavailable",
            format!("no work while writes to the database fail ({failure})"),
        ));
    }
    check_worker(&request.worker)?;
    s.store.register_worker(&request.worker).await?;
    let wait = request
        .wait_seconds
        .min(s.config.server.max_claim_wait_seconds);
    let deadline = Instant::now() + Duration::from_secs_f64(wait);
    loop {
        let notified = s.queued.notified();
        if let Some(lease) = s.store.claim(&request.worker.id, s.lease_ms()).await? {
            s.metrics.claims.fetch_add(1, Ordering::Relaxed);
            log_fields(Some(lease.job_id), Some(&request.worker.id));
            return reply(StatusCode::OK, &lease);
        }
        let left = deadline.saturating_duration_since(Instant::now());
        if left.is_zero() {
            s.metrics.empty_claims.fetch_add(1, Ordering::Relaxed);
            return Ok(StatusCode::NO_CONTENT.into_response());
        }
        // Woken by a submission, or every half second to see expired leases come back.
        let _ = tokio::time::timeout(left.min(Duration::from_millis(500)), notified).await;
    }
}

/// Refuses a job whose estimated work ([`RunSpec::estimated_work`]) exceeds `limit`
/// particle-steps (`limits.job_particle_steps`), saying the estimate.
fn check_work(spec: &RunSpec, limit: f64) -> Result<(), ApiError> {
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

/// Most slots one worker may announce.
const MAX_WORKER_SLOTS: i64 = 1024;

/// A text a person reads back (a name, an id): no control characters (NUL included) and no
/// bidirectional overrides or isolates, which can make a listing read other than it is.
fn printable(text: &str) -> bool {
    !text
        .chars()
        .any(|c| c.is_control() || matches!(c, '\u{202A}'..='\u{202E}' | '\u{2066}'..='\u{2069}'))
}

/// A claimant's registration: an id of 1–200 printable characters, a host of at most 255, a
/// process id ≥ 1 and 1 to [`MAX_WORKER_SLOTS`] slots (issue 18, item 5).
fn check_worker(w: &overtop_runner::store::WorkerInfo) -> Result<(), ApiError> {
    let invalid = |field: &str, message: String| {
        ApiError::new(StatusCode::UNPROCESSABLE_ENTITY, "invalid_request", message)
            .field(Some(field.into()))
    };
    if w.id.trim().is_empty() || w.id.chars().count() > 200 || !printable(&w.id) {
        return Err(invalid(
            "worker.id",
            "worker.id must have 1 to 200 printable characters".into(),
        ));
    }
    if w.host.chars().count() > 255 || !printable(&w.host) {
        return Err(invalid(
            "worker.host",
            "worker.host must have at most 255 printable characters".into(),
        ));
    }
    if w.pid < 1 {
        return Err(invalid(
            "worker.pid",
            format!("worker.pid must be at least 1, got {}", w.pid),
        ));
    }
    if !(1..=MAX_WORKER_SLOTS).contains(&w.slots) {
        return Err(invalid(
            "worker.slots",
            format!(
                "worker.slots must be in [1, {MAX_WORKER_SLOTS}], got {}",
                w.slots
            ),
        ));
    }
    Ok(())
}

async fn heartbeat(
    State(s): State<AppState>,
    _: Allowed<ToWork>,
    Path(token): Path<String>,
    JsonBody(body): JsonBody,
) -> ApiResult {
    let request: HeartbeatRequest = typed(body)?;
    log_fields(None, Some(&request.worker_id));
    let progress = serde_json::to_value(request.progress).unwrap_or(Value::Null);
    let reply = s
        .store
        .heartbeat(&token, &request.worker_id, &progress, s.lease_ms())
        .await?;
    self::reply(StatusCode::OK, &reply)
}

/// A result is stored (and served from the cache) only when it is a flume result of this
/// server's solver version: every field of its type present and of its type (JSON has no NaN
/// or infinity, so every required number is finite), and `run.solver_version` the version that
/// the job's hash was made with (issue 18).
fn check_result(result: &Value) -> Result<(), ApiError> {
    let invalid = |field: &str, message: String| {
        ApiError::new(StatusCode::UNPROCESSABLE_ENTITY, "invalid_result", message)
            .field(Some(field.into()))
    };
    let parsed = <overtop_mps::flume::FlumeResult as Deserialize>::deserialize(result)
        .map_err(|e| invalid("result", format!("the result is not a flume result: {e}")))?;
    let version = &parsed.run.solver_version;
    if version != overtop_mps::SOLVER_VERSION {
        return Err(invalid(
            "result.run.solver_version",
            format!(
                "the result was computed by `{version}`; this server's jobs need `{}`",
                overtop_mps::SOLVER_VERSION
            ),
        ));
    }
    Ok(())
}

async fn complete(
    State(s): State<AppState>,
    _: Allowed<ToWork>,
    Path(token): Path<String>,
    JsonBody(body): JsonBody,
) -> ApiResult {
    let request: CompleteRequest = typed(body)?;
    log_fields(None, Some(&request.worker_id));
    check_result(&request.result)?;
    let mut artifacts = Vec::with_capacity(request.artifacts.len());
    for (name, content) in &request.artifacts {
        let valid_name = !name.is_empty()
            && name.len() <= 200
            && !name.contains("..")
            && !name.starts_with('/')
            && printable(name);
        let bytes = base64_decode(content)
            .filter(|_| valid_name)
            .ok_or_else(|| {
                ApiError::new(
                    StatusCode::UNPROCESSABLE_ENTITY,
                    "invalid_request",
                    format!(
                        "artifact {name:?}: bad name (1-200 printable characters, no `..`, not \
                         absolute) or not base64"
                    ),
                )
                .field(Some("artifacts".into()))
            })?;
        artifacts.push((name.clone(), bytes));
    }
    let id = s
        .store
        .complete(&token, &request.worker_id, &request.result, &artifacts)
        .await?;
    log_fields(Some(id), None);
    s.metrics.completions.fetch_add(1, Ordering::Relaxed);
    if let Some(w) = request
        .result
        .pointer("/run/wall_seconds")
        .and_then(Value::as_f64)
    {
        s.metrics
            .run_micros
            .fetch_add((w * 1e6) as u64, Ordering::Relaxed);
        s.metrics.runs.fetch_add(1, Ordering::Relaxed);
    }
    reply(
        StatusCode::OK,
        &openapi::Completed {
            job_id: id,
            state: JobState::Succeeded,
        },
    )
}

async fn fail(
    State(s): State<AppState>,
    _: Allowed<ToWork>,
    Path(token): Path<String>,
    JsonBody(body): JsonBody,
) -> ApiResult {
    let request: FailRequest = typed(body)?;
    log_fields(None, Some(&request.worker_id));
    let state = s
        .store
        .fail(&token, &request.worker_id, request.kind, &request.message)
        .await?;
    s.metrics.failures.fetch_add(1, Ordering::Relaxed);
    if state == JobState::Queued {
        s.queued.notify_waiters();
    }
    reply(StatusCode::OK, &openapi::FailReply { state })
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
