//! The bodies the handlers write (and the documentation reads): each route's replies, typed, so
//! that `openapi.json` is generated from what the handlers send.

use std::collections::BTreeMap;

use schemars::JsonSchema;
use serde::Serialize;
use serde_json::Value;

use overtop_mps::flume::result::FlumeResult;
use overtop_runner::spec::RunSpec;
use overtop_runner::store::{Job, JobEvent, JobState, Sweep, WorkerView};
use overtop_runner::sweep::PointSummary;

/// `{"status": …}` of `/healthz` (`ok`) and `/readyz` (`ready`).
#[derive(Debug, Serialize, JsonSchema)]
pub struct Status {
    /// `ok` or `ready`.
    pub status: String,
}

/// Every error: `{"error": {"code", "message", "field"?}}`.
#[derive(Debug, Serialize, JsonSchema)]
pub struct ErrorBody {
    /// The error.
    pub error: ErrorDetail,
}

/// What went wrong.
#[derive(Debug, Serialize, JsonSchema)]
pub struct ErrorDetail {
    /// Machine-readable kind (`invalid_spec`, `not_found`, `conflict`, …).
    pub code: String,
    /// What is wrong, naming the field and its bound where there is one.
    pub message: String,
    /// The dotted path of the field at fault.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub field: Option<String>,
}

/// Whether a submission was answered from the cache.
#[derive(Debug, Clone, Copy, Serialize, JsonSchema)]
#[serde(rename_all = "snake_case")]
pub enum CacheOutcome {
    /// A job with the same spec hash had succeeded: it is returned with its result.
    Hit,
    /// Queued.
    Miss,
}

/// A flume result as stored (checked against [`FlumeResult`] before it is).
#[derive(Debug, Serialize, JsonSchema)]
#[serde(transparent)]
pub struct StoredResult(#[schemars(with = "FlumeResult")] pub Value);

/// The answer to `POST /jobs`.
#[derive(Debug, Serialize, JsonSchema)]
pub struct Submission {
    /// Hit or miss.
    pub cache: CacheOutcome,
    /// The job queued, or the one that succeeded with the same spec.
    pub job: Job,
    /// Its result, on a cache hit.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub result: Option<StoredResult>,
}

/// `POST /jobs`: a RunSpec with the submission's options beside its sections. (Only its schema
/// is used: the handler splits the options off and parses the rest as a [`RunSpec`].)
#[derive(Debug, serde::Deserialize, JsonSchema)]
pub struct JobSubmission {
    /// The experiment.
    #[serde(flatten)]
    pub spec: RunSpec,
    /// Answer from the cache when the same spec has succeeded (default true).
    #[serde(default = "super::super::yes")]
    pub cache: bool,
    /// Claimed before lower priorities, in [-1000, 1000] (default 0).
    #[serde(default)]
    #[schemars(range(min = super::super::bounds::PRIORITY.0, max = super::super::bounds::PRIORITY.1))]
    pub priority: i64,
    /// Attempts before the job fails, in [1, 100] (default `server.max_attempts`).
    #[serde(default)]
    #[schemars(range(min = super::super::bounds::ATTEMPTS.0, max = super::super::bounds::ATTEMPTS.1))]
    pub max_attempts: i64,
}

/// `GET /jobs` query. (Only its schema is used: the handler reads the parameters as text, to
/// name the one at fault.)
#[derive(Debug, serde::Deserialize, JsonSchema)]
pub struct JobsQuery {
    /// Only jobs in this state.
    #[serde(default)]
    #[schemars(with = "JobState")]
    pub state: Option<JobState>,
    /// Only the jobs of this sweep.
    #[serde(default)]
    #[schemars(range(max = i64::MAX))]
    pub sweep: u64,
    /// Jobs with an id above this (the previous page's `next_cursor`).
    #[serde(default)]
    #[schemars(range(max = i64::MAX))]
    pub after: u64,
    /// At most this many, in [1, 1000] (default 100).
    #[serde(default)]
    #[schemars(range(min = super::super::bounds::LIST_LIMIT.0, max = super::super::bounds::LIST_LIMIT.1))]
    pub limit: u32,
}

/// A page of jobs.
#[derive(Debug, Serialize, JsonSchema)]
pub struct JobList {
    /// Oldest first.
    pub jobs: Vec<Job>,
    /// `after` of the next page, when there is one.
    pub next_cursor: Option<i64>,
}

/// A job with its result once it succeeded.
#[derive(Debug, Serialize, JsonSchema)]
pub struct JobView {
    /// The job.
    pub job: Job,
    /// Its result (null until it succeeded).
    pub result: Option<StoredResult>,
}

/// A job alone (after a cancel).
#[derive(Debug, Serialize, JsonSchema)]
pub struct JobOnly {
    /// The job.
    pub job: Job,
}

/// A job's history.
#[derive(Debug, Serialize, JsonSchema)]
pub struct Events {
    /// Oldest first.
    pub events: Vec<JobEvent>,
}

/// A job's artifact names.
#[derive(Debug, Serialize, JsonSchema)]
pub struct ArtifactNames {
    /// `series.csv`, `snapshots/…`, `frames/…`.
    pub artifacts: Vec<String>,
}

/// `POST /sweeps`.
#[derive(Debug, serde::Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct SweepRequest {
    /// A name for people, 1–200 characters.
    #[schemars(length(min = 1, max = super::super::bounds::NAME_CHARS))]
    pub name: String,
    /// The RunSpec every job starts from.
    #[schemars(with = "RunSpec")]
    pub base: Value,
    /// Dotted RunSpec field → the values it takes; the jobs are the grid's product.
    pub grid: BTreeMap<String, Vec<Value>>,
    /// Answer grid points from the cache (default true).
    #[serde(default = "super::super::yes")]
    pub cache: bool,
    /// Priority of every job, in [-1000, 1000] (default 0).
    #[serde(default)]
    #[schemars(range(min = super::super::bounds::PRIORITY.0, max = super::super::bounds::PRIORITY.1))]
    pub priority: i64,
    /// Runs of each grid point (`solver.replicate` = 0 … replicates − 1), in [1, 100]. Default 1.
    #[serde(default = "super::super::one")]
    #[schemars(range(min = 1, max = overtop_runner::sweep::MAX_REPLICATES))]
    pub replicates: u32,
}

/// The answer to `POST /sweeps`.
#[derive(Debug, Serialize, JsonSchema)]
pub struct SweepCreated {
    /// The sweep.
    pub sweep: Sweep,
    /// Jobs it expanded to.
    pub jobs: usize,
    /// Of which answered from the cache.
    pub cache_hits: usize,
}

/// Every sweep.
#[derive(Debug, Serialize, JsonSchema)]
pub struct SweepList {
    /// Newest first.
    pub sweeps: Vec<Sweep>,
}

/// One sweep.
#[derive(Debug, Serialize, JsonSchema)]
pub struct SweepView {
    /// The sweep with its counts.
    pub sweep: Sweep,
}

/// One job of a sweep's results.
#[derive(Debug, Serialize, JsonSchema)]
pub struct SweepRow {
    /// The job.
    pub job_id: i64,
    /// Its state.
    pub state: JobState,
    /// Its grid values.
    pub parameters: Value,
    /// Its result (null until it succeeded).
    pub result: Option<StoredResult>,
}

/// A sweep's results: per job, and per grid point over its replicates.
#[derive(Debug, Serialize, JsonSchema)]
pub struct SweepResults {
    /// One row per job.
    pub results: Vec<SweepRow>,
    /// One per grid point.
    pub points: Vec<PointSummary>,
}

/// `GET /api/v1/queue`: the queue at a glance.
#[derive(Debug, Serialize, JsonSchema)]
pub struct QueueView {
    /// Jobs by state, every state named.
    pub counts: BTreeMap<String, i64>,
    /// Jobs in all.
    pub total: i64,
    /// The 100 workers seen last, newest first.
    pub workers: Vec<WorkerView>,
    /// A worker silent this long loses its leases (`server.lease_seconds`).
    pub lease_seconds: f64,
    /// The server's clock (Unix ms), to read `last_seen` against.
    pub now: i64,
}

/// `GET /api/v1/whoami`: the caller's token and what it may do.
#[derive(Debug, Serialize, JsonSchema)]
pub struct Identity {
    /// Whether the server checks tokens (off: anyone on loopback may do anything).
    pub auth: bool,
    /// The name of the caller's token (none without one).
    pub token: Option<String>,
    /// The roles the caller may act in: `submit`, `work`, `admin` (all of them with auth off
    /// or an admin token; none without a token).
    pub may: Vec<String>,
}

/// Jobs queued again by a retry.
#[derive(Debug, Serialize, JsonSchema)]
pub struct Requeued {
    /// How many.
    pub requeued: usize,
}

/// Jobs cancelled.
#[derive(Debug, Serialize, JsonSchema)]
pub struct Cancelled {
    /// How many.
    pub cancelled: usize,
}

/// A result taken.
#[derive(Debug, Serialize, JsonSchema)]
pub struct Completed {
    /// The job.
    pub job_id: i64,
    /// `succeeded`.
    pub state: JobState,
}

/// A failure taken.
#[derive(Debug, Serialize, JsonSchema)]
pub struct FailReply {
    /// `queued` again, or `failed`.
    pub state: JobState,
}
