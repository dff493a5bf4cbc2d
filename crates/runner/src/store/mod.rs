//! The job store: SQLite (WAL) through sqlx, with leases fenced by random tokens (DESIGN §4).
//!
//! Every read-then-write runs in a `BEGIN IMMEDIATE` transaction, the claim is one `UPDATE …
//! RETURNING` statement, and no transaction is ever held across network I/O: the HTTP layer calls
//! one method per request and each method commits before it returns.

use std::str::FromStr;
use std::time::Duration;

use serde::{Deserialize, Serialize};
use serde_json::Value;
use sqlx::sqlite::{SqliteConnectOptions, SqliteJournalMode, SqlitePoolOptions, SqliteSynchronous};
use sqlx::{Row, SqlitePool};

use crate::spec::RunSpec;

mod admin;
pub use admin::{Contents, PruneCounts, TokenRecord, check_copy, restore};

/// Milliseconds since the Unix epoch.
pub fn now_ms() -> i64 {
    std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| d.as_millis() as i64)
}

/// 128 random bits as hex, from the operating system's CSPRNG (`getrandom`): lease tokens, token
/// secrets, worker ids. When the OS cannot give randomness this fails, loudly, rather than
/// making a guessable token.
pub fn random_token() -> std::io::Result<String> {
    let mut bytes = [0u8; 16];
    getrandom::getrandom(&mut bytes).map_err(|e| {
        std::io::Error::other(format!(
            "the operating system's random number generator failed: {e}"
        ))
    })?;
    Ok(bytes.iter().map(|b| format!("{b:02x}")).collect())
}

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

const JOB_COLUMNS: &str = "id, sweep_id, state, spec, spec_hash, parameters, priority, attempts, max_attempts, \
     lease_owner, lease_expires_at, progress, error_kind, error, created_at, started_at, finished_at, updated_at";

fn job_from_row(row: &sqlx::sqlite::SqliteRow) -> Result<Job, StoreError> {
    let parse = |s: String| serde_json::from_str(&s).unwrap_or(Value::Null);
    let state: String = row.try_get("state")?;
    Ok(Job {
        id: row.try_get("id")?,
        sweep_id: row.try_get("sweep_id")?,
        state: state.parse().map_err(|e: String| StoreError::Conflict(e))?,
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
    pub from_state: Option<String>,
    /// State after.
    pub to_state: String,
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
    /// Fresh id per process: 1–200 printable characters.
    #[schemars(length(min = 1, max = 200))]
    pub id: String,
    /// Host name, at most 255 characters.
    #[schemars(length(max = 255))]
    pub host: String,
    /// Process id, at least 1.
    #[schemars(range(min = 1))]
    pub pid: i64,
    /// Slots, in [1, 1024].
    #[schemars(range(min = 1, max = 1024))]
    pub slots: i64,
    /// Slurm / Kubernetes ids and the like.
    pub metadata: Value,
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
    /// The validated spec.
    pub spec: RunSpec,
    /// Grid values (for sweeps).
    pub parameters: Value,
    /// Priority (higher first).
    pub priority: i64,
    /// Attempts allowed.
    pub max_attempts: i64,
}

/// The job row a lease token points at.
#[derive(Debug)]
struct LeaseRow {
    id: i64,
    state: String,
    owner: Option<String>,
    attempts: i64,
    max_attempts: i64,
    expires_at: Option<i64>,
}

impl LeaseRow {
    /// The fence: the job must still be running under this lease, and the lease not expired.
    fn check_live(&self, now: i64) -> Result<(), StoreError> {
        let id = self.id;
        match self.state.as_str() {
            "running" if self.expires_at.is_some_and(|e| e >= now) => Ok(()),
            "running" => Err(StoreError::Fenced(format!(
                "the lease of job {id} expired; it will be run again"
            ))),
            other => Err(StoreError::Fenced(format!("job {id} is {other}"))),
        }
    }
}

/// A write transaction on a pooled connection of its own, begun with `BEGIN IMMEDIATE` under the
/// process's writer lock, which it holds until it ends.
///
/// It is not sqlx's `Transaction`, because of what SQLite does on some errors: on
/// `SQLITE_FULL` ("database or disk is full") it rolls the transaction back by itself, sqlx's
/// `ROLLBACK` then fails ("no transaction is active"), and sqlx keeps counting the connection as
/// inside a transaction: back in the pool, every later `BEGIN` on it failed with "attempted to
/// call begin_with at non-zero transaction depth", also after the space was freed, until a restart
/// (issue 18, item 1). Here a transaction that does not commit — an error in it, a `COMMIT` that
/// fails, a future dropped half-way — never goes back to the pool: its connection is closed
/// (SQLite rolls back what is left of it) and the pool opens a fresh one.
struct WriteTx {
    _writer: tokio::sync::OwnedMutexGuard<()>,
    conn: Option<sqlx::pool::PoolConnection<sqlx::Sqlite>>,
}

impl WriteTx {
    /// Commits; the connection goes back to the pool only when that succeeded.
    async fn commit(mut self) -> Result<(), StoreError> {
        let conn = self.conn.as_mut().expect("open until it ends");
        sqlx::query("COMMIT").execute(&mut **conn).await?;
        drop(self.conn.take());
        Ok(())
    }
}

impl std::ops::Deref for WriteTx {
    type Target = sqlx::SqliteConnection;

    fn deref(&self) -> &Self::Target {
        self.conn.as_ref().expect("open until it ends")
    }
}

impl std::ops::DerefMut for WriteTx {
    fn deref_mut(&mut self) -> &mut Self::Target {
        self.conn.as_mut().expect("open until it ends")
    }
}

impl Drop for WriteTx {
    fn drop(&mut self) {
        if let Some(mut conn) = self.conn.take() {
            // Not committed: whatever state its transaction is in, the connection is closed.
            conn.close_on_drop();
        }
    }
}

/// The SQLite job store.
#[derive(Debug, Clone)]
pub struct Store {
    pool: SqlitePool,
    /// Writers of this process queue here instead of in SQLite's busy handler, whose sleeps
    /// (milliseconds each) would dominate under contention; other processes still meet the busy
    /// timeout.
    writer: std::sync::Arc<tokio::sync::Mutex<()>>,
    /// The storage failure of the last write while it is unresolved ([`Store::write_failure`]).
    write_failure: std::sync::Arc<std::sync::Mutex<Option<String>>>,
    /// A shared lock on the file beside the database that says it is open ([`in_use_path`]):
    /// [`restore`] takes it exclusively, so that it never replaces a database under a server.
    _in_use: std::sync::Arc<std::fs::File>,
}

/// True for the errors of the storage itself (SQLITE_FULL, SQLITE_IOERR and its extended codes,
/// an I/O error), as against those of the statement.
fn is_storage_failure(e: &sqlx::Error) -> bool {
    match e {
        sqlx::Error::Io(_) => true,
        sqlx::Error::Database(db) => db
            .code()
            .and_then(|c| c.parse::<i64>().ok())
            .is_some_and(|c| matches!(c & 0xff, 10 | 13)),
        _ => false,
    }
}

static MIGRATOR: sqlx::migrate::Migrator = sqlx::migrate!("../../migrations");

/// The file beside the database `path` that every open [`Store`] holds a shared lock on.
pub fn in_use_path(path: &std::path::Path) -> std::path::PathBuf {
    sibling(path, ".in-use")
}

/// `path` with `suffix` appended to its file name.
fn sibling(path: &std::path::Path, suffix: &str) -> std::path::PathBuf {
    let mut name = path.file_name().unwrap_or_default().to_os_string();
    name.push(suffix);
    path.with_file_name(name)
}

impl Store {
    /// Opens (creating if needed) the database file at `path`, in WAL mode with a busy timeout, and
    /// applies the migrations.
    pub async fn open(path: &std::path::Path) -> Result<Self, StoreError> {
        if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
            std::fs::create_dir_all(dir).map_err(|e| StoreError::Db(sqlx::Error::Io(e)))?;
        }
        let options = SqliteConnectOptions::new()
            .filename(path)
            .create_if_missing(true)
            .journal_mode(SqliteJournalMode::Wal)
            .synchronous(SqliteSynchronous::Normal)
            .busy_timeout(Duration::from_secs(10))
            .foreign_keys(true);
        // Servers started at once on a new file race to create its schema: both would run
        // migration 1, and the loser would fail ("table … already exists", "duplicate column").
        // Opening and migrating are serialised across processes by an advisory lock on a file
        // beside the database (not on the database itself: closing a descriptor of it would drop
        // SQLite's own locks); the next opener then finds the migrations applied.
        let lock_path = sibling(path, ".open-lock");
        let lock = tokio::task::spawn_blocking(move || -> std::io::Result<std::fs::File> {
            let file = std::fs::OpenOptions::new()
                .create(true)
                .truncate(false)
                .write(true)
                .open(&lock_path)?;
            file.lock()?;
            Ok(file)
        })
        .await
        .map_err(|e| StoreError::Db(sqlx::Error::Io(std::io::Error::other(e))))?
        .map_err(|e| StoreError::Db(sqlx::Error::Io(e)))?;
        let pool = SqlitePoolOptions::new()
            .max_connections(8)
            .connect_with(options)
            .await?;
        MIGRATOR.run(&pool).await?;
        let in_use = std::fs::OpenOptions::new()
            .create(true)
            .truncate(false)
            .write(true)
            .open(in_use_path(path))
            .and_then(|file| file.lock_shared().map(|()| file))
            .map_err(|e| StoreError::Db(sqlx::Error::Io(e)))?;
        drop(lock);
        Ok(Self {
            pool,
            writer: Default::default(),
            write_failure: Default::default(),
            _in_use: std::sync::Arc::new(in_use),
        })
    }

    /// A `BEGIN IMMEDIATE` transaction ([`WriteTx`]), holding this process's writer lock.
    async fn write(&self) -> Result<WriteTx, StoreError> {
        let writer = self.writer.clone().lock_owned().await;
        let mut conn = self.pool.acquire().await?;
        if let Err(e) = sqlx::query("BEGIN IMMEDIATE").execute(&mut *conn).await {
            conn.close_on_drop();
            return Err(e.into());
        }
        Ok(WriteTx {
            _writer: writer,
            conn: Some(conn),
        })
    }

    /// Notes how a write ended: a storage failure (the disk full, an I/O error) marks the store
    /// as failing writes until a later write succeeds ([`Store::write_failure`]).
    /// `wrote` says whether a successful outcome wrote anything (a claim of an empty queue, a
    /// reaper with nothing to reap, did not, and prove nothing).
    fn track<T>(
        &self,
        outcome: Result<T, StoreError>,
        wrote: impl Fn(&T) -> bool,
    ) -> Result<T, StoreError> {
        let mut failure = self.write_failure.lock().unwrap_or_else(|e| e.into_inner());
        match &outcome {
            Ok(value) if wrote(value) => *failure = None,
            Ok(_) => {}
            Err(StoreError::Db(e)) if is_storage_failure(e) => *failure = Some(e.to_string()),
            Err(_) => {}
        }
        outcome
    }

    /// The storage failure of the last write, while no write has succeeded since: the server is
    /// then not ready and hands out no work that it could not take back.
    pub fn write_failure(&self) -> Option<String> {
        self.write_failure
            .lock()
            .unwrap_or_else(|e| e.into_inner())
            .clone()
    }

    /// While writes fail, tries one (rewriting the newest job's row in a transaction of its own)
    /// and says whether writes work again. The reaper calls it, so that a store recovers when the
    /// space comes back even if nobody writes. (On a disk that is still full a write of a page or
    /// two can succeed in the write-ahead log's old frames; the next larger write that fails marks
    /// the store again.)
    pub async fn probe_write(&self) -> bool {
        if self.write_failure().is_none() {
            return true;
        }
        let outcome = async {
            let mut tx = self.write().await?;
            sqlx::query(
                "UPDATE jobs SET updated_at = updated_at WHERE id = (SELECT MAX(id) FROM jobs)",
            )
            .execute(&mut *tx)
            .await?;
            tx.commit().await
        }
        .await;
        self.track(outcome, |_| true).is_ok()
    }

    /// Closes every connection of this store (and of its clones), waiting for them to close.
    pub async fn close(&self) {
        self.pool.close().await;
    }

    /// True when the database answers.
    pub async fn ping(&self) -> bool {
        sqlx::query("SELECT 1").execute(&self.pool).await.is_ok()
    }

    async fn event(
        tx: &mut sqlx::SqliteConnection,
        job_id: i64,
        from: Option<&str>,
        to: &str,
        reason: &str,
        worker: Option<&str>,
    ) -> Result<(), StoreError> {
        sqlx::query(
            "INSERT INTO job_events (job_id, at, from_state, to_state, reason, worker_id) VALUES (?, ?, ?, ?, ?, ?)",
        )
        .bind(job_id)
        .bind(now_ms())
        .bind(from)
        .bind(to)
        .bind(reason)
        .bind(worker)
        .execute(&mut *tx)
        .await?;
        Ok(())
    }

    async fn insert_job(
        tx: &mut sqlx::SqliteConnection,
        sweep_id: Option<i64>,
        job: &NewJob,
    ) -> Result<i64, StoreError> {
        let now = now_ms();
        let id: i64 = sqlx::query_scalar(
            "INSERT INTO jobs (sweep_id, spec, spec_hash, parameters, priority, max_attempts, created_at, updated_at) \
             VALUES (?, ?, ?, ?, ?, ?, ?, ?) RETURNING id",
        )
        .bind(sweep_id)
        .bind(job.spec.canonical_json())
        .bind(job.spec.hash())
        .bind(job.parameters.to_string())
        .bind(job.priority)
        .bind(job.max_attempts)
        .bind(now)
        .bind(now)
        .fetch_one(&mut *tx)
        .await?;
        Self::event(tx, id, None, "queued", "submitted", None).await?;
        Ok(id)
    }

    /// Queues `job`, or returns the job that already succeeded with the same spec hash when
    /// `use_cache` (a visible cache hit).
    pub async fn submit(&self, job: NewJob, use_cache: bool) -> Result<Submitted, StoreError> {
        self.track(
            async {
                let mut tx = self.write().await?;
                if use_cache {
                    let hit: Option<i64> = sqlx::query_scalar(
                        "SELECT id FROM jobs WHERE spec_hash = ? AND state = 'succeeded' ORDER BY id LIMIT 1",
                    )
                    .bind(job.spec.hash())
                    .fetch_optional(&mut *tx)
                    .await?;
                    if let Some(id) = hit {
                        tx.commit().await?;
                        return Ok(Submitted::CacheHit(self.job(id).await?));
                    }
                }
                let id = Self::insert_job(&mut tx, None, &job).await?;
                tx.commit().await?;
                Ok(Submitted::Queued(self.job(id).await?))
            }
            .await,
            |_| true,
        )
    }

    /// Creates a sweep and all its jobs in one transaction (all or nothing). With `use_cache`, jobs
    /// whose spec already succeeded start succeeded with that result. Returns the sweep id and the
    /// number of cache hits.
    pub async fn create_sweep(
        &self,
        name: &str,
        base_spec: &Value,
        grid: &Value,
        jobs: &[NewJob],
        use_cache: bool,
    ) -> Result<(i64, usize), StoreError> {
        self.track(
            async {
                let mut tx = self.write().await?;
                let id: i64 = sqlx::query_scalar(
                    "INSERT INTO sweeps (name, base_spec, grid, created_at) VALUES (?, ?, ?, ?) RETURNING id",
                )
                .bind(name)
                .bind(base_spec.to_string())
                .bind(grid.to_string())
                .bind(now_ms())
                .fetch_one(&mut *tx)
                .await?;
                let mut hits = 0;
                for job in jobs {
                    let job_id = Self::insert_job(&mut tx, Some(id), job).await?;
                    if use_cache && Self::fill_from_cache(&mut tx, job_id, &job.spec.hash()).await? {
                        hits += 1;
                    }
                }
                tx.commit().await?;
                Ok((id, hits))
            }
            .await,
            |_| true,
        )
    }

    /// When a job with the same hash already succeeded, copies its result into `job_id` and marks it
    /// succeeded (a cache hit, recorded in the history). Returns whether it did.
    async fn fill_from_cache(
        tx: &mut sqlx::SqliteConnection,
        job_id: i64,
        hash: &str,
    ) -> Result<bool, StoreError> {
        let hit = sqlx::query(
            "SELECT jobs.id AS id, results.result AS result, results.worker_id AS worker FROM jobs \
             JOIN results ON results.job_id = jobs.id \
             WHERE jobs.spec_hash = ? AND jobs.state = 'succeeded' AND jobs.id <> ? ORDER BY jobs.id LIMIT 1",
        )
        .bind(hash)
        .bind(job_id)
        .fetch_optional(&mut *tx)
        .await?;
        let Some(hit) = hit else {
            return Ok(false);
        };
        let (source, result, worker): (i64, String, String) = (
            hit.try_get("id")?,
            hit.try_get("result")?,
            hit.try_get("worker")?,
        );
        let now = now_ms();
        sqlx::query(
            "UPDATE jobs SET state = 'succeeded', finished_at = ?, updated_at = ? WHERE id = ?",
        )
        .bind(now)
        .bind(now)
        .bind(job_id)
        .execute(&mut *tx)
        .await?;
        sqlx::query(
            "INSERT INTO results (job_id, result, worker_id, created_at) VALUES (?, ?, ?, ?)",
        )
        .bind(job_id)
        .bind(result)
        .bind(worker)
        .bind(now)
        .execute(&mut *tx)
        .await?;
        sqlx::query(
            "INSERT INTO artifacts (job_id, name, content) SELECT ?, name, content FROM artifacts WHERE job_id = ?",
        )
        .bind(job_id)
        .bind(source)
        .execute(&mut *tx)
        .await?;
        Self::event(
            tx,
            job_id,
            Some("queued"),
            "succeeded",
            &format!("cache hit: result of job {source}"),
            None,
        )
        .await?;
        Ok(true)
    }

    /// One job.
    pub async fn job(&self, id: i64) -> Result<Job, StoreError> {
        let row = sqlx::query(&format!("SELECT {JOB_COLUMNS} FROM jobs WHERE id = ?"))
            .bind(id)
            .fetch_optional(&self.pool)
            .await?
            .ok_or_else(|| StoreError::NotFound(format!("job {id}")))?;
        job_from_row(&row)
    }

    /// Jobs with id > `after`, oldest first, optionally of one state and/or sweep; at most `limit`.
    pub async fn jobs(
        &self,
        state: Option<JobState>,
        sweep: Option<i64>,
        after: i64,
        limit: i64,
    ) -> Result<Vec<Job>, StoreError> {
        let rows = sqlx::query(&format!(
            "SELECT {JOB_COLUMNS} FROM jobs WHERE id > ? AND (? IS NULL OR state = ?) \
             AND (? IS NULL OR sweep_id = ?) ORDER BY id LIMIT ?"
        ))
        .bind(after)
        .bind(state.map(JobState::as_str))
        .bind(state.map(JobState::as_str))
        .bind(sweep)
        .bind(sweep)
        .bind(limit)
        .fetch_all(&self.pool)
        .await?;
        rows.iter().map(job_from_row).collect()
    }

    /// The event history of a job, oldest first.
    pub async fn events(&self, id: i64) -> Result<Vec<JobEvent>, StoreError> {
        self.job(id).await?;
        let rows = sqlx::query(
            "SELECT at, from_state, to_state, reason, worker_id FROM job_events WHERE job_id = ? ORDER BY id",
        )
        .bind(id)
        .fetch_all(&self.pool)
        .await?;
        rows.iter()
            .map(|r| {
                Ok(JobEvent {
                    at: r.try_get("at")?,
                    from_state: r.try_get("from_state")?,
                    to_state: r.try_get("to_state")?,
                    reason: r.try_get("reason")?,
                    worker_id: r.try_get("worker_id")?,
                })
            })
            .collect()
    }

    /// The result of a succeeded job; a conflict for a job that has none (yet).
    pub async fn result(&self, id: i64) -> Result<Value, StoreError> {
        let job = self.job(id).await?;
        let text: Option<String> =
            sqlx::query_scalar("SELECT result FROM results WHERE job_id = ?")
                .bind(id)
                .fetch_optional(&self.pool)
                .await?;
        match text {
            Some(t) => Ok(serde_json::from_str(&t).unwrap_or(Value::Null)),
            None => Err(StoreError::Conflict(format!(
                "job {id} is {} and has no result",
                job.state.as_str()
            ))),
        }
    }

    /// Names of a job's artifacts.
    pub async fn artifact_names(&self, id: i64) -> Result<Vec<String>, StoreError> {
        Ok(
            sqlx::query_scalar("SELECT name FROM artifacts WHERE job_id = ? ORDER BY name")
                .bind(id)
                .fetch_all(&self.pool)
                .await?,
        )
    }

    /// One artifact's bytes.
    pub async fn artifact(&self, id: i64, name: &str) -> Result<Vec<u8>, StoreError> {
        self.job(id).await?;
        sqlx::query_scalar("SELECT content FROM artifacts WHERE job_id = ? AND name = ?")
            .bind(id)
            .bind(name)
            .fetch_optional(&self.pool)
            .await?
            .ok_or_else(|| StoreError::NotFound(format!("artifact `{name}` of job {id}")))
    }

    /// Records (or refreshes) a worker.
    pub async fn register_worker(&self, w: &WorkerInfo) -> Result<(), StoreError> {
        self.track(
            async {
                let now = now_ms();
                sqlx::query(
                    "INSERT INTO workers (id, host, pid, slots, metadata, first_seen, last_seen) VALUES (?, ?, ?, ?, ?, ?, ?) \
                     ON CONFLICT (id) DO UPDATE SET last_seen = excluded.last_seen, slots = excluded.slots",
                )
                .bind(&w.id)
                .bind(&w.host)
                .bind(w.pid)
                .bind(w.slots)
                .bind(w.metadata.to_string())
                .bind(now)
                .bind(now)
                .execute(&self.pool)
                .await?;
                Ok(())
            }
            .await,
            |_| true,
        )
    }

    /// Returns expired leases to the queue (attempts left) or fails them (exhausted), each with an
    /// event saying why. Returns how many it reaped.
    pub async fn reap(&self) -> Result<usize, StoreError> {
        self.track(
            async {
                let now = now_ms();
                // A read first (no write lock): claims call this every time.
                let expired: bool = sqlx::query_scalar(
                    "SELECT EXISTS (SELECT 1 FROM jobs WHERE state = 'running' AND lease_expires_at < ?)",
                )
                .bind(now)
                .fetch_one(&self.pool)
                .await?;
                if !expired {
                    return Ok(0);
                }
                let mut tx = self.write().await?;
                let rows = sqlx::query(
                    "UPDATE jobs SET state = CASE WHEN attempts < max_attempts THEN 'queued' ELSE 'failed' END, \
                     error_kind = 'lease_lost', error = 'lease of worker ' || COALESCE(lease_owner, '?') || ' expired', \
                     lease_token = NULL, lease_expires_at = NULL, updated_at = ?1, \
                     finished_at = CASE WHEN attempts < max_attempts THEN NULL ELSE ?1 END \
                     WHERE state = 'running' AND lease_expires_at < ?1 RETURNING id, state, lease_owner, attempts, max_attempts",
                )
                .bind(now)
                .fetch_all(&mut *tx)
                .await?;
                for r in &rows {
                    let (id, state): (i64, String) = (r.try_get("id")?, r.try_get("state")?);
                    let owner: Option<String> = r.try_get("lease_owner")?;
                    let (attempts, max): (i64, i64) = (r.try_get("attempts")?, r.try_get("max_attempts")?);
                    let reason = if state == "queued" {
                        format!("lease lost: expired (attempt {attempts} of {max}); queued again")
                    } else {
                        format!("lease lost: expired on the last attempt ({attempts} of {max})")
                    };
                    Self::event(
                        &mut tx,
                        id,
                        Some("running"),
                        &state,
                        &reason,
                        owner.as_deref(),
                    )
                    .await?;
                }
                tx.commit().await?;
                Ok(rows.len())
            }
            .await,
            |reaped: &usize| *reaped > 0,
        )
    }

    /// The job holding `token`; a fenced refusal when no job does (any more).
    /// The job of the lease `token` held by `worker`. A token that another worker holds is
    /// answered as one that does not exist: a lease is the pair, not the token alone.
    async fn lease_row(
        tx: &mut sqlx::SqliteConnection,
        token: &str,
        worker: &str,
    ) -> Result<LeaseRow, StoreError> {
        let row = sqlx::query(
            "SELECT id, state, lease_owner, attempts, max_attempts, lease_expires_at FROM jobs \
             WHERE lease_token = ? AND lease_owner = ?",
        )
        .bind(token)
        .bind(worker)
        .fetch_optional(&mut *tx)
        .await?
        .ok_or_else(|| {
            StoreError::Fenced(format!(
                "worker `{worker}` holds no such lease (it expired and went to another worker, or \
                 it was never this worker's)"
            ))
        })?;
        Ok(LeaseRow {
            id: row.try_get("id")?,
            state: row.try_get("state")?,
            owner: row.try_get("lease_owner")?,
            attempts: row.try_get("attempts")?,
            max_attempts: row.try_get("max_attempts")?,
            expires_at: row.try_get("lease_expires_at")?,
        })
    }

    /// Leases the best queued job to `worker` for `lease_ms`, or `None` when nothing is queued.
    pub async fn claim(&self, worker: &str, lease_ms: i64) -> Result<Option<Lease>, StoreError> {
        self.track(
            async {
                if let Some(lease) = self.try_claim(worker, lease_ms).await? {
                    return Ok(Some(lease));
                }
                // Nothing queued: leases that expired since the reaper last ran come back first. (While
                // the queue is not empty the server's reaper task returns them within its interval.)
                if self.reap().await? > 0 {
                    return self.try_claim(worker, lease_ms).await;
                }
                Ok(None)
            }
            .await,
            |lease: &Option<Lease>| lease.is_some(),
        )
    }

    async fn try_claim(&self, worker: &str, lease_ms: i64) -> Result<Option<Lease>, StoreError> {
        let (now, token) = (now_ms(), random_token().map_err(sqlx::Error::Io)?);
        let expires_at = now + lease_ms;
        let _writer = self.writer.clone().lock_owned().await;
        // One statement: atomic on its own; the transition is logged by `jobs_log_transition`.
        let row = sqlx::query(
            "UPDATE jobs SET state = 'running', lease_owner = ?1, lease_token = ?2, lease_expires_at = ?3, \
             attempts = attempts + 1, started_at = COALESCE(started_at, ?4), updated_at = ?4, progress = NULL, \
             log_reason = 'claimed (attempt ' || (attempts + 1) || ')', log_worker = ?1 \
             WHERE id = (SELECT id FROM jobs WHERE state = 'queued' ORDER BY priority DESC, id LIMIT 1) \
             RETURNING id, spec, attempts",
        )
        .bind(worker)
        .bind(&token)
        .bind(expires_at)
        .bind(now)
        .fetch_optional(&self.pool)
        .await?;
        let Some(row) = row else {
            return Ok(None);
        };
        let spec: String = row.try_get("spec")?;
        Ok(Some(Lease {
            job_id: row.try_get("id")?,
            token,
            worker: worker.to_string(),
            spec: serde_json::from_str(&spec).unwrap_or(Value::Null),
            attempt: row.try_get("attempts")?,
            expires_at,
            lease_ms,
        }))
    }

    /// Renews the lease `token` of `worker` and stores `progress`; tells the worker to go on, stop
    /// (cancelled) or that the lease is lost (also when another worker holds `token`).
    pub async fn heartbeat(
        &self,
        token: &str,
        worker: &str,
        progress: &Value,
        lease_ms: i64,
    ) -> Result<HeartbeatReply, StoreError> {
        self.track(
            async {
                let now = now_ms();
                let expires_at = now + lease_ms;
                let renewed = sqlx::query(
                    "UPDATE jobs SET lease_expires_at = ?, progress = ?, updated_at = ? \
                     WHERE lease_token = ? AND lease_owner = ? AND state = 'running' AND lease_expires_at >= ?",
                )
                .bind(expires_at)
                .bind(progress.to_string())
                .bind(now)
                .bind(token)
                .bind(worker)
                .bind(now)
                .execute(&self.pool)
                .await?
                .rows_affected();
                if renewed == 1 {
                    return Ok(HeartbeatReply::Continue { expires_at });
                }
                let state: Option<String> =
                    sqlx::query_scalar("SELECT state FROM jobs WHERE lease_token = ? AND lease_owner = ?")
                        .bind(token)
                        .bind(worker)
                        .fetch_optional(&self.pool)
                        .await?;
                Ok(match state.as_deref() {
                    Some("cancelled") => HeartbeatReply::Cancel,
                    Some("running") => HeartbeatReply::Lost {
                        reason: "the lease expired".into(),
                    },
                    Some(other) => HeartbeatReply::Lost {
                        reason: format!("the job is {other}"),
                    },
                    None => HeartbeatReply::Lost {
                        reason: "the lease expired or belongs to another worker now".into(),
                    },
                })
            }
            .await,
            |_| true,
        )
    }

    /// Stores the result of the run of `worker` holding `token` and marks the job succeeded. A stale
    /// token, or one that `worker` does not hold, is refused ([`StoreError::Fenced`]) and changes
    /// nothing; repeating a completion that already
    /// went through (a retried upload) is accepted and changes nothing either.
    pub async fn complete(
        &self,
        token: &str,
        worker: &str,
        result: &Value,
        artifacts: &[(String, Vec<u8>)],
    ) -> Result<i64, StoreError> {
        self.track(
            async {
                let now = now_ms();
                // One statement stores the result only for a live lease; `results_mark_succeeded` then
                // marks the job succeeded and `jobs_log_transition` logs it. With artifacts, the same
                // statement and their inserts share one transaction.
                const STORE_RESULT: &str = "INSERT INTO results (job_id, result, worker_id, created_at) \
                     SELECT id, ?, lease_owner, ? FROM jobs \
                     WHERE lease_token = ? AND lease_owner = ? AND state = 'running' AND lease_expires_at >= ? \
                     RETURNING job_id";
                let text = result.to_string();
                if artifacts.is_empty() {
                    let _writer = self.writer.clone().lock_owned().await;
                    let stored = sqlx::query(STORE_RESULT)
                        .bind(&text)
                        .bind(now)
                        .bind(token)
                        .bind(worker)
                        .bind(now)
                        .fetch_optional(&self.pool)
                        .await?;
                    if let Some(row) = stored {
                        return Ok(row.try_get("job_id")?);
                    }
                }
                let mut tx = self.write().await?;
                let stored = if artifacts.is_empty() {
                    None
                } else {
                    sqlx::query(STORE_RESULT)
                        .bind(&text)
                        .bind(now)
                        .bind(token)
                        .bind(worker)
                        .bind(now)
                        .fetch_optional(&mut *tx)
                        .await?
                };
                let Some(stored) = stored else {
                    let lease = Self::lease_row(&mut tx, token, worker).await?;
                    if lease.state == "succeeded" {
                        // A retried upload of a completion that went through: accepted, nothing changes.
                        return Ok(lease.id);
                    }
                    lease.check_live(now)?;
                    return Err(StoreError::Conflict(format!(
                        "job {} could not take its result",
                        lease.id
                    )));
                };
                let id: i64 = stored.try_get("job_id")?;
                for (name, content) in artifacts {
                    sqlx::query(
                        "INSERT OR REPLACE INTO artifacts (job_id, name, content) VALUES (?, ?, ?)",
                    )
                    .bind(id)
                    .bind(name)
                    .bind(content)
                    .execute(&mut *tx)
                    .await?;
                }
                tx.commit().await?;
                Ok(id)
            }
            .await,
            |_| true,
        )
    }

    /// Records the failure of the run of `worker` holding `token` (refused like a completion when
    /// `worker` does not hold it): final → failed; retryable → queued while
    /// attempts are left; shutdown → queued without counting the attempt.
    pub async fn fail(
        &self,
        token: &str,
        worker: &str,
        kind: FailureKind,
        message: &str,
    ) -> Result<JobState, StoreError> {
        self.track(
            async {
                let now = now_ms();
                let mut tx = self.write().await?;
                let lease = Self::lease_row(&mut tx, token, worker).await?;
                lease.check_live(now)?;
                let (id, attempts, max, owner) =
                    (lease.id, lease.attempts, lease.max_attempts, lease.owner);
                let (next, attempts, label) = match kind {
                    FailureKind::Final => (JobState::Failed, attempts, "final"),
                    FailureKind::Retryable if attempts < max => (JobState::Queued, attempts, "retryable"),
                    FailureKind::Retryable => (JobState::Failed, attempts, "retryable"),
                    FailureKind::Shutdown => (JobState::Queued, (attempts - 1).max(0), "shutdown"),
                };
                sqlx::query(
                    "UPDATE jobs SET state = ?, attempts = ?, error_kind = ?, error = ?, lease_token = NULL, \
                     lease_expires_at = NULL, updated_at = ?, finished_at = ? WHERE id = ?",
                )
                .bind(next.as_str())
                .bind(attempts)
                .bind(label)
                .bind(message)
                .bind(now)
                .bind(next.is_finished().then_some(now))
                .bind(id)
                .execute(&mut *tx)
                .await?;
                let reason = match kind {
                    FailureKind::Shutdown => format!("handed back by a worker shutting down: {message}"),
                    _ => format!("{label} failure: {message}"),
                };
                Self::event(
                    &mut tx,
                    id,
                    Some("running"),
                    next.as_str(),
                    &reason,
                    owner.as_deref(),
                )
                .await?;
                tx.commit().await?;
                Ok(next)
            }
            .await,
            |_| true,
        )
    }

    /// Cancels a queued or running job (a running job's worker learns it at its next heartbeat).
    pub async fn cancel(&self, id: i64, reason: &str) -> Result<Job, StoreError> {
        self.track(
            async {
                let now = now_ms();
                let mut tx = self.write().await?;
                let state: Option<String> = sqlx::query_scalar("SELECT state FROM jobs WHERE id = ?")
                    .bind(id)
                    .fetch_optional(&mut *tx)
                    .await?;
                let state = state.ok_or_else(|| StoreError::NotFound(format!("job {id}")))?;
                if state != "queued" && state != "running" {
                    return Err(StoreError::Conflict(format!(
                        "job {id} is {state}: only queued and running jobs can be cancelled"
                    )));
                }
                sqlx::query(
                    "UPDATE jobs SET state = 'cancelled', finished_at = ?, updated_at = ?, lease_expires_at = NULL, \
                     error_kind = 'cancelled', error = ? WHERE id = ?",
                )
                .bind(now)
                .bind(now)
                .bind(reason)
                .bind(id)
                .execute(&mut *tx)
                .await?;
                Self::event(&mut tx, id, Some(&state), "cancelled", reason, None).await?;
                tx.commit().await?;
                self.job(id).await
            }
            .await,
            |_| true,
        )
    }

    /// Puts failed and cancelled jobs of a sweep back in the queue (history kept, attempts reset).
    pub async fn retry_sweep(&self, sweep: i64) -> Result<usize, StoreError> {
        self.track(
            async {
                self.sweep(sweep).await?;
                let now = now_ms();
                let mut tx = self.write().await?;
                let rows = sqlx::query(
                    "UPDATE jobs SET state = 'queued', attempts = 0, lease_token = NULL, lease_owner = NULL, \
                     lease_expires_at = NULL, finished_at = NULL, updated_at = ? \
                     WHERE sweep_id = ? AND state IN ('failed', 'cancelled') RETURNING id, error_kind",
                )
                .bind(now)
                .bind(sweep)
                .fetch_all(&mut *tx)
                .await?;
                for r in &rows {
                    let id: i64 = r.try_get("id")?;
                    let was: Option<String> = r.try_get("error_kind")?;
                    let from = if was.as_deref() == Some("cancelled") {
                        "cancelled"
                    } else {
                        "failed"
                    };
                    Self::event(&mut tx, id, Some(from), "queued", "sweep retried", None).await?;
                }
                tx.commit().await?;
                Ok(rows.len())
            }
            .await,
            |_| true,
        )
    }

    /// Cancels every queued and running job of a sweep.
    pub async fn cancel_sweep(&self, sweep: i64) -> Result<usize, StoreError> {
        self.sweep(sweep).await?;
        let ids: Vec<i64> = sqlx::query_scalar(
            "SELECT id FROM jobs WHERE sweep_id = ? AND state IN ('queued', 'running') ORDER BY id",
        )
        .bind(sweep)
        .fetch_all(&self.pool)
        .await?;
        let mut n = 0;
        for id in ids {
            // A job may finish in between: that is not an error of the sweep's cancel.
            if self.cancel(id, "sweep cancelled").await.is_ok() {
                n += 1;
            }
        }
        Ok(n)
    }

    /// A sweep with its counts.
    pub async fn sweep(&self, id: i64) -> Result<Sweep, StoreError> {
        let row =
            sqlx::query("SELECT id, name, base_spec, grid, created_at FROM sweeps WHERE id = ?")
                .bind(id)
                .fetch_optional(&self.pool)
                .await?
                .ok_or_else(|| StoreError::NotFound(format!("sweep {id}")))?;
        self.sweep_from_row(&row).await
    }

    async fn sweep_from_row(&self, row: &sqlx::sqlite::SqliteRow) -> Result<Sweep, StoreError> {
        let id: i64 = row.try_get("id")?;
        let mut counts: std::collections::BTreeMap<String, i64> = JobState::ALL
            .iter()
            .map(|s| (s.as_str().to_string(), 0))
            .collect();
        let rows =
            sqlx::query("SELECT state, COUNT(*) AS n FROM jobs WHERE sweep_id = ? GROUP BY state")
                .bind(id)
                .fetch_all(&self.pool)
                .await?;
        for r in rows {
            counts.insert(r.try_get("state")?, r.try_get("n")?);
        }
        let total: i64 = counts.values().sum();
        let done = counts["succeeded"] + counts["failed"] + counts["cancelled"];
        let parse = |s: String| serde_json::from_str(&s).unwrap_or(Value::Null);
        Ok(Sweep {
            id,
            name: row.try_get("name")?,
            base_spec: parse(row.try_get("base_spec")?),
            grid: parse(row.try_get("grid")?),
            created_at: row.try_get("created_at")?,
            counts,
            total,
            fraction_done: if total > 0 {
                done as f64 / total as f64
            } else {
                1.0
            },
        })
    }

    /// Sweeps, newest first.
    pub async fn sweeps(&self, limit: i64) -> Result<Vec<Sweep>, StoreError> {
        let rows = sqlx::query(
            "SELECT id, name, base_spec, grid, created_at FROM sweeps ORDER BY id DESC LIMIT ?",
        )
        .bind(limit)
        .fetch_all(&self.pool)
        .await?;
        let mut out = Vec::with_capacity(rows.len());
        for r in &rows {
            out.push(self.sweep_from_row(r).await?);
        }
        Ok(out)
    }

    /// Every job of a sweep with its result when it has one.
    pub async fn sweep_results(&self, id: i64) -> Result<Vec<(Job, Option<Value>)>, StoreError> {
        self.sweep(id).await?;
        let rows = sqlx::query(&format!(
            "SELECT {JOB_COLUMNS}, (SELECT result FROM results WHERE job_id = jobs.id) AS result \
             FROM jobs WHERE sweep_id = ? ORDER BY id"
        ))
        .bind(id)
        .fetch_all(&self.pool)
        .await?;
        rows.iter()
            .map(|r| {
                let result: Option<String> = r.try_get("result")?;
                Ok((
                    job_from_row(r)?,
                    result.and_then(|t| serde_json::from_str(&t).ok()),
                ))
            })
            .collect()
    }

    /// Jobs by state (for metrics).
    pub async fn counts(&self) -> Result<Vec<(String, i64)>, StoreError> {
        let rows =
            sqlx::query("SELECT state, COUNT(*) AS n FROM jobs GROUP BY state ORDER BY state")
                .fetch_all(&self.pool)
                .await?;
        rows.iter()
            .map(|r| Ok((r.try_get("state")?, r.try_get("n")?)))
            .collect()
    }

    /// Rows in the results table (tests and metrics).
    pub async fn result_count(&self) -> Result<i64, StoreError> {
        Ok(sqlx::query_scalar("SELECT COUNT(*) FROM results")
            .fetch_one(&self.pool)
            .await?)
    }
}
