//! Leases and workers: registration, claims, heartbeats, results, failures and the reaper.

use super::*;

impl Store {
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

    /// The `limit` workers seen last, newest first, each with the jobs it holds now.
    pub async fn workers(&self, limit: i64) -> Result<Vec<WorkerView>, StoreError> {
        let rows = sqlx::query(
            "SELECT w.id, w.host, w.pid, w.slots, w.metadata, w.first_seen, w.last_seen, \
             (SELECT COUNT(*) FROM jobs j WHERE j.state = 'running' AND j.lease_owner = w.id) AS running \
             FROM workers w ORDER BY w.last_seen DESC, w.id LIMIT ?",
        )
        .bind(limit)
        .fetch_all(&self.pool)
        .await?;
        rows.iter()
            .map(|r| {
                Ok(WorkerView {
                    id: r.try_get("id")?,
                    host: r.try_get("host")?,
                    pid: r.try_get("pid")?,
                    slots: r.try_get("slots")?,
                    metadata: serde_json::from_str(&r.try_get::<String, _>("metadata")?)
                        .unwrap_or(Value::Null),
                    first_seen: r.try_get("first_seen")?,
                    last_seen: r.try_get("last_seen")?,
                    running: r.try_get("running")?,
                })
            })
            .collect()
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
                     finished_at = CASE WHEN attempts < max_attempts THEN NULL ELSE ?1 END, \
                     log_reason = CASE WHEN attempts < max_attempts \
                         THEN 'lease lost: expired (attempt ' || attempts || ' of ' || max_attempts || '); queued again' \
                         ELSE 'lease lost: expired on the last attempt (' || attempts || ' of ' || max_attempts || ')' END, \
                     log_worker = lease_owner \
                     WHERE state = 'running' AND lease_expires_at < ?1 RETURNING id",
                )
                .bind(now)
                .fetch_all(&mut *tx)
                .await?;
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

    /// Claims the next queued job. One that may use the cache and whose spec has succeeded since
    /// it was queued takes that result instead (recorded as a cache hit) and the next is tried.
    async fn try_claim(&self, worker: &str, lease_ms: i64) -> Result<Option<Lease>, StoreError> {
        let token = random_token().map_err(sqlx::Error::Io)?;
        let mut tx = self.write().await?;
        let now = now_ms();
        let expires_at = now + lease_ms;
        let row = loop {
            let next = sqlx::query(
                "SELECT id, spec_hash, use_cache FROM jobs WHERE state = 'queued' \
                 ORDER BY priority DESC, id LIMIT 1",
            )
            .fetch_optional(&mut *tx)
            .await?;
            let Some(next) = next else {
                tx.commit().await?;
                return Ok(None);
            };
            let (id, hash, use_cache): (i64, String, bool) = (
                next.try_get("id")?,
                next.try_get("spec_hash")?,
                next.try_get("use_cache")?,
            );
            if use_cache && Self::fill_from_cache(&mut tx, id, &hash).await? {
                continue;
            }
            // The transition is logged by `jobs_log_transition`.
            break sqlx::query(
                "UPDATE jobs SET state = 'running', lease_owner = ?1, lease_token = ?2, lease_expires_at = ?3, \
                 attempts = attempts + 1, started_at = COALESCE(started_at, ?4), updated_at = ?4, progress = NULL, \
                 log_reason = 'claimed (attempt ' || (attempts + 1) || ')', log_worker = ?1 \
                 WHERE id = ?5 RETURNING id, spec, attempts",
            )
            .bind(worker)
            .bind(&token)
            .bind(expires_at)
            .bind(now)
            .bind(id)
            .fetch_one(&mut *tx)
            .await?;
        };
        tx.commit().await?;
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
                    sqlx::query("UPDATE workers SET last_seen = ? WHERE id = ?")
                        .bind(now)
                        .bind(worker)
                        .execute(&self.pool)
                        .await?;
                    return Ok(HeartbeatReply::Continue { expires_at });
                }
                let state: Option<JobState> =
                    sqlx::query_scalar("SELECT state FROM jobs WHERE lease_token = ? AND lease_owner = ?")
                        .bind(token)
                        .bind(worker)
                        .fetch_optional(&self.pool)
                        .await?;
                Ok(match state {
                    Some(JobState::Cancelled) => HeartbeatReply::Cancel,
                    Some(JobState::Running) => HeartbeatReply::Lost {
                        reason: "the lease expired".into(),
                    },
                    Some(other) => HeartbeatReply::Lost {
                        reason: format!("the job is {}", other.as_str()),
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
                    if lease.state == JobState::Succeeded {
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
                let reason = match kind {
                    FailureKind::Shutdown => format!("handed back by a worker shutting down: {message}"),
                    _ => format!("{label} failure: {message}"),
                };
                sqlx::query(
                    "UPDATE jobs SET state = ?, attempts = ?, error_kind = ?, error = ?, lease_token = NULL, \
                     lease_expires_at = NULL, updated_at = ?, finished_at = ?, log_reason = ?, log_worker = ? WHERE id = ?",
                )
                .bind(next.as_str())
                .bind(attempts)
                .bind(label)
                .bind(message)
                .bind(now)
                .bind(next.is_finished().then_some(now))
                .bind(reason)
                .bind(owner)
                .bind(id)
                .execute(&mut *tx)
                .await?;
                tx.commit().await?;
                Ok(next)
            }
            .await,
            |_| true,
        )
    }
}
