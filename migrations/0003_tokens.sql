-- Bearer tokens made with `overtop admin tokens create` (issue 21): only the SHA-256 of the secret
-- is stored. A revoked token keeps its row (when and what it was) and stops working at once.

CREATE TABLE tokens (
    id          INTEGER PRIMARY KEY AUTOINCREMENT,
    name        TEXT    NOT NULL,
    sha256      TEXT    NOT NULL UNIQUE,     -- lowercase hex of the secret's SHA-256
    role        TEXT    NOT NULL CHECK (role IN ('submit', 'work', 'admin')),
    created_at  INTEGER NOT NULL,
    revoked_at  INTEGER
);
-- A name belongs to one live token at a time; revoked ones may share it.
CREATE UNIQUE INDEX tokens_live_name ON tokens (name) WHERE revoked_at IS NULL;

-- Retention prunes events and artifacts of jobs finished before a cutoff.
CREATE INDEX jobs_finished ON jobs (finished_at) WHERE finished_at IS NOT NULL;
