//! Requests that never reach a handler still get the API's JSON errors (issue 18, item 6): a URI
//! over the API's 8 KiB (the middleware) or over hyper's 64 KiB (a 100 kB id), a head over the
//! read buffer, and bytes that are not HTTP — all against the real server over TCP.

use std::io::{Read, Write};

use overtop_e2e::{Server, scratch};

/// Sends `raw` on a fresh connection and reads the answer to its end: (status, head, body).
fn exchange(addr: &str, raw: &[u8]) -> (u16, String, String) {
    let mut stream = std::net::TcpStream::connect(addr).unwrap();
    stream
        .set_read_timeout(Some(std::time::Duration::from_secs(30)))
        .unwrap();
    // The server may answer and close before it has read everything.
    let _ = stream.write_all(raw);
    let mut answer = Vec::new();
    let _ = stream.read_to_end(&mut answer);
    let text = String::from_utf8_lossy(&answer).into_owned();
    let (head, body) = text.split_once("\r\n\r\n").unwrap_or((&text, ""));
    let status = head
        .split(' ')
        .nth(1)
        .and_then(|s| s.parse().ok())
        .unwrap_or(0);
    (status, head.to_string(), body.to_string())
}

#[test]
fn refusals_before_the_router_are_json_too() {
    let dir = scratch("http-wire");
    let server = Server::start("127.0.0.1:0", &dir.join("q.db"), &["--slots", "0"]);
    let get = |path: &str| format!("GET {path} HTTP/1.1\r\nHost: x\r\nConnection: close\r\n\r\n");
    let big_header = format!(
        "GET /healthz HTTP/1.1\r\nHost: x\r\nX-Big: {}\r\n\r\n",
        "a".repeat(600_000)
    );
    let cases: Vec<(String, Vec<u8>, u16, &str)> = vec![
        (
            "a 20 kB id".into(),
            get(&format!("/api/v1/jobs/{}", "1".repeat(20_000))).into_bytes(),
            414,
            "uri_too_long",
        ),
        (
            "a 100 kB id".into(),
            get(&format!("/api/v1/jobs/{}", "1".repeat(100_000))).into_bytes(),
            414,
            "uri_too_long",
        ),
        (
            "a 600 kB header".into(),
            big_header.into_bytes(),
            431,
            "headers_too_large",
        ),
        (
            "a header without a colon".into(),
            b"GET /healthz HTTP/1.1\r\nHost: x\r\nNo colon here\r\n\r\n".to_vec(),
            400,
            "bad_request",
        ),
        (
            "not HTTP".into(),
            b"GARBAGE\r\n\r\n".to_vec(),
            400,
            "bad_request",
        ),
    ];
    for (what, raw, status, code) in cases {
        let (got, head, body) = exchange(&server.addr, &raw);
        assert_eq!(got, status, "{what}: {head}");
        assert!(
            head.to_ascii_lowercase()
                .contains("content-type: application/json"),
            "{what}: {head}"
        );
        let v: serde_json::Value =
            serde_json::from_str(&body).unwrap_or_else(|e| panic!("{what}: {e}: {body}"));
        assert_eq!(v["error"]["code"], code, "{what}: {body}");
        assert!(v["error"]["message"].is_string());
    }
    // A long id that is still read is refused without being echoed whole.
    let (status, _, body) = exchange(
        &server.addr,
        get(&format!("/api/v1/jobs/{}", "7".repeat(5_000))).as_bytes(),
    );
    assert_eq!(status, 404);
    assert!(body.len() < 300, "{body}");
    // And the server still serves.
    let (status, _, body) = exchange(&server.addr, get("/healthz").as_bytes());
    assert_eq!((status, body.as_str()), (200, r#"{"status":"ok"}"#));
}
