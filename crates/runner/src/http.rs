//! A small HTTP/1.1 client for workers (hyper, one connection per request, JSON bodies). Workers
//! talk to the API only through it.

use std::time::Duration;

use bytes::Bytes;
use http_body_util::{BodyExt, Full};
use hyper::Request;
use hyper_util::rt::TokioIo;

/// Why a request got no HTTP answer (the server may be down: worth a retry).
#[derive(Debug, thiserror::Error)]
pub enum HttpError {
    /// This machine failed before anything was sent (its random number generator, say).
    #[error("{0}")]
    Local(String),
    /// Bad URL.
    #[error("invalid server URL `{0}`: expected http://host:port")]
    Url(String),
    /// The server refused the credentials (401/403): retrying cannot help.
    #[error("the server refused this worker ({status}): {message}")]
    Refused {
        /// HTTP status.
        status: u16,
        /// The server's message.
        message: String,
    },
    /// Connecting, sending or receiving failed.
    #[error("cannot reach {url}: {message}")]
    Unreachable {
        /// Server URL.
        url: String,
        /// What failed.
        message: String,
    },
}

/// An HTTP answer.
#[derive(Debug, Clone)]
pub struct Response {
    /// Status code.
    pub status: u16,
    /// Body.
    pub body: Bytes,
}

impl Response {
    /// The body as JSON.
    pub fn json<T: serde::de::DeserializeOwned>(&self) -> Result<T, serde_json::Error> {
        serde_json::from_slice(&self.body)
    }

    /// The error message of an `{"error": {"message"}}` body, or the body as text.
    pub fn error_message(&self) -> String {
        serde_json::from_slice::<serde_json::Value>(&self.body)
            .ok()
            .and_then(|v| {
                v.pointer("/error/message")
                    .and_then(|m| m.as_str())
                    .map(str::to_string)
            })
            .unwrap_or_else(|| String::from_utf8_lossy(&self.body).into_owned())
    }
}

/// The API server a worker talks to.
#[derive(Debug, Clone)]
pub struct Client {
    base: String,
    authority: String,
    token: Option<String>,
    timeout: Duration,
}

impl Client {
    /// A client for `base` (`http://host:port`), with an optional bearer token.
    pub fn new(base: &str, token: Option<String>) -> Result<Self, HttpError> {
        let trimmed = base.trim_end_matches('/');
        let authority = trimmed
            .strip_prefix("http://")
            .filter(|a| !a.is_empty() && !a.contains('/'))
            .ok_or_else(|| HttpError::Url(base.to_string()))?
            .to_string();
        Ok(Self {
            base: trimmed.to_string(),
            authority,
            token,
            timeout: Duration::from_secs(60),
        })
    }

    /// The base URL.
    pub fn base(&self) -> &str {
        &self.base
    }

    /// Sends `method path` with an optional JSON body; `timeout` bounds the whole exchange.
    pub async fn request(
        &self,
        method: &str,
        path: &str,
        body: Option<&serde_json::Value>,
        timeout: Option<Duration>,
    ) -> Result<Response, HttpError> {
        let limit = timeout.unwrap_or(self.timeout);
        match tokio::time::timeout(limit, self.exchange(method, path, body)).await {
            Ok(r) => r,
            Err(_) => Err(HttpError::Unreachable {
                url: self.base.clone(),
                message: format!("no answer within {} s", limit.as_secs_f64()),
            }),
        }
    }

    async fn exchange(
        &self,
        method: &str,
        path: &str,
        body: Option<&serde_json::Value>,
    ) -> Result<Response, HttpError> {
        let unreachable = |e: &dyn std::fmt::Display| HttpError::Unreachable {
            url: self.base.clone(),
            message: e.to_string(),
        };
        let stream = tokio::net::TcpStream::connect(&self.authority)
            .await
            .map_err(|e| unreachable(&e))?;
        let (mut sender, connection) = hyper::client::conn::http1::handshake(TokioIo::new(stream))
            .await
            .map_err(|e| unreachable(&e))?;
        tokio::spawn(async move {
            let _ = connection.await;
        });
        let mut builder = Request::builder()
            .method(method)
            .uri(path)
            .header("host", &self.authority);
        if let Some(token) = &self.token {
            builder = builder.header("authorization", format!("Bearer {token}"));
        }
        let bytes = match body {
            Some(v) => {
                builder = builder.header("content-type", "application/json");
                Bytes::from(serde_json::to_vec(v).map_err(|e| unreachable(&e))?)
            }
            None => Bytes::new(),
        };
        let request = builder
            .body(Full::new(bytes))
            .map_err(|e| unreachable(&e))?;
        let response = sender
            .send_request(request)
            .await
            .map_err(|e| unreachable(&e))?;
        let status = response.status().as_u16();
        let body = response
            .into_body()
            .collect()
            .await
            .map_err(|e| unreachable(&e))?
            .to_bytes();
        Ok(Response { status, body })
    }
}
