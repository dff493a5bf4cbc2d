//! The worker: leases jobs from the API over HTTP, runs them off the async runtime, heartbeats,
//! and hands results back — retrying uploads while the server is unreachable.
//!
//! One process has a fresh id (host, pid, a random suffix; Slurm and Kubernetes ids as metadata)
//! and N slots; each slot runs one job at a time on its own rayon pool of `threads_per_slot`.
//! Heartbeats go out at a third of the lease; a `cancel` or `lost` answer stops the run. On
//! shutdown the worker stops claiming, stops its runs and hands them back (`shutdown` failures,
//! which requeue the job without counting the attempt) — or, with a drain time, lets them finish
//! for up to that long first.

use std::collections::BTreeMap;
use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use serde_json::json;
use tokio::sync::watch;

use crate::execute::{Progress, RunError, execute};
use crate::http::Client;
use crate::protocol::{
    ClaimRequest, CompleteRequest, FailRequest, HeartbeatRequest, base64_encode,
};
use crate::spec::CheckedSpec;
use crate::store::{FailureKind, HeartbeatReply, Lease, WorkerInfo};

/// How a worker runs.
#[derive(Debug, Clone)]
pub struct WorkerConfig {
    /// API base URL, `http://host:port`.
    pub server: String,
    /// Bearer token with the `work` role (none when the server runs without auth).
    pub token: Option<String>,
    /// Jobs at once.
    pub slots: usize,
    /// Solver threads per slot.
    pub threads_per_slot: usize,
    /// Exit after this long without a job (none: run until shut down).
    pub max_idle: Option<Duration>,
    /// Long-poll of one claim (s).
    pub wait_seconds: f64,
    /// Where runs write their files before upload (a temporary folder by default).
    pub scratch: PathBuf,
    /// Give up re-sending a finished result after this long (the lease will have expired).
    pub upload_patience: Duration,
    /// On shutdown, let running jobs finish for up to this long before handing them back
    /// (zero: hand them back at once).
    pub drain: Duration,
}

impl WorkerConfig {
    /// Defaults for `server`: one slot per core, one thread each, 20 s long-polls.
    pub fn new(server: &str) -> Self {
        let cores = std::thread::available_parallelism().map_or(1, |n| n.get());
        Self {
            server: server.to_string(),
            token: None,
            slots: cores,
            threads_per_slot: 1,
            max_idle: None,
            wait_seconds: 20.0,
            scratch: std::env::temp_dir().join("overtop-worker"),
            upload_patience: Duration::from_secs(600),
            drain: Duration::ZERO,
        }
    }
}

/// This process as a worker: a fresh id and where it runs.
pub fn identity(slots: usize) -> std::io::Result<WorkerInfo> {
    let host = std::env::var("HOSTNAME")
        .ok()
        .or_else(|| std::fs::read_to_string("/etc/hostname").ok())
        .map(|h| h.trim().to_string())
        .filter(|h| !h.is_empty())
        .unwrap_or_else(|| "unknown-host".into());
    let pid = std::process::id();
    let mut metadata = serde_json::Map::new();
    for key in [
        "SLURM_JOB_ID",
        "SLURM_ARRAY_TASK_ID",
        "SLURM_NODEID",
        "KUBERNETES_POD_NAME",
        "POD_NAME",
        "POD_NAMESPACE",
    ] {
        if let Ok(v) = std::env::var(key) {
            metadata.insert(key.to_lowercase(), json!(v));
        }
    }
    Ok(WorkerInfo {
        id: format!("{host}-{pid}-{}", &crate::store::random_token()?[..8]),
        host,
        pid: pid as i64,
        slots: slots as i64,
        metadata: serde_json::Value::Object(metadata),
    })
}

/// What a worker did before it stopped.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct WorkerSummary {
    /// Results handed back.
    pub succeeded: u64,
    /// Failures reported.
    pub failed: u64,
    /// Runs stopped by cancel or a lost lease.
    pub stopped: u64,
    /// Runs handed back at shutdown.
    pub handed_back: u64,
}

#[derive(Debug, Default)]
struct Counters {
    summary: Mutex<WorkerSummary>,
    /// Set when the server refuses this worker's token: every slot stops.
    refused: Mutex<Option<(u16, String)>>,
    last_activity: Mutex<Option<Instant>>,
    busy: std::sync::atomic::AtomicUsize,
}

/// Runs the worker until `shutdown` turns true (or the idle limit passes).
pub async fn run(
    config: WorkerConfig,
    shutdown: watch::Receiver<bool>,
) -> Result<WorkerSummary, crate::http::HttpError> {
    let client = Client::new(&config.server, config.token.clone())?;
    let me = identity(config.slots).map_err(|e| crate::http::HttpError::Local(e.to_string()))?;
    tracing::info!(worker = %me.id, server = %config.server, slots = config.slots, "worker started");
    let counters = Arc::new(Counters::default());
    *counters.last_activity.lock().expect("lock") = Some(Instant::now());
    let (idle_tx, idle_rx) = watch::channel(false);
    let mut slots = Vec::new();
    for slot in 0..config.slots.max(1) {
        let (client, me, config, counters) =
            (client.clone(), me.clone(), config.clone(), counters.clone());
        let mut stop = shutdown.clone();
        let idle = idle_rx.clone();
        slots.push(tokio::spawn(async move {
            slot_loop(slot, &client, &me, &config, &counters, &mut stop, idle).await;
        }));
    }
    if let Some(limit) = config.max_idle {
        let counters = counters.clone();
        tokio::spawn(async move {
            loop {
                tokio::time::sleep(Duration::from_millis(200)).await;
                let last = counters
                    .last_activity
                    .lock()
                    .expect("lock")
                    .unwrap_or_else(Instant::now);
                if counters.busy.load(Ordering::SeqCst) == 0 && last.elapsed() >= limit {
                    let _ = idle_tx.send(true);
                    break;
                }
            }
        });
    }
    for s in slots {
        let _ = s.await;
    }
    if let Some((status, message)) = counters.refused.lock().expect("lock").clone() {
        return Err(crate::http::HttpError::Refused { status, message });
    }
    let summary = *counters.summary.lock().expect("lock");
    tracing::info!(worker = %me.id, ?summary, "worker stopped");
    Ok(summary)
}

async fn slot_loop(
    slot: usize,
    client: &Client,
    me: &WorkerInfo,
    config: &WorkerConfig,
    counters: &Counters,
    shutdown: &mut watch::Receiver<bool>,
    idle: watch::Receiver<bool>,
) {
    let mut backoff = Duration::from_millis(200);
    loop {
        if *shutdown.borrow() || *idle.borrow() {
            return;
        }
        let body = serde_json::to_value(ClaimRequest {
            worker: me.clone(),
            wait_seconds: config.wait_seconds,
        })
        .expect("serialisable");
        let wait = Duration::from_secs_f64(config.wait_seconds + 10.0);
        let claim = tokio::select! {
            r = client.request("POST", "/api/v1/leases", Some(&body), Some(wait)) => r,
            _ = shutdown.changed() => return,
        };
        let lease: Lease = match claim {
            Ok(r) if r.status == 200 => match r.json() {
                Ok(lease) => lease,
                Err(e) => {
                    tracing::error!(slot, error = %e, "unreadable lease");
                    continue;
                }
            },
            Ok(r) if r.status == 204 => {
                backoff = Duration::from_millis(200);
                continue;
            }
            Ok(r) if r.status == 401 || r.status == 403 => {
                tracing::error!(slot, status = r.status, error = %r.error_message(), "the server refuses this worker's token");
                *counters.refused.lock().expect("lock") = Some((r.status, r.error_message()));
                return;
            }
            Ok(r) => {
                tracing::error!(slot, status = r.status, error = %r.error_message(), "claim refused");
                sleep_or_stop(backoff, shutdown).await;
                backoff = (backoff * 2).min(Duration::from_secs(10));
                continue;
            }
            Err(e) => {
                tracing::warn!(slot, error = %e, "server unreachable, retrying");
                sleep_or_stop(backoff, shutdown).await;
                backoff = (backoff * 2).min(Duration::from_secs(10));
                continue;
            }
        };
        backoff = Duration::from_millis(200);
        counters.busy.fetch_add(1, Ordering::SeqCst);
        let outcome = run_lease(slot, client, config, &lease, shutdown).await;
        {
            let mut s = counters.summary.lock().expect("lock");
            match outcome {
                SlotOutcome::Succeeded => s.succeeded += 1,
                SlotOutcome::Failed => s.failed += 1,
                SlotOutcome::Stopped => s.stopped += 1,
                SlotOutcome::HandedBack => s.handed_back += 1,
            }
        }
        *counters.last_activity.lock().expect("lock") = Some(Instant::now());
        counters.busy.fetch_sub(1, Ordering::SeqCst);
    }
}

async fn sleep_or_stop(d: Duration, shutdown: &mut watch::Receiver<bool>) {
    tokio::select! {
        _ = tokio::time::sleep(d) => {}
        _ = shutdown.changed() => {}
    }
}

enum SlotOutcome {
    Succeeded,
    Failed,
    Stopped,
    HandedBack,
}

#[derive(Debug, Clone, Copy, PartialEq)]
enum StopReason {
    None,
    Cancelled,
    Lost,
    Shutdown,
}

async fn run_lease(
    slot: usize,
    client: &Client,
    config: &WorkerConfig,
    lease: &Lease,
    shutdown: &mut watch::Receiver<bool>,
) -> SlotOutcome {
    use tracing::Instrument;
    let span = tracing::info_span!(
        "job",
        job = lease.job_id,
        attempt = lease.attempt,
        slot,
        worker = %lease.worker
    );
    run_lease_in_span(client, config, lease, shutdown)
        .instrument(span)
        .await
}

async fn run_lease_in_span(
    client: &Client,
    config: &WorkerConfig,
    lease: &Lease,
    shutdown: &mut watch::Receiver<bool>,
) -> SlotOutcome {
    let token = lease.token.clone();
    // The lease's spec came over the network: the worker's edge checks it.
    let spec = match CheckedSpec::from_value(lease.spec.clone()) {
        Ok(s) => s,
        Err(e) => {
            report_failure(client, lease, FailureKind::Final, &e.to_string()).await;
            return SlotOutcome::Failed;
        }
    };
    tracing::info!("running");
    let stop = Arc::new(AtomicBool::new(false));
    let progress = Arc::new(Mutex::new(Progress::default()));
    let dir = config
        .scratch
        .join(format!("job-{}-{}", lease.job_id, &token[..8]));
    let threads = config.threads_per_slot;
    let mut handle = {
        let (stop, progress, dir) = (stop.clone(), progress.clone(), dir.clone());
        tokio::task::spawn_blocking(move || {
            execute(&spec, threads, Some(&dir), &mut |p| {
                *progress.lock().expect("lock") = *p;
                !stop.load(Ordering::SeqCst)
            })
        })
    };
    let period = Duration::from_millis((lease.lease_ms / 3).max(100) as u64);
    let mut ticker = tokio::time::interval_at(tokio::time::Instant::now() + period, period);
    let mut reason = StopReason::None;
    let mut drain_deadline: Option<tokio::time::Instant> = None;
    let joined = loop {
        let deadline = drain_deadline;
        tokio::select! {
            joined = &mut handle => break joined,
            _ = ticker.tick() => {
                let p = *progress.lock().expect("lock");
                let body = serde_json::to_value(HeartbeatRequest { worker_id: lease.worker.clone(), progress: p }).expect("serialisable");
                let path = format!("/api/v1/leases/{token}/heartbeat");
                match client.request("POST", &path, Some(&body), Some(period)).await {
                    Ok(r) if r.status == 200 => match r.json::<HeartbeatReply>() {
                        Ok(HeartbeatReply::Continue { .. }) => {}
                        Ok(HeartbeatReply::Cancel) => {
                            tracing::info!("cancelled: stopping");
                            reason = StopReason::Cancelled;
                            stop.store(true, Ordering::SeqCst);
                        }
                        Ok(HeartbeatReply::Lost { reason: why }) => {
                            tracing::warn!(why, "lease lost: stopping");
                            reason = StopReason::Lost;
                            stop.store(true, Ordering::SeqCst);
                        }
                        Err(e) => tracing::warn!(error = %e, "unreadable heartbeat reply"),
                    },
                    Ok(r) => tracing::warn!(status = r.status, error = %r.error_message(), "heartbeat refused"),
                    Err(e) => tracing::warn!(error = %e, "heartbeat failed; the lease runs on"),
                }
            }
            _ = shutdown.changed(), if reason == StopReason::None && drain_deadline.is_none() => {
                if *shutdown.borrow() {
                    if config.drain.is_zero() {
                        tracing::info!("shutting down: handing the job back");
                        reason = StopReason::Shutdown;
                        stop.store(true, Ordering::SeqCst);
                    } else {
                        tracing::info!(seconds = config.drain.as_secs_f64(), "shutting down: letting the job finish");
                        drain_deadline = Some(tokio::time::Instant::now() + config.drain);
                    }
                }
            }
            _ = async { tokio::time::sleep_until(deadline.unwrap_or_else(tokio::time::Instant::now)).await }, if deadline.is_some() && reason == StopReason::None => {
                tracing::info!("drain time is up: handing the job back");
                reason = StopReason::Shutdown;
                stop.store(true, Ordering::SeqCst);
            }
        }
    };
    let outcome = match joined {
        Ok(Ok(outcome)) => {
            let artifacts = collect_artifacts(&outcome, &dir);
            let result = serde_json::to_value(&outcome.result).expect("serialisable");
            let body = serde_json::to_value(CompleteRequest {
                worker_id: lease.worker.clone(),
                result: result.clone(),
                artifacts,
            })
            .expect("serialisable");
            // Too large for the server: the result and the series alone, which always fit.
            let slim = serde_json::to_value(CompleteRequest {
                worker_id: lease.worker.clone(),
                result,
                artifacts: BTreeMap::from([(
                    "series.csv".to_string(),
                    base64_encode(outcome.series_csv.as_bytes()),
                )]),
            })
            .expect("serialisable");
            if upload(client, config, &token, &body, &slim).await {
                SlotOutcome::Succeeded
            } else {
                SlotOutcome::Stopped
            }
        }
        Ok(Err(RunError::Stopped { .. })) => match reason {
            StopReason::Shutdown => {
                report_failure(client, lease, FailureKind::Shutdown, "worker shutting down").await;
                SlotOutcome::HandedBack
            }
            _ => SlotOutcome::Stopped,
        },
        Ok(Err(e)) => {
            let kind = if e.is_final() {
                FailureKind::Final
            } else {
                FailureKind::Retryable
            };
            tracing::warn!(error = %e, ?kind, "run failed");
            report_failure(client, lease, kind, &e.to_string()).await;
            SlotOutcome::Failed
        }
        Err(join) => {
            report_failure(
                client,
                lease,
                FailureKind::Retryable,
                &format!("the run crashed: {join}"),
            )
            .await;
            SlotOutcome::Failed
        }
    };
    let _ = std::fs::remove_dir_all(&dir);
    outcome
}

/// Raw bytes of artifacts one completion carries at most (base64 makes it a third larger; the
/// server's default body limit is 4 MiB). Frames beyond it stay in the worker's scratch folder.
pub const ARTIFACT_BUDGET: usize = 2 * 1024 * 1024;

/// series.csv, then the snapshots, then the ParaView frames and their index while they fit in
/// [`ARTIFACT_BUDGET`].
fn collect_artifacts(
    outcome: &crate::execute::RunOutcome,
    dir: &std::path::Path,
) -> BTreeMap<String, String> {
    let mut artifacts = BTreeMap::new();
    let mut used = outcome.series_csv.len();
    artifacts.insert(
        "series.csv".to_string(),
        base64_encode(outcome.series_csv.as_bytes()),
    );
    let names: Vec<String> = outcome
        .files
        .iter()
        .map(|f| f.to_string_lossy().replace('\\', "/"))
        .collect();
    let (mut kept, mut dropped) = (0usize, 0usize);
    for prefix in ["snapshots/", "frames"] {
        for name in names.iter().filter(|n| n.starts_with(prefix)) {
            let Ok(bytes) = std::fs::read(dir.join(name)) else {
                continue;
            };
            if used + bytes.len() > ARTIFACT_BUDGET {
                dropped += 1;
                continue;
            }
            used += bytes.len();
            kept += 1;
            artifacts.insert(name.clone(), base64_encode(&bytes));
        }
    }
    if dropped > 0 {
        tracing::warn!(
            kept,
            dropped,
            budget = ARTIFACT_BUDGET,
            "some frames or snapshots exceed the upload budget and stay on the worker"
        );
    }
    artifacts
}

/// Sends the result until the server takes it (or refuses it for good); backs off while it is
/// unreachable. Returns true when stored.
async fn upload(
    client: &Client,
    config: &WorkerConfig,
    token: &str,
    full: &serde_json::Value,
    slim: &serde_json::Value,
) -> bool {
    let started = Instant::now();
    let mut backoff = Duration::from_millis(100);
    let path = format!("/api/v1/leases/{token}/result");
    let mut body = full;
    loop {
        match client.request("PUT", &path, Some(body), None).await {
            Ok(r) if r.status == 200 => {
                tracing::info!("result stored");
                return true;
            }
            Ok(r) if r.status == 413 && !std::ptr::eq(body, slim) => {
                tracing::warn!(
                    "the artifacts exceed the server's body limit: sending the result and series.csv only"
                );
                body = slim;
                continue;
            }
            Ok(r) if r.status == 409 || r.status == 422 || r.status == 404 => {
                tracing::warn!(status = r.status, error = %r.error_message(), "result refused");
                return false;
            }
            Ok(r) => {
                tracing::warn!(status = r.status, error = %r.error_message(), "result not taken, retrying")
            }
            Err(e) => tracing::warn!(error = %e, "server unreachable, retrying the upload"),
        }
        if started.elapsed() > config.upload_patience {
            tracing::error!("giving up on the upload");
            return false;
        }
        tokio::time::sleep(backoff).await;
        backoff = (backoff * 2).min(Duration::from_secs(5));
    }
}

async fn report_failure(client: &Client, lease: &Lease, kind: FailureKind, message: &str) {
    let token = &lease.token;
    let body = serde_json::to_value(FailRequest {
        worker_id: lease.worker.clone(),
        kind,
        message: message.to_string(),
    })
    .expect("serialisable");
    let path = format!("/api/v1/leases/{token}/fail");
    for attempt in 0..5u32 {
        match client.request("POST", &path, Some(&body), None).await {
            Ok(r) if r.status == 200 || r.status == 409 => return,
            Ok(r) => {
                tracing::warn!(status = r.status, error = %r.error_message(), "failure report refused")
            }
            Err(e) => tracing::warn!(error = %e, "failure report not delivered"),
        }
        tokio::time::sleep(Duration::from_millis(200 << attempt)).await;
    }
}
