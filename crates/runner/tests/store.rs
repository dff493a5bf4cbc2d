//! The SQLite store on real files: lifecycle, fencing, expiry, failure kinds, cancel, sweeps, cache
//! and concurrent claims.

mod common;
use common::{id_of, job};

use std::collections::HashSet;
use std::sync::Arc;

use overtop_runner::store::{
    FailureKind, HeartbeatReply, JobState, NewJob, Store, StoreError, Submitted,
};
use serde_json::json;

async fn store(name: &str) -> Store {
    let dir = std::env::temp_dir().join(format!("overtop-store-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    Store::open(&dir.join("queue.db")).await.unwrap()
}

#[tokio::test]
async fn lifecycle_with_results_written_once_and_cache() {
    let s = store("lifecycle").await;
    let id = id_of(s.submit(job(0.1), true).await.unwrap());
    let lease = s.claim("w1", 10_000).await.unwrap().unwrap();
    assert_eq!((lease.job_id, lease.attempt), (id, 1));
    assert!(
        s.claim("w2", 10_000).await.unwrap().is_none(),
        "one job, one lease"
    );
    let reply = s
        .heartbeat(
            &lease.token,
            &lease.worker,
            &json!({"fraction": 0.5}),
            10_000,
        )
        .await
        .unwrap();
    assert!(matches!(reply, HeartbeatReply::Continue { .. }));
    assert_eq!(
        s.job(id).await.unwrap().progress,
        Some(json!({"fraction": 0.5}))
    );
    assert!(matches!(s.result(id).await, Err(StoreError::Conflict(_))));
    s.complete(
        &lease.token,
        &lease.worker,
        &json!({"overtopping": {"B": 3}}),
        &[("series.csv".into(), b"t\n".to_vec())],
    )
    .await
    .unwrap();
    // A repeated upload (the reply was lost) is accepted and changes nothing.
    s.complete(
        &lease.token,
        &lease.worker,
        &json!({"overtopping": {"B": 999}}),
        &[],
    )
    .await
    .unwrap();
    assert_eq!(
        s.result(id).await.unwrap(),
        json!({"overtopping": {"B": 3}})
    );
    assert_eq!(s.result_count().await.unwrap(), 1);
    assert_eq!(s.artifact(id, "series.csv").await.unwrap(), b"t\n");
    // The same spec is a cache hit; with the cache off it is a new job.
    assert!(
        matches!(s.submit(job(0.1), true).await.unwrap(), Submitted::CacheHit(j) if j.id == id)
    );
    assert!(matches!(s.submit(job(0.1), false).await.unwrap(), Submitted::Queued(j) if j.id != id));
    let states: Vec<String> = s
        .events(id)
        .await
        .unwrap()
        .into_iter()
        .map(|e| e.to_state.as_str().to_string())
        .collect();
    assert_eq!(states, ["queued", "running", "succeeded"]);
}

/// A lease is the pair of its token and its worker (issue 18, item 2): a worker that learns
/// another's token can neither renew, complete nor fail that lease, and the job stays its
/// claimant's.
#[tokio::test]
async fn a_lease_belongs_to_the_worker_that_claimed_it() {
    let s = store("owner").await;
    let id = id_of(s.submit(job(0.1), true).await.unwrap());
    let lease = s.claim("w1", 10_000).await.unwrap().unwrap();
    assert_eq!(lease.worker, "w1");
    assert!(matches!(
        s.heartbeat(&lease.token, "w2", &json!({}), 10_000)
            .await
            .unwrap(),
        HeartbeatReply::Lost { .. }
    ));
    let err = s
        .complete(&lease.token, "w2", &json!({"by": "w2"}), &[])
        .await
        .unwrap_err();
    assert!(
        matches!(err, StoreError::Fenced(ref m) if m.contains("`w2` holds no such lease")),
        "{err}"
    );
    let err = s
        .fail(&lease.token, "w2", FailureKind::Final, "not mine")
        .await
        .unwrap_err();
    assert!(matches!(err, StoreError::Fenced(_)), "{err}");
    assert_eq!(s.job(id).await.unwrap().state, JobState::Running);
    assert!(matches!(
        s.heartbeat(&lease.token, "w1", &json!({}), 10_000)
            .await
            .unwrap(),
        HeartbeatReply::Continue { .. }
    ));
    s.complete(&lease.token, "w1", &json!({"by": "w1"}), &[])
        .await
        .unwrap();
    let job = s.job(id).await.unwrap();
    assert_eq!(job.state, JobState::Succeeded);
    assert_eq!(s.result(id).await.unwrap()["by"], "w1");
}

#[tokio::test]
async fn an_expired_lease_is_fenced_and_the_job_runs_again() {
    let s = store("fencing").await;
    let id = id_of(s.submit(job(0.2), true).await.unwrap());
    let stale = s.claim("w1", 50).await.unwrap().unwrap();
    tokio::time::sleep(std::time::Duration::from_millis(80)).await;
    // Expired but not reaped yet: already refused, and nothing changes.
    let err = s
        .complete(&stale.token, &stale.worker, &json!({"x": 1}), &[])
        .await
        .unwrap_err();
    assert!(
        matches!(err, StoreError::Fenced(ref m) if m.contains("expired")),
        "{err}"
    );
    assert!(matches!(
        s.heartbeat(&stale.token, &stale.worker, &json!({}), 50)
            .await
            .unwrap(),
        HeartbeatReply::Lost { .. }
    ));
    // The next claim reaps it and hands it to another worker.
    let fresh = s.claim("w2", 10_000).await.unwrap().unwrap();
    assert_eq!((fresh.job_id, fresh.attempt), (id, 2));
    let err = s
        .complete(&stale.token, &stale.worker, &json!({"x": 1}), &[])
        .await
        .unwrap_err();
    assert!(matches!(err, StoreError::Fenced(_)), "{err}");
    assert!(matches!(
        s.fail(&stale.token, &stale.worker, FailureKind::Final, "late")
            .await,
        Err(StoreError::Fenced(_))
    ));
    assert_eq!(s.result_count().await.unwrap(), 0);
    s.complete(&fresh.token, &fresh.worker, &json!({"x": 2}), &[])
        .await
        .unwrap();
    assert_eq!(s.result(id).await.unwrap(), json!({"x": 2}));
    let events = s.events(id).await.unwrap();
    assert!(
        events
            .iter()
            .any(|e| e.reason.contains("lease lost") && e.worker_id.as_deref() == Some("w1"))
    );
}

#[tokio::test]
async fn failure_kinds_and_exhausted_attempts() {
    let s = store("failures").await;
    // Final: no retry.
    let a = id_of(s.submit(job(0.3), true).await.unwrap());
    let l = s.claim("w", 10_000).await.unwrap().unwrap();
    assert_eq!(
        s.fail(&l.token, &l.worker, FailureKind::Final, "bad input")
            .await
            .unwrap(),
        JobState::Failed
    );
    assert_eq!(s.job(a).await.unwrap().error_kind.as_deref(), Some("final"));
    // Retryable: back to the queue while attempts are left (max 2), then failed.
    let b = id_of(s.submit(job(0.4), true).await.unwrap());
    let l = s.claim("w", 10_000).await.unwrap().unwrap();
    assert_eq!(
        s.fail(&l.token, &l.worker, FailureKind::Retryable, "crash")
            .await
            .unwrap(),
        JobState::Queued
    );
    let l = s.claim("w", 10_000).await.unwrap().unwrap();
    assert_eq!(l.attempt, 2);
    assert_eq!(
        s.fail(&l.token, &l.worker, FailureKind::Retryable, "crash")
            .await
            .unwrap(),
        JobState::Failed
    );
    assert_eq!(s.job(b).await.unwrap().state, JobState::Failed);
    // Shutdown hands back without using an attempt.
    let c = id_of(s.submit(job(0.5), true).await.unwrap());
    for _ in 0..3 {
        let l = s.claim("w", 10_000).await.unwrap().unwrap();
        assert_eq!(l.job_id, c);
        assert_eq!(
            s.fail(&l.token, &l.worker, FailureKind::Shutdown, "SIGTERM")
                .await
                .unwrap(),
            JobState::Queued
        );
    }
    assert_eq!(s.job(c).await.unwrap().attempts, 0);
    // Expiry on the last attempt fails the job.
    let d = id_of(s.submit(job(0.6), false).await.unwrap());
    s.cancel(c, "not needed").await.unwrap();
    for attempt in 1..=2 {
        let l = s.claim("w", 1).await.unwrap().unwrap();
        assert_eq!((l.job_id, l.attempt), (d, attempt));
        tokio::time::sleep(std::time::Duration::from_millis(5)).await;
    }
    s.reap().await.unwrap();
    let j = s.job(d).await.unwrap();
    assert_eq!(
        (j.state, j.error_kind.as_deref()),
        (JobState::Failed, Some("lease_lost"))
    );
}

#[tokio::test]
async fn cancel_queued_and_running_jobs() {
    let s = store("cancel").await;
    let queued = id_of(s.submit(job(0.7), true).await.unwrap());
    let running = id_of(s.submit(job(0.8), true).await.unwrap());
    s.cancel(queued, "user").await.unwrap();
    let l = s.claim("w", 10_000).await.unwrap().unwrap();
    assert_eq!(l.job_id, running, "a cancelled job is never claimed");
    s.cancel(running, "user").await.unwrap();
    assert_eq!(
        s.heartbeat(&l.token, &l.worker, &json!({}), 10_000)
            .await
            .unwrap(),
        HeartbeatReply::Cancel
    );
    assert!(matches!(
        s.complete(&l.token, &l.worker, &json!({}), &[]).await,
        Err(StoreError::Fenced(_))
    ));
    assert!(matches!(
        s.cancel(running, "again").await,
        Err(StoreError::Conflict(_))
    ));
    assert!(matches!(
        s.cancel(999, "none").await,
        Err(StoreError::NotFound(_))
    ));
    assert_eq!(s.job(running).await.unwrap().state, JobState::Cancelled);
}

#[tokio::test]
async fn sweeps_retry_and_resume_from_the_cache() {
    let s = store("sweeps").await;
    let jobs = vec![job(0.11), job(0.12), job(0.13)];
    let (sweep, hits) = s
        .create_sweep("t", &json!({}), &json!({"x": [1, 2, 3]}), &jobs, true)
        .await
        .unwrap();
    assert_eq!(hits, 0);
    let l1 = s.claim("w", 10_000).await.unwrap().unwrap();
    s.complete(&l1.token, &l1.worker, &json!({"r": 1}), &[])
        .await
        .unwrap();
    let l2 = s.claim("w", 10_000).await.unwrap().unwrap();
    s.fail(&l2.token, &l2.worker, FailureKind::Final, "no")
        .await
        .unwrap();
    assert_eq!(s.cancel_sweep(sweep).await.unwrap(), 1);
    let view = s.sweep(sweep).await.unwrap();
    assert_eq!(
        (
            view.counts["succeeded"],
            view.counts["failed"],
            view.counts["cancelled"]
        ),
        (1, 1, 1)
    );
    assert_eq!(view.fraction_done, 1.0);
    assert_eq!(s.retry_sweep(sweep).await.unwrap(), 2);
    assert_eq!(s.sweep(sweep).await.unwrap().counts["queued"], 2);
    // The same sweep again: the finished point comes from the cache.
    let (again, hits) = s
        .create_sweep("t2", &json!({}), &json!({}), &jobs, true)
        .await
        .unwrap();
    assert_eq!(hits, 1);
    let rows = s.sweep_results(again).await.unwrap();
    assert_eq!(rows.len(), 3);
    assert_eq!(rows[0].1, Some(json!({"r": 1})));
    assert!(
        s.events(rows[0].0.id)
            .await
            .unwrap()
            .iter()
            .any(|e| e.reason.contains("cache hit"))
    );
}

/// 8 concurrent claimers over 200 jobs: each job is leased once and completed once.
#[tokio::test(flavor = "multi_thread", worker_threads = 4)]
async fn concurrent_claims_never_share_a_job() {
    let s = store("concurrent").await;
    let jobs: Vec<NewJob> = (0..200).map(|k| job(0.01 + k as f64 * 1e-4)).collect();
    s.create_sweep("many", &json!({}), &json!({}), &jobs, false)
        .await
        .unwrap();
    let seen = Arc::new(std::sync::Mutex::new(Vec::new()));
    let mut tasks = Vec::new();
    for w in 0..8 {
        let (s, seen) = (s.clone(), seen.clone());
        tasks.push(tokio::spawn(async move {
            while let Some(l) = s.claim(&format!("w{w}"), 60_000).await.unwrap() {
                seen.lock().unwrap().push(l.job_id);
                s.complete(&l.token, &l.worker, &json!({"by": w}), &[])
                    .await
                    .unwrap();
            }
        }));
    }
    for t in tasks {
        t.await.unwrap();
    }
    let seen = seen.lock().unwrap().clone();
    assert_eq!(seen.len(), 200);
    assert_eq!(seen.iter().collect::<HashSet<_>>().len(), 200);
    assert_eq!(s.result_count().await.unwrap(), 200);
}

/// Servers started at once on a new database (issue 18): each opens it and migrates, none fails
/// with "table … already exists" or "database is locked", and the schema is there once.
#[tokio::test(flavor = "multi_thread", worker_threads = 4)]
async fn stores_opened_at_once_on_a_new_database_all_migrate() {
    for round in 0..8 {
        let dir = std::env::temp_dir().join(format!(
            "overtop-store-{}-concurrent-{round}",
            std::process::id()
        ));
        let _ = std::fs::remove_dir_all(&dir);
        let path = dir.join("queue.db");
        let opens: Vec<_> = (0..4)
            .map(|_| {
                let path = path.clone();
                tokio::spawn(async move { Store::open(&path).await })
            })
            .collect();
        let mut stores = Vec::new();
        for open in opens {
            stores.push(
                open.await
                    .unwrap()
                    .unwrap_or_else(|e| panic!("round {round}: {e}")),
            );
        }
        let mut ids = HashSet::new();
        for (k, s) in stores.iter().enumerate() {
            ids.insert(id_of(
                s.submit(job(0.1 + 0.01 * k as f64), true).await.unwrap(),
            ));
        }
        assert_eq!(ids.len(), 4, "round {round}");
    }
}

/// A job queued before an identical one finished takes that result when a worker would claim
/// it (two sweeps of the same points, a rerun after an interrupted one), recorded as a cache hit
/// with the result and artefacts; one queued with the cache off still runs.
#[tokio::test]
async fn a_queued_job_whose_spec_has_since_succeeded_takes_that_result_at_claim() {
    let s = store("claim-cache").await;
    let first = id_of(s.submit(job(0.3), true).await.unwrap());
    let twin = id_of(s.submit(job(0.3), true).await.unwrap());
    let forced = id_of(s.submit(job(0.3), false).await.unwrap());
    assert!(first != twin && twin != forced, "nothing had succeeded yet");
    let lease = s.claim("w1", 10_000).await.unwrap().unwrap();
    assert_eq!(lease.job_id, first);
    s.complete(
        &lease.token,
        &lease.worker,
        &json!({"overtopping": {"B": 7}}),
        &[("series.csv".into(), b"t\n".to_vec())],
    )
    .await
    .unwrap();
    let next = s.claim("w1", 10_000).await.unwrap().unwrap();
    assert_eq!(
        next.job_id, forced,
        "the twin was answered, the forced job runs"
    );
    assert_eq!(s.job(twin).await.unwrap().state, JobState::Succeeded);
    assert_eq!(
        s.result(twin).await.unwrap(),
        json!({"overtopping": {"B": 7}})
    );
    assert_eq!(s.artifact(twin, "series.csv").await.unwrap(), b"t\n");
    let hit = format!("cache hit: result of job {first}");
    assert!(
        s.events(twin)
            .await
            .unwrap()
            .iter()
            .any(|e| e.reason == hit),
        "{:?}",
        s.events(twin).await.unwrap()
    );
    assert!(s.claim("w2", 10_000).await.unwrap().is_none());
}

/// The dashboard's worker list: last seen at a claim or a heartbeat, with the jobs held now.
#[tokio::test]
async fn workers_are_listed_with_their_last_heartbeat_and_jobs() {
    use overtop_runner::store::WorkerInfo;
    let s = store("workers").await;
    for (id, slots) in [("w1", 2), ("w2", 1)] {
        s.register_worker(&WorkerInfo {
            id: id.into(),
            host: "lab".into(),
            pid: 7,
            slots,
            metadata: json!({"slurm_job": "42"}),
        })
        .await
        .unwrap();
        tokio::time::sleep(std::time::Duration::from_millis(5)).await;
    }
    let listed = s.workers(10).await.unwrap();
    assert_eq!(
        listed.iter().map(|w| w.id.as_str()).collect::<Vec<_>>(),
        ["w2", "w1"],
        "the last seen first"
    );
    assert!(listed.iter().all(|w| w.running == 0));
    assert_eq!(listed[1].slots, 2);
    assert_eq!(listed[1].metadata, json!({"slurm_job": "42"}));
    s.submit(job(0.1), true).await.unwrap();
    let lease = s.claim("w1", 10_000).await.unwrap().unwrap();
    let before = s.workers(10).await.unwrap()[1].last_seen;
    tokio::time::sleep(std::time::Duration::from_millis(5)).await;
    s.heartbeat(&lease.token, "w1", &json!({}), 10_000)
        .await
        .unwrap();
    let listed = s.workers(10).await.unwrap();
    assert_eq!(listed[0].id, "w1", "its heartbeat made it the last seen");
    assert!(listed[0].last_seen > before);
    assert_eq!((listed[0].running, listed[1].running), (1, 0));
    assert_eq!(s.workers(1).await.unwrap().len(), 1, "the limit holds");
}

/// Every transition leaves its event through one mechanism (issue 19, item 3): submission,
/// claim, completion, failure, reaping, cancel, retry and cache hit each give their (from, to,
/// reason, worker), and a state changed without a reason is refused by the database itself.
#[tokio::test]
async fn every_transition_is_logged_one_way_and_none_without_a_reason() {
    let dir = std::env::temp_dir().join(format!("overtop-store-{}-history", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let s = Store::open(&dir.join("queue.db")).await.unwrap();
    let history = |events: Vec<overtop_runner::store::JobEvent>| -> Vec<(Option<String>, String, String, Option<String>)> {
        events
            .into_iter()
            .map(|e| {
                (
                    e.from_state.map(|s| s.as_str().to_string()),
                    e.to_state.as_str().to_string(),
                    e.reason,
                    e.worker_id,
                )
            })
            .collect()
    };
    let row = |from: Option<&str>, to: &str, reason: &str, worker: Option<&str>| {
        (
            from.map(String::from),
            to.to_string(),
            reason.to_string(),
            worker.map(String::from),
        )
    };
    // Claimed, expired and reaped, claimed again, failed (retryable), claimed, completed.
    let mut one = job(0.1);
    one.max_attempts = 3;
    let a = id_of(s.submit(one, true).await.unwrap());
    s.claim("w1", 20).await.unwrap().unwrap();
    tokio::time::sleep(std::time::Duration::from_millis(40)).await;
    assert_eq!(s.reap().await.unwrap(), 1);
    let l = s.claim("w2", 10_000).await.unwrap().unwrap();
    s.fail(&l.token, &l.worker, FailureKind::Retryable, "disk full")
        .await
        .unwrap();
    let l = s.claim("w3", 10_000).await.unwrap().unwrap();
    s.complete(&l.token, &l.worker, &json!({"overtopping": {"B": 1}}), &[])
        .await
        .unwrap();
    assert_eq!(
        history(s.events(a).await.unwrap()),
        [
            row(None, "queued", "submitted", None),
            row(Some("queued"), "running", "claimed (attempt 1)", Some("w1")),
            row(
                Some("running"),
                "queued",
                "lease lost: expired (attempt 1 of 3); queued again",
                Some("w1")
            ),
            row(Some("queued"), "running", "claimed (attempt 2)", Some("w2")),
            row(
                Some("running"),
                "queued",
                "retryable failure: disk full",
                Some("w2")
            ),
            row(Some("queued"), "running", "claimed (attempt 3)", Some("w3")),
            row(Some("running"), "succeeded", "result stored", Some("w3")),
        ]
    );
    // A sweep: one point cancelled then retried, one answered from the cache.
    let mut cached = job(0.1);
    cached.parameters = json!({"p": 0});
    let (sweep, hits) = s
        .create_sweep("h", &json!({}), &json!({}), &[cached, job(0.2)], true)
        .await
        .unwrap();
    assert_eq!(hits, 1);
    let rows = s.sweep_results(sweep).await.unwrap();
    let (hit, other) = (rows[0].0.id, rows[1].0.id);
    assert_eq!(
        history(s.events(hit).await.unwrap()),
        [
            row(None, "queued", "submitted", None),
            row(
                Some("queued"),
                "succeeded",
                &format!("cache hit: result of job {a}"),
                None
            ),
        ]
    );
    s.cancel_sweep(sweep).await.unwrap();
    s.retry_sweep(sweep).await.unwrap();
    assert_eq!(
        history(s.events(other).await.unwrap()),
        [
            row(None, "queued", "submitted", None),
            row(Some("queued"), "cancelled", "sweep cancelled", None),
            row(Some("cancelled"), "queued", "sweep retried", None),
        ]
    );
    // No path around it: a bare state change is refused and changes nothing.
    let pool = sqlx::SqlitePool::connect(&format!("sqlite://{}", dir.join("queue.db").display()))
        .await
        .unwrap();
    let err = sqlx::query("UPDATE jobs SET state = 'failed' WHERE id = ?")
        .bind(other)
        .execute(&pool)
        .await
        .unwrap_err();
    assert!(err.to_string().contains("needs a reason"), "{err}");
    assert_eq!(s.job(other).await.unwrap().state, JobState::Queued);
    let err = sqlx::query(
        "INSERT INTO jobs (spec, spec_hash, parameters, priority, max_attempts, created_at, updated_at) \
         VALUES ('{}', 'x', '{}', 0, 1, 0, 0)",
    )
    .execute(&pool)
    .await
    .unwrap_err();
    assert!(err.to_string().contains("needs a reason"), "{err}");
}
