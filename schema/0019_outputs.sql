-- 0019_outputs.sql — quotas on the frames and collision logs jobs store,
-- and their retention (issue 19, item 4; docs/service.md#storage-quotas).
--
-- frames_bytes and collisions_bytes are what a job is charged for its
-- outputs: the estimate of its spec from the insert until it ends (an
-- upper bound: frames_check's bytes per frame, COLLISIONS_CSV_ROW_MAX
-- bytes per kept event), then the bytes it actually stored (the trigger
-- below, in the transaction that ends it), 0 once the outputs are gone (a
-- cancel, the retention sweeper). The quotas --max-frames-storage,
-- --max-client-frames-storage, --max-collisions-storage and
-- --max-client-collisions-storage sum these columns over the jobs that
-- hold any (the partial index), per owner (0006_cost.sql) or in total,
-- inside the transaction that inserts a job.
--
-- outputs_removed_at (ms since the epoch) is when the retention sweeper
-- (--retain-outputs) deleted the job's frames and collision log; NULL
-- while they are kept.
ALTER TABLE jobs ADD COLUMN frames_bytes INTEGER NOT NULL DEFAULT 0
    CHECK (frames_bytes >= 0);
ALTER TABLE jobs ADD COLUMN collisions_bytes INTEGER NOT NULL DEFAULT 0
    CHECK (collisions_bytes >= 0);
ALTER TABLE jobs ADD COLUMN outputs_removed_at INTEGER;

UPDATE jobs SET
    frames_bytes = (SELECT coalesce(sum(length(media) + length(jar)), 0)
                    FROM job_frames f WHERE f.job_id = jobs.id),
    collisions_bytes = (SELECT coalesce(sum(length(csv)), 0)
                        FROM job_collisions c WHERE c.job_id = jobs.id);

CREATE INDEX jobs_outputs_held ON jobs (owner, finished_at)
    WHERE frames_bytes + collisions_bytes > 0;

-- A job that ends is charged what it stored (length() of a blob reads no
-- overflow page); a cancelled one nothing (0018's trigger deletes its
-- outputs in the same transaction).
CREATE TRIGGER jobs_outputs_settled AFTER UPDATE OF state ON jobs
WHEN NEW.state IN ('done', 'failed', 'cancelled')
BEGIN
    UPDATE jobs SET
        frames_bytes = CASE WHEN NEW.state = 'cancelled' THEN 0 ELSE
            (SELECT coalesce(sum(length(media) + length(jar)), 0)
             FROM job_frames f WHERE f.job_id = NEW.id) END,
        collisions_bytes = CASE WHEN NEW.state = 'cancelled' THEN 0 ELSE
            (SELECT coalesce(sum(length(csv)), 0)
             FROM job_collisions c WHERE c.job_id = NEW.id) END
    WHERE id = NEW.id;
END;
