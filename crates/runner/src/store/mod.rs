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

mod admin;
mod jobs;
mod leases;
mod sweeps;
mod types;
pub use admin::{Contents, PruneCounts, TokenRecord, check_copy, restore};
pub use types::*;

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

    async fn insert_job(
        tx: &mut sqlx::SqliteConnection,
        sweep_id: Option<i64>,
        job: &NewJob,
        use_cache: bool,
    ) -> Result<i64, StoreError> {
        let now = now_ms();
        let id: i64 = sqlx::query_scalar(
            "INSERT INTO jobs (sweep_id, spec, spec_hash, parameters, priority, max_attempts, created_at, updated_at, use_cache, log_reason) \
             VALUES (?, ?, ?, ?, ?, ?, ?, ?, ?, 'submitted') RETURNING id",
        )
        .bind(sweep_id)
        .bind(job.spec.canonical_json())
        .bind(job.spec.hash())
        .bind(job.parameters.to_string())
        .bind(job.priority)
        .bind(job.max_attempts)
        .bind(now)
        .bind(now)
        .bind(use_cache)
        .fetch_one(&mut *tx)
        .await?;
        Ok(id)
    }
}
