//! The README's five-minute tour (issue 21), run as it stands with bash against the real binary,
//! so that the README cannot drift from what the service does. The block after `<!-- tour -->`
//! runs in a scratch folder with `overtop` on the PATH and port 8080 replaced by a free one.

#[cfg(unix)]
use std::os::unix::process::CommandExt;
use std::path::Path;
use std::time::{Duration, Instant};

use overtop_e2e::{overtop_binary, scratch};

fn tour() -> String {
    let readme =
        std::fs::read_to_string(Path::new(env!("CARGO_MANIFEST_DIR")).join("../README.md"))
            .unwrap();
    let after = readme
        .split_once("<!-- tour -->")
        .expect("a `<!-- tour -->` marker in the README")
        .1;
    let block = after
        .trim_start()
        .strip_prefix("```sh\n")
        .expect("a ```sh block after the marker");
    block[..block.find("\n```").expect("the block's end")].to_string()
}

fn free_port() -> u16 {
    std::net::TcpListener::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port()
}

#[cfg(unix)]
#[test]
fn the_readme_tour_runs_as_written() {
    let script = tour();
    assert!(script.contains("overtop serve") && script.contains("curl"));
    let script = script.replace("8080", &free_port().to_string());
    let dir = scratch("readme-tour");
    std::fs::write(dir.join("tour.sh"), &script).unwrap();
    let bin = overtop_binary();
    let path = format!(
        "{}:{}",
        bin.parent().unwrap().display(),
        std::env::var("PATH").unwrap_or_default()
    );
    // Output to files (the server the tour starts in the background inherits them: pipes would
    // stay open as long as it lives), in a process group of its own, killed at the end whatever
    // happened.
    let (out_path, err_path) = (dir.join("stdout.txt"), dir.join("stderr.txt"));
    let mut child = std::process::Command::new("bash")
        .args(["-eu", "tour.sh"])
        .current_dir(&dir)
        .env("PATH", path)
        .env("OVERTOP_LOG", "warn")
        .stdout(std::fs::File::create(&out_path).unwrap())
        .stderr(std::fs::File::create(&err_path).unwrap())
        .process_group(0)
        .spawn()
        .expect("bash runs");
    let group = child.id();
    let started = Instant::now();
    let status = loop {
        if let Some(status) = child.try_wait().unwrap() {
            break Some(status);
        }
        if started.elapsed() > Duration::from_secs(300) {
            break None;
        }
        std::thread::sleep(Duration::from_millis(100));
    };
    // The server stops on the tour's own `kill`; anything left of the group goes now.
    std::thread::sleep(Duration::from_millis(200));
    let _ = std::process::Command::new("kill")
        .args(["-KILL", "--", &format!("-{group}")])
        .stderr(std::process::Stdio::null())
        .status();
    let stdout = std::fs::read_to_string(&out_path).unwrap();
    let stderr = std::fs::read_to_string(&err_path).unwrap();
    let status = status
        .unwrap_or_else(|| panic!("the tour did not finish in 5 minutes:\n{stdout}\n{stderr}"));
    assert!(
        status.success(),
        "the tour failed ({status:?}):\n{stdout}\n{stderr}"
    );
    // What each step says it prints.
    assert!(stdout.contains(r#""state":"queued""#), "{stdout}");
    assert!(stdout.contains(r#""overtopping""#), "the result: {stdout}");
    assert!(
        stdout.contains("\ntime_s,paddle_m,"),
        "series.csv's header: {stdout}"
    );
    assert!(stdout.contains(r#""cache_hits":1"#), "{stdout}");
    assert!(
        stdout.contains("job_id,breakwater.toe_depth,B,d,Q,Q_over_HL"),
        "the sweep's CSV: {stdout}"
    );
    let rows = stdout.lines().filter(|l| l.ends_with(",succeeded")).count();
    assert_eq!(rows, 2, "one CSV row per grid value: {stdout}");
}

/// Every request body in the README (`curl … /api/v1/PATH … -d '{…}'`) is valid JSON that the
/// real server accepts at that route (a server without slots: nothing runs).
#[test]
fn every_request_body_in_the_readme_is_accepted() {
    let readme =
        std::fs::read_to_string(Path::new(env!("CARGO_MANIFEST_DIR")).join("../README.md"))
            .unwrap();
    // Join continued lines, then take each curl command with a -d body.
    let joined = readme.replace("\\\n", " ");
    let mut bodies = Vec::new();
    let mut rest = joined.as_str();
    while let Some(at) = rest.find("curl -s localhost:8080/api/v1/") {
        let command = &rest[at..];
        let route = command["curl -s localhost:8080".len()..]
            .split_whitespace()
            .next()
            .unwrap()
            .to_string();
        let end = command.find("\n```").unwrap_or(command.len());
        let command = &command[..end];
        let next = command[1..]
            .find("curl -s ")
            .map_or(command.len(), |k| k + 1);
        let this = &command[..next];
        if let Some(d) = this.find("-d '") {
            let body = &this[d + 4..];
            let body = &body[..body.find('\'').expect("a closing quote")];
            bodies.push((route, body.to_string()));
        }
        rest = &rest[at + next..];
    }
    assert!(bodies.len() >= 3, "found {bodies:?}");
    let dir = scratch("readme-bodies");
    let server = overtop_e2e::Server::start("127.0.0.1:0", &dir.join("q.db"), &["--slots", "0"]);
    for (route, body) in &bodies {
        let value: serde_json::Value = serde_json::from_str(body)
            .unwrap_or_else(|e| panic!("README body for {route} is not JSON ({e}): {body}"));
        let (status, answer) = overtop_e2e::post_json(&server.addr, route, &value);
        assert!(
            status == 201 || status == 200,
            "README body for {route} refused ({status}): {answer}"
        );
    }
}
