//! The store's operations (issue 21): an online backup taken while jobs run and its restore, tokens
//! made and revoked, and retention that prunes events and artifacts but keeps results.

mod common;
use common::{id_of, job};

use std::path::PathBuf;

use overtop_runner::store::{self, JobState, PruneCounts, Store, StoreError, now_ms};
use serde_json::json;

fn dir(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("overtop-admin-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

/// Submits a job, runs it to success with a result and one artifact; returns its id.
async fn finished_job(s: &Store, end_time: f64) -> i64 {
    let id = id_of(s.submit(job(end_time), false).await.unwrap());
    let lease = s.claim("w1", 60_000).await.unwrap().unwrap();
    assert_eq!(lease.job_id, id);
    s.complete(
        &lease.token,
        &lease.worker,
        &json!({"overtopping": {"B": end_time * 100.0}}),
        &[("series.csv".into(), format!("t\n{end_time}\n").into_bytes())],
    )
    .await
    .unwrap();
    id
}

#[tokio::test(flavor = "multi_thread", worker_threads = 4)]
async fn a_backup_taken_while_jobs_run_restores_every_result_artifact_and_event() {
    let d = dir("backup");
    let db = d.join("queue.db");
    let s = Store::open(&db).await.unwrap();
    let done = finished_job(&s, 0.1).await;
    s.create_token("lab", &"ab".repeat(32), "submit")
        .await
        .unwrap();
    // A job left running (leased) and writers going on while the backup is taken.
    let running = id_of(s.submit(job(0.2), false).await.unwrap());
    let lease = s.claim("w2", 60_000).await.unwrap().unwrap();
    assert_eq!(lease.job_id, running);
    let writer = {
        let s = s.clone();
        tokio::spawn(async move {
            for k in 0..40 {
                s.submit(job(1.0 + k as f64), false).await.unwrap();
            }
        })
    };
    let copy = d.join("backups/copy.db");
    let contents = s.backup(&copy).await.unwrap();
    writer.await.unwrap();
    assert!(contents.jobs >= 2 && contents.results == 1 && contents.artifacts == 1);
    assert_eq!(contents.tokens, 1);
    // The backup is a snapshot: it has what was stored when it was taken, no half of a write.
    assert!(
        matches!(s.backup(&copy).await, Err(StoreError::Conflict(m)) if m.contains("exists")),
        "a backup never overwrites"
    );

    // Restoring over a database that is open is refused, and changes nothing.
    assert!(matches!(
        store::restore(&copy, &db, true).await,
        Err(StoreError::Conflict(m)) if m.contains("is open")
    ));
    assert_eq!(s.jobs(None, None, 0, 1000).await.unwrap().len(), 42);

    let fresh = d.join("restored/queue.db");
    let restored = store::restore(&copy, &fresh, false).await.unwrap();
    assert_eq!(restored, contents);
    assert!(matches!(
        store::restore(&copy, &fresh, false).await,
        Err(StoreError::Conflict(m)) if m.contains("--force")
    ));
    let r = Store::open(&fresh).await.unwrap();
    assert_eq!(r.job(done).await.unwrap().state, JobState::Succeeded);
    assert_eq!(r.result(done).await.unwrap(), s.result(done).await.unwrap());
    assert_eq!(
        r.artifact(done, "series.csv").await.unwrap(),
        b"t\n0.1\n".to_vec()
    );
    let events = |st: &Store, id| {
        let st = st.clone();
        async move {
            st.events(id)
                .await
                .unwrap()
                .into_iter()
                .map(|e| (e.to_state, e.reason, e.at))
                .collect::<Vec<_>>()
        }
    };
    assert_eq!(events(&r, done).await, events(&s, done).await);
    assert_eq!(
        events(&r, done).await.len(),
        3,
        "queued, running, succeeded"
    );
    // The running job comes back running with its lease: the reaper of the restored server
    // hands it back when the lease expires, as after any restart.
    assert_eq!(r.job(running).await.unwrap().state, JobState::Running);
    assert_eq!(r.tokens().await.unwrap().len(), 1);
}

#[tokio::test]
async fn a_damaged_or_foreign_file_is_not_restored() {
    let d = dir("damaged");
    let junk = d.join("junk.db");
    std::fs::write(&junk, b"this is not a database at all, only some bytes").unwrap();
    let target = d.join("queue.db");
    assert!(store::restore(&junk, &target, false).await.is_err());
    assert!(!target.exists(), "nothing is written when the check fails");
    assert!(matches!(
        store::restore(&d.join("missing.db"), &target, false).await,
        Err(StoreError::NotFound(_))
    ));
}

#[tokio::test]
async fn tokens_are_made_listed_and_revoked_by_name() {
    let d = dir("tokens");
    let s = Store::open(&d.join("queue.db")).await.unwrap();
    let (a, b) = ("a".repeat(64), "b".repeat(64));
    s.create_token("lab", &a, "submit").await.unwrap();
    assert!(matches!(
        s.create_token("lab", &b, "work").await,
        Err(StoreError::Conflict(m)) if m.contains("revoke it first")
    ));
    assert!(
        s.create_token("other", &b, "root").await.is_err(),
        "a role outside submit, work, admin is refused by the schema"
    );
    assert_eq!(
        s.token_by_hash(&a).await.unwrap(),
        Some(("lab".into(), "submit".into()))
    );
    assert_eq!(s.live_tokens().await.unwrap(), 1);
    let revoked = s.revoke_token("lab").await.unwrap();
    assert!(revoked.revoked_at.is_some());
    assert_eq!(s.token_by_hash(&a).await.unwrap(), None);
    assert!(matches!(
        s.revoke_token("lab").await,
        Err(StoreError::NotFound(_))
    ));
    // The name is free again; the revoked row stays listed.
    s.create_token("lab", &b, "work").await.unwrap();
    let all = s.tokens().await.unwrap();
    assert_eq!(all.len(), 2);
    assert_eq!(
        (all[0].revoked_at.is_some(), all[1].revoked_at.is_none()),
        (true, true)
    );
    assert_eq!(s.live_tokens().await.unwrap(), 1);
}

#[tokio::test]
async fn retention_prunes_old_events_and_artifacts_of_finished_jobs_only() {
    let d = dir("prune");
    let s = Store::open(&d.join("queue.db")).await.unwrap();
    let done = finished_job(&s, 0.1).await;
    // A worker that holds a job stays whenever it was last seen; `finished_job`'s worker goes.
    for id in ["w1", "busy"] {
        s.register_worker(&overtop_runner::store::WorkerInfo {
            id: id.into(),
            host: "lab".into(),
            pid: 1,
            slots: 1,
            metadata: json!({}),
        })
        .await
        .unwrap();
    }
    let busy = s.submit(job(0.5), false).await.unwrap();
    let lease = s.claim("busy", 3_600_000).await.unwrap().unwrap();
    assert_eq!(lease.job_id, id_of(busy));
    let queued = id_of(s.submit(job(0.3), false).await.unwrap());
    // Off (None) keeps everything, and so does a cutoff in the past.
    assert_eq!(s.prune(None, None).await.unwrap(), PruneCounts::default());
    assert_eq!(s.events(done).await.unwrap().len(), 3);
    let past = now_ms() - 3_600_000;
    assert_eq!(
        s.prune(Some(past), Some(past)).await.unwrap(),
        PruneCounts::default()
    );
    // A cutoff after everything: the finished job loses its events and artifact, keeps its state
    // and result; the queued job keeps its event.
    let future = now_ms() + 1_000;
    let counts = s.prune(Some(future), Some(future)).await.unwrap();
    assert_eq!(
        counts,
        PruneCounts {
            events: 3,
            artifacts: 1,
            workers: 1,
        }
    );
    let left: Vec<String> = s
        .workers(10)
        .await
        .unwrap()
        .into_iter()
        .map(|w| w.id)
        .collect();
    assert_eq!(left, ["busy"]);
    assert!(s.events(done).await.unwrap().is_empty());
    assert!(s.artifact_names(done).await.unwrap().is_empty());
    assert_eq!(s.job(done).await.unwrap().state, JobState::Succeeded);
    assert_eq!(
        s.result(done).await.unwrap(),
        json!({"overtopping": {"B": 10.0}})
    );
    assert_eq!(s.events(queued).await.unwrap().len(), 1);
}

#[test]
fn tokens_are_128_random_bits_from_the_os() {
    let a = store::random_token().unwrap();
    let b = store::random_token().unwrap();
    assert_eq!(a.len(), 32);
    assert!(a.bytes().all(|c| c.is_ascii_hexdigit()));
    assert_ne!(a, b);
}
