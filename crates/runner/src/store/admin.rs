//! What an operator does to a store (issue 21): an online backup and its restore, the tokens made
//! from the command line, and retention of old events and artifacts.

use std::path::Path;

use serde::Serialize;
use sqlx::Row;
use sqlx::sqlite::SqliteConnectOptions;

use super::{MIGRATOR, Store, StoreError, in_use_path, now_ms, sibling};

/// A token made with `overtop admin tokens create`: its name, role and dates, never its secret
/// (the store keeps only the secret's SHA-256).
#[derive(Debug, Clone, PartialEq, Eq, Serialize, schemars::JsonSchema)]
pub struct TokenRecord {
    /// Name, unique among the live tokens.
    pub name: String,
    /// `submit`, `work` or `admin`.
    pub role: String,
    /// When it was made (Unix ms).
    pub created_at: i64,
    /// When it was revoked (Unix ms); `None` while it is live.
    pub revoked_at: Option<i64>,
}

/// What a prune removed.
#[derive(Debug, Default, Clone, Copy, PartialEq, Eq, Serialize, schemars::JsonSchema)]
pub struct PruneCounts {
    /// Event rows removed.
    pub events: u64,
    /// Artifacts removed.
    pub artifacts: u64,
    /// Workers removed: not seen since the events' cutoff and holding no job (a worker
    /// registers afresh, with a new id, every time it starts).
    pub workers: u64,
}

/// What a database holds, as [`check_copy`] counted it.
#[derive(Debug, Default, Clone, Copy, PartialEq, Eq, Serialize, schemars::JsonSchema)]
pub struct Contents {
    /// Jobs.
    pub jobs: i64,
    /// Stored results.
    pub results: i64,
    /// Artifacts.
    pub artifacts: i64,
    /// Event rows.
    pub events: i64,
    /// Tokens (live and revoked).
    pub tokens: i64,
}

fn io(e: std::io::Error) -> StoreError {
    StoreError::Db(sqlx::Error::Io(e))
}

fn utf8(path: &Path) -> Result<&str, StoreError> {
    path.to_str()
        .ok_or_else(|| StoreError::Conflict(format!("`{}` is not a UTF-8 path", path.display())))
}

/// Opens the database at `path` read-only and checks that it is a whole overtop database that
/// this binary can open: SQLite's integrity check passes, and every migration applied to it is
/// one this binary knows (a backup of a newer version is refused). Returns what it holds.
pub async fn check_copy(path: &Path) -> Result<Contents, StoreError> {
    if !path.is_file() {
        return Err(StoreError::NotFound(format!(
            "database `{}`",
            path.display()
        )));
    }
    let options = SqliteConnectOptions::new().filename(path).read_only(true);
    let mut conn = sqlx::ConnectOptions::connect(&options).await?;
    let verdict: String = sqlx::query_scalar("PRAGMA integrity_check")
        .fetch_one(&mut conn)
        .await?;
    if verdict != "ok" {
        return Err(StoreError::Conflict(format!(
            "`{}` fails SQLite's integrity check: {verdict}",
            path.display()
        )));
    }
    let applied: Vec<i64> = sqlx::query_scalar("SELECT version FROM _sqlx_migrations")
        .fetch_all(&mut conn)
        .await
        .map_err(|_| {
            StoreError::Conflict(format!("`{}` is not an overtop database", path.display()))
        })?;
    if let Some(v) = applied
        .iter()
        .find(|&&v| !MIGRATOR.iter().any(|m| m.version == v))
    {
        return Err(StoreError::Conflict(format!(
            "`{}` has migration {v}, which this binary does not know: restore it with the \
             version that made it",
            path.display()
        )));
    }
    let count = |table: &'static str| format!("SELECT COUNT(*) FROM {table}");
    let mut contents = Contents::default();
    for (table, slot) in [
        ("jobs", &mut contents.jobs),
        ("results", &mut contents.results),
        ("artifacts", &mut contents.artifacts),
        ("job_events", &mut contents.events),
    ] {
        *slot = sqlx::query_scalar(&count(table))
            .fetch_one(&mut conn)
            .await?;
    }
    // Backups made before the tokens' migration have no such table.
    contents.tokens = sqlx::query_scalar(&count("tokens"))
        .fetch_one(&mut conn)
        .await
        .unwrap_or(0);
    sqlx::Connection::close(conn).await?;
    Ok(contents)
}

/// Replaces the database at `database` by the backup at `backup`, after [`check_copy`] passes.
/// Refuses while any store has `database` open (a server, a command: the lock on
/// [`in_use_path`]), and refuses an existing database unless `force`. The copy is written beside
/// the database and renamed over it, and the old write-ahead log is removed, so that a failure
/// half-way leaves the old database as it was. The next [`Store::open`] applies the migrations
/// that are newer than the backup.
pub async fn restore(backup: &Path, database: &Path, force: bool) -> Result<Contents, StoreError> {
    if database.exists() && !force {
        return Err(StoreError::Conflict(format!(
            "`{}` exists: pass --force to replace it",
            database.display()
        )));
    }
    if let Some(dir) = database.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir).map_err(io)?;
    }
    let lock = std::fs::OpenOptions::new()
        .create(true)
        .truncate(false)
        .write(true)
        .open(in_use_path(database))
        .map_err(io)?;
    match lock.try_lock() {
        Ok(()) => {}
        Err(std::fs::TryLockError::WouldBlock) => {
            return Err(StoreError::Conflict(format!(
                "`{}` is open (a running server or command): stop it before restoring",
                database.display()
            )));
        }
        Err(std::fs::TryLockError::Error(e)) => return Err(io(e)),
    }
    let contents = check_copy(backup).await?;
    let partial = sibling(database, ".restoring");
    std::fs::copy(backup, &partial).map_err(io)?;
    std::fs::File::open(&partial)
        .and_then(|f| f.sync_all())
        .map_err(io)?;
    for stale in ["-wal", "-shm"] {
        match std::fs::remove_file(sibling(database, stale)) {
            Err(e) if e.kind() != std::io::ErrorKind::NotFound => return Err(io(e)),
            _ => {}
        }
    }
    std::fs::rename(&partial, database).map_err(io)?;
    drop(lock);
    Ok(contents)
}

impl Store {
    /// Writes a consistent copy of the whole database (jobs, results, artifacts, events, tokens)
    /// to `out`, which must not exist, while the store stays in use: SQLite's `VACUUM INTO` reads
    /// one snapshot, and writers go on meanwhile (WAL). The copy is written beside `out`, checked
    /// ([`check_copy`]) and then renamed to it. Returns what it holds.
    pub async fn backup(&self, out: &Path) -> Result<Contents, StoreError> {
        if out.exists() {
            return Err(StoreError::Conflict(format!(
                "`{}` exists: a backup never overwrites a file",
                out.display()
            )));
        }
        if let Some(dir) = out.parent().filter(|d| !d.as_os_str().is_empty()) {
            std::fs::create_dir_all(dir).map_err(io)?;
        }
        let partial = sibling(out, ".partial");
        match std::fs::remove_file(&partial) {
            Err(e) if e.kind() != std::io::ErrorKind::NotFound => return Err(io(e)),
            _ => {}
        }
        let written = async {
            sqlx::query("VACUUM INTO ?")
                .bind(utf8(&partial)?)
                .execute(&self.pool)
                .await?;
            let contents = check_copy(&partial).await?;
            std::fs::rename(&partial, out).map_err(io)?;
            Ok(contents)
        }
        .await;
        if written.is_err() {
            let _ = std::fs::remove_file(&partial);
        }
        written
    }

    /// Copies the write-ahead log into the database and truncates it (at shutdown: the database
    /// file alone is then complete).
    pub async fn checkpoint(&self) -> Result<(), StoreError> {
        let row = sqlx::query("PRAGMA wal_checkpoint(TRUNCATE)")
            .fetch_one(&self.pool)
            .await?;
        let busy: i64 = row.try_get(0)?;
        if busy != 0 {
            return Err(StoreError::Conflict(
                "the checkpoint could not finish: another connection is reading or writing".into(),
            ));
        }
        Ok(())
    }

    /// Stores a token `name` with `role` whose secret hashes to `sha256` (lowercase hex). A live
    /// token of that name must not exist.
    pub async fn create_token(
        &self,
        name: &str,
        sha256: &str,
        role: &str,
    ) -> Result<TokenRecord, StoreError> {
        let outcome = async {
            let mut tx = self.write().await?;
            let now = now_ms();
            let inserted = sqlx::query(
                "INSERT INTO tokens (name, sha256, role, created_at) VALUES (?, ?, ?, ?)",
            )
            .bind(name)
            .bind(sha256)
            .bind(role)
            .bind(now)
            .execute(&mut *tx)
            .await;
            match inserted {
                Err(sqlx::Error::Database(e)) if e.is_unique_violation() => {
                    return Err(StoreError::Conflict(format!(
                        "a live token named `{name}` exists (or one with the same secret): \
                         revoke it first"
                    )));
                }
                other => other?,
            };
            tx.commit().await?;
            Ok(TokenRecord {
                name: name.into(),
                role: role.into(),
                created_at: now,
                revoked_at: None,
            })
        }
        .await;
        self.track(outcome, |_| true)
    }

    /// Every token made from the command line, live and revoked, oldest first.
    pub async fn tokens(&self) -> Result<Vec<TokenRecord>, StoreError> {
        let rows = sqlx::query(
            "SELECT name, role, created_at, revoked_at FROM tokens ORDER BY created_at, id",
        )
        .fetch_all(&self.pool)
        .await?;
        rows.iter()
            .map(|r| {
                Ok(TokenRecord {
                    name: r.try_get("name")?,
                    role: r.try_get("role")?,
                    created_at: r.try_get("created_at")?,
                    revoked_at: r.try_get("revoked_at")?,
                })
            })
            .collect()
    }

    /// Revokes the live token `name`; a server refuses it from its next request on.
    pub async fn revoke_token(&self, name: &str) -> Result<TokenRecord, StoreError> {
        let outcome = async {
            let mut tx = self.write().await?;
            let row = sqlx::query(
                "UPDATE tokens SET revoked_at = ? WHERE name = ? AND revoked_at IS NULL \
                 RETURNING name, role, created_at, revoked_at",
            )
            .bind(now_ms())
            .bind(name)
            .fetch_optional(&mut *tx)
            .await?
            .ok_or_else(|| StoreError::NotFound(format!("live token `{name}`")))?;
            tx.commit().await?;
            Ok(TokenRecord {
                name: row.try_get("name")?,
                role: row.try_get("role")?,
                created_at: row.try_get("created_at")?,
                revoked_at: row.try_get("revoked_at")?,
            })
        }
        .await;
        self.track(outcome, |_| true)
    }

    /// The (name, role) of the live token whose secret hashes to `sha256`.
    pub async fn token_by_hash(
        &self,
        sha256: &str,
    ) -> Result<Option<(String, String)>, StoreError> {
        Ok(
            sqlx::query_as("SELECT name, role FROM tokens WHERE sha256 = ? AND revoked_at IS NULL")
                .bind(sha256)
                .fetch_optional(&self.pool)
                .await?,
        )
    }

    /// How many tokens are live.
    pub async fn live_tokens(&self) -> Result<i64, StoreError> {
        Ok(
            sqlx::query_scalar("SELECT COUNT(*) FROM tokens WHERE revoked_at IS NULL")
                .fetch_one(&self.pool)
                .await?,
        )
    }

    /// Removes the event rows older than `events_before` and the artifacts of the jobs finished
    /// before `artifacts_before` (Unix ms; `None` keeps them). Only finished jobs lose anything:
    /// an event row goes when both it and its job's end are older than the cutoff. Jobs, their
    /// states and their results are always kept.
    pub async fn prune(
        &self,
        events_before: Option<i64>,
        artifacts_before: Option<i64>,
    ) -> Result<PruneCounts, StoreError> {
        let outcome = async {
            let mut tx = self.write().await?;
            let mut counts = PruneCounts::default();
            if let Some(cutoff) = events_before {
                counts.events = sqlx::query(
                    "DELETE FROM job_events WHERE at < ?1 AND job_id IN \
                     (SELECT id FROM jobs WHERE finished_at IS NOT NULL AND finished_at < ?1)",
                )
                .bind(cutoff)
                .execute(&mut *tx)
                .await?
                .rows_affected();
                counts.workers = sqlx::query(
                    "DELETE FROM workers WHERE last_seen < ? AND id NOT IN \
                     (SELECT lease_owner FROM jobs WHERE state = 'running' AND lease_owner IS NOT NULL)",
                )
                .bind(cutoff)
                .execute(&mut *tx)
                .await?
                .rows_affected();
            }
            if let Some(cutoff) = artifacts_before {
                counts.artifacts = sqlx::query(
                    "DELETE FROM artifacts WHERE job_id IN \
                     (SELECT id FROM jobs WHERE finished_at IS NOT NULL AND finished_at < ?)",
                )
                .bind(cutoff)
                .execute(&mut *tx)
                .await?
                .rows_affected();
            }
            tx.commit().await?;
            Ok(counts)
        }
        .await;
        self.track(outcome, |c| c.events + c.artifacts + c.workers > 0)
    }
}
