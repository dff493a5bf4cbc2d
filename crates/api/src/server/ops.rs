//! Operations: liveness, readiness, metrics and the OpenAPI document.

use super::*;

pub(super) async fn readyz(State(s): State<AppState>) -> Response {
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
pub(super) async fn metrics(State(s): State<AppState>, _: Allowed<ToRead>) -> ApiResult {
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

/// The queue at a glance: jobs by state (every state, zeros included) and the workers seen last,
/// with the lease time after which a silent worker's jobs go back to the queue.
pub(super) async fn queue(State(s): State<AppState>, _: Allowed<ToRead>) -> ApiResult {
    let counts: BTreeMap<String, i64> = s.store.counts().await?.into_iter().collect();
    let counts: BTreeMap<String, i64> = JobState::ALL
        .iter()
        .map(|st| {
            (
                st.as_str().to_string(),
                *counts.get(st.as_str()).unwrap_or(&0),
            )
        })
        .collect();
    reply(
        StatusCode::OK,
        &openapi::QueueView {
            total: counts.values().sum(),
            counts,
            workers: s.store.workers(WORKERS_LISTED).await?,
            lease_seconds: s.config.server.lease_seconds,
            now: overtop_runner::store::now_ms(),
        },
    )
}

/// Who the caller is and what it may do (the dashboard shows only the buttons it may use).
/// A read like any other: 401 where reads need a token and none or an unknown one is given.
pub(super) async fn whoami(State(s): State<AppState>, Caller(caller): Caller) -> ApiResult {
    let roles: Vec<Role> = match (&caller, s.auth) {
        (_, false) => vec![Role::Submit, Role::Work, Role::Admin],
        (Some((_, roles)), true) if roles.contains(&Role::Admin) => {
            vec![Role::Submit, Role::Work, Role::Admin]
        }
        (Some((_, roles)), true) => roles.clone(),
        (None, true) => Vec::new(),
    };
    reply(
        StatusCode::OK,
        &openapi::Identity {
            auth: s.auth,
            token: caller.map(|(name, _)| name),
            may: roles
                .into_iter()
                .map(|r| role_name(r).to_string())
                .collect(),
        },
    )
}

/// Workers `GET /api/v1/queue` lists (the last seen).
const WORKERS_LISTED: i64 = 100;

pub(super) async fn openapi(_: Allowed<ToRead>) -> ApiResult {
    static DOCUMENT: std::sync::OnceLock<Value> = std::sync::OnceLock::new();
    ok(
        StatusCode::OK,
        DOCUMENT.get_or_init(openapi::document).clone(),
    )
}

pub(super) async fn healthz() -> ApiResult {
    reply(
        StatusCode::OK,
        &openapi::Status {
            status: "ok".into(),
        },
    )
}
