-- 0003_gap.sql — sim-to-real gap diagnosis (issue 5): experiment sets and
-- diagnoses over them.
--
-- An experiment set is stored as posted (compact JSON); an identical set
-- (same canonical text: sorted keys) is stored once. A diagnosis names its
-- set and the gap options, and links every DEM run of its plan to a job;
-- runs with the same spec share a job (the jobs table's live-spec index),
-- which is what keeps a diagnosis of 12 conditions at tens of jobs.
CREATE TABLE experiments (
    id             INTEGER PRIMARY KEY,
    name           TEXT    NOT NULL,
    body           TEXT    NOT NULL,         -- the set as posted
    body_hash      TEXT    NOT NULL UNIQUE,  -- SHA-256 of its canonical text
    n_measurements INTEGER NOT NULL,
    n_conditions   INTEGER NOT NULL,         -- distinct DEM conditions
    created_at     INTEGER NOT NULL
) STRICT;

-- 'pending' until the report (or the reason it cannot be made) is written,
-- once; the API's queued/running state of a pending diagnosis is read
-- from its jobs.
CREATE TABLE diagnoses (
    id            INTEGER PRIMARY KEY,
    experiment_id INTEGER NOT NULL REFERENCES experiments (id),
    options       TEXT    NOT NULL,  -- the gap options, defaults filled in
    state         TEXT    NOT NULL DEFAULT 'pending'
                  CHECK (state IN ('pending', 'done', 'failed')),
    report        TEXT,              -- the issue-5 output, once done
    error         TEXT,              -- why it failed
    created_at    INTEGER NOT NULL,
    finished_at   INTEGER
) STRICT;

CREATE INDEX diagnoses_experiment ON diagnoses (experiment_id, id);

-- The runs of a diagnosis's plan (gap_plan_make order) and their jobs.
CREATE TABLE diagnosis_jobs (
    diagnosis_id INTEGER NOT NULL REFERENCES diagnoses (id) ON DELETE CASCADE,
    run_index    INTEGER NOT NULL,
    job_id       INTEGER NOT NULL REFERENCES jobs (id),
    condition    INTEGER NOT NULL,  -- index of the distinct condition
    kind         TEXT    NOT NULL
                 CHECK (kind IN ('base', 'friction', 'restitution')),
    value        REAL    NOT NULL,  -- friction or restitution of the run
    PRIMARY KEY (diagnosis_id, run_index)
) STRICT, WITHOUT ROWID;

CREATE INDEX diagnosis_jobs_job ON diagnosis_jobs (job_id);
