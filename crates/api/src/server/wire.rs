//! The connections under axum: every error in JSON, also those hyper answers by itself.
//!
//! hyper refuses some requests before any handler sees them — a request line or header it cannot
//! parse (400), a URI over its fixed 64 KiB (414), a head over its read buffer (431) — and answers
//! those with an empty body. [`JsonErrorsListener`] wraps each accepted connection so that such a
//! response goes out as the API's usual `{"error": {"code", "message"}}` instead (issue 18, item
//! 6). It recognises hyper's own responses by what only they have together: one of those three
//! statuses, `content-length: 0`, and no `x-request-id` (every response that passed the router has
//! one). Shorter URIs that are still too long are refused by the router's middleware
//! ([`MAX_URI_BYTES`]).

use std::io;
use std::pin::Pin;
use std::task::{Context, Poll, ready};

use tokio::io::{AsyncRead, AsyncWrite, ReadBuf};
use tokio::net::{TcpListener, TcpStream};

/// Longest URI (path and query) the API reads; longer ones get a JSON 414 from the middleware.
pub const MAX_URI_BYTES: usize = 8 * 1024;

/// A TCP listener whose connections answer hyper's own errors in JSON.
#[derive(Debug)]
pub struct JsonErrorsListener(pub TcpListener);

impl axum::serve::Listener for JsonErrorsListener {
    type Io = JsonErrors<TcpStream>;
    type Addr = std::net::SocketAddr;

    async fn accept(&mut self) -> (Self::Io, Self::Addr) {
        let (stream, addr) = axum::serve::Listener::accept(&mut self.0).await;
        (JsonErrors::new(stream), addr)
    }

    fn local_addr(&self) -> io::Result<Self::Addr> {
        self.0.local_addr()
    }
}

/// A connection that replaces hyper's bodiless error responses by JSON ones.
#[derive(Debug)]
pub struct JsonErrors<T> {
    inner: T,
    /// A replacement response still to be written, and how much of it is.
    pending: Vec<u8>,
    written: usize,
}

impl<T> JsonErrors<T> {
    /// Wraps `inner`.
    pub fn new(inner: T) -> Self {
        Self {
            inner,
            pending: Vec::new(),
            written: 0,
        }
    }
}

/// The JSON response for a response head that hyper wrote by itself, or None for any other.
fn replacement(head: &[u8]) -> Option<Vec<u8>> {
    // hyper's own error heads are a status line and three short headers. Every other write (the
    // bodies of large answers among them) is passed on after this look at its first bytes.
    const MAX_HEAD: usize = 256;
    let status_line = head.get(..13)?;
    if head.len() > MAX_HEAD
        || !matches!(
            status_line,
            b"HTTP/1.1 400 " | b"HTTP/1.1 414 " | b"HTTP/1.1 431 "
        )
    {
        return None;
    }
    let text = std::str::from_utf8(head).ok()?;
    // The whole write is one response head and nothing else.
    let end = text.find("\r\n\r\n")?;
    if end + 4 != text.len() {
        return None;
    }
    let (status, code, message) = match text.get(..13)? {
        "HTTP/1.1 400 " => (
            "400 Bad Request",
            "bad_request",
            "the request is not valid HTTP/1.1 (its request line or a header cannot be parsed)",
        ),
        "HTTP/1.1 414 " => (
            "414 URI Too Long",
            "uri_too_long",
            "the request's URI is longer than the server reads",
        ),
        "HTTP/1.1 431 " => (
            "431 Request Header Fields Too Large",
            "headers_too_large",
            "the request's head is larger than the server reads",
        ),
        _ => return None,
    };
    let lower = text.to_ascii_lowercase();
    if !lower.contains("\r\ncontent-length: 0\r\n") || lower.contains("\r\nx-request-id:") {
        return None;
    }
    let body = serde_json::json!({"error": {"code": code, "message": message}}).to_string();
    let date = text
        .lines()
        .find(|l| l.to_ascii_lowercase().starts_with("date:"))
        .map_or(String::new(), |l| format!("{l}\r\n"));
    Some(
        format!(
            "HTTP/1.1 {status}\r\ncontent-type: application/json\r\ncontent-length: {}\r\n\
             connection: close\r\n{date}\r\n{body}",
            body.len()
        )
        .into_bytes(),
    )
}

impl<T: AsyncWrite + Unpin> JsonErrors<T> {
    /// Writes what is left of a replacement.
    fn poll_pending(&mut self, cx: &mut Context<'_>) -> Poll<io::Result<()>> {
        while self.written < self.pending.len() {
            let n =
                ready!(Pin::new(&mut self.inner).poll_write(cx, &self.pending[self.written..]))?;
            if n == 0 {
                return Poll::Ready(Err(io::ErrorKind::WriteZero.into()));
            }
            self.written += n;
        }
        self.pending.clear();
        self.written = 0;
        Poll::Ready(Ok(()))
    }
}

impl<T: AsyncRead + Unpin> AsyncRead for JsonErrors<T> {
    fn poll_read(
        mut self: Pin<&mut Self>,
        cx: &mut Context<'_>,
        buf: &mut ReadBuf<'_>,
    ) -> Poll<io::Result<()>> {
        Pin::new(&mut self.inner).poll_read(cx, buf)
    }
}

// Not vectored (the default `is_write_vectored` is false): hyper then flattens each response
// head into one buffer, which is what `replacement` looks at.
impl<T: AsyncWrite + Unpin> AsyncWrite for JsonErrors<T> {
    fn poll_write(
        mut self: Pin<&mut Self>,
        cx: &mut Context<'_>,
        buf: &[u8],
    ) -> Poll<io::Result<usize>> {
        ready!(self.poll_pending(cx))?;
        if let Some(json) = replacement(buf) {
            self.pending = json;
            // hyper's bytes count as written; ours go out now or on the next write or flush.
            if let Poll::Ready(Err(e)) = self.poll_pending(cx) {
                return Poll::Ready(Err(e));
            }
            return Poll::Ready(Ok(buf.len()));
        }
        Pin::new(&mut self.inner).poll_write(cx, buf)
    }

    fn poll_flush(mut self: Pin<&mut Self>, cx: &mut Context<'_>) -> Poll<io::Result<()>> {
        ready!(self.poll_pending(cx))?;
        Pin::new(&mut self.inner).poll_flush(cx)
    }

    fn poll_shutdown(mut self: Pin<&mut Self>, cx: &mut Context<'_>) -> Poll<io::Result<()>> {
        ready!(self.poll_pending(cx))?;
        Pin::new(&mut self.inner).poll_shutdown(cx)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn only_hypers_own_error_heads_are_replaced() {
        let hyper_414 =
            b"HTTP/1.1 414 URI Too Long\r\nconnection: close\r\ncontent-length: 0\r\ndate: Thu, 17 Dec 2026 21:31:02 GMT\r\n\r\n";
        let json = String::from_utf8(replacement(hyper_414).unwrap()).unwrap();
        assert!(json.starts_with("HTTP/1.1 414 URI Too Long\r\n"), "{json}");
        assert!(json.contains("date: Thu, 17 Dec 2026 21:31:02 GMT\r\n"));
        let (head, body) = json.split_once("\r\n\r\n").unwrap();
        assert!(head.contains(&format!("content-length: {}", body.len())));
        let v: serde_json::Value = serde_json::from_str(body).unwrap();
        assert_eq!(v["error"]["code"], "uri_too_long");
        // The router's responses carry x-request-id; bodies and other statuses pass untouched.
        for other in [
            &b"HTTP/1.1 414 URI Too Long\r\nx-request-id: 4\r\ncontent-length: 0\r\n\r\n"[..],
            b"HTTP/1.1 404 Not Found\r\ncontent-length: 0\r\n\r\n",
            b"HTTP/1.1 400 Bad Request\r\ncontent-length: 2\r\n\r\n{}",
            b"HTTP/1.1 431 Request Header Fields Too Large\r\ncontent-length: 0\r\n\r\nextra",
            b"HTTP/1.1 200 OK\r\ncontent-length: 0\r\n\r\n",
        ] {
            assert!(
                replacement(other).is_none(),
                "{}",
                String::from_utf8_lossy(other)
            );
        }
    }
}
