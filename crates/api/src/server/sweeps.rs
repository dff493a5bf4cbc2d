//! Sweeps: create (a grid over a base spec, with replicates), list, read, results as JSON
//! and CSV, retry and cancel.

use super::*;

pub(super) async fn create_sweep(
    State(s): State<AppState>,
    _: Allowed<ToSubmit>,
    JsonBody(body): JsonBody,
) -> ApiResult {
    let request: openapi::SweepRequest = typed(body)?;
    if request.name.trim().is_empty() || request.name.chars().count() > bounds::NAME_CHARS {
        return Err(ApiError::new(
            StatusCode::UNPROCESSABLE_ENTITY,
            "invalid_request",
            format!("name must have 1 to {} characters", bounds::NAME_CHARS),
        )
        .field(Some("name".into())));
    }
    let (lo, hi) = bounds::PRIORITY;
    if !(lo..=hi).contains(&request.priority) {
        return Err(ApiError::new(
            StatusCode::UNPROCESSABLE_ENTITY,
            "invalid_request",
            format!("priority must be in [{lo}, {hi}], got {}", request.priority),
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

pub(super) async fn list_sweeps(State(s): State<AppState>, _: Allowed<ToRead>) -> ApiResult {
    reply(
        StatusCode::OK,
        &openapi::SweepList {
            sweeps: s.store.sweeps(1000).await?,
        },
    )
}

pub(super) async fn get_sweep(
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

pub(super) async fn sweep_results(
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
pub(super) fn summarise(rows: &[(Job, Option<Value>)]) -> Vec<overtop_runner::sweep::PointSummary> {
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

pub(super) fn csv_cell(v: &Value) -> String {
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

pub(super) async fn sweep_results_csv(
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

pub(super) async fn retry_sweep(
    State(s): State<AppState>,
    _: Allowed<ToSubmit>,
    Path(id): Path<String>,
) -> ApiResult {
    let n = s.store.retry_sweep(parse_id(&id, "sweep")?).await?;
    s.queued.notify_waiters();
    reply(StatusCode::OK, &openapi::Requeued { requeued: n })
}

pub(super) async fn cancel_sweep(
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
