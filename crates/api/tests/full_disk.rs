//! The service on a full disk (issue 18, item 1): a 3 MiB tmpfs holds the database; a filler file
//! takes the rest of it until writes fail with "database or disk is full", and is then removed.
//! While writes fail the server is not ready and hands out no work; writes must work again as
//! soon as the space is back, without a restart, and nothing stored before must be lost. Needs
//! root to mount the tmpfs (CI runs as root); elsewhere it says why it did not run.

use std::io::Write;
use std::path::{Path, PathBuf};
use std::process::Command;

use axum::body::{Body, to_bytes};
use axum::http::{Request, StatusCode};
use overtop_api::config::Config;
use overtop_api::server::{AppState, app};
use overtop_runner::spec::CheckedSpec;
use overtop_runner::store::{FailureKind, JobState, NewJob, Store, Submitted};
use serde_json::{Value, json};
use tower::ServiceExt;

/// A tmpfs mounted for the test's lifetime.
struct Tmpfs(PathBuf);

impl Tmpfs {
    fn mount(name: &str, size: &str) -> Result<Self, String> {
        let dir = std::env::temp_dir().join(format!("overtop-full-{}-{name}", std::process::id()));
        std::fs::create_dir_all(&dir).map_err(|e| e.to_string())?;
        let out = Command::new("mount")
            .args(["-t", "tmpfs", "-o", &format!("size={size}"), "tmpfs"])
            .arg(&dir)
            .output()
            .map_err(|e| format!("no `mount`: {e}"))?;
        if !out.status.success() {
            let _ = std::fs::remove_dir(&dir);
            return Err(String::from_utf8_lossy(&out.stderr).trim().to_string());
        }
        Ok(Self(dir))
    }
}

impl Drop for Tmpfs {
    fn drop(&mut self) {
        // Lazily where something still holds it open (a test that failed half-way).
        let _ = Command::new("umount").arg("-l").arg(&self.0).status();
        let _ = std::fs::remove_dir(&self.0);
    }
}

/// Fills the file system of `dir` with `path` until a write fails; returns the bytes written.
fn fill(path: &Path) -> usize {
    let mut file = std::fs::File::create(path).unwrap();
    let block = vec![0u8; 4096];
    let mut written = 0;
    while file
        .write_all(&block)
        .and_then(|()| file.sync_all())
        .is_ok()
    {
        written += block.len();
    }
    written
}

fn job(k: usize) -> NewJob {
    let spec = CheckedSpec::from_value(json!({
        "wave": {"case": 8},
        "solver": {"end_time": 0.1 + 1e-3 * k as f64}
    }))
    .unwrap();
    NewJob {
        spec,
        parameters: json!({"k": k}),
        priority: 0,
        max_attempts: 2,
    }
}

/// Status and JSON body of one request to the app.
async fn request(
    state: &AppState,
    method: &str,
    uri: &str,
    body: Option<Value>,
) -> (StatusCode, Value) {
    let mut r = Request::builder().method(method).uri(uri);
    if body.is_some() {
        r = r.header("content-type", "application/json");
    }
    let body = body.map_or_else(Body::empty, |v| Body::from(v.to_string()));
    let response = app(state.clone())
        .oneshot(r.body(body).unwrap())
        .await
        .unwrap();
    let status = response.status();
    let bytes = to_bytes(response.into_body(), 1 << 20).await.unwrap();
    (
        status,
        serde_json::from_slice(&bytes).unwrap_or(Value::Null),
    )
}

fn claim(worker: &str) -> Value {
    json!({"worker": {"id": worker, "host": "h", "pid": 1, "slots": 1, "metadata": {}}, "wait_seconds": 0})
}

fn id_of(s: Submitted) -> i64 {
    match s {
        Submitted::Queued(j) | Submitted::CacheHit(j) => j.id,
    }
}

#[tokio::test]
async fn writes_recover_when_the_disk_has_room_again() {
    let fs = match Tmpfs::mount("recover", "3m") {
        Ok(fs) => fs,
        Err(why) => {
            eprintln!(
                "skipped: cannot mount a tmpfs here ({why}); run as root to test a full disk"
            );
            return;
        }
    };
    let s = Store::open(&fs.0.join("queue.db")).await.unwrap();
    let server = AppState::new(s.clone(), Config::default(), &[]);
    let mut stored = Vec::new();
    for k in 0..20 {
        stored.push(id_of(s.submit(job(k), false).await.unwrap()));
    }
    let lease = s.claim("w1", 60_000).await.unwrap().unwrap();
    // Fill the disk, then write until the store says so: a submission with a large parameter
    // block, in a transaction.
    let filler = fs.0.join("filler");
    let filled = fill(&filler);
    let big = "x".repeat(64 * 1024);
    let mut failures = Vec::new();
    for k in 100..140 {
        let mut j = job(k);
        j.parameters = json!({"k": k, "pad": big});
        match s.submit(j, false).await {
            Ok(sub) => stored.push(id_of(sub)),
            Err(e) => failures.push(e.to_string()),
        }
    }
    println!(
        "filled {filled} bytes; {} submissions refused, first: {:?}",
        failures.len(),
        failures.first()
    );
    assert!(
        failures.iter().any(|e| e.contains("full")),
        "the disk never filled: {failures:?}"
    );
    // While writes fail the store says so (the server is then not ready and hands out no work).
    // (A write of a page or two may still fit in the write-ahead log's old frames, so the probe
    // is not tried before the space is back.)
    let failure = s.write_failure().expect("the store knows its writes fail");
    assert!(failure.contains("full"), "{failure}");
    let (status, body) = request(&server, "GET", "/readyz", None).await;
    assert_eq!(status, StatusCode::SERVICE_UNAVAILABLE, "{body}");
    let (status, body) = request(&server, "POST", "/api/v1/leases", Some(claim("w2"))).await;
    assert_eq!(status, StatusCode::SERVICE_UNAVAILABLE, "{body}");
    // Space is back: the probe (the server's reaper makes it) succeeds, and every kind of write
    // works again, at once.
    std::fs::remove_file(&filler).unwrap();
    assert!(s.probe_write().await);
    assert_eq!(s.write_failure(), None);
    let (status, body) = request(&server, "GET", "/readyz", None).await;
    assert_eq!(status, StatusCode::OK, "{body}");
    for k in 200..205 {
        stored.push(id_of(s.submit(job(k), false).await.unwrap_or_else(|e| {
            panic!("submission {k} after the space came back: {e}")
        })));
    }
    s.fail(
        &lease.token,
        &lease.worker,
        FailureKind::Retryable,
        "try again",
    )
    .await
    .unwrap_or_else(|e| panic!("a failure report after the space came back: {e}"));
    let again = s.claim("w1", 60_000).await.unwrap().unwrap();
    s.complete(
        &again.token,
        &again.worker,
        &json!({"B": 3}),
        &[("series.csv".into(), b"t,B\n".to_vec())],
    )
    .await
    .unwrap_or_else(|e| panic!("a completion after the space came back: {e}"));
    s.cancel(stored[5], "not needed").await.unwrap();
    // Nothing stored before is lost.
    for &id in &stored {
        s.job(id).await.unwrap_or_else(|e| panic!("job {id}: {e}"));
    }
    assert_eq!(
        s.job(again.job_id).await.unwrap().state,
        JobState::Succeeded
    );
    s.close().await;
}
