-- The job store of overtop (DESIGN §4). Times are Unix milliseconds (INTEGER).

CREATE TABLE sweeps (
    id          INTEGER PRIMARY KEY AUTOINCREMENT,
    name        TEXT    NOT NULL,
    base_spec   TEXT    NOT NULL,            -- the base RunSpec as submitted (JSON)
    grid        TEXT    NOT NULL,            -- {"field.path": [values…]} (JSON)
    created_at  INTEGER NOT NULL
);

CREATE TABLE jobs (
    id                INTEGER PRIMARY KEY AUTOINCREMENT,
    sweep_id          INTEGER REFERENCES sweeps (id),
    spec              TEXT    NOT NULL,      -- canonical, defaults-filled RunSpec (JSON)
    spec_hash         TEXT    NOT NULL,      -- SHA-256 of spec + solver version
    parameters        TEXT    NOT NULL DEFAULT '{}',  -- the sweep's grid values of this job (JSON)
    state             TEXT    NOT NULL DEFAULT 'queued'
                      CHECK (state IN ('queued', 'running', 'succeeded', 'failed', 'cancelled')),
    priority          INTEGER NOT NULL DEFAULT 0,
    attempts          INTEGER NOT NULL DEFAULT 0,
    max_attempts      INTEGER NOT NULL DEFAULT 3,
    lease_owner       TEXT,
    lease_token       TEXT,
    lease_expires_at  INTEGER,
    progress          TEXT,                  -- last heartbeat's progress (JSON)
    error_kind        TEXT,                  -- final | retryable | lease_lost | cancelled
    error             TEXT,
    created_at        INTEGER NOT NULL,
    started_at        INTEGER,
    finished_at       INTEGER,
    updated_at        INTEGER NOT NULL
);

-- The claim takes the best queued job: state, then priority, then age.
CREATE INDEX jobs_claim ON jobs (state, priority DESC, id);
-- The reaper scans running jobs by expiry.
CREATE INDEX jobs_lease_expiry ON jobs (state, lease_expires_at);
CREATE UNIQUE INDEX jobs_lease_token ON jobs (lease_token) WHERE lease_token IS NOT NULL;
CREATE INDEX jobs_spec_hash ON jobs (spec_hash, state);
CREATE INDEX jobs_sweep ON jobs (sweep_id, id);

-- One result per job, written once.
CREATE TABLE results (
    job_id      INTEGER PRIMARY KEY REFERENCES jobs (id),
    result      TEXT    NOT NULL,            -- FlumeResult (JSON)
    worker_id   TEXT    NOT NULL,
    created_at  INTEGER NOT NULL
);

-- Small files a run hands back (series.csv, snapshots), by name.
CREATE TABLE artifacts (
    job_id      INTEGER NOT NULL REFERENCES jobs (id),
    name        TEXT    NOT NULL,
    content     BLOB    NOT NULL,
    PRIMARY KEY (job_id, name)
);

CREATE TABLE workers (
    id          TEXT    PRIMARY KEY,
    host        TEXT    NOT NULL,
    pid         INTEGER NOT NULL,
    slots       INTEGER NOT NULL,
    metadata    TEXT    NOT NULL DEFAULT '{}',  -- Slurm / Kubernetes ids (JSON)
    first_seen  INTEGER NOT NULL,
    last_seen   INTEGER NOT NULL
);

-- Every state transition of every job, with why.
CREATE TABLE job_events (
    id          INTEGER PRIMARY KEY AUTOINCREMENT,
    job_id      INTEGER NOT NULL REFERENCES jobs (id),
    at          INTEGER NOT NULL,
    from_state  TEXT,
    to_state    TEXT    NOT NULL,
    reason      TEXT    NOT NULL,
    worker_id   TEXT
);
CREATE INDEX job_events_job ON job_events (job_id, id);
