/*
 * store_gap.h — the tables of the gap diagnosis (schema/0003_gap.sql,
 * 0005_cancel.sql): experiment sets, diagnoses and the links of a
 * diagnosis's runs to their jobs. SQL only, under the rules at the top of
 * store.c; what a diagnosis means (planning, settling, rendering) is
 * api_gap.c and gap_settle.c.
 *
 * A diagnosis is 'pending' until it is settled once — done with its
 * report, failed with the reason, or cancelled — by
 * store_gap_diag_settle_tx() or store_gap_diag_cancel(). Functions ending
 * in _tx join the caller's transaction (a job-final hook, the settle
 * callback of store_gap_diag_create, or store_transact) and refuse to run
 * outside one; every other writer is one BEGIN IMMEDIATE transaction.
 *
 * Threading: as store.h (one connection, one thread at a time).
 */
#ifndef MS_STORE_GAP_H
#define MS_STORE_GAP_H

#include <stddef.h>
#include <stdint.h>

#include "store.h"

enum store_gap_state {
    STORE_GAP_PENDING = 0,
    STORE_GAP_DONE,
    STORE_GAP_FAILED,
    STORE_GAP_CANCELLED,
    STORE_GAP_NSTATES
};

/* "pending", "done", "failed", "cancelled"; NULL for an invalid value. */
const char *store_gap_state_name(enum store_gap_state s);

/* ------------------------------------------------------ experiments */

struct store_gap_exp {
    int64_t id;
    char *name, *body; /* malloc'd; body: the set as posted */
    int64_t n_measurements, n_conditions, created_at;
};
void store_gap_exp_cleanup(struct store_gap_exp *e);

/* Experiment set id. ENOTFOUND when none. */
STORE_MUST_CHECK enum store_err
store_gap_exp_get(struct store_conn *c, int64_t id, struct store_gap_exp *out);

/* Store a set unless one with the same canonical hash is stored: one
 * transaction (look up, insert). *out_existing = 1 when the stored copy's
 * id was returned. */
STORE_MUST_CHECK enum store_err
store_gap_exp_put(struct store_conn *c, const char *name, const char *body,
                  const char *hash, size_t n_measurements, size_t n_conditions,
                  int64_t *out_id, int *out_existing);

/* The ids of the newest (at most max) diagnoses of set exp_id, newest
 * first, into ids[]; *out_n gets how many. */
STORE_MUST_CHECK enum store_err
store_gap_exp_diagnoses(struct store_conn *c, int64_t exp_id, size_t max,
                        int64_t *ids, size_t *out_n);

/* One row of a list page (strings valid during the callback only). */
struct store_gap_exp_row {
    int64_t id;
    const char *name;
    int64_t n_measurements, n_conditions, created_at;
};
typedef int (*store_gap_exp_fn)(void *ctx, const struct store_gap_exp_row *r);

/* Sets newest first with id below before (0: from the newest), at most
 * limit through fn (nonzero stops the walk: ENOMEM); *out_more = 1 when
 * more rows follow. */
STORE_MUST_CHECK enum store_err store_gap_exp_list(struct store_conn *c,
                                                   int64_t before, int limit,
                                                   store_gap_exp_fn fn,
                                                   void *ctx, int *out_more);

/* -------------------------------------------------------- diagnoses */

struct store_gap_diag {
    int64_t id, experiment_id;
    enum store_gap_state state;
    char *options; /* malloc'd JSON text, defaults filled in */
    char *report;  /* malloc'd JSON text once done, else NULL */
    char *error;   /* why it failed, else NULL */
    int64_t created_at, finished_at;
};
void store_gap_diag_cleanup(struct store_gap_diag *d);

/* One run of a diagnosis's plan with the state of its job. */
struct store_gap_run {
    int64_t job_id;
    int64_t condition;
    char kind[16]; /* base, friction, restitution */
    double value;
    enum store_state state;
    char spec_hash[65];
    char *error; /* the job's, NULL unless it failed */
};

struct store_gap_runs {
    struct store_gap_run *v;
    size_t n;
};
void store_gap_runs_cleanup(struct store_gap_runs *r);

/* Diagnosis id and (runs non-NULL) its runs in plan order, from one read
 * snapshot, so the row's state and its jobs' states agree. */
STORE_MUST_CHECK enum store_err store_gap_diag_get(struct store_conn *c,
                                                   int64_t id,
                                                   struct store_gap_diag *out,
                                                   struct store_gap_runs *runs);

/* The stored result of each run whose job has one, in plan order:
 * fn(ctx, run index, job id, result JSON); nonzero stops the walk (and
 * gives ECONFLICT). */
typedef int (*store_gap_result_fn)(void *ctx, size_t run, int64_t job_id,
                                   const char *result);
STORE_MUST_CHECK enum store_err store_gap_diag_results(struct store_conn *c,
                                                       int64_t id,
                                                       store_gap_result_fn fn,
                                                       void *ctx);

/* The newest diagnosis of (set, options) that is pending or done and none
 * of whose jobs failed or was cancelled. ENOTFOUND when none. */
STORE_MUST_CHECK enum store_err store_gap_diag_find(struct store_conn *c,
                                                    int64_t exp_id,
                                                    const char *options,
                                                    int64_t *out_id);

/* One run of a new diagnosis: its job and what it varies. */
struct store_gap_link {
    int64_t job_id;
    int64_t condition;
    const char *kind;
    double value;
};

/* Settles a diagnosis inside the caller's transaction (see gap_settle.h). */
typedef enum store_err (*store_gap_settle_fn)(void *ctx, struct store_conn *c,
                                              int64_t diag_id);

/*
 * Insert a diagnosis of set exp_id with its n runs, then call settle (may
 * be NULL) in the same transaction: jobs that became final before this
 * commit settle it here, jobs that become final after it find it through
 * their job-final hook, so none is missed.
 */
STORE_MUST_CHECK enum store_err
store_gap_diag_create(struct store_conn *c, int64_t exp_id, const char *options,
                      const struct store_gap_link *links, size_t n,
                      store_gap_settle_fn settle, void *ctx, int64_t *out_id);

/* Inside the caller's transaction: a pending diagnosis becomes state
 * (DONE with report, or FAILED with error); one no longer pending is left
 * alone (STORE_OK). */
STORE_MUST_CHECK enum store_err
store_gap_diag_settle_tx(struct store_conn *c, int64_t id,
                         enum store_gap_state state, const char *report,
                         const char *error);

/* The pending diagnoses that link job_id (_tx: inside the caller's
 * transaction), or every pending diagnosis: a malloc'd array (NULL when
 * *out_n is 0). */
STORE_MUST_CHECK enum store_err
store_gap_diag_pending_of_job_tx(struct store_conn *c, int64_t job_id,
                                 int64_t **out_ids, size_t *out_n);
STORE_MUST_CHECK enum store_err
store_gap_diag_pending(struct store_conn *c, int64_t **out_ids, size_t *out_n);

/* The pending diagnoses whose jobs are all done (and that have at least
 * one): those whose report is due, oldest first; a malloc'd array (NULL
 * when *out_n is 0). One query, so a report worker's pass reads no
 * diagnosis that still waits for a job. */
STORE_MUST_CHECK enum store_err
store_gap_diag_ready(struct store_conn *c, int64_t **out_ids, size_t *out_n);

/* What DELETE /v1/diagnoses/{id} did (arrays malloc'd). */
struct store_gap_cancel {
    enum store_gap_state state; /* the state that refused it (ECONFLICT) */
    int64_t *cancelled;         /* queued jobs now cancelled */
    size_t ncancelled;
    int64_t *stopping; /* running jobs whose cancel was requested (their
                          workers stop them: workers_cancel) */
    size_t nstopping;
    int64_t *kept; /* unfinished jobs another pending diagnosis, a sweep or
                      a client asked for */
    size_t nkept;
};
void store_gap_cancel_cleanup(struct store_gap_cancel *x);

/*
 * Cancel a pending diagnosis in one transaction: its state becomes
 * cancelled, and each of its queued or running jobs that no other pending
 * diagnosis links, no sweep holds and no client asked for
 * (store_submit.client) is cancelled as DELETE /v1/jobs/{id} would
 * (job-final hooks included). ENOTFOUND for no such diagnosis; ECONFLICT
 * when it is no longer pending (out->state says what it is).
 */
STORE_MUST_CHECK enum store_err
store_gap_diag_cancel(struct store_conn *c, int64_t id,
                      struct store_gap_cancel *out);

/* One row of the diagnoses list: state is the API's (queued or running
 * while pending, from its distinct jobs; else the stored state). */
struct store_gap_diag_row {
    int64_t id, experiment_id;
    const char *state;
    int64_t created_at, finished_at;
    const char *error, *cause; /* NULL when absent */
    double shrink;             /* NAN when absent */
    int64_t jobs_total, jobs_done;
};
typedef int (*store_gap_diag_fn)(void *ctx, const struct store_gap_diag_row *r);

/* Diagnoses newest first: of set exp_id (0: any), in API state state
 * (NULL: any), id below before (0: from the newest), at most limit through
 * fn; *out_more = 1 when more rows follow. */
STORE_MUST_CHECK enum store_err
store_gap_diag_list(struct store_conn *c, int64_t exp_id, const char *state,
                    int64_t before, int limit, store_gap_diag_fn fn, void *ctx,
                    int *out_more);

#endif /* MS_STORE_GAP_H */
