//! The one table of routes (issue 18, item 7; issue 19, item 2): the router is built from it and
//! `/api/v1/openapi.json` is generated from it, with the schema of every body, query and response
//! generated from the Rust types the handlers read and write (schemars), so that neither can drift
//! from the other or from the code.

use std::collections::BTreeMap;

use axum::routing::MethodRouter;
use schemars::generate::{SchemaGenerator, SchemaSettings};
use schemars::{JsonSchema, Schema};
use serde::Serialize;
use serde_json::{Value, json};

use super::AppState;
use overtop_mps::flume::result::FlumeResult;
use overtop_runner::spec::RunSpec;
use overtop_runner::store::{HeartbeatReply, Job, JobEvent, JobState, Lease, Sweep, WorkerView};
use overtop_runner::sweep::PointSummary;

/// Makes the schema of one type (a reference into `components/schemas` for named types).
pub type SchemaFn = fn(&mut SchemaGenerator) -> Schema;

fn schema<T: JsonSchema>(generator: &mut SchemaGenerator) -> Schema {
    generator.subschema_for::<T>()
}

/// One answer a route gives besides the errors (which every route documents as `default`).
#[derive(Debug, Clone, Copy)]
pub enum Reply {
    /// A JSON body of this schema.
    Json(u16, SchemaFn),
    /// A body of this media type (a CSV, an artifact, a backup).
    Media(u16, &'static str),
    /// No body.
    Empty(u16),
}

/// One route: what it is for, who may call it, what it reads and answers, and its handler.
#[derive(Debug)]
pub struct Route {
    /// `get`, `post` or `put`.
    pub method: &'static str,
    /// The path, with `{id}`-style parameters.
    pub path: &'static str,
    /// `none`, `read`, `submit`, `work` or `admin`.
    pub role: &'static str,
    /// One line.
    pub summary: &'static str,
    /// The JSON body it reads.
    pub body: Option<SchemaFn>,
    /// Its query parameters, as the properties of one object schema.
    pub query: Option<SchemaFn>,
    /// What it answers besides errors.
    pub replies: &'static [Reply],
    /// The handler.
    pub handler: MethodRouter<AppState>,
}

// ---- The bodies the handlers write (and the documentation reads) -------------------------

/// `{"status": …}` of `/healthz` (`ok`) and `/readyz` (`ready`).
#[derive(Debug, Serialize, JsonSchema)]
pub struct Status {
    /// `ok` or `ready`.
    pub status: String,
}

/// Every error: `{"error": {"code", "message", "field"?}}`.
#[derive(Debug, Serialize, JsonSchema)]
pub struct ErrorBody {
    /// The error.
    pub error: ErrorDetail,
}

/// What went wrong.
#[derive(Debug, Serialize, JsonSchema)]
pub struct ErrorDetail {
    /// Machine-readable kind (`invalid_spec`, `not_found`, `conflict`, …).
    pub code: String,
    /// What is wrong, naming the field and its bound where there is one.
    pub message: String,
    /// The dotted path of the field at fault.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub field: Option<String>,
}

/// Whether a submission was answered from the cache.
#[derive(Debug, Clone, Copy, Serialize, JsonSchema)]
#[serde(rename_all = "snake_case")]
pub enum CacheOutcome {
    /// A job with the same spec hash had succeeded: it is returned with its result.
    Hit,
    /// Queued.
    Miss,
}

/// A flume result as stored (checked against [`FlumeResult`] before it is).
#[derive(Debug, Serialize, JsonSchema)]
#[serde(transparent)]
pub struct StoredResult(#[schemars(with = "FlumeResult")] pub Value);

/// The answer to `POST /jobs`.
#[derive(Debug, Serialize, JsonSchema)]
pub struct Submission {
    /// Hit or miss.
    pub cache: CacheOutcome,
    /// The job queued, or the one that succeeded with the same spec.
    pub job: Job,
    /// Its result, on a cache hit.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub result: Option<StoredResult>,
}

/// `POST /jobs`: a RunSpec with the submission's options beside its sections. (Only its schema
/// is used: the handler splits the options off and parses the rest as a [`RunSpec`].)
#[derive(Debug, serde::Deserialize, JsonSchema)]
pub struct JobSubmission {
    /// The experiment.
    #[serde(flatten)]
    pub spec: RunSpec,
    /// Answer from the cache when the same spec has succeeded (default true).
    #[serde(default = "super::yes")]
    pub cache: bool,
    /// Claimed before lower priorities, in [-1000, 1000] (default 0).
    #[serde(default)]
    #[schemars(range(min = super::bounds::PRIORITY.0, max = super::bounds::PRIORITY.1))]
    pub priority: i64,
    /// Attempts before the job fails, in [1, 100] (default `server.max_attempts`).
    #[serde(default)]
    #[schemars(range(min = super::bounds::ATTEMPTS.0, max = super::bounds::ATTEMPTS.1))]
    pub max_attempts: i64,
}

/// `GET /jobs` query. (Only its schema is used: the handler reads the parameters as text, to
/// name the one at fault.)
#[derive(Debug, serde::Deserialize, JsonSchema)]
pub struct JobsQuery {
    /// Only jobs in this state.
    #[serde(default)]
    #[schemars(with = "JobState")]
    pub state: Option<JobState>,
    /// Only the jobs of this sweep.
    #[serde(default)]
    #[schemars(range(max = i64::MAX))]
    pub sweep: u64,
    /// Jobs with an id above this (the previous page's `next_cursor`).
    #[serde(default)]
    #[schemars(range(max = i64::MAX))]
    pub after: u64,
    /// At most this many, in [1, 1000] (default 100).
    #[serde(default)]
    #[schemars(range(min = super::bounds::LIST_LIMIT.0, max = super::bounds::LIST_LIMIT.1))]
    pub limit: u32,
}

/// A page of jobs.
#[derive(Debug, Serialize, JsonSchema)]
pub struct JobList {
    /// Oldest first.
    pub jobs: Vec<Job>,
    /// `after` of the next page, when there is one.
    pub next_cursor: Option<i64>,
}

/// A job with its result once it succeeded.
#[derive(Debug, Serialize, JsonSchema)]
pub struct JobView {
    /// The job.
    pub job: Job,
    /// Its result (null until it succeeded).
    pub result: Option<StoredResult>,
}

/// A job alone (after a cancel).
#[derive(Debug, Serialize, JsonSchema)]
pub struct JobOnly {
    /// The job.
    pub job: Job,
}

/// A job's history.
#[derive(Debug, Serialize, JsonSchema)]
pub struct Events {
    /// Oldest first.
    pub events: Vec<JobEvent>,
}

/// A job's artifact names.
#[derive(Debug, Serialize, JsonSchema)]
pub struct ArtifactNames {
    /// `series.csv`, `snapshots/…`, `frames/…`.
    pub artifacts: Vec<String>,
}

/// `POST /sweeps`.
#[derive(Debug, serde::Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct SweepRequest {
    /// A name for people, 1–200 characters.
    #[schemars(length(min = 1, max = super::bounds::NAME_CHARS))]
    pub name: String,
    /// The RunSpec every job starts from.
    #[schemars(with = "RunSpec")]
    pub base: Value,
    /// Dotted RunSpec field → the values it takes; the jobs are the grid's product.
    pub grid: BTreeMap<String, Vec<Value>>,
    /// Answer grid points from the cache (default true).
    #[serde(default = "super::yes")]
    pub cache: bool,
    /// Priority of every job, in [-1000, 1000] (default 0).
    #[serde(default)]
    #[schemars(range(min = super::bounds::PRIORITY.0, max = super::bounds::PRIORITY.1))]
    pub priority: i64,
    /// Runs of each grid point (`solver.replicate` = 0 … replicates − 1), in [1, 100]. Default 1.
    #[serde(default = "super::one")]
    #[schemars(range(min = 1, max = overtop_runner::sweep::MAX_REPLICATES))]
    pub replicates: u32,
}

/// The answer to `POST /sweeps`.
#[derive(Debug, Serialize, JsonSchema)]
pub struct SweepCreated {
    /// The sweep.
    pub sweep: Sweep,
    /// Jobs it expanded to.
    pub jobs: usize,
    /// Of which answered from the cache.
    pub cache_hits: usize,
}

/// Every sweep.
#[derive(Debug, Serialize, JsonSchema)]
pub struct SweepList {
    /// Newest first.
    pub sweeps: Vec<Sweep>,
}

/// One sweep.
#[derive(Debug, Serialize, JsonSchema)]
pub struct SweepView {
    /// The sweep with its counts.
    pub sweep: Sweep,
}

/// One job of a sweep's results.
#[derive(Debug, Serialize, JsonSchema)]
pub struct SweepRow {
    /// The job.
    pub job_id: i64,
    /// Its state.
    pub state: JobState,
    /// Its grid values.
    pub parameters: Value,
    /// Its result (null until it succeeded).
    pub result: Option<StoredResult>,
}

/// A sweep's results: per job, and per grid point over its replicates.
#[derive(Debug, Serialize, JsonSchema)]
pub struct SweepResults {
    /// One row per job.
    pub results: Vec<SweepRow>,
    /// One per grid point.
    pub points: Vec<PointSummary>,
}

/// `GET /api/v1/queue`: the queue at a glance.
#[derive(Debug, Serialize, JsonSchema)]
pub struct QueueView {
    /// Jobs by state, every state named.
    pub counts: BTreeMap<String, i64>,
    /// Jobs in all.
    pub total: i64,
    /// The 100 workers seen last, newest first.
    pub workers: Vec<WorkerView>,
    /// A worker silent this long loses its leases (`server.lease_seconds`).
    pub lease_seconds: f64,
    /// The server's clock (Unix ms), to read `last_seen` against.
    pub now: i64,
}

/// `GET /api/v1/whoami`: the caller's token and what it may do.
#[derive(Debug, Serialize, JsonSchema)]
pub struct Identity {
    /// Whether the server checks tokens (off: anyone on loopback may do anything).
    pub auth: bool,
    /// The name of the caller's token (none without one).
    pub token: Option<String>,
    /// The roles the caller may act in: `submit`, `work`, `admin` (all of them with auth off
    /// or an admin token; none without a token).
    pub may: Vec<String>,
}

/// Jobs queued again by a retry.
#[derive(Debug, Serialize, JsonSchema)]
pub struct Requeued {
    /// How many.
    pub requeued: usize,
}

/// Jobs cancelled.
#[derive(Debug, Serialize, JsonSchema)]
pub struct Cancelled {
    /// How many.
    pub cancelled: usize,
}

/// A result taken.
#[derive(Debug, Serialize, JsonSchema)]
pub struct Completed {
    /// The job.
    pub job_id: i64,
    /// `succeeded`.
    pub state: JobState,
}

/// A failure taken.
#[derive(Debug, Serialize, JsonSchema)]
pub struct FailReply {
    /// `queued` again, or `failed`.
    pub state: JobState,
}

// ---- The table -------------------------------------------------------------------------------

/// Every route of the API.
pub fn routes() -> Vec<Route> {
    use super::admin;
    use super::dashboard;
    use super::jobs::*;
    use super::leases::*;
    use super::ops::*;
    use super::sweeps::*;
    use Reply::{Empty, Json, Media};
    use axum::routing::{get, post, put};
    use overtop_runner::protocol::{ClaimRequest, CompleteRequest, FailRequest, HeartbeatRequest};
    let route = |method: &'static str,
                 path: &'static str,
                 role: &'static str,
                 summary: &'static str,
                 handler: MethodRouter<AppState>| Route {
        method,
        path,
        role,
        summary,
        body: None,
        query: None,
        replies: &[],
        handler,
    };
    let with = |mut r: Route,
                body: Option<SchemaFn>,
                query: Option<SchemaFn>,
                replies: &'static [Reply]| {
        r.body = body;
        r.query = query;
        r.replies = replies;
        r
    };
    vec![
        with(
            route(
                "get",
                "/",
                "none",
                "The dashboard: queue, sweeps, jobs, plots and a submit form (HTML)",
                get(dashboard::index),
            ),
            None,
            None,
            &[Media(200, "text/html")],
        ),
        with(
            route(
                "get",
                "/ui/{asset}",
                "none",
                "The dashboard's script and style sheet",
                get(dashboard::asset),
            ),
            None,
            None,
            &[Media(200, "text/javascript"), Media(200, "text/css")],
        ),
        with(
            route("get", "/healthz", "none", "Liveness", get(healthz)),
            None,
            None,
            &[Json(200, schema::<Status>)],
        ),
        with(
            route(
                "get",
                "/readyz",
                "none",
                "Readiness: the database answers and takes writes",
                get(readyz),
            ),
            None,
            None,
            &[Json(200, schema::<Status>)],
        ),
        with(
            route(
                "get",
                "/metrics",
                "read",
                "Prometheus metrics",
                get(metrics),
            ),
            None,
            None,
            &[Media(200, "text/plain")],
        ),
        with(
            route(
                "get",
                "/api/v1/openapi.json",
                "read",
                "This document",
                get(openapi),
            ),
            None,
            None,
            &[Media(200, "application/json")],
        ),
        with(
            route(
                "get",
                "/api/v1/queue",
                "read",
                "The queue at a glance: jobs by state and the workers seen last",
                get(queue),
            ),
            None,
            None,
            &[Json(200, schema::<QueueView>)],
        ),
        with(
            route(
                "get",
                "/api/v1/whoami",
                "read",
                "The caller's token and the roles it may act in",
                get(whoami),
            ),
            None,
            None,
            &[Json(200, schema::<Identity>)],
        ),
        with(
            route(
                "post",
                "/api/v1/jobs",
                "submit",
                "Submit a RunSpec (201 queued; 200 cache hit; \"cache\": false forces a run)",
                post(submit_job),
            ),
            Some(schema::<JobSubmission>),
            None,
            &[
                Json(201, schema::<Submission>),
                Json(200, schema::<Submission>),
            ],
        ),
        with(
            route(
                "get",
                "/api/v1/jobs",
                "read",
                "List jobs (?state=&sweep=&after=&limit=)",
                get(list_jobs),
            ),
            None,
            Some(schema::<JobsQuery>),
            &[Json(200, schema::<JobList>)],
        ),
        with(
            route(
                "get",
                "/api/v1/jobs/{id}",
                "read",
                "One job with progress, and its result when done",
                get(get_job),
            ),
            None,
            None,
            &[Json(200, schema::<JobView>)],
        ),
        with(
            route(
                "get",
                "/api/v1/jobs/{id}/result",
                "read",
                "The result (409 while not succeeded)",
                get(get_result),
            ),
            None,
            None,
            &[Json(200, schema::<StoredResult>)],
        ),
        with(
            route(
                "post",
                "/api/v1/jobs/{id}/cancel",
                "submit",
                "Cancel a queued or running job",
                post(cancel_job),
            ),
            None,
            None,
            &[Json(200, schema::<JobOnly>)],
        ),
        with(
            route(
                "get",
                "/api/v1/jobs/{id}/events",
                "read",
                "State history",
                get(job_events),
            ),
            None,
            None,
            &[Json(200, schema::<Events>)],
        ),
        with(
            route(
                "get",
                "/api/v1/jobs/{id}/artifacts",
                "read",
                "Artifact names",
                get(artifact_names),
            ),
            None,
            None,
            &[Json(200, schema::<ArtifactNames>)],
        ),
        with(
            route(
                "get",
                "/api/v1/jobs/{id}/artifacts/{name}",
                "read",
                "One artifact (series.csv, snapshots/…)",
                get(artifact),
            ),
            None,
            None,
            &[Media(200, "application/octet-stream")],
        ),
        with(
            route(
                "post",
                "/api/v1/sweeps",
                "submit",
                "Create a sweep: name, base RunSpec, grid {field: [values]}",
                post(create_sweep),
            ),
            Some(schema::<SweepRequest>),
            None,
            &[Json(201, schema::<SweepCreated>)],
        ),
        with(
            route(
                "get",
                "/api/v1/sweeps",
                "read",
                "List sweeps",
                get(list_sweeps),
            ),
            None,
            None,
            &[Json(200, schema::<SweepList>)],
        ),
        with(
            route(
                "get",
                "/api/v1/sweeps/{id}",
                "read",
                "A sweep with counts by state",
                get(get_sweep),
            ),
            None,
            None,
            &[Json(200, schema::<SweepView>)],
        ),
        with(
            route(
                "get",
                "/api/v1/sweeps/{id}/results",
                "read",
                "Every job of the sweep with its result, and each grid point over its replicates",
                get(sweep_results),
            ),
            None,
            None,
            &[Json(200, schema::<SweepResults>)],
        ),
        with(
            route(
                "get",
                "/api/v1/sweeps/{id}/results.csv",
                "read",
                "One CSV row per job",
                get(sweep_results_csv),
            ),
            None,
            None,
            &[Media(200, "text/csv")],
        ),
        with(
            route(
                "post",
                "/api/v1/sweeps/{id}/retry",
                "submit",
                "Queue failed and cancelled jobs again",
                post(retry_sweep),
            ),
            None,
            None,
            &[Json(200, schema::<Requeued>)],
        ),
        with(
            route(
                "post",
                "/api/v1/sweeps/{id}/cancel",
                "submit",
                "Cancel the sweep's queued and running jobs",
                post(cancel_sweep),
            ),
            None,
            None,
            &[Json(200, schema::<Cancelled>)],
        ),
        with(
            route(
                "post",
                "/api/v1/leases",
                "work",
                "Claim a job (long-poll; 204 when none)",
                post(claim),
            ),
            Some(schema::<ClaimRequest>),
            None,
            &[Json(200, schema::<Lease>), Empty(204)],
        ),
        with(
            route(
                "post",
                "/api/v1/leases/{token}/heartbeat",
                "work",
                "Renew a lease with progress",
                post(heartbeat),
            ),
            Some(schema::<HeartbeatRequest>),
            None,
            &[Json(200, schema::<HeartbeatReply>)],
        ),
        with(
            route(
                "put",
                "/api/v1/leases/{token}/result",
                "work",
                "Hand back the result",
                put(complete),
            ),
            Some(schema::<CompleteRequest>),
            None,
            &[Json(200, schema::<Completed>)],
        ),
        with(
            route(
                "post",
                "/api/v1/leases/{token}/fail",
                "work",
                "Report a failure",
                post(fail),
            ),
            Some(schema::<FailRequest>),
            None,
            &[Json(200, schema::<FailReply>)],
        ),
        with(
            route(
                "post",
                "/api/v1/admin/backup",
                "admin",
                "A consistent copy of the whole database, taken while the server runs",
                post(admin::backup),
            ),
            None,
            None,
            &[Media(200, "application/vnd.sqlite3")],
        ),
    ]
}

/// The router's path for a documented one: the artifact's name is a wildcard (it has slashes).
pub fn router_path(path: &str) -> String {
    path.replace("{name}", "{*name}")
}

/// The OpenAPI 3.0 document of [`routes`].
pub fn document() -> Value {
    let mut generator = SchemaGenerator::new(SchemaSettings::openapi3());
    let error = schema::<ErrorBody>(&mut generator);
    let mut paths = serde_json::Map::new();
    for r in routes() {
        let mut parameters: Vec<Value> = r
            .path
            .split('/')
            .filter_map(|p| p.strip_prefix('{').and_then(|p| p.strip_suffix('}')))
            .map(|name| {
                let schema = if name == "id" {
                    json!({"type": "string", "pattern": "^(0|[1-9][0-9]{0,17})$"})
                } else {
                    json!({"type": "string", "minLength": 1})
                };
                json!({"name": name, "in": "path", "required": true, "schema": schema})
            })
            .collect();
        if let Some(query) = r.query {
            let object = query(&mut generator);
            let object = resolve(&generator, object.as_value());
            for (name, schema) in object["properties"].as_object().into_iter().flatten() {
                parameters.push(json!({
                    "name": name,
                    "in": "query",
                    "required": false,
                    "description": schema.get("description").cloned().unwrap_or(Value::Null),
                    "schema": schema,
                }));
            }
        }
        let mut responses = serde_json::Map::new();
        for reply in r.replies {
            let (status, content) = match *reply {
                Reply::Json(status, f) => (
                    status,
                    Some(json!({"application/json": {"schema": f(&mut generator)}})),
                ),
                Reply::Media(status, media) => (status, Some(json!({media: {}}))),
                Reply::Empty(status) => (status, None),
            };
            // Two replies of one status are one response with both media types.
            let response = responses
                .entry(status.to_string())
                .or_insert_with(|| json!({"description": r.summary}));
            if let Some(Value::Object(content)) = content {
                let merged = response["content"].as_object().cloned().unwrap_or_default();
                response["content"] = Value::Object(merged.into_iter().chain(content).collect());
            }
        }
        responses.insert(
            "default".into(),
            json!({
                "description": "An error: 400, 401, 403, 404, 405, 409, 413, 414, 415, 422, 431, 503",
                "content": {"application/json": {"schema": error}},
            }),
        );
        let mut operation = json!({
            "summary": r.summary,
            "x-role": r.role,
            "parameters": parameters,
            "responses": responses,
        });
        if let Some(body) = r.body {
            operation["requestBody"] = json!({
                "required": true,
                "content": {"application/json": {"schema": body(&mut generator)}},
            });
        }
        if r.role != "none" {
            operation["security"] = json!([{"bearer": []}, {}]);
        }
        let entry = paths.entry(r.path.to_string()).or_insert_with(|| json!({}));
        entry[r.method] = operation;
    }
    let schemas: serde_json::Map<String, Value> =
        generator.take_definitions(true).into_iter().collect();
    json!({
        "openapi": "3.0.3",
        "info": {
            "title": "overtop",
            "version": env!("CARGO_PKG_VERSION"),
            "description": "Numerical wave-flume experiments on overtopping breakwaters",
        },
        "paths": paths,
        "components": {
            "schemas": schemas,
            "securitySchemes": {"bearer": {"type": "http", "scheme": "bearer"}},
        },
    })
}

/// `schema` itself, or the definition it refers to.
fn resolve(generator: &SchemaGenerator, schema: &Value) -> Value {
    match schema.get("$ref").and_then(Value::as_str) {
        Some(reference) => {
            let name = reference.rsplit('/').next().unwrap_or_default();
            generator
                .definitions()
                .get(name)
                .cloned()
                .unwrap_or(Value::Null)
        }
        None => schema.clone(),
    }
}
