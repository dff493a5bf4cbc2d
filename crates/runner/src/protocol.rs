//! The worker protocol (DESIGN §5, worker side), shared by the API server and the worker:
//! `POST /api/v1/leases` (claim, long-poll), `POST /api/v1/leases/{token}/heartbeat`,
//! `PUT /api/v1/leases/{token}/result`, `POST /api/v1/leases/{token}/fail`. A lease is the pair of
//! its token and the claimant's worker id: every call about it carries both (`worker_id`), and a
//! token with another worker's id is answered as one that does not exist.

use std::collections::BTreeMap;

use serde::{Deserialize, Serialize};

use crate::execute::Progress;
use crate::store::{FailureKind, WorkerInfo};

/// Longest long-poll a claim may ask for (s).
pub const MAX_WAIT_SECONDS: f64 = 60.0;

/// Body of a claim.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct ClaimRequest {
    /// Who claims.
    pub worker: WorkerInfo,
    /// How long the server may hold the request when nothing is queued (s, at most 60).
    #[serde(default)]
    #[schemars(range(min = 0.0, max = MAX_WAIT_SECONDS))]
    pub wait_seconds: f64,
}

/// Body of a heartbeat.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct HeartbeatRequest {
    /// The worker that claimed the lease.
    pub worker_id: String,
    /// Progress of the run.
    pub progress: Progress,
}

/// Body of a completion: the result and small artifacts (base64).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct CompleteRequest {
    /// The worker that claimed the lease.
    pub worker_id: String,
    /// The run's result (FlumeResult as JSON).
    #[schemars(with = "overtop_mps::flume::result::FlumeResult")]
    pub result: serde_json::Value,
    /// File name → base64 content.
    #[serde(default)]
    pub artifacts: BTreeMap<String, String>,
}

/// Body of a failure report.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct FailRequest {
    /// The worker that claimed the lease.
    pub worker_id: String,
    /// final, retryable or shutdown.
    pub kind: FailureKind,
    /// What went wrong.
    pub message: String,
}

const ALPHABET: &[u8; 64] = b"ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789+/";

/// Standard base64 with padding.
pub fn base64_encode(data: &[u8]) -> String {
    let mut out = String::with_capacity(data.len().div_ceil(3) * 4);
    for chunk in data.chunks(3) {
        let b = [
            chunk[0],
            chunk.get(1).copied().unwrap_or(0),
            chunk.get(2).copied().unwrap_or(0),
        ];
        let n = (b[0] as u32) << 16 | (b[1] as u32) << 8 | b[2] as u32;
        for k in 0..4 {
            if k <= chunk.len() {
                out.push(ALPHABET[(n >> (18 - 6 * k) & 63) as usize] as char);
            } else {
                out.push('=');
            }
        }
    }
    out
}

/// Decodes standard base64 (padding optional); `None` on any other character.
pub fn base64_decode(text: &str) -> Option<Vec<u8>> {
    let mut out = Vec::with_capacity(text.len() / 4 * 3);
    let (mut acc, mut bits) = (0u32, 0u32);
    for c in text.bytes().filter(|&c| c != b'=') {
        let v = ALPHABET.iter().position(|&a| a == c)? as u32;
        acc = acc << 6 | v;
        bits += 6;
        if bits >= 8 {
            bits -= 8;
            out.push((acc >> bits) as u8);
            acc &= (1 << bits) - 1;
        }
    }
    Some(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn base64_round_trips_and_matches_rfc4648() {
        for (plain, encoded) in [
            ("", ""),
            ("f", "Zg=="),
            ("fo", "Zm8="),
            ("foo", "Zm9v"),
            ("foob", "Zm9vYg=="),
            ("fooba", "Zm9vYmE="),
            ("foobar", "Zm9vYmFy"),
        ] {
            assert_eq!(base64_encode(plain.as_bytes()), encoded);
            assert_eq!(base64_decode(encoded).unwrap(), plain.as_bytes());
        }
        let bytes: Vec<u8> = (0..=255).collect();
        assert_eq!(base64_decode(&base64_encode(&bytes)).unwrap(), bytes);
        assert!(base64_decode("ab$d").is_none());
    }
}
