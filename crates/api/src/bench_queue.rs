//! `overtop bench --case queue`: claims + completions per second on the SQLite store (1 and 8
//! concurrent claimers, no HTTP), and the same over the HTTP API on loopback (the API's overhead
//! per job).

use std::sync::Arc;
use std::time::Instant;

use anyhow::Result;
use serde_json::json;

use crate::config::Config;
use crate::server::{AppState, app};
use overtop_runner::http::Client;
use overtop_runner::spec::RunSpec;
use overtop_runner::store::{Lease, NewJob, Store};

/// One measurement.
#[derive(Debug, Clone, serde::Serialize)]
pub struct QueueBench {
    /// `store`, `store+series` (each completion with a 64 KiB series.csv, like a real run) or
    /// `http` (with the series, base64 over HTTP).
    pub path: &'static str,
    /// Concurrent claimers.
    pub workers: usize,
    /// Jobs claimed and completed.
    pub jobs: usize,
    /// Wall time (s).
    pub seconds: f64,
    /// Jobs per second (one claim + one completion each).
    pub jobs_per_second: f64,
    /// Mean wall time per job and claimer (ms).
    pub ms_per_job: f64,
}

/// A benchmark's scratch folder, removed when dropped (each store fills 140 MB with series).
struct Scratch(std::path::PathBuf);

impl Drop for Scratch {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.0);
    }
}

async fn fresh_store(tag: &str, jobs: usize) -> Result<(Store, Scratch)> {
    let dir = std::env::temp_dir().join(format!("overtop-bench-{}-{tag}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let store = Store::open(&dir.join("q.db")).await?;
    let scratch = Scratch(dir);
    let base = RunSpec::from_value(json!({"wave": {"case": 8}, "solver": {"end_time": 0.01}}))?;
    let new: Vec<NewJob> = (0..jobs)
        .map(|k| {
            let mut spec = base.clone();
            spec.case.solver.end_time = 0.01 + k as f64 * 1e-6;
            NewJob {
                spec: spec.check().expect("a valid spec"),
                parameters: json!({}),
                priority: 0,
                max_attempts: 3,
            }
        })
        .collect();
    store
        .create_sweep("bench", &json!({}), &json!({}), &new, false)
        .await?;
    Ok((store, scratch))
}

/// Runs the benchmark.
pub async fn run(jobs: usize) -> Result<Vec<QueueBench>> {
    // A real result (the API stores only flume results of its solver version): a 2 ms run.
    let spec = overtop_runner::CheckedSpec::from_value(
        json!({"wave": {"case": 8}, "solver": {"end_time": 0.002}}),
    )?;
    let result = serde_json::to_value(
        overtop_runner::execute(&spec, 1, None, &mut |_| true)
            .map_err(|e| anyhow::anyhow!("the sample run failed: {e}"))?
            .result,
    )?;
    let series: Vec<(String, Vec<u8>)> = vec![("series.csv".into(), vec![b'0'; 64 * 1024])];
    let mut out = Vec::new();
    for (path, workers) in [
        ("store", 1usize),
        ("store", 8),
        ("store+series", 1),
        ("store+series", 8),
    ] {
        let artifacts = if path == "store" {
            Vec::new()
        } else {
            series.clone()
        };
        let (store, _scratch) = fresh_store(&format!("{path}{workers}"), jobs).await?;
        let started = Instant::now();
        let mut tasks = Vec::new();
        for w in 0..workers {
            let (store, result, artifacts) = (store.clone(), result.clone(), artifacts.clone());
            tasks.push(tokio::spawn(async move {
                let mut n = 0usize;
                while let Some(l) = store.claim(&format!("bench-{w}"), 60_000).await? {
                    store
                        .complete(&l.token, &l.worker, &result, &artifacts)
                        .await?;
                    n += 1;
                }
                anyhow::Ok(n)
            }));
        }
        let mut done = 0;
        for t in tasks {
            done += t.await??;
        }
        out.push(measure(
            path,
            workers,
            done,
            started.elapsed().as_secs_f64(),
        ));
    }
    for workers in [1usize, 8] {
        let (store, _scratch) = fresh_store(&format!("http{workers}"), jobs / 2).await?;
        let state = AppState::new(store, Config::default(), &[]);
        let listener = tokio::net::TcpListener::bind("127.0.0.1:0").await?;
        let addr = listener.local_addr()?;
        let listener = crate::server::wire::JsonErrorsListener(listener);
        let server = tokio::spawn(async move { axum::serve(listener, app(state)).await });
        let client = Arc::new(Client::new(&format!("http://{addr}"), None)?);
        let series64 = overtop_runner::protocol::base64_encode(&series[0].1);
        let started = Instant::now();
        let mut tasks = Vec::new();
        for w in 0..workers {
            let (client, result, series64) = (client.clone(), result.clone(), series64.clone());
            tasks.push(tokio::spawn(async move {
                let worker = format!("bench-{w}");
                let claim = json!({"worker": {"id": worker, "host": "bench", "pid": std::process::id(), "slots": 1, "metadata": {}}, "wait_seconds": 0});
                let mut n = 0usize;
                loop {
                    let r = client.request("POST", "/api/v1/leases", Some(&claim), None).await?;
                    // 204: the queue is empty. Anything else but a lease is a broken benchmark.
                    if r.status == 204 {
                        break;
                    }
                    anyhow::ensure!(r.status == 200, "claim refused: {}", r.error_message());
                    let lease: Lease = r.json()?;
                    let body = json!({"worker_id": worker, "result": result, "artifacts": {"series.csv": series64}});
                    let r = client
                        .request("PUT", &format!("/api/v1/leases/{}/result", lease.token), Some(&body), None)
                        .await?;
                    anyhow::ensure!(r.status == 200, "completion refused: {}", r.error_message());
                    n += 1;
                }
                anyhow::Ok(n)
            }));
        }
        let mut done = 0;
        for t in tasks {
            done += t.await??;
        }
        out.push(measure(
            "http",
            workers,
            done,
            started.elapsed().as_secs_f64(),
        ));
        server.abort();
    }
    Ok(out)
}

fn measure(path: &'static str, workers: usize, jobs: usize, seconds: f64) -> QueueBench {
    QueueBench {
        path,
        workers,
        jobs,
        seconds,
        jobs_per_second: jobs as f64 / seconds,
        ms_per_job: 1e3 * seconds * workers as f64 / jobs.max(1) as f64,
    }
}
