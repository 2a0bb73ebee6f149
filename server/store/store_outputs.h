/*
 * store_outputs.h — what jobs store besides their result (frames and
 * collision logs, schema/0019_outputs.sql): the storage quotas a new job
 * is checked against, and the retention sweeper's deletion of the outputs
 * of jobs that ended long ago. SQL only, under the rules at the top of
 * store.c.
 *
 * Invariant: jobs.frames_bytes / collisions_bytes are the bytes a job is
 * charged (its spec's estimate until it ends, then what it stored, 0 once
 * its outputs are gone), so the quotas are sums over one indexed set of
 * rows, read inside the transaction that inserts the next job.
 *
 * Threading: as store.h (one connection, one thread at a time).
 */
#ifndef MS_STORE_OUTPUTS_H
#define MS_STORE_OUTPUTS_H

#include <stdint.h>

#include "store.h"

/* Charge a new job's rows with *out_bytes and check the quotas: see
 * store_charge.out in store.h. Inside the caller's transaction, after the
 * new jobs were inserted (they count): STORE_ESTORAGE with *over naming
 * the quota passed by the sum, else OK. q NULL checks nothing. */
STORE_MUST_CHECK enum store_err
store_outputs_check(struct store_conn *c, const char *owner,
                    const struct store_out_quota *q, enum store_out_over *over);

/*
 * Delete the frames and collision log of the job that ended longest ago,
 * before cutoff_ms (ms since the epoch), among those still holding bytes
 * (done or failed), and record the removal (jobs.outputs_removed_at = now,
 * its charge 0), in one transaction. *out_id is the job, *out_bytes what
 * it held. ENOTFOUND when no job qualifies.
 */
STORE_MUST_CHECK enum store_err store_outputs_expire(struct store_conn *c,
                                                     int64_t cutoff_ms,
                                                     int64_t *out_id,
                                                     long long *out_bytes);

/* When job id's outputs were removed by retention (ms; 0: they were not).
 * ENOTFOUND when there is no such job. */
STORE_MUST_CHECK enum store_err
store_outputs_removed_at(struct store_conn *c, int64_t id, int64_t *out_ms);

#endif /* MS_STORE_OUTPUTS_H */
