-- The hot paths (claim, completion) record their state transitions through triggers, so each is
-- one statement: a claim is one UPDATE, a completion one INSERT into results.

-- Set by a statement that changes a job's state, read (and cleared) by the trigger below.
ALTER TABLE jobs ADD COLUMN log_reason TEXT;
ALTER TABLE jobs ADD COLUMN log_worker TEXT;

CREATE TRIGGER jobs_log_transition AFTER UPDATE OF state ON jobs
WHEN NEW.log_reason IS NOT NULL
BEGIN
    INSERT INTO job_events (job_id, at, from_state, to_state, reason, worker_id)
    VALUES (NEW.id, NEW.updated_at, OLD.state, NEW.state, NEW.log_reason, NEW.log_worker);
    UPDATE jobs SET log_reason = NULL, log_worker = NULL WHERE id = NEW.id;
END;

-- Storing the result of a running job makes it succeeded (the store inserts only for a live lease).
CREATE TRIGGER results_mark_succeeded AFTER INSERT ON results
WHEN (SELECT state FROM jobs WHERE id = NEW.job_id) = 'running'
BEGIN
    UPDATE jobs SET state = 'succeeded', finished_at = NEW.created_at, updated_at = NEW.created_at,
        lease_expires_at = NULL, error_kind = NULL, error = NULL,
        log_reason = 'result stored', log_worker = NEW.worker_id
    WHERE id = NEW.job_id;
END;
