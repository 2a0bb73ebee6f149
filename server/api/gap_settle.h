/*
 * gap_settle.h — settling a diagnosis: the one place where a pending
 * diagnosis becomes done (with its report) or failed (with the reason).
 *
 * Two steps, so that no write transaction waits for a report (a size fit
 * that varies the kinetics takes minutes; docs/gap.md#limits had it):
 *
 *   1. Inside the write transaction whose change decides it: a failed or
 *      cancelled job fails the diagnosis at once ("job N failed: <why>"),
 *      so no reader sees a failed job under a pending diagnosis; when
 *      every distinct job is done, the report worker is woken.
 *   2. The report worker (one thread): outside any transaction it re-makes
 *      the plan from the stored set and options, checks each re-made run's
 *      canonical spec hash against its job (a gap method that now plans
 *      differently says so instead of mixing results of another plan),
 *      reads the results and runs gap_diagnose() without holding a
 *      connection; then one short transaction stores the report, or why
 *      there is none, unless the diagnosis stopped being pending meanwhile
 *      (a DELETE wins). gap_diagnose_until asks between its fits whether
 *      the report is still wanted: a DELETE of that diagnosis
 *      (gap_settle_abandon) or a stop ends the computation within one
 *      fit, and nothing is stored.
 *
 * Between the two a reader sees the diagnosis pending with every job done
 * (the API's state running, progress 1). Nothing is lost on a crash or
 * stop there: the row stays pending, and the next start's
 * gap_settle_start finds it and computes the report again.
 *
 * Step 1 is called from two places, in a transaction holding the write
 * lock:
 *
 *   gap_settle_job_final  the job-final hook (store_on_final), in the
 *                         transaction of the worker (or DELETE) that made
 *                         a job final: every pending diagnosis linking it
 *   gap_settle_tx         store_gap_diag_create's callback: jobs that were
 *                         final before the diagnosis existed
 *
 * and once per pending diagnosis by gap_settle_start (rows whose jobs
 * became final while no hook ran: crash recovery, older daemons).
 *
 * The worker reads the pending list in a write transaction, which begins
 * only after the transaction that woke it has committed, so a wake is
 * never lost; reports are computed one at a time, oldest diagnosis first.
 *
 * Thread-safety: step 1 on any thread, each with its own connection;
 * gap_settle_start and gap_settle_stop from the main thread.
 */
#ifndef MS_GAP_SETTLE_H
#define MS_GAP_SETTLE_H

#include <stdint.h>

#include "store.h"

/* Step 1 for diagnosis diag_id (store_gap_settle_fn; ctx unused).
 * STORE_OK also when it stays pending or was settled already; an error
 * only when the store failed. */
enum store_err gap_settle_tx(void *ctx, struct store_conn *c, int64_t diag_id);

/* The job-final hook: settle every pending diagnosis that links job_id
 * (store_final_fn; ctx unused). */
enum store_err gap_settle_job_final(void *ctx, struct store_conn *c,
                                    int64_t job_id, enum store_state state);

/* Step 1 for every pending diagnosis, each in its own transaction
 * (*out_checked gets how many were pending), then start the report
 * worker with a pass due. STORE_OK, the first store error, or ENOMEM when
 * the thread cannot be started. */
enum store_err gap_settle_start(struct store *st, size_t *out_checked);

/* Stop the report worker: waits while it uses the store, not for a report
 * being computed (that diagnosis stays pending; its computation gives up
 * at its next fit). Safe without a start. */
void gap_settle_stop(void);

/* Diagnosis diag_id was cancelled (DELETE): if its report is being
 * computed, the computation gives up at its next fit. Any thread. */
void gap_settle_abandon(int64_t diag_id);

#endif /* MS_GAP_SETTLE_H */
