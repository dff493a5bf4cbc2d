//! Jobs: submission (with the cache), reads, cancel, counts.

use super::*;

impl Store {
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
                let id = Self::insert_job(&mut tx, None, &job, use_cache).await?;
                tx.commit().await?;
                Ok(Submitted::Queued(self.job(id).await?))
            }
            .await,
            |_| true,
        )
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

    /// Cancels a queued or running job (a running job's worker learns it at its next heartbeat).
    pub async fn cancel(&self, id: i64, reason: &str) -> Result<Job, StoreError> {
        self.track(
            async {
                let now = now_ms();
                let mut tx = self.write().await?;
                let state: Option<JobState> = sqlx::query_scalar("SELECT state FROM jobs WHERE id = ?")
                    .bind(id)
                    .fetch_optional(&mut *tx)
                    .await?;
                let state = state.ok_or_else(|| StoreError::NotFound(format!("job {id}")))?;
                if !matches!(state, JobState::Queued | JobState::Running) {
                    return Err(StoreError::Conflict(format!(
                        "job {id} is {}: only queued and running jobs can be cancelled",
                        state.as_str()
                    )));
                }
                sqlx::query(
                    "UPDATE jobs SET state = 'cancelled', finished_at = ?1, updated_at = ?1, lease_expires_at = NULL, \
                     error_kind = 'cancelled', error = ?2, log_reason = ?2 WHERE id = ?3",
                )
                .bind(now)
                .bind(reason)
                .bind(id)
                .execute(&mut *tx)
                .await?;
                tx.commit().await?;
                self.job(id).await
            }
            .await,
            |_| true,
        )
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
