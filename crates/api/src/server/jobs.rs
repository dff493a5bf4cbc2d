//! Jobs: submit (with the cache), list, read, cancel, events and artifacts.

use super::*;

/// Options of a submission, beside the spec.
pub(super) fn split_options(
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

pub(super) fn bool_option(
    o: &BTreeMap<String, Value>,
    key: &str,
    default: bool,
) -> Result<bool, ApiError> {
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

pub(super) fn int_option(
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

/// The HTTP edge: a body's RunSpec, checked.
pub(super) fn spec_from(value: Value) -> Result<CheckedSpec, ApiError> {
    Ok(CheckedSpec::from_value(value)?)
}

pub(super) async fn submit_job(
    State(s): State<AppState>,
    _: Allowed<ToSubmit>,
    JsonBody(body): JsonBody,
) -> ApiResult {
    let (value, options) = split_options(body, &["cache", "priority", "max_attempts"])?;
    let use_cache = bool_option(&options, "cache", true)?;
    let priority = int_option(
        &options,
        "priority",
        0,
        bounds::PRIORITY.0,
        bounds::PRIORITY.1,
    )?;
    let max_attempts = int_option(
        &options,
        "max_attempts",
        s.config.server.max_attempts,
        bounds::ATTEMPTS.0,
        bounds::ATTEMPTS.1,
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
pub(super) struct ListQuery {
    state: Option<String>,
    sweep: Option<String>,
    after: Option<String>,
    limit: Option<String>,
}

pub(super) async fn list_jobs(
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
        .filter(|l| {
            (i64::from(bounds::LIST_LIMIT.0)..=i64::from(bounds::LIST_LIMIT.1)).contains(l)
        });
    if q.limit.is_some() && limit.is_none() {
        let (lo, hi) = bounds::LIST_LIMIT;
        return Err(bad(
            "limit",
            format!("limit must be an integer in [{lo}, {hi}]"),
        ));
    }
    let limit = limit.unwrap_or(bounds::LIST_DEFAULT);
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

pub(super) async fn get_job(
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

pub(super) async fn get_result(
    State(s): State<AppState>,
    _: Allowed<ToRead>,
    Path(id): Path<String>,
) -> ApiResult {
    reply(
        StatusCode::OK,
        &openapi::StoredResult(s.store.result(parse_id(&id, "job")?).await?),
    )
}

pub(super) async fn cancel_job(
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

pub(super) async fn job_events(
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

pub(super) async fn artifact_names(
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

pub(super) async fn artifact(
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
