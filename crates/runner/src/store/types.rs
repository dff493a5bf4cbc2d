//! The store's types: job states, jobs, events, leases, workers, sweeps, and its errors.

use super::*;

/// Longest worker id (characters), which the API checks and its schema states.
pub const WORKER_ID_CHARS: usize = 200;
/// Longest host name of a worker (characters).
pub const WORKER_HOST_CHARS: usize = 255;
/// Most slots one worker may announce.
pub const MAX_WORKER_SLOTS: i64 = 1024;

/// The state of a job.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(rename_all = "snake_case")]
pub enum JobState {
    /// Waiting for a worker.
    Queued,
    /// Leased to a worker.
    Running,
    /// Finished with a result.
    Succeeded,
    /// Finished without one (final error or attempts exhausted).
    Failed,
    /// Cancelled by a user.
    Cancelled,
}

impl JobState {
    /// Every state, in lifecycle order.
    pub const ALL: [JobState; 5] = [
        Self::Queued,
        Self::Running,
        Self::Succeeded,
        Self::Failed,
        Self::Cancelled,
    ];

    /// Name in the database and the API.
    pub fn as_str(self) -> &'static str {
        match self {
            Self::Queued => "queued",
            Self::Running => "running",
            Self::Succeeded => "succeeded",
            Self::Failed => "failed",
            Self::Cancelled => "cancelled",
        }
    }

    /// True for succeeded, failed and cancelled.
    pub fn is_finished(self) -> bool {
        matches!(self, Self::Succeeded | Self::Failed | Self::Cancelled)
    }
}

// The state as the database holds it: its name (the `state` column, the events' states).
impl sqlx::Type<sqlx::Sqlite> for JobState {
    fn type_info() -> sqlx::sqlite::SqliteTypeInfo {
        <&str as sqlx::Type<sqlx::Sqlite>>::type_info()
    }

    fn compatible(ty: &sqlx::sqlite::SqliteTypeInfo) -> bool {
        <&str as sqlx::Type<sqlx::Sqlite>>::compatible(ty)
    }
}

impl<'q> sqlx::Encode<'q, sqlx::Sqlite> for JobState {
    fn encode_by_ref(
        &self,
        buf: &mut Vec<sqlx::sqlite::SqliteArgumentValue<'q>>,
    ) -> Result<sqlx::encode::IsNull, sqlx::error::BoxDynError> {
        <&str as sqlx::Encode<'q, sqlx::Sqlite>>::encode_by_ref(&self.as_str(), buf)
    }
}

impl<'r> sqlx::Decode<'r, sqlx::Sqlite> for JobState {
    fn decode(value: sqlx::sqlite::SqliteValueRef<'r>) -> Result<Self, sqlx::error::BoxDynError> {
        let name = <&str as sqlx::Decode<'r, sqlx::Sqlite>>::decode(value)?;
        Ok(name.parse::<JobState>()?)
    }
}

impl FromStr for JobState {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        Self::ALL
            .into_iter()
            .find(|st| st.as_str() == s)
            .ok_or_else(|| {
                format!(
                    "unknown state `{s}`: expected queued, running, succeeded, failed or cancelled"
                )
            })
    }
}

/// Errors of the store.
#[derive(Debug, thiserror::Error)]
pub enum StoreError {
    /// The database failed.
    #[error("database: {0}")]
    Db(#[from] sqlx::Error),
    /// Migrations failed at start.
    #[error("migrations: {0}")]
    Migrate(#[from] sqlx::migrate::MigrateError),
    /// No such job, sweep or artifact.
    #[error("{0} not found")]
    NotFound(String),
    /// The operation does not fit the job's state (cancel a finished job, result of a running one).
    #[error("{0}")]
    Conflict(String),
    /// A lease token that is not (or no longer) the job's: the caller changes nothing.
    #[error("lease refused: {0}")]
    Fenced(String),
}

/// Why a worker gives a job back.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(rename_all = "snake_case")]
pub enum FailureKind {
    /// Bad input or a deterministic solver error: no retry.
    Final,
    /// A crash or an environment failure: retried while attempts are left.
    Retryable,
    /// The worker is shutting down: back to the queue, and the attempt is not counted.
    Shutdown,
}

/// A job as the API shows it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
pub struct Job {
    /// Id.
    pub id: i64,
    /// Sweep it belongs to.
    pub sweep_id: Option<i64>,
    /// State.
    pub state: JobState,
    /// The canonical spec.
    pub spec: Value,
    /// Spec hash.
    pub spec_hash: String,
    /// The sweep's grid values of this job (`{}` outside sweeps).
    pub parameters: Value,
    /// Claim priority (higher first).
    pub priority: i64,
    /// Attempts started.
    pub attempts: i64,
    /// Attempts allowed.
    pub max_attempts: i64,
    /// Worker holding the lease.
    pub lease_owner: Option<String>,
    /// Lease expiry (Unix ms).
    pub lease_expires_at: Option<i64>,
    /// Last progress (simulated time, fraction, ETA, steps).
    pub progress: Option<Value>,
    /// Error kind of the last failure.
    pub error_kind: Option<String>,
    /// Error message of the last failure.
    pub error: Option<String>,
    /// Created (Unix ms).
    pub created_at: i64,
    /// First started (Unix ms).
    pub started_at: Option<i64>,
    /// Finished (Unix ms).
    pub finished_at: Option<i64>,
    /// Last change (Unix ms).
    pub updated_at: i64,
}

pub(super) const JOB_COLUMNS: &str = "id, sweep_id, state, spec, spec_hash, parameters, priority, attempts, max_attempts, \
     lease_owner, lease_expires_at, progress, error_kind, error, created_at, started_at, finished_at, updated_at";

pub(super) fn job_from_row(row: &sqlx::sqlite::SqliteRow) -> Result<Job, StoreError> {
    let parse = |s: String| serde_json::from_str(&s).unwrap_or(Value::Null);
    let state: JobState = row.try_get("state")?;
    Ok(Job {
        id: row.try_get("id")?,
        sweep_id: row.try_get("sweep_id")?,
        state,
        spec: parse(row.try_get("spec")?),
        spec_hash: row.try_get("spec_hash")?,
        parameters: parse(row.try_get("parameters")?),
        priority: row.try_get("priority")?,
        attempts: row.try_get("attempts")?,
        max_attempts: row.try_get("max_attempts")?,
        lease_owner: row.try_get("lease_owner")?,
        lease_expires_at: row.try_get("lease_expires_at")?,
        progress: row.try_get::<Option<String>, _>("progress")?.map(parse),
        error_kind: row.try_get("error_kind")?,
        error: row.try_get("error")?,
        created_at: row.try_get("created_at")?,
        started_at: row.try_get("started_at")?,
        finished_at: row.try_get("finished_at")?,
        updated_at: row.try_get("updated_at")?,
    })
}

/// One state transition.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
pub struct JobEvent {
    /// Time (Unix ms).
    pub at: i64,
    /// State before (none at creation).
    pub from_state: Option<JobState>,
    /// State after.
    pub to_state: JobState,
    /// Why.
    pub reason: String,
    /// Worker involved.
    pub worker_id: Option<String>,
}

/// A lease handed to a worker.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
pub struct Lease {
    /// The job.
    pub job_id: i64,
    /// The fencing token: every later call about this run carries it, with the worker's id.
    pub token: String,
    /// The worker that claimed it: the only one whose heartbeats, result and failure count.
    #[serde(default)]
    pub worker: String,
    /// The spec to run.
    pub spec: Value,
    /// This attempt's number (1 for the first).
    pub attempt: i64,
    /// Expiry (Unix ms), renewed by heartbeats.
    pub expires_at: i64,
    /// Lease length (ms): heartbeat at a third of it.
    pub lease_ms: i64,
}

/// What a heartbeat learns.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(tag = "status", rename_all = "snake_case")]
pub enum HeartbeatReply {
    /// Go on; the lease now expires at `expires_at` (Unix ms).
    Continue {
        /// New expiry.
        expires_at: i64,
    },
    /// The job was cancelled: stop.
    Cancel,
    /// The lease is no longer this worker's: stop, and do not report.
    Lost {
        /// Why.
        reason: String,
    },
}

/// A worker as registered.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
pub struct WorkerInfo {
    /// Fresh id per process: 1–[`WORKER_ID_CHARS`] printable characters.
    #[schemars(length(min = 1, max = WORKER_ID_CHARS))]
    pub id: String,
    /// Host name, at most [`WORKER_HOST_CHARS`] characters.
    #[schemars(length(max = WORKER_HOST_CHARS))]
    pub host: String,
    /// Process id, at least 1.
    #[schemars(range(min = 1))]
    pub pid: i64,
    /// Slots, in [1, [`MAX_WORKER_SLOTS`]].
    #[schemars(range(min = 1, max = MAX_WORKER_SLOTS))]
    pub slots: i64,
    /// Slurm / Kubernetes ids and the like.
    pub metadata: Value,
}

/// A worker as the queue last saw it (the dashboard's and `GET /api/v1/queue`'s view).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
pub struct WorkerView {
    /// Its id (fresh per process).
    pub id: String,
    /// Host name.
    pub host: String,
    /// Process id.
    pub pid: i64,
    /// Jobs it runs at once.
    pub slots: i64,
    /// Slurm / Kubernetes ids and the like.
    pub metadata: Value,
    /// First registered (Unix ms).
    pub first_seen: i64,
    /// Last claim or heartbeat (Unix ms).
    pub last_seen: i64,
    /// Jobs it holds a lease on now.
    pub running: i64,
}

/// A sweep with its job counts.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
pub struct Sweep {
    /// Id.
    pub id: i64,
    /// Name.
    pub name: String,
    /// Base spec as submitted.
    pub base_spec: Value,
    /// Grid.
    pub grid: Value,
    /// Created (Unix ms).
    pub created_at: i64,
    /// Jobs by state.
    pub counts: std::collections::BTreeMap<String, i64>,
    /// All jobs.
    pub total: i64,
    /// Finished jobs over all jobs.
    pub fraction_done: f64,
}

/// How a submitted spec was taken.
#[derive(Debug, Clone, PartialEq)]
pub enum Submitted {
    /// A new queued job.
    Queued(Job),
    /// The same spec already succeeded: its job (the result is there).
    CacheHit(Job),
}

/// A new job for [`Store::submit`] and [`Store::create_sweep`].
#[derive(Debug, Clone)]
pub struct NewJob {
    /// The checked spec.
    pub spec: crate::spec::CheckedSpec,
    /// Grid values (for sweeps).
    pub parameters: Value,
    /// Priority (higher first).
    pub priority: i64,
    /// Attempts allowed.
    pub max_attempts: i64,
}

/// The job row a lease token points at.
#[derive(Debug)]
pub(super) struct LeaseRow {
    pub(super) id: i64,
    pub(super) state: JobState,
    pub(super) owner: Option<String>,
    pub(super) attempts: i64,
    pub(super) max_attempts: i64,
    pub(super) expires_at: Option<i64>,
}

impl LeaseRow {
    /// The fence: the job must still be running under this lease, and the lease not expired.
    pub(super) fn check_live(&self, now: i64) -> Result<(), StoreError> {
        let id = self.id;
        match self.state {
            JobState::Running if self.expires_at.is_some_and(|e| e >= now) => Ok(()),
            JobState::Running => Err(StoreError::Fenced(format!(
                "the lease of job {id} expired; it will be run again"
            ))),
            other => Err(StoreError::Fenced(format!(
                "job {id} is {}",
                other.as_str()
            ))),
        }
    }
}
