//! Every route through `app(state)`, without a socket: successes, each error status, roles, and a
//! table of bad inputs that must leave the database unchanged.

use axum::body::{Body, to_bytes};
use axum::http::{Request, StatusCode};
use overtop_api::config::{Config, Role, TokenConfig, hash_secret};
use overtop_api::server::openapi::routes;
use overtop_api::server::{AppState, app};
use overtop_runner::store::Store;
use serde_json::{Value, json};
use tower::ServiceExt;

async fn state(name: &str, tokens: bool) -> AppState {
    let dir = std::env::temp_dir().join(format!("overtop-api-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let store = Store::open(&dir.join("q.db")).await.unwrap();
    let mut config = Config::default();
    config.limits.body_bytes = 64 * 1024;
    config.limits.sweep_jobs = 50;
    if tokens {
        for (name, role) in [
            ("alice", Role::Submit),
            ("bob", Role::Work),
            ("root", Role::Admin),
        ] {
            config.tokens.push(TokenConfig {
                name: name.into(),
                sha256: hash_secret(&format!("{name}-secret")),
                roles: vec![role],
            });
        }
    }
    AppState::new(store, config, &[])
}

/// A real flume result (of a 2 ms run of case 8), with B set to `b`.
fn result_with_b(b: u64) -> Value {
    let spec = overtop_runner::CheckedSpec::from_value(
        json!({"wave": {"case": 8}, "solver": {"end_time": 0.002}}),
    )
    .unwrap();
    let outcome = overtop_runner::execute(&spec, 1, None, &mut |_| true).unwrap();
    let mut v = serde_json::to_value(&outcome.result).unwrap();
    v["overtopping"]["B"] = json!(b);
    v
}

async fn call(
    s: &AppState,
    method: &str,
    uri: &str,
    token: Option<&str>,
    body: Option<Body>,
    ctype: Option<&str>,
) -> (StatusCode, Value, Vec<u8>) {
    let mut r = Request::builder().method(method).uri(uri);
    if let Some(t) = token {
        r = r.header("authorization", format!("Bearer {t}-secret"));
    }
    if let Some(c) = ctype {
        r = r.header("content-type", c);
    }
    let response = app(s.clone())
        .oneshot(r.body(body.unwrap_or_else(Body::empty)).unwrap())
        .await
        .unwrap();
    let status = response.status();
    let bytes = to_bytes(response.into_body(), 1 << 26)
        .await
        .unwrap()
        .to_vec();
    let v = serde_json::from_slice(&bytes).unwrap_or(Value::Null);
    (status, v, bytes)
}

async fn post(s: &AppState, uri: &str, token: Option<&str>, v: &Value) -> (StatusCode, Value) {
    let (st, v, _) = call(
        s,
        "POST",
        uri,
        token,
        Some(Body::from(v.to_string())),
        Some("application/json"),
    )
    .await;
    (st, v)
}

const SPEC: &str = r#"{"wave": {"case": 8}, "breakwater": {"kind": "reflective", "toe_depth": 0.05}, "solver": {"end_time": 0.05}}"#;

fn worker(id: &str) -> Value {
    json!({"worker": {"id": id, "host": "h", "pid": 1, "slots": 1, "metadata": {}}, "wait_seconds": 0})
}

#[tokio::test]
async fn job_lifecycle_through_every_route() {
    let s = state("lifecycle", false).await;
    let spec: Value = serde_json::from_str(SPEC).unwrap();
    let (st, v) = post(&s, "/api/v1/jobs", None, &spec).await;
    assert_eq!(st, StatusCode::CREATED, "{v}");
    assert_eq!(v["cache"], "miss");
    let id = v["job"]["id"].as_i64().unwrap();
    let (st, v, _) = call(
        &s,
        "GET",
        &format!("/api/v1/jobs/{id}/result"),
        None,
        None,
        None,
    )
    .await;
    assert_eq!(
        (st, v["error"]["code"].as_str()),
        (StatusCode::CONFLICT, Some("conflict"))
    );
    // A worker claims, heartbeats and completes.
    let (st, lease) = post(&s, "/api/v1/leases", None, &worker("w1")).await;
    assert_eq!(st, StatusCode::OK, "{lease}");
    let token = lease["token"].as_str().unwrap().to_string();
    let (st, _) = post(&s, "/api/v1/leases", None, &worker("w2")).await;
    assert_eq!(st, StatusCode::NO_CONTENT);
    let progress = json!({"worker_id": "w1", "progress": {"time": 0.02, "end_time": 0.05, "fraction": 0.4, "steps": 10, "wall_seconds": 0.1, "eta_seconds": 0.15}});
    // A lease is its token and its worker: another worker holding the token is refused, for
    // heartbeats, results and failures alike, and the job stays w1's.
    let mut stolen = progress.clone();
    stolen["worker_id"] = json!("w2");
    let (st, v) = post(
        &s,
        &format!("/api/v1/leases/{token}/heartbeat"),
        None,
        &stolen,
    )
    .await;
    assert_eq!(
        (st, v["status"].as_str()),
        (StatusCode::OK, Some("lost")),
        "{v}"
    );
    let (st, v, _) = call(
        &s,
        "PUT",
        &format!("/api/v1/leases/{token}/result"),
        None,
        Some(Body::from(
            json!({"worker_id": "w2", "result": result_with_b(7)}).to_string(),
        )),
        Some("application/json"),
    )
    .await;
    assert_eq!(
        (st, v["error"]["code"].as_str()),
        (StatusCode::CONFLICT, Some("lease_lost")),
        "{v}"
    );
    let (st, v) = post(
        &s,
        &format!("/api/v1/leases/{token}/fail"),
        None,
        &json!({"worker_id": "w2", "kind": "final", "message": "not mine"}),
    )
    .await;
    assert_eq!(
        (st, v["error"]["code"].as_str()),
        (StatusCode::CONFLICT, Some("lease_lost")),
        "{v}"
    );
    let (_, v, _) = call(&s, "GET", &format!("/api/v1/jobs/{id}"), None, None, None).await;
    assert_eq!(v["job"]["state"], "running", "{v}");
    let (st, v) = post(
        &s,
        &format!("/api/v1/leases/{token}/heartbeat"),
        None,
        &progress,
    )
    .await;
    assert_eq!(
        (st, v["status"].as_str()),
        (StatusCode::OK, Some("continue"))
    );
    let (_, v, _) = call(&s, "GET", &format!("/api/v1/jobs/{id}"), None, None, None).await;
    assert_eq!(v["job"]["state"], "running");
    assert_eq!(v["job"]["progress"]["fraction"], 0.4);
    // Anything but a flume result of this solver version is refused, and the job stays running.
    let mut other_version = result_with_b(4);
    other_version["run"]["solver_version"] = json!("overtop-mps 0.0.1+numerics.1");
    for (bad, field) in [
        (json!({"worker_id": "w1", "result": "hello"}), "result"),
        (json!({"worker_id": "w1", "result": {}}), "result"),
        (
            json!({"worker_id": "w1", "result": {"overtopping": {"B": 4}}}),
            "result",
        ),
        (
            json!({"worker_id": "w1", "result": result_with_b(4), "artifacts": {"series\u{0}.csv": "dCxCCjAsMAo="}}),
            "artifacts",
        ),
        (
            json!({"worker_id": "w1", "result": result_with_b(4), "artifacts": {"\u{202E}vsc.sh": "dCxCCjAsMAo="}}),
            "artifacts",
        ),
        (
            json!({"worker_id": "w1", "result": other_version}),
            "result.run.solver_version",
        ),
    ] {
        let (st, v, _) = call(
            &s,
            "PUT",
            &format!("/api/v1/leases/{token}/result"),
            None,
            Some(Body::from(bad.to_string())),
            Some("application/json"),
        )
        .await;
        assert_eq!(st, StatusCode::UNPROCESSABLE_ENTITY, "{bad}: {v}");
        assert_eq!(v["error"]["field"], field, "{v}");
        let (_, v, _) = call(&s, "GET", &format!("/api/v1/jobs/{id}"), None, None, None).await;
        assert_eq!(v["job"]["state"], "running");
    }
    let done = json!({"worker_id": "w1", "result": result_with_b(4), "artifacts": {"series.csv": "dCxCCjAsMAo="}});
    let (st, v, _) = call(
        &s,
        "PUT",
        &format!("/api/v1/leases/{token}/result"),
        None,
        Some(Body::from(done.to_string())),
        Some("application/json"),
    )
    .await;
    assert_eq!(st, StatusCode::OK, "{v}");
    let (st, v, _) = call(
        &s,
        "GET",
        &format!("/api/v1/jobs/{id}/result"),
        None,
        None,
        None,
    )
    .await;
    assert_eq!(
        (st, v["overtopping"]["B"].as_i64()),
        (StatusCode::OK, Some(4))
    );
    let (_, v, _) = call(
        &s,
        "GET",
        &format!("/api/v1/jobs/{id}/artifacts"),
        None,
        None,
        None,
    )
    .await;
    assert_eq!(v["artifacts"], json!(["series.csv"]));
    let (st, _, bytes) = call(
        &s,
        "GET",
        &format!("/api/v1/jobs/{id}/artifacts/series.csv"),
        None,
        None,
        None,
    )
    .await;
    assert_eq!(
        (st, bytes.as_slice()),
        (StatusCode::OK, b"t,B\n0,0\n".as_slice())
    );
    let (_, v, _) = call(
        &s,
        "GET",
        &format!("/api/v1/jobs/{id}/events"),
        None,
        None,
        None,
    )
    .await;
    assert_eq!(v["events"].as_array().unwrap().len(), 3);
    // Cache hit, then a forced new run.
    let (st, v) = post(&s, "/api/v1/jobs", None, &spec).await;
    assert_eq!(
        (
            st,
            v["cache"].as_str(),
            v["result"]["overtopping"]["B"].as_i64()
        ),
        (StatusCode::OK, Some("hit"), Some(4))
    );
    let mut forced = spec.clone();
    forced["cache"] = json!(false);
    let (st, v) = post(&s, "/api/v1/jobs", None, &forced).await;
    assert_eq!(st, StatusCode::CREATED);
    let second = v["job"]["id"].as_i64().unwrap();
    let (st, v) = post(
        &s,
        &format!("/api/v1/jobs/{second}/cancel"),
        None,
        &json!({}),
    )
    .await;
    assert_eq!(
        (st, v["job"]["state"].as_str()),
        (StatusCode::OK, Some("cancelled"))
    );
    let (st, v) = post(&s, &format!("/api/v1/jobs/{id}/cancel"), None, &json!({})).await;
    assert_eq!(
        (st, v["error"]["code"].as_str()),
        (StatusCode::CONFLICT, Some("conflict"))
    );
    // Listing with a filter and cursor pagination.
    let (_, v, _) = call(&s, "GET", "/api/v1/jobs?limit=1", None, None, None).await;
    assert_eq!(v["jobs"].as_array().unwrap().len(), 1);
    let cursor = v["next_cursor"].as_i64().unwrap();
    let (_, v, _) = call(
        &s,
        "GET",
        &format!("/api/v1/jobs?after={cursor}&state=cancelled"),
        None,
        None,
        None,
    )
    .await;
    assert_eq!(v["jobs"][0]["id"].as_i64(), Some(second));
    // A stale token gets a clear refusal.
    let (st, v, _) = call(
        &s,
        "PUT",
        &format!("/api/v1/leases/{token}x/result"),
        None,
        Some(Body::from(done.to_string())),
        Some("application/json"),
    )
    .await;
    assert_eq!(
        (st, v["error"]["code"].as_str()),
        (StatusCode::CONFLICT, Some("lease_lost"))
    );
    // Health, readiness, metrics and the OpenAPI document.
    for uri in ["/healthz", "/readyz", "/metrics", "/api/v1/openapi.json"] {
        let (st, _, _) = call(&s, "GET", uri, None, None, None).await;
        assert_eq!(st, StatusCode::OK, "{uri}");
    }
    let (_, _, metrics) = call(&s, "GET", "/metrics", None, None, None).await;
    let metrics = String::from_utf8(metrics).unwrap();
    assert!(
        metrics.contains("overtop_jobs{state=\"succeeded\"} 1")
            && metrics.contains("overtop_claims_total 1"),
        "{metrics}"
    );
}

#[tokio::test]
async fn every_documented_route_is_served() {
    let s = state("routes", false).await;
    let (_, doc, _) = call(&s, "GET", "/api/v1/openapi.json", None, None, None).await;
    for route in routes() {
        let (method, path) = (route.method, route.path);
        assert!(
            doc["paths"][path][method].is_object(),
            "{method} {path} missing from the document"
        );
        let uri = path
            .replace("{id}", "1")
            .replace("{token}", "t")
            .replace("{name}", "series.csv");
        let (st, v, _) = call(
            &s,
            &method.to_uppercase(),
            &uri,
            None,
            Some(Body::from("{}")),
            Some("application/json"),
        )
        .await;
        assert!(
            st != StatusCode::METHOD_NOT_ALLOWED
                && !(st == StatusCode::NOT_FOUND && v["error"]["message"] == "no such route"),
            "{method} {uri}: {st} {v}"
        );
    }
}

#[tokio::test]
async fn sweeps_expand_validate_and_report_csv() {
    let s = state("sweeps", false).await;
    let body = json!({"name": "fig7", "base": serde_json::from_str::<Value>(SPEC).unwrap(),
        "grid": {"breakwater.toe_depth": [0.0, 0.05, 0.1], "breakwater.kind": ["reflective", "transmissive"]}});
    let (st, v) = post(&s, "/api/v1/sweeps", None, &body).await;
    assert_eq!(
        (st, v["jobs"].as_i64()),
        (StatusCode::CREATED, Some(6)),
        "{v}"
    );
    let sweep = v["sweep"]["id"].as_i64().unwrap();
    let (_, v, _) = call(
        &s,
        "GET",
        &format!("/api/v1/sweeps/{sweep}"),
        None,
        None,
        None,
    )
    .await;
    assert_eq!(v["sweep"]["counts"]["queued"], 6);
    let (_, _, csv) = call(
        &s,
        "GET",
        &format!("/api/v1/sweeps/{sweep}/results.csv"),
        None,
        None,
        None,
    )
    .await;
    let csv = String::from_utf8(csv).unwrap();
    assert!(
        csv.starts_with("job_id,breakwater.kind,breakwater.toe_depth,B,d,Q,Q_over_HL"),
        "{csv}"
    );
    assert_eq!(csv.lines().count(), 7);
    // One invalid point rejects the whole sweep: nothing stored.
    let mut bad = body.clone();
    bad["grid"]["breakwater.toe_depth"] = json!([0.0, 0.5]);
    let (st, v) = post(&s, "/api/v1/sweeps", None, &bad).await;
    assert_eq!(
        (st, v["error"]["field"].as_str()),
        (
            StatusCode::UNPROCESSABLE_ENTITY,
            Some("breakwater.toe_depth")
        ),
        "{v}"
    );
    let mut huge = body.clone();
    huge["grid"]["wave.case"] = json!([1, 2, 3, 4, 5, 6, 7, 8, 1, 2]);
    let (st, v) = post(&s, "/api/v1/sweeps", None, &huge).await;
    assert!(
        st == StatusCode::UNPROCESSABLE_ENTITY
            && v["error"]["message"]
                .as_str()
                .unwrap()
                .contains("cap of 50"),
        "{v}"
    );
    let (_, v, _) = call(&s, "GET", "/api/v1/sweeps", None, None, None).await;
    assert_eq!(v["sweeps"].as_array().unwrap().len(), 1);
    let (st, v) = post(
        &s,
        &format!("/api/v1/sweeps/{sweep}/cancel"),
        None,
        &json!({}),
    )
    .await;
    assert_eq!((st, v["cancelled"].as_i64()), (StatusCode::OK, Some(6)));
    let (st, v) = post(
        &s,
        &format!("/api/v1/sweeps/{sweep}/retry"),
        None,
        &json!({}),
    )
    .await;
    assert_eq!((st, v["requeued"].as_i64()), (StatusCode::OK, Some(6)));
    let (_, v, _) = call(
        &s,
        "GET",
        &format!("/api/v1/sweeps/{sweep}/results"),
        None,
        None,
        None,
    )
    .await;
    assert_eq!(v["results"].as_array().unwrap().len(), 6);
}

#[tokio::test]
async fn roles_and_tokens() {
    let s = state("auth", true).await;
    let spec: Value = serde_json::from_str(SPEC).unwrap();
    let (st, v) = post(&s, "/api/v1/jobs", None, &spec).await;
    assert_eq!(
        (st, v["error"]["code"].as_str()),
        (StatusCode::UNAUTHORIZED, Some("unauthorized"))
    );
    let (st, _) = post(&s, "/api/v1/jobs", Some("mallory"), &spec).await;
    assert_eq!(st, StatusCode::UNAUTHORIZED);
    let (st, v) = post(&s, "/api/v1/jobs", Some("bob"), &spec).await;
    assert_eq!(
        (st, v["error"]["code"].as_str()),
        (StatusCode::FORBIDDEN, Some("forbidden")),
        "a worker token cannot submit"
    );
    let (st, _) = post(&s, "/api/v1/jobs", Some("alice"), &spec).await;
    assert_eq!(st, StatusCode::CREATED);
    let (st, _) = post(&s, "/api/v1/leases", Some("alice"), &worker("w")).await;
    assert_eq!(st, StatusCode::FORBIDDEN, "a submit token cannot claim");
    let (st, _) = post(&s, "/api/v1/leases", Some("bob"), &worker("w")).await;
    assert_eq!(st, StatusCode::OK);
    let (st, _) = post(&s, "/api/v1/jobs/1/cancel", Some("root"), &json!({})).await;
    assert_eq!(st, StatusCode::OK, "admin may do everything");
    // Reading is open by default configuration.
    let (st, _, _) = call(&s, "GET", "/api/v1/jobs/1", None, None, None).await;
    assert_eq!(st, StatusCode::OK);
    // The scheme's name is case-insensitive (RFC 7235).
    let spec = Body::from(SPEC);
    let r = Request::builder()
        .method("POST")
        .uri("/api/v1/jobs")
        .header("authorization", "bearer alice-secret")
        .header("content-type", "application/json; charset=utf-8")
        .body(spec)
        .unwrap();
    let response = app(s.clone()).oneshot(r).await.unwrap();
    assert_eq!(
        response.status(),
        StatusCode::CREATED,
        "alice's lower-case scheme"
    );
    // With reads closed, the metrics are closed too.
    let mut closed = (*s.config).clone();
    closed.server.read_without_token = false;
    let c = AppState::new(s.store.clone(), closed, &[]);
    for uri in ["/metrics", "/api/v1/jobs/1"] {
        let (st, _, _) = call(&c, "GET", uri, None, None, None).await;
        assert_eq!(st, StatusCode::UNAUTHORIZED, "{uri}");
        let (st, _, _) = call(&c, "GET", uri, Some("bob"), None, None).await;
        assert_eq!(st, StatusCode::OK, "{uri}");
    }
}

/// (method, uri, body, content type, expected status, text the message or field must contain).
type BadInput = (
    &'static str,
    &'static str,
    Vec<u8>,
    Option<&'static str>,
    StatusCode,
    &'static str,
);

#[tokio::test]
async fn bad_inputs_get_their_status_and_change_nothing() {
    let s = state("bad", false).await;
    let spec = SPEC.to_string();
    // Job 1 exists, so that its other names (`+1`, `01`) are seen to be refused.
    let (st, _) = post(
        &s,
        "/api/v1/jobs",
        None,
        &serde_json::from_str(SPEC).unwrap(),
    )
    .await;
    assert_eq!(st, StatusCode::CREATED);
    let deep = format!("{}{}", "[".repeat(5000), "]".repeat(5000));
    let ten_mb = format!(
        "{{\"wave\": {{\"case\": 8}}, \"pad\": \"{}\"}}",
        "x".repeat(10 << 20)
    );
    let cases: Vec<BadInput> = vec![
        ("POST", "/api/v1/jobs", b"{\"wave\": ".to_vec(), Some("application/json"), StatusCode::BAD_REQUEST, "malformed JSON"),
        ("POST", "/api/v1/jobs", vec![0xff, 0xfe, b'{', b'}'], Some("application/json"), StatusCode::BAD_REQUEST, "UTF-8"),
        ("POST", "/api/v1/jobs", spec.clone().into_bytes(), Some("text/plain"), StatusCode::UNSUPPORTED_MEDIA_TYPE, "Content-Type"),
        ("POST", "/api/v1/jobs", spec.clone().into_bytes(), None, StatusCode::UNSUPPORTED_MEDIA_TYPE, "Content-Type"),
        ("POST", "/api/v1/jobs", spec.clone().into_bytes(), Some("application/jsonx"), StatusCode::UNSUPPORTED_MEDIA_TYPE, "Content-Type"),
        ("POST", "/api/v1/jobs", br#"{"wave": {"case": 8, "case": 2}}"#.to_vec(), Some("application/json"), StatusCode::BAD_REQUEST, "duplicate key `case`"),
        ("POST", "/api/v1/jobs?priority=1", br#"[{"a": 1}, {"b": 1, "b": 2}]"#.to_vec(), Some("application/json"), StatusCode::BAD_REQUEST, "duplicate key `b`"),
        ("GET", "/api/v1/jobs/+1", vec![], None, StatusCode::NOT_FOUND, "job +1 not found"),
        ("GET", "/api/v1/jobs/01", vec![], None, StatusCode::NOT_FOUND, "job 01 not found"),
        ("GET", "/api/v1/jobs/%ff", vec![], None, StatusCode::BAD_REQUEST, "the path cannot be read"),
        ("POST", "/api/v1/jobs", b"{\"wave\": {\"case\": \"8\"}}".to_vec(), Some("application/json"), StatusCode::UNPROCESSABLE_ENTITY, "invalid type"),
        ("POST", "/api/v1/jobs", b"{\"wave\": {\"amplitude\": \"NaN\", \"period\": 2}}".to_vec(), Some("application/json"), StatusCode::UNPROCESSABLE_ENTITY, "invalid type"),
        ("POST", "/api/v1/jobs", b"{\"wave\": {\"amplitude\": \"Infinity\", \"period\": 2}}".to_vec(), Some("application/json"), StatusCode::UNPROCESSABLE_ENTITY, "invalid type"),
        ("POST", "/api/v1/jobs", b"{\"wave\": {\"case\": 8}, \"colour\": 1}".to_vec(), Some("application/json"), StatusCode::UNPROCESSABLE_ENTITY, "unknown field"),
        ("POST", "/api/v1/jobs", b"{}".to_vec(), Some("application/json"), StatusCode::UNPROCESSABLE_ENTITY, "wave.amplitude"),
        ("POST", "/api/v1/jobs", b"[1, 2]".to_vec(), Some("application/json"), StatusCode::UNPROCESSABLE_ENTITY, "object"),
        ("POST", "/api/v1/jobs", b"{\"wave\": {\"amplitude\": -0.1, \"period\": 2}}".to_vec(), Some("application/json"), StatusCode::UNPROCESSABLE_ENTITY, "wave.amplitude"),
        ("POST", "/api/v1/jobs", b"{\"wave\": {\"case\": 8}, \"solver\": {\"particle_spacing\": 1e-9}}".to_vec(), Some("application/json"), StatusCode::UNPROCESSABLE_ENTITY, "solver.particle_spacing"),
        ("POST", "/api/v1/jobs", b"{\"wave\": {\"case\": 8}, \"solver\": {\"end_time\": 1e300}}".to_vec(), Some("application/json"), StatusCode::UNPROCESSABLE_ENTITY, "solver.end_time"),
        ("POST", "/api/v1/jobs", b"{\"wave\": {\"case\": 8}, \"breakwater\": {\"toe_depth\": 0.3}}".to_vec(), Some("application/json"), StatusCode::UNPROCESSABLE_ENTITY, "breakwater.toe_depth"),
        ("POST", "/api/v1/jobs", b"{\"wave\": {\"case\": 8}, \"cache\": \"no\"}".to_vec(), Some("application/json"), StatusCode::UNPROCESSABLE_ENTITY, "cache"),
        ("POST", "/api/v1/jobs", deep.into_bytes(), Some("application/json"), StatusCode::BAD_REQUEST, "recursion limit"),
        ("POST", "/api/v1/jobs", ten_mb.into_bytes(), Some("application/json"), StatusCode::PAYLOAD_TOO_LARGE, "limits.body_bytes"),
        ("POST", "/api/v1/sweeps", b"{\"name\": \"x\", \"base\": {}, \"grid\": {\"wave.case\": 3}}".to_vec(), Some("application/json"), StatusCode::UNPROCESSABLE_ENTITY, "invalid type"),
        ("POST", "/api/v1/sweeps", b"{\"name\": \"x\", \"base\": {\"wave\": {\"case\": 8}}, \"grid\": {\"wave..case\": [1]}}".to_vec(), Some("application/json"), StatusCode::UNPROCESSABLE_ENTITY, "field path"),
        ("GET", "/api/v1/jobs/12345", vec![], None, StatusCode::NOT_FOUND, "job 12345"),
        ("GET", "/api/v1/jobs/abc", vec![], None, StatusCode::NOT_FOUND, "job abc"),
        ("GET", "/api/v1/sweeps/7/results.csv", vec![], None, StatusCode::NOT_FOUND, "sweep 7"),
        ("GET", "/api/v1/jobs?state=done", vec![], None, StatusCode::UNPROCESSABLE_ENTITY, "unknown state"),
        ("GET", "/api/v1/jobs?limit=0", vec![], None, StatusCode::UNPROCESSABLE_ENTITY, "limit"),
        ("GET", "/api/v2/jobs", vec![], None, StatusCode::NOT_FOUND, "no such route"),
        ("DELETE", "/api/v1/jobs", vec![], None, StatusCode::METHOD_NOT_ALLOWED, "method"),
        ("PUT", "/api/v1/jobs/1/cancel", vec![], None, StatusCode::METHOD_NOT_ALLOWED, "method"),
        ("POST", "/api/v1/leases", b"{\"worker\": {\"id\": 1}}".to_vec(), Some("application/json"), StatusCode::UNPROCESSABLE_ENTITY, "invalid type"),
        ("POST", "/api/v1/leases", br#"{"worker": {"id": "", "host": "h", "pid": 1, "slots": 1, "metadata": {}}}"#.to_vec(), Some("application/json"), StatusCode::UNPROCESSABLE_ENTITY, "worker.id must have 1 to 200"),
        ("POST", "/api/v1/leases", "{\"worker\": {\"id\": \"w\u{202E}x\", \"host\": \"h\", \"pid\": 1, \"slots\": 1, \"metadata\": {}}}".as_bytes().to_vec(), Some("application/json"), StatusCode::UNPROCESSABLE_ENTITY, "printable"),
        ("POST", "/api/v1/leases", br#"{"worker": {"id": "w", "host": "h", "pid": 0, "slots": 1, "metadata": {}}}"#.to_vec(), Some("application/json"), StatusCode::UNPROCESSABLE_ENTITY, "worker.pid must be at least 1"),
        ("POST", "/api/v1/leases", br#"{"worker": {"id": "w", "host": "h", "pid": 1, "slots": 16000000000, "metadata": {}}}"#.to_vec(), Some("application/json"), StatusCode::UNPROCESSABLE_ENTITY, "worker.slots must be in [1, 1024]"),
        ("POST", "/api/v1/sweeps", br#"{"name": "s", "base": {"wave": {"case": 8}}, "grid": {"wave.case": [7, 8]}, "priority": 5000}"#.to_vec(), Some("application/json"), StatusCode::UNPROCESSABLE_ENTITY, "priority must be in [-1000, 1000]"),
        ("POST", "/api/v1/jobs", br#"{"wave": {"case": 8}, "solver": {"end_time": 120, "dt_fixed": 1.1e-7}}"#.to_vec(), Some("application/json"), StatusCode::UNPROCESSABLE_ENTITY, "more than limits.job_particle_steps"),
        ("POST", "/api/v1/sweeps", br#"{"name": "s", "base": {"wave": {"case": 8}, "solver": {"end_time": 120}}, "grid": {"solver.particle_spacing": [0.02, 0.001]}}"#.to_vec(), Some("application/json"), StatusCode::UNPROCESSABLE_ENTITY, "more than limits.job_particle_steps"),
        ("POST", "/api/v1/leases/nope/heartbeat", b"{\"progress\": {}}".to_vec(), Some("application/json"), StatusCode::UNPROCESSABLE_ENTITY, "missing field"),
    ];
    let before = s.store.counts().await.unwrap();
    for (method, uri, body, ctype, status, needle) in cases {
        let (st, v, raw) = call(&s, method, uri, None, Some(Body::from(body)), ctype).await;
        let message = v["error"]["message"]
            .as_str()
            .unwrap_or_default()
            .to_string()
            + " "
            + v["error"]["field"].as_str().unwrap_or_default();
        assert_eq!(
            st,
            status,
            "{method} {uri}: {}",
            String::from_utf8_lossy(&raw[..raw.len().min(300)])
        );
        assert!(
            message.contains(needle),
            "{method} {uri}: `{message}` lacks `{needle}`"
        );
        assert!(v["error"]["code"].is_string());
    }
    assert_eq!(
        s.store.counts().await.unwrap(),
        before,
        "a refused request stored something"
    );
    assert_eq!(
        before,
        [("queued".to_string(), 1)],
        "only the job made above"
    );
}

/// The served document is generated from the route table and the types (issue 18, item 7): every
/// operation has its error schema, every JSON answer and body a schema, and every `$ref` in it
/// names a schema in `components` (schemathesis, in `.ci/fuzz`, checks the answers against them).
#[tokio::test]
async fn the_openapi_document_has_a_schema_for_every_body_and_every_ref_resolves() {
    let s = state("openapi", false).await;
    let (st, doc, _) = call(&s, "GET", "/api/v1/openapi.json", None, None, None).await;
    assert_eq!(st, StatusCode::OK);
    let schemas = doc["components"]["schemas"].as_object().expect("schemas");
    for name in [
        "RunSpec",
        "FlumeResult",
        "Job",
        "Sweep",
        "Lease",
        "ErrorBody",
    ] {
        assert!(schemas.contains_key(name), "{name} missing");
    }
    let mut operations = 0;
    for route in routes() {
        let op = &doc["paths"][route.path][route.method];
        operations += 1;
        assert_eq!(
            op["responses"]["default"]["content"]["application/json"]["schema"]["$ref"],
            "#/components/schemas/ErrorBody",
            "{} {}",
            route.method,
            route.path
        );
        assert!(
            route.body.is_none()
                || op["requestBody"]["content"]["application/json"]["schema"].is_object(),
            "{} {} has no body schema",
            route.method,
            route.path
        );
    }
    assert_eq!(
        operations,
        doc["paths"]
            .as_object()
            .unwrap()
            .values()
            .map(|p| p.as_object().unwrap().len())
            .sum::<usize>()
    );
    // The submission's schema carries the RunSpec's sections and the options beside them.
    let submission = &schemas["JobSubmission"]["properties"];
    for key in [
        "wave",
        "breakwater",
        "solver",
        "cache",
        "priority",
        "max_attempts",
    ] {
        assert!(submission[key].is_object(), "JobSubmission.{key}");
    }
    fn refs(v: &Value, out: &mut Vec<String>) {
        match v {
            Value::Object(m) => {
                if let Some(Value::String(r)) = m.get("$ref") {
                    out.push(r.clone());
                }
                m.values().for_each(|x| refs(x, out));
            }
            Value::Array(a) => a.iter().for_each(|x| refs(x, out)),
            _ => {}
        }
    }
    let mut all = Vec::new();
    refs(&doc, &mut all);
    assert!(all.len() > 50, "{}", all.len());
    for r in all {
        let name = r
            .strip_prefix("#/components/schemas/")
            .unwrap_or_else(|| panic!("a $ref outside components: {r}"));
        assert!(schemas.contains_key(name), "{r} does not resolve");
    }
}

/// Defaults are documented once, in the types' doc comments, and tested against the code here:
/// every "Default X" in a schema's description must be the default the code fills in (which the
/// generated document carries beside it), so that docs and `Default` impls cannot drift apart.
#[test]
fn every_documented_default_is_the_code_s_default() {
    let doc = overtop_api::server::openapi::document();
    let mut checked = 0;
    for (name, schema) in doc["components"]["schemas"].as_object().unwrap() {
        for (field, p) in schema["properties"].as_object().into_iter().flatten() {
            let Some(desc) = p["description"].as_str() else {
                continue;
            };
            let Some(at) = desc.find("Default ") else {
                continue;
            };
            let mut said = &desc[at + "Default ".len()..];
            // "Default β = 0.97": the value after a symbol's "=".
            if let Some((_, rest)) = said.split_once(" = ").filter(|(sym, _)| !sym.contains(' ')) {
                said = rest;
            }
            let Some(default) = p.get("default") else {
                continue;
            };
            let ok = if let Some(name) = said.strip_prefix('`') {
                let name = &name[..name.find('`').unwrap()];
                default.as_str() == Some(name)
            } else if said.starts_with(|c: char| c.is_ascii_digit()) {
                let number: String = said
                    .chars()
                    .take_while(|c| c.is_ascii_digit() || "+-.eE".contains(*c))
                    .collect();
                let number: f64 = number.trim_end_matches('.').parse().unwrap();
                let code = default.as_f64().unwrap();
                (number - code).abs() <= 1e-12 * code.abs().max(1e-300)
            } else {
                continue;
            };
            assert!(
                ok,
                "{name}.{field}: the docs say `Default {}` but the code's default is {default}",
                &said[..said.len().min(30)]
            );
            checked += 1;
        }
    }
    assert!(checked >= 30, "only {checked} documented defaults found");
}
