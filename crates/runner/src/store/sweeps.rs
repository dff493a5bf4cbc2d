//! Sweeps: creation (with the cache), retry, cancel, reads and results.

use super::*;

impl Store {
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
                    let job_id = Self::insert_job(&mut tx, Some(id), job, use_cache).await?;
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
    pub(super) async fn fill_from_cache(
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
            "UPDATE jobs SET state = 'succeeded', finished_at = ?1, updated_at = ?1, log_reason = ?2 WHERE id = ?3",
        )
        .bind(now)
        .bind(format!("cache hit: result of job {source}"))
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
        Ok(true)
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
                     lease_expires_at = NULL, finished_at = NULL, updated_at = ?, log_reason = 'sweep retried' \
                     WHERE sweep_id = ? AND state IN ('failed', 'cancelled') RETURNING id",
                )
                .bind(now)
                .bind(sweep)
                .fetch_all(&mut *tx)
                .await?;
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
        let mut done = 0;
        for r in rows {
            let (state, n): (JobState, i64) = (r.try_get("state")?, r.try_get("n")?);
            if state.is_finished() {
                done += n;
            }
            counts.insert(state.as_str().to_string(), n);
        }
        let total: i64 = counts.values().sum();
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
}
