//! Leases, the workers' side: claim (long-poll), heartbeat, hand back a result (checked
//! against the result type and the solver version) or a failure.

use super::*;

pub(super) async fn claim(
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

/// A text a person reads back (a name, an id): no control characters (NUL included) and no
/// bidirectional overrides or isolates, which can make a listing read other than it is.
pub(super) fn printable(text: &str) -> bool {
    !text
        .chars()
        .any(|c| c.is_control() || matches!(c, '\u{202A}'..='\u{202E}' | '\u{2066}'..='\u{2069}'))
}

/// A claimant's registration: an id of 1–200 printable characters, a host of at most 255, a
/// process id ≥ 1 and 1 to [`MAX_WORKER_SLOTS`] slots (issue 18, item 5).
pub(super) fn check_worker(w: &overtop_runner::store::WorkerInfo) -> Result<(), ApiError> {
    let invalid = |field: &str, message: String| {
        ApiError::new(StatusCode::UNPROCESSABLE_ENTITY, "invalid_request", message)
            .field(Some(field.into()))
    };
    use overtop_runner::store::{MAX_WORKER_SLOTS, WORKER_HOST_CHARS, WORKER_ID_CHARS};
    if w.id.trim().is_empty() || w.id.chars().count() > WORKER_ID_CHARS || !printable(&w.id) {
        return Err(invalid(
            "worker.id",
            format!("worker.id must have 1 to {WORKER_ID_CHARS} printable characters"),
        ));
    }
    if w.host.chars().count() > WORKER_HOST_CHARS || !printable(&w.host) {
        return Err(invalid(
            "worker.host",
            format!("worker.host must have at most {WORKER_HOST_CHARS} printable characters"),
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

pub(super) async fn heartbeat(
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
pub(super) fn check_result(result: &Value) -> Result<(), ApiError> {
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

pub(super) async fn complete(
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
            && name.chars().count() <= bounds::NAME_CHARS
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

pub(super) async fn fail(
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
