/*
 * grinding_settle.h — settling the grinding rows (docs/service.md#grinding):
 * the one place where a pending kinetics or fit row becomes done (with its
 * answer) or failed (with the reason), always inside the write
 * transaction whose change decides it, through the store's job-final hook
 * mechanism (store_on_final) that settles diagnoses. No HTTP thread
 * computes kinetics or fits; a GET only reads the row.
 *
 * A kinetics row is settled when its job is final: done, the kinetics of
 * its stored request on the job's stored spec and result (grind_run);
 * failed or cancelled (or gone), the reason. A fit row is settled when
 * every job it lists is final: all done, the fit (grind_fit_run); one
 * failed, cancelled or gone, the reason. Called from:
 *
 *   grinding_settle_job_final  the job-final hook, in the transaction of
 *                              the worker (or DELETE) that made a job
 *                              final: every pending row that needs it
 *   grinding_settle_row        store_grinding_put's and _fit_put's
 *                              callback: jobs final before the row existed
 *   grinding_settle_pending    the start hook, one transaction per pending
 *                              row: rows whose jobs became final while no
 *                              hook ran (crash recovery, older daemons)
 *
 * Thread-safety: any thread, each with its own connection.
 */
#ifndef MS_GRINDING_SETTLE_H
#define MS_GRINDING_SETTLE_H

#include <stddef.h>
#include <stdint.h>

#include "store.h"

/* Settle kinetics row id if it can be (store_grinding_settle_fn; ctx
 * unused). STORE_OK also when it stays pending or was settled already. */
enum store_err grinding_settle_row(void *ctx, struct store_conn *c, int64_t id);

/* The same for fit row id. */
enum store_err grinding_settle_fit_row(void *ctx, struct store_conn *c,
                                       int64_t id);

/* The job-final hook (store_final_fn; ctx unused): settle every pending
 * kinetics and fit row that needs job_id. */
enum store_err grinding_settle_job_final(void *ctx, struct store_conn *c,
                                         int64_t job_id,
                                         enum store_state state);

/* Settle every pending row that can be, each in its own transaction;
 * *out_checked gets how many were pending. STORE_OK or the first store
 * error. */
enum store_err grinding_settle_pending(struct store *st, size_t *out_checked);

#endif /* MS_GRINDING_SETTLE_H */
