//! `overtop admin` against a running server (issue 21): tokens made and revoked without a restart,
//! an online backup (command line and API) taken while a job runs and restored into a fresh
//! server with every result, artifact and event; a graceful SIGTERM of the server that leaves no
//! job running and the WAL checkpointed; JSON logs.

use std::path::Path;
use std::time::Duration;

use overtop_e2e::{Server, get_json, http_with_token, overtop, scratch, wait_for};
use serde_json::{Value, json};

const MINUTE: Duration = Duration::from_secs(60);

/// Runs `overtop admin ARGS` (which must succeed): its stdout.
fn admin(args: &[&str], database: &Path) -> String {
    let out = overtop()
        .arg("admin")
        .args(args)
        .arg("--database")
        .arg(database)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "overtop admin {args:?}: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    String::from_utf8(out.stdout).unwrap()
}

fn submit(addr: &str, token: &str, spec: Value) -> (u16, Value) {
    let (status, body) = http_with_token(
        addr,
        "POST",
        "/api/v1/jobs",
        Some(&spec.to_string()),
        Some(token),
    )
    .unwrap();
    (status, serde_json::from_str(&body).unwrap_or(Value::Null))
}

fn state(addr: &str, id: i64) -> String {
    get_json(addr, &format!("/api/v1/jobs/{id}"))["job"]["state"]
        .as_str()
        .unwrap()
        .to_string()
}

/// Everything a user can read of a finished job: the job row, result, artifacts and events.
fn everything(addr: &str, id: i64) -> Value {
    let names = get_json(addr, &format!("/api/v1/jobs/{id}/artifacts"));
    let artifacts: Vec<Value> = names["artifacts"]
        .as_array()
        .unwrap()
        .iter()
        .map(|n| {
            let path = format!("/api/v1/jobs/{id}/artifacts/{}", n.as_str().unwrap());
            let (status, body) = overtop_e2e::http(addr, "GET", &path, None).unwrap();
            assert_eq!(status, 200);
            json!([n, body])
        })
        .collect();
    json!({
        "job": get_json(addr, &format!("/api/v1/jobs/{id}")),
        "events": get_json(addr, &format!("/api/v1/jobs/{id}/events")),
        "artifacts": artifacts,
    })
}

#[cfg(unix)]
#[test]
fn tokens_backup_restore_and_a_graceful_shutdown_through_the_cli() {
    let dir = scratch("admin");
    let db = dir.join("q.db");
    let admin_token = admin(&["tokens", "create", "ops", "--role", "admin"], &db);
    let submit_token = admin(&["tokens", "create", "lab", "--role", "submit"], &db);
    let (admin_token, submit_token) = (admin_token.trim(), submit_token.trim());
    assert_eq!(submit_token.len(), 32, "{submit_token:?}");
    let listed = admin(&["tokens", "list", "--json"], &db);
    assert!(!listed.contains(submit_token), "secrets are never listed");

    // Stored tokens switch auth on (and would allow a non-loopback bind).
    let server = Server::start(
        "127.0.0.1:0",
        &db,
        &["--slots", "1", "--lease-seconds", "30"],
    );
    let addr = server.addr.clone();
    let quick = json!({"wave": {"case": 8}, "solver": {"end_time": 0.05}});
    assert_eq!(submit(&addr, "wrong", quick.clone()).0, 401);
    let (status, body) = submit(&addr, submit_token, quick);
    assert_eq!(status, 201, "{body}");
    let done = body["job"]["id"].as_i64().unwrap();
    wait_for(MINUTE, "the quick job", || {
        (state(&addr, done) == "succeeded").then_some(())
    });

    // Revoked while the server runs: refused from the next request on; a new token works at once.
    admin(&["tokens", "revoke", "lab"], &db);
    let (status, body) = submit(&addr, submit_token, json!({"wave": {"case": 8}}));
    assert_eq!(status, 401, "{body}");
    let fresh = admin(&["tokens", "create", "lab2", "--role", "submit"], &db);
    let (status, body) = submit(
        &addr,
        fresh.trim(),
        json!({"wave": {"case": 8}, "solver": {"end_time": 30.0}}),
    );
    assert_eq!(status, 201, "{body}");
    let long = body["job"]["id"].as_i64().unwrap();
    wait_for(MINUTE, "the long job to run", || {
        (state(&addr, long) == "running").then_some(())
    });

    // Backups while it runs: from the command line, and over the API for an admin token only.
    let copy = dir.join("copy.db");
    let said = admin(&["backup", copy.to_str().unwrap()], &db);
    assert!(said.contains("2 jobs, 1 results"), "{said}");
    let (status, _) = http_with_token(
        &addr,
        "POST",
        "/api/v1/admin/backup",
        None,
        Some(fresh.trim()),
    )
    .unwrap();
    assert_eq!(status, 403, "a submit token may not take backups");
    let (status, bytes) = http_with_token(
        &addr,
        "POST",
        "/api/v1/admin/backup",
        None,
        Some(admin_token),
    )
    .unwrap();
    assert_eq!(status, 200);
    assert!(bytes.starts_with("SQLite format 3\0"), "a SQLite file");
    let leftovers: Vec<_> = std::fs::read_dir(&dir)
        .unwrap()
        .filter_map(|e| e.ok())
        .filter(|e| e.file_name().to_string_lossy().contains("backup"))
        .collect();
    assert!(leftovers.is_empty(), "the API's copy is not left on disk");
    let before = everything(&addr, done);

    // A restore under the running server is refused.
    let out = overtop()
        .args(["admin", "restore", "--force", "--database"])
        .arg(&db)
        .arg(&copy)
        .output()
        .unwrap();
    assert!(!out.status.success());
    assert!(
        String::from_utf8_lossy(&out.stderr).contains("stop it before restoring"),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );

    // SIGTERM: the local slot hands the long job back, the server exits 0, the WAL is empty.
    let mut server = server;
    let status = std::process::Command::new("kill")
        .args(["-TERM", &server.child.id().to_string()])
        .status()
        .unwrap();
    assert!(status.success());
    let exit = wait_for(MINUTE, "the server to exit", || {
        server.child.try_wait().unwrap()
    });
    assert!(exit.success(), "server exit {exit:?}");
    let wal = dir.join("q.db-wal");
    assert!(
        !wal.exists() || std::fs::metadata(&wal).unwrap().len() == 0,
        "the WAL is checkpointed at shutdown"
    );
    // Restarted without slots: the job is queued at once, not running with a dead owner.
    let again = Server::start("127.0.0.1:0", &db, &["--slots", "0"]);
    let job = get_json(&again.addr, &format!("/api/v1/jobs/{long}"));
    assert_eq!(job["job"]["state"], "queued", "{job}");
    drop(again);

    // The backup restored into a fresh database serves the same job, result, artifacts, events.
    let restored = dir.join("restored/q.db");
    let said = admin(&["restore", copy.to_str().unwrap()], &restored);
    assert!(said.contains("2 jobs, 1 results"), "{said}");
    let server = Server::start("127.0.0.1:0", &restored, &["--slots", "0"]);
    assert_eq!(everything(&server.addr, done), before);
    // Its tokens came along: the revoked one stays revoked, the admin one works.
    let (status, _) = submit(&server.addr, submit_token, json!({"wave": {"case": 8}}));
    assert_eq!(status, 401);
    let (status, _) = http_with_token(
        &server.addr,
        "POST",
        "/api/v1/admin/backup",
        None,
        Some(admin_token),
    )
    .unwrap();
    assert_eq!(status, 200);
}

#[test]
fn json_logs_carry_the_request_and_its_client() {
    use std::io::{BufRead, BufReader};
    let dir = scratch("json-logs");
    let db = dir.join("q.db");
    let mut child = overtop()
        .args(["serve", "--log-format", "json", "--bind", "127.0.0.1:0"])
        .args(["--slots", "0", "--database"])
        .arg(&db)
        .env("OVERTOP_LOG", "info,overtop_api::server=debug")
        .env("OVERTOP_TOKENS", "ci:submit:s3cret")
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    let mut line = String::new();
    BufReader::new(child.stdout.take().unwrap())
        .read_line(&mut line)
        .unwrap();
    let addr = line.trim().rsplit("http://").next().unwrap().to_string();
    let (status, _) =
        http_with_token(&addr, "GET", "/api/v1/jobs/7", None, Some("s3cret")).unwrap();
    assert_eq!(status, 404);
    let _ = child.kill();
    let _ = child.wait();
    let mut lines = Vec::new();
    for l in BufReader::new(child.stderr.take().unwrap()).lines() {
        let l = l.unwrap();
        let v: Value = serde_json::from_str(&l).unwrap_or_else(|e| panic!("{e}: {l}"));
        lines.push(v);
    }
    assert!(lines.iter().any(|v| v["message"] == "serving"), "{lines:?}");
    let answered = lines
        .iter()
        .find(|v| v["message"] == "answered" && v["span"]["route"] == "/api/v1/jobs/7")
        .unwrap_or_else(|| panic!("no answered line: {lines:?}"));
    assert_eq!(answered["status"], 404);
    assert_eq!(answered["span"]["client"], "ci");
    assert!(answered["span"]["id"].as_u64().is_some());
}

/// `[retention]` in the config: the server prunes the artifacts and old events of finished jobs
/// on its own and keeps their results.
#[test]
fn the_server_prunes_what_retention_says_and_keeps_results() {
    let dir = scratch("retention");
    let config = dir.join("overtop.toml");
    // About 0.9 s: a job finished a second ago is "old".
    std::fs::write(
        &config,
        "[retention]\nartifacts_days = 1e-5\nevents_days = 1e-5\ninterval_seconds = 1\n",
    )
    .unwrap();
    let server = Server::start(
        "127.0.0.1:0",
        &dir.join("q.db"),
        &["--slots", "1", "--config", config.to_str().unwrap()],
    );
    let addr = server.addr.clone();
    let (status, body) = overtop_e2e::post_json(
        &addr,
        "/api/v1/jobs",
        &json!({"wave": {"case": 8}, "solver": {"end_time": 0.05}}),
    );
    assert_eq!(status, 201, "{body}");
    let id = body["job"]["id"].as_i64().unwrap();
    wait_for(MINUTE, "the job", || {
        (state(&addr, id) == "succeeded").then_some(())
    });
    let result = get_json(&addr, &format!("/api/v1/jobs/{id}/result"));
    wait_for(MINUTE, "the prune", || {
        let names = get_json(&addr, &format!("/api/v1/jobs/{id}/artifacts"));
        let events = get_json(&addr, &format!("/api/v1/jobs/{id}/events"));
        (names["artifacts"].as_array().unwrap().is_empty()
            && events["events"].as_array().unwrap().is_empty())
        .then_some(())
    });
    assert_eq!(state(&addr, id), "succeeded");
    assert_eq!(
        get_json(&addr, &format!("/api/v1/jobs/{id}/result")),
        result
    );
}
