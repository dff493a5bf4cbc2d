//! Helpers shared by the store's integration tests.

use overtop_runner::spec::CheckedSpec;
use overtop_runner::store::{NewJob, Submitted};
use serde_json::json;

/// A job of case 8 that runs `end_time` s (distinct end times: distinct spec hashes).
pub fn job(end_time: f64) -> NewJob {
    let spec =
        CheckedSpec::from_value(json!({"wave": {"case": 8}, "solver": {"end_time": end_time}}))
            .unwrap();
    NewJob {
        spec,
        parameters: json!({}),
        priority: 0,
        max_attempts: 2,
    }
}

/// The id of a submission, queued or answered from the cache.
pub fn id_of(s: Submitted) -> i64 {
    match s {
        Submitted::Queued(j) | Submitted::CacheHit(j) => j.id,
    }
}
