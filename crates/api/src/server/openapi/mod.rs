//! The one table of routes (issue 18, item 7; issue 19, item 2): the router is built from it and
//! `/api/v1/openapi.json` is generated from it, with the schema of every body, query and response
//! generated from the Rust types the handlers read and write (schemars), so that neither can drift
//! from the other or from the code.

use axum::routing::MethodRouter;
use schemars::generate::{SchemaGenerator, SchemaSettings};
use schemars::{JsonSchema, Schema};
use serde_json::{Value, json};

use super::AppState;
use overtop_runner::store::{HeartbeatReply, Lease};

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

mod bodies;
pub use bodies::*;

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
