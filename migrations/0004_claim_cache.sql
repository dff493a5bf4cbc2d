-- Whether a job may be answered from the cache (a succeeded job of the same spec hash). Checked at
-- submission and again when a worker would claim it, so that a job queued before an identical one
-- finished (two sweeps of the same points, a rerun after an interrupted one) takes that result
-- instead of running again. Jobs submitted with the cache off keep 0 and always run.
ALTER TABLE jobs ADD COLUMN use_cache INTEGER NOT NULL DEFAULT 1;
