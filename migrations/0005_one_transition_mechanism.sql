-- One mechanism for every change of a job's state (issue 19, item 3): the statement that changes
-- it writes why into `log_reason` (and the worker into `log_worker`), and `jobs_log_transition`
-- (0002) turns that into the job's event. Claims, completions, failures, cancels, the reaper,
-- retries, cache hits and submissions all go this way, and a change without a reason is refused,
-- so that no path can change a state without leaving its event.

CREATE TRIGGER jobs_transition_needs_reason BEFORE UPDATE OF state ON jobs
WHEN NEW.state IS NOT OLD.state AND NEW.log_reason IS NULL
BEGIN
    SELECT RAISE(ABORT, 'a job state change needs a reason (log_reason)');
END;

CREATE TRIGGER jobs_submission_needs_reason BEFORE INSERT ON jobs
WHEN NEW.log_reason IS NULL
BEGIN
    SELECT RAISE(ABORT, 'a new job needs a reason (log_reason)');
END;

-- A job's first state, when it is inserted.
CREATE TRIGGER jobs_log_submission AFTER INSERT ON jobs
BEGIN
    INSERT INTO job_events (job_id, at, from_state, to_state, reason, worker_id)
    VALUES (NEW.id, NEW.created_at, NULL, NEW.state, NEW.log_reason, NEW.log_worker);
    UPDATE jobs SET log_reason = NULL, log_worker = NULL WHERE id = NEW.id;
END;
