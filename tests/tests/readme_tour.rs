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
