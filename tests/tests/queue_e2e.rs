//! The queue end to end: the real `overtop` binary as server and worker processes on loopback.

use std::time::Duration;

use overtop_e2e::{Server, Worker, finished_sweep, get_json, http, post_json, scratch, wait_for};
use serde_json::{Value, json};

const MINUTE: Duration = Duration::from_secs(60);

fn job_state(addr: &str, id: i64) -> String {
    get_json(addr, &format!("/api/v1/jobs/{id}"))["job"]["state"]
        .as_str()
        .unwrap()
        .to_string()
}

fn submit(addr: &str, spec: Value) -> i64 {
    let (status, v) = post_json(addr, "/api/v1/jobs", &spec);
    assert!(status == 201 || status == 200, "{status} {v}");
    v["job"]["id"].as_i64().unwrap()
}

/// A sweep's results CSV, which must answer 200.
fn results_csv(addr: &str, sweep: i64) -> String {
    let (status, csv) = http(
        addr,
        "GET",
        &format!("/api/v1/sweeps/{sweep}/results.csv"),
        None,
    )
    .unwrap();
    assert_eq!(status, 200, "{csv}");
    csv
}

fn events(addr: &str, id: i64) -> Vec<Value> {
    get_json(addr, &format!("/api/v1/jobs/{id}/events"))["events"]
        .as_array()
        .unwrap()
        .clone()
}

#[test]
fn a_sweep_runs_on_a_worker_process_and_reports_csv() {
    let dir = scratch("sweep");
    let server = Server::start("127.0.0.1:0", &dir.join("q.db"), &["--slots", "0"]);
    let _worker = Worker::start(&server.url, &["--slots", "2"]);
    let body = json!({"name": "3x2", "base": {"wave": {"case": 8}, "solver": {"end_time": 0.05},
            "outputs": {"frame_interval": 0.025, "snapshot_times": [0.05]}},
        "grid": {"breakwater.toe_depth": [0.0, 0.05, 0.1], "breakwater.kind": ["reflective", "transmissive"]}});
    let (sweep, results) = finished_sweep(&server.addr, &body, 6);
    let csv = results_csv(&server.addr, sweep);
    let lines: Vec<&str> = csv.lines().collect();
    assert_eq!(lines.len(), 7, "{csv}");
    let header: Vec<&str> = lines[0].split(',').collect();
    let col = |name: &str| header.iter().position(|h| *h == name).unwrap();
    for (row, r) in lines[1..]
        .iter()
        .zip(results["results"].as_array().unwrap())
    {
        let cells: Vec<&str> = row.split(',').collect();
        let result = &r["result"];
        assert_eq!(cells[col("job_id")], r["job_id"].to_string());
        assert_eq!(cells[col("B")], result["overtopping"]["B"].to_string());
        assert_eq!(cells[col("H")], result["waves"]["H"].to_string());
        assert_eq!(
            cells[col("tan_theta")],
            result["structure"]["tan_theta"].to_string()
        );
        assert_eq!(
            cells[col("breakwater.kind")],
            r["parameters"]["breakwater.kind"].as_str().unwrap()
        );
        assert_eq!(cells[col("state")], "succeeded");
    }
    // The series came back as an artifact.
    let id = results["results"][0]["job_id"].as_i64().unwrap();
    let (status, series) = http(
        &server.addr,
        "GET",
        &format!("/api/v1/jobs/{id}/artifacts/series.csv"),
        None,
    )
    .unwrap();
    assert!(
        status == 200 && series.starts_with("time_s,paddle_m"),
        "{status} {series}"
    );
}

/// A sweep over `measurement.waves` (issue 16, item 2): each job's end time follows from its
/// waves, its result gives the overtopping of each measured wave with Q's spread, the CSV gives
/// that spread per run, and series.csv which wave each sample falls in.
#[test]
fn a_sweep_measures_overtopping_wave_by_wave() {
    let dir = scratch("per-wave");
    let server = Server::start("127.0.0.1:0", &dir.join("q.db"), &["--slots", "2"]);
    let base = json!({"wave": {"amplitude": 0.08, "period": 1.5},
        "flume": {"length": 4, "breakwater_x": 2.5},
        "breakwater": {"kind": "reflective", "crest_height": 0.02, "toe_depth": 0.05, "slope_length": 0.4},
        "solver": {"particle_spacing": 0.025}});
    let body = json!({"name": "per wave", "base": base, "grid": {"measurement.waves": [2, 3]}});
    let (status, v) = post_json(&server.addr, "/api/v1/sweeps", &body);
    assert_eq!((status, v["jobs"].as_i64()), (201, Some(2)), "{v}");
    let sweep = v["sweep"]["id"].as_i64().unwrap();
    wait_for(2 * MINUTE, "the sweep", || {
        let s = get_json(&server.addr, &format!("/api/v1/sweeps/{sweep}"));
        (s["sweep"]["counts"]["succeeded"] == 2).then_some(())
    });
    let results = get_json(&server.addr, &format!("/api/v1/sweeps/{sweep}/results"));
    let rows = results["results"].as_array().unwrap();
    let csv = results_csv(&server.addr, sweep);
    let lines: Vec<&str> = csv.lines().collect();
    let header: Vec<&str> = lines[0].split(',').collect();
    let col = |name: &str| header.iter().position(|h| *h == name).unwrap();
    for (row, line) in rows.iter().zip(&lines[1..]) {
        let waves = row["parameters"]["measurement.waves"].as_u64().unwrap();
        let job = get_json(
            &server.addr,
            &format!("/api/v1/jobs/{}", row["job_id"].as_i64().unwrap()),
        );
        let end = job["job"]["spec"]["solver"]["end_time"].as_f64().unwrap();
        // The first crest by linear theory at 1.5 s + 2.4 m / 1.31 m/s, then 1 + waves + ½ periods.
        assert!(
            (end - (3.33 + (waves as f64 + 1.5) * 1.5)).abs() < 0.05,
            "{waves} waves: end time {end}"
        );
        let o = &row["result"]["overtopping"];
        let w = &o["per_wave"];
        assert_eq!(
            (w["waves"].as_u64(), o["d"].as_u64()),
            (Some(waves), Some(waves)),
            "{o}"
        );
        assert_eq!(w["B"].as_array().unwrap().len() as u64, waves);
        assert!(o["single_window"]["B"].as_u64() >= o["B"].as_u64(), "{o}");
        let cells: Vec<&str> = line.split(',').collect();
        assert_eq!(cells[col("d")], waves.to_string());
        assert_eq!(cells[col("Q_over_HL")], o["Q_over_HL"].to_string());
        assert_eq!(
            cells[col("Q_over_HL_wave_std")],
            w["Q_over_HL"]["std"].to_string()
        );
        assert_eq!(
            cells[col("Q_wave_ci95_high")],
            w["Q"]["ci95"][1].to_string()
        );
    }
    let id = rows[0]["job_id"].as_i64().unwrap();
    let (_, series) = http(
        &server.addr,
        "GET",
        &format!("/api/v1/jobs/{id}/artifacts/series.csv"),
        None,
    )
    .unwrap();
    assert!(
        series
            .lines()
            .next()
            .unwrap()
            .ends_with(",B,wave,wave_volume_m2"),
        "{}",
        &series[..200]
    );
    let waves: std::collections::BTreeSet<&str> = series
        .lines()
        .skip(1)
        .filter_map(|l| l.split(',').rev().nth(1))
        .filter(|w| !w.is_empty())
        .collect();
    assert_eq!(waves.into_iter().collect::<Vec<_>>(), ["0", "1"]);
}

/// `"replicates": 3` runs each of two grid points three times (`solver.replicate` 0, 1, 2):
/// the results give each point its jobs and the spread of its values, the CSV each row its
/// point's; replicate 0 is the plain spec, whose result a later plain job gets from the cache.
#[test]
fn a_sweep_with_replicates_reports_each_points_spread() {
    let dir = scratch("replicates");
    let server = Server::start("127.0.0.1:0", &dir.join("q.db"), &["--slots", "2"]);
    let base = json!({"wave": {"case": 8}, "solver": {"end_time": 0.05}});
    let body = json!({"name": "replicated", "base": base, "replicates": 3,
        "grid": {"breakwater.toe_depth": [0.0, 0.05]}});
    let (sweep, results) = finished_sweep(&server.addr, &body, 6);
    let rows = results["results"].as_array().unwrap();
    let points = results["points"].as_array().unwrap();
    assert_eq!(points.len(), 2, "{results}");
    for point in points {
        let jobs: Vec<i64> = point["jobs"]
            .as_array()
            .unwrap()
            .iter()
            .map(|j| j.as_i64().unwrap())
            .collect();
        assert_eq!((jobs.len(), point["finished"].as_i64()), (3, Some(3)));
        let mine: Vec<&Value> = rows
            .iter()
            .filter(|r| jobs.contains(&r["job_id"].as_i64().unwrap()))
            .collect();
        let replicates: Vec<i64> = mine
            .iter()
            .map(|r| r["parameters"]["solver.replicate"].as_i64().unwrap())
            .collect();
        assert_eq!(replicates, [0, 1, 2]);
        for r in &mine {
            assert_eq!(
                r["parameters"]["breakwater.toe_depth"],
                point["parameters"]["breakwater.toe_depth"]
            );
        }
        let b: Vec<f64> = mine
            .iter()
            .map(|r| r["result"]["overtopping"]["B"].as_f64().unwrap())
            .collect();
        let spread = &point["values"]["B"];
        assert_eq!(spread["n"], 3);
        assert_eq!(
            spread["mean"].as_f64().unwrap(),
            b.iter().sum::<f64>() / 3.0
        );
        assert!(spread["ci95"].is_array(), "{spread}");
    }
    let csv = results_csv(&server.addr, sweep);
    let lines: Vec<&str> = csv.lines().collect();
    let header: Vec<&str> = lines[0].split(',').collect();
    let col = |name: &str| header.iter().position(|h| *h == name).unwrap();
    assert_eq!(lines.len(), 7, "{csv}");
    for line in &lines[1..] {
        let cells: Vec<&str> = line.split(',').collect();
        assert_eq!(cells.len(), header.len(), "{line}");
        assert_eq!(cells[col("B_n")], "3");
        let id: i64 = cells[col("job_id")].parse().unwrap();
        let point = points
            .iter()
            .find(|p| p["jobs"].as_array().unwrap().contains(&json!(id)))
            .unwrap();
        assert_eq!(
            cells[col("B_mean")],
            point["values"]["B"]["mean"].to_string()
        );
    }
    // Replicate 0 is the plain spec: submitting it alone is a cache hit.
    let plain = json!({"wave": {"case": 8}, "solver": {"end_time": 0.05}, "breakwater": {"toe_depth": 0.05}});
    let (status, v) = post_json(&server.addr, "/api/v1/jobs", &plain);
    assert_eq!(status, 200, "{v}");
    // Replicates beside a grid over `solver.replicate`, or out of range, are refused.
    for body in [
        json!({"name": "x", "base": base, "replicates": 2, "grid": {"solver.replicate": [0, 1]}}),
        json!({"name": "x", "base": base, "replicates": 0, "grid": {}}),
    ] {
        let (status, v) = post_json(&server.addr, "/api/v1/sweeps", &body);
        assert_eq!(status, 422, "{v}");
        assert_eq!(v["error"]["field"], "replicates", "{v}");
    }
}

/// 4 worker processes × 300 short jobs: each succeeds exactly once, no job was claimed twice,
/// one result row per job.
#[test]
fn four_workers_three_hundred_jobs() {
    let dir = scratch("many");
    let server = Server::start("127.0.0.1:0", &dir.join("q.db"), &["--slots", "0"]);
    let ends: Vec<f64> = (0..300).map(|k| 0.002 + k as f64 * 1e-6).collect();
    let body = json!({"name": "many", "base": {"wave": {"case": 3}, "breakwater": {"kind": "none"}, "solver": {"end_time": 0.002}},
        "grid": {"solver.end_time": ends}});
    let (status, v) = post_json(&server.addr, "/api/v1/sweeps", &body);
    assert_eq!(status, 201, "{v}");
    let sweep = v["sweep"]["id"].as_i64().unwrap();
    let workers: Vec<Worker> = (0..4)
        .map(|_| Worker::start(&server.url, &["--slots", "1"]))
        .collect();
    wait_for(Duration::from_secs(300), "300 jobs", || {
        let s = get_json(&server.addr, &format!("/api/v1/sweeps/{sweep}"));
        (s["sweep"]["counts"]["succeeded"] == 300).then_some(())
    });
    drop(workers);
    let rows = get_json(&server.addr, &format!("/api/v1/sweeps/{sweep}/results"));
    let rows = rows["results"].as_array().unwrap();
    assert_eq!(rows.len(), 300);
    assert!(
        rows.iter()
            .all(|r| r["state"] == "succeeded" && r["result"]["run"]["steps"].as_u64() > Some(0))
    );
    let mut owners = std::collections::HashSet::new();
    for r in rows {
        let ev = events(&server.addr, r["job_id"].as_i64().unwrap());
        let claims: Vec<&Value> = ev.iter().filter(|e| e["to_state"] == "running").collect();
        let done = ev.iter().filter(|e| e["to_state"] == "succeeded").count();
        assert_eq!((claims.len(), done), (1, 1), "job {}: {ev:?}", r["job_id"]);
        owners.insert(claims[0]["worker_id"].as_str().unwrap().to_string());
    }
    assert!(owners.len() >= 2, "the work was shared: {owners:?}");
    let metrics = http(&server.addr, "GET", "/metrics", None).unwrap().1;
    assert!(
        metrics.contains("overtop_jobs{state=\"succeeded\"} 300"),
        "{metrics}"
    );
    assert!(
        metrics.contains("overtop_completions_total 300"),
        "{metrics}"
    );
}

/// kill -9 of a worker mid-run: the lease expires and another worker runs the job.
#[test]
fn a_killed_worker_loses_its_lease_and_the_job_runs_elsewhere() {
    let dir = scratch("kill");
    let server = Server::start(
        "127.0.0.1:0",
        &dir.join("q.db"),
        &["--slots", "0", "--lease-seconds", "1.5"],
    );
    let id = submit(
        &server.addr,
        json!({"wave": {"case": 8}, "solver": {"end_time": 1.0}}),
    );
    let mut first = Worker::start(&server.url, &["--slots", "1"]);
    wait_for(MINUTE, "the first worker to run the job", || {
        let job = get_json(&server.addr, &format!("/api/v1/jobs/{id}"));
        (job["job"]["state"] == "running" && job["job"]["progress"].is_object()).then_some(())
    });
    first.kill();
    let _second = Worker::start(&server.url, &["--slots", "1"]);
    wait_for(MINUTE, "the job to succeed on the second worker", || {
        (job_state(&server.addr, id) == "succeeded").then_some(())
    });
    let ev = events(&server.addr, id);
    assert!(
        ev.iter()
            .any(|e| e["reason"].as_str().unwrap().contains("lease lost")),
        "{ev:?}"
    );
    let claimers: std::collections::HashSet<&str> = ev
        .iter()
        .filter(|e| e["to_state"] == "running")
        .map(|e| e["worker_id"].as_str().unwrap())
        .collect();
    assert_eq!(claimers.len(), 2, "{ev:?}");
    assert_eq!(
        get_json(&server.addr, &format!("/api/v1/jobs/{id}"))["job"]["attempts"],
        2
    );
}

/// Cancel a queued and a running job; the running job's worker stops and takes the next job.
#[test]
fn cancel_a_queued_and_a_running_job() {
    let dir = scratch("cancel");
    let server = Server::start(
        "127.0.0.1:0",
        &dir.join("q.db"),
        &["--slots", "0", "--lease-seconds", "1.5"],
    );
    let long = submit(
        &server.addr,
        json!({"wave": {"case": 8}, "solver": {"end_time": 30.0}}),
    );
    let queued = submit(
        &server.addr,
        json!({"wave": {"case": 8}, "solver": {"end_time": 29.0}}),
    );
    let (status, _) = post_json(
        &server.addr,
        &format!("/api/v1/jobs/{queued}/cancel"),
        &json!({}),
    );
    assert_eq!(status, 200);
    let _worker = Worker::start(&server.url, &["--slots", "1"]);
    wait_for(MINUTE, "the long job to run", || {
        (job_state(&server.addr, long) == "running").then_some(())
    });
    let (status, v) = post_json(
        &server.addr,
        &format!("/api/v1/jobs/{long}/cancel"),
        &json!({}),
    );
    assert_eq!(
        (status, v["job"]["state"].as_str()),
        (200, Some("cancelled"))
    );
    // The worker learns it at its next heartbeat and is free for the next job.
    let next = submit(
        &server.addr,
        json!({"wave": {"case": 8}, "solver": {"end_time": 0.02}}),
    );
    wait_for(MINUTE, "the next job", || {
        (job_state(&server.addr, next) == "succeeded").then_some(())
    });
    assert_eq!(job_state(&server.addr, long), "cancelled");
    assert_eq!(job_state(&server.addr, queued), "cancelled");
    let (status, v) = http(
        &server.addr,
        "GET",
        &format!("/api/v1/jobs/{long}/result"),
        None,
    )
    .unwrap();
    assert_eq!(status, 409, "{v}");
}

/// The server restarts (kill -9) while jobs are queued and running, and stays down a couple of
/// seconds while the worker finishes: nothing queued is lost, the running job is recovered,
/// finished results stay.
#[test]
fn server_restart_loses_nothing() {
    let dir = scratch("restart");
    let db = dir.join("q.db");
    let mut server = Server::start(
        "127.0.0.1:0",
        &db,
        &["--slots", "0", "--lease-seconds", "4"],
    );
    let addr = server.addr.clone();
    let done = submit(
        &addr,
        json!({"wave": {"case": 8}, "solver": {"end_time": 0.02}}),
    );
    let _worker = Worker::start(&server.url, &["--slots", "1"]);
    wait_for(MINUTE, "the first job", || {
        (job_state(&addr, done) == "succeeded").then_some(())
    });
    let before = get_json(&addr, &format!("/api/v1/jobs/{done}/result"));
    let running = submit(
        &addr,
        json!({"wave": {"case": 8}, "solver": {"end_time": 0.6}}),
    );
    let queued: Vec<i64> = (0..3)
        .map(|k| {
            submit(
                &addr,
                json!({"wave": {"case": 8}, "solver": {"end_time": 0.03 + 0.001 * k as f64}}),
            )
        })
        .collect();
    wait_for(MINUTE, "the long job to run", || {
        (job_state(&addr, running) == "running").then_some(())
    });
    server.kill();
    std::thread::sleep(Duration::from_secs(2));
    let server = Server::start(&addr, &db, &["--slots", "0", "--lease-seconds", "4"]);
    for id in queued.iter().copied().chain([running]) {
        wait_for(MINUTE, "every job after the restart", || {
            (job_state(&server.addr, id) == "succeeded").then_some(())
        });
    }
    assert_eq!(
        get_json(&server.addr, &format!("/api/v1/jobs/{done}/result")),
        before
    );
    let jobs = get_json(&server.addr, "/api/v1/jobs?limit=100");
    assert_eq!(jobs["jobs"].as_array().unwrap().len(), 5);
}

/// SIGTERM drains a worker: it stops claiming, hands its running job back (the attempt is not
/// counted) and exits; another worker then runs the job.
#[cfg(unix)]
#[test]
fn sigterm_hands_the_running_job_back() {
    let dir = scratch("sigterm");
    let server = Server::start(
        "127.0.0.1:0",
        &dir.join("q.db"),
        &["--slots", "0", "--lease-seconds", "30"],
    );
    let id = submit(
        &server.addr,
        json!({"wave": {"case": 8}, "solver": {"end_time": 20.0}}),
    );
    let mut first = Worker::start(&server.url, &["--slots", "1"]);
    wait_for(MINUTE, "the job to run", || {
        (job_state(&server.addr, id) == "running").then_some(())
    });
    let status = std::process::Command::new("kill")
        .args(["-TERM", &first.child.id().to_string()])
        .status()
        .unwrap();
    assert!(status.success());
    let exit = wait_for(MINUTE, "the worker to exit", || {
        first.child.try_wait().unwrap()
    });
    assert!(exit.success(), "worker exit {exit:?}");
    // Handed back at once, long before the 30 s lease would have expired.
    let job = get_json(&server.addr, &format!("/api/v1/jobs/{id}"));
    assert_eq!(job["job"]["state"], "queued", "{job}");
    assert_eq!(job["job"]["attempts"], 0);
    let ev = events(&server.addr, id);
    assert!(
        ev.iter()
            .any(|e| e["reason"].as_str().unwrap().contains("shutting down")),
        "{ev:?}"
    );
}

/// With `--drain`, SIGTERM lets the running job finish and report before the worker exits.
#[cfg(unix)]
#[test]
fn sigterm_with_drain_finishes_the_running_job() {
    let dir = scratch("drain");
    let server = Server::start("127.0.0.1:0", &dir.join("q.db"), &["--slots", "0"]);
    let id = submit(
        &server.addr,
        json!({"wave": {"case": 8}, "solver": {"end_time": 0.8}}),
    );
    let mut worker = Worker::start(&server.url, &["--slots", "1", "--drain", "60"]);
    wait_for(MINUTE, "the job to run", || {
        (job_state(&server.addr, id) == "running").then_some(())
    });
    let status = std::process::Command::new("kill")
        .args(["-TERM", &worker.child.id().to_string()])
        .status()
        .unwrap();
    assert!(status.success());
    let exit = wait_for(MINUTE, "the worker to exit", || {
        worker.child.try_wait().unwrap()
    });
    assert!(exit.success(), "worker exit {exit:?}");
    assert_eq!(job_state(&server.addr, id), "succeeded");
    assert_eq!(
        get_json(&server.addr, &format!("/api/v1/jobs/{id}"))["job"]["attempts"],
        1
    );
}

/// With tokens configured the server enforces them: no token 401, a submit token submits, a worker
/// with a wrong token exits with a clear error, one with the work token runs the job.
#[test]
fn tokens_are_enforced_end_to_end() {
    use overtop_e2e::http_with_token;
    let dir = scratch("tokens");
    let server = Server::start_with_env(
        "127.0.0.1:0",
        &dir.join("q.db"),
        &["--slots", "0"],
        &[(
            "OVERTOP_TOKENS",
            "lab:submit:lab-secret,farm:work:farm-secret",
        )],
    );
    let spec = json!({"wave": {"case": 8}, "solver": {"end_time": 0.02}}).to_string();
    let (status, _) =
        http_with_token(&server.addr, "POST", "/api/v1/jobs", Some(&spec), None).unwrap();
    assert_eq!(status, 401);
    let (status, _) = http_with_token(
        &server.addr,
        "POST",
        "/api/v1/jobs",
        Some(&spec),
        Some("farm-secret"),
    )
    .unwrap();
    assert_eq!(status, 403, "a work token cannot submit");
    let (status, body) = http_with_token(
        &server.addr,
        "POST",
        "/api/v1/jobs",
        Some(&spec),
        Some("lab-secret"),
    )
    .unwrap();
    assert_eq!(status, 201, "{body}");
    let id = serde_json::from_str::<Value>(&body).unwrap()["job"]["id"]
        .as_i64()
        .unwrap();
    let mut intruder = Worker::start(&server.url, &["--slots", "1", "--token", "lab-secret"]);
    let exit = wait_for(MINUTE, "the refused worker to exit", || {
        intruder.child.try_wait().unwrap()
    });
    assert!(!exit.success(), "a worker with a submit token must not run");
    assert_eq!(job_state(&server.addr, id), "queued");
    let _worker = Worker::start(&server.url, &["--slots", "1", "--token", "farm-secret"]);
    wait_for(MINUTE, "the job", || {
        (job_state(&server.addr, id) == "succeeded").then_some(())
    });
}
