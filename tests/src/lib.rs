//! Helpers of the end-to-end tests (in `tests/tests/`), which run the real `overtop` binary.

pub mod browser;

use std::path::PathBuf;
use std::process::Command;
use std::sync::OnceLock;

/// Path of the `overtop` binary of this build profile, built once (a no-op when it is up to date).
pub fn overtop_binary() -> PathBuf {
    static BINARY: OnceLock<PathBuf> = OnceLock::new();
    BINARY
        .get_or_init(|| {
            // target/<profile>/deps/<test> → target/<profile>/overtop
            let exe = std::env::current_exe().expect("test executable path");
            let profile_dir = exe
                .parent()
                .and_then(|d| d.parent())
                .expect("target/<profile>");
            let release = profile_dir.file_name().is_some_and(|n| n == "release");
            let mut build = Command::new(env!("CARGO"));
            build.args(["build", "--quiet", "-p", "overtop-api", "--bin", "overtop"]);
            if release {
                build.arg("--release");
            }
            let status = build.status().expect("cargo runs");
            assert!(status.success(), "building overtop failed");
            profile_dir.join(format!("overtop{}", std::env::consts::EXE_SUFFIX))
        })
        .clone()
}

/// A command for the `overtop` binary.
pub fn overtop() -> Command {
    Command::new(overtop_binary())
}

/// Runs `overtop` with `args`, which must succeed, and parses its standard output as JSON.
pub fn overtop_json(args: &[&str]) -> serde_json::Value {
    let out = overtop().args(args).output().expect("overtop runs");
    assert!(
        out.status.success(),
        "overtop {args:?} failed; stderr: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    serde_json::from_slice(&out.stdout).expect("stdout is JSON")
}

/// A running `overtop serve` process, killed when dropped.
#[derive(Debug)]
pub struct Server {
    /// The process.
    pub child: std::process::Child,
    /// `http://127.0.0.1:PORT`.
    pub url: String,
    /// `127.0.0.1:PORT`.
    pub addr: String,
}

impl Server {
    /// Starts `overtop serve` on `bind` (port 0 for a free one) with `database` and extra `args`,
    /// and waits for its "listening" line.
    pub fn start(bind: &str, database: &std::path::Path, args: &[&str]) -> Self {
        Self::start_with_env(bind, database, args, &[])
    }

    /// [`Server::start`] with extra environment variables (e.g. `OVERTOP_TOKENS`).
    pub fn start_with_env(
        bind: &str,
        database: &std::path::Path,
        args: &[&str],
        env: &[(&str, &str)],
    ) -> Self {
        use std::io::BufRead;
        let mut child = overtop()
            .args(["serve", "--bind", bind, "--database"])
            .arg(database)
            .args(args)
            .envs(env.iter().copied())
            .env("OVERTOP_LOG", "warn")
            .stdout(std::process::Stdio::piped())
            .spawn()
            .expect("overtop serve starts");
        let stdout = child.stdout.take().expect("stdout");
        let mut line = String::new();
        std::io::BufReader::new(stdout)
            .read_line(&mut line)
            .expect("a listening line");
        let url = line
            .trim()
            .rsplit(' ')
            .next()
            .filter(|u| u.starts_with("http://"))
            .unwrap_or_else(|| panic!("unexpected first line `{line}`"))
            .to_string();
        let addr = url.trim_start_matches("http://").to_string();
        Self { child, url, addr }
    }

    /// Kills the process at once (SIGKILL).
    pub fn kill(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

impl Drop for Server {
    fn drop(&mut self) {
        self.kill();
    }
}

/// A running `overtop worker` process, killed when dropped.
#[derive(Debug)]
pub struct Worker {
    /// The process.
    pub child: std::process::Child,
}

impl Worker {
    /// Starts `overtop worker --server URL` with extra `args`.
    pub fn start(url: &str, args: &[&str]) -> Self {
        let child = overtop()
            .args(["worker", "--server", url, "--wait", "1"])
            .args(args)
            .env("OVERTOP_LOG", "warn")
            .spawn()
            .expect("overtop worker starts");
        Self { child }
    }

    /// SIGKILL.
    pub fn kill(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

impl Drop for Worker {
    fn drop(&mut self) {
        self.kill();
    }
}

/// One blocking HTTP/1.1 request (`Connection: close`): returns (status, body).
pub fn http(
    addr: &str,
    method: &str,
    path: &str,
    body: Option<&str>,
) -> std::io::Result<(u16, String)> {
    http_with_token(addr, method, path, body, None)
}

/// [`http`] with an optional bearer token.
pub fn http_with_token(
    addr: &str,
    method: &str,
    path: &str,
    body: Option<&str>,
    token: Option<&str>,
) -> std::io::Result<(u16, String)> {
    use std::io::{Read, Write};
    let mut stream = std::net::TcpStream::connect(addr)?;
    stream.set_read_timeout(Some(std::time::Duration::from_secs(30)))?;
    let body = body.unwrap_or("");
    let auth = token.map_or(String::new(), |t| format!("Authorization: Bearer {t}\r\n"));
    write!(
        stream,
        "{method} {path} HTTP/1.1\r\nHost: {addr}\r\nConnection: close\r\n{auth}Content-Type: application/json\r\nContent-Length: {}\r\n\r\n{body}",
        body.len()
    )?;
    let mut raw = Vec::new();
    stream.read_to_end(&mut raw)?;
    let text = String::from_utf8_lossy(&raw).into_owned();
    let status = text
        .split(' ')
        .nth(1)
        .and_then(|s| s.parse().ok())
        .unwrap_or(0);
    let (head, rest) = text.split_once("\r\n\r\n").unwrap_or((&text, ""));
    let chunked = head
        .to_ascii_lowercase()
        .contains("transfer-encoding: chunked");
    let body = if chunked {
        dechunk(rest)
    } else {
        rest.to_string()
    };
    Ok((status, body))
}

fn dechunk(mut s: &str) -> String {
    let mut out = String::new();
    while let Some((size, rest)) = s.split_once("\r\n") {
        let n = usize::from_str_radix(size.trim(), 16).unwrap_or(0);
        if n == 0 || rest.len() < n {
            break;
        }
        out.push_str(&rest[..n]);
        s = rest[n..].trim_start_matches("\r\n");
    }
    out
}

/// GET returning JSON (panics on failure).
pub fn get_json(addr: &str, path: &str) -> serde_json::Value {
    let (status, body) = http(addr, "GET", path, None).expect("server answers");
    assert_eq!(status, 200, "GET {path}: {body}");
    serde_json::from_str(&body).expect("JSON")
}

/// POST JSON returning (status, JSON).
pub fn post_json(addr: &str, path: &str, body: &serde_json::Value) -> (u16, serde_json::Value) {
    let (status, text) = http(addr, "POST", path, Some(&body.to_string())).expect("server answers");
    (
        status,
        serde_json::from_str(&text).unwrap_or(serde_json::Value::Null),
    )
}

/// Submits the sweep `body` (which must be accepted), waits up to a minute until all `jobs` of
/// it have succeeded, and returns its id and its `GET /sweeps/{id}/results`.
pub fn finished_sweep(
    addr: &str,
    body: &serde_json::Value,
    jobs: usize,
) -> (i64, serde_json::Value) {
    let (status, v) = post_json(addr, "/api/v1/sweeps", body);
    assert_eq!(
        (status, v["jobs"].as_u64()),
        (201, Some(jobs as u64)),
        "{v}"
    );
    let sweep = v["sweep"]["id"].as_i64().expect("a sweep id");
    wait_for(std::time::Duration::from_secs(60), "the sweep", || {
        let s = get_json(addr, &format!("/api/v1/sweeps/{sweep}"));
        (s["sweep"]["counts"]["succeeded"] == jobs).then_some(())
    });
    (
        sweep,
        get_json(addr, &format!("/api/v1/sweeps/{sweep}/results")),
    )
}

/// Polls `check` every 50 ms until it returns Some, or panics after `limit`.
pub fn wait_for<T>(
    limit: std::time::Duration,
    what: &str,
    mut check: impl FnMut() -> Option<T>,
) -> T {
    let started = std::time::Instant::now();
    loop {
        if let Some(v) = check() {
            return v;
        }
        assert!(started.elapsed() < limit, "timed out waiting for {what}");
        std::thread::sleep(std::time::Duration::from_millis(50));
    }
}

/// A fresh temporary folder for one test.
pub fn scratch(name: &str) -> std::path::PathBuf {
    let dir = std::env::temp_dir().join(format!("overtop-e2e-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).expect("scratch folder");
    dir
}
