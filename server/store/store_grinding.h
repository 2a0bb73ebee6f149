/*
 * store_grinding.h — grinding requests and their kinetics
 * (schema/0014_grinding.sql). SQL only, under the rules at the top of
 * store.c.
 *
 * Threading: as store.h (one connection, one thread at a time).
 */
#ifndef MS_STORE_GRINDING_H
#define MS_STORE_GRINDING_H

#include <stddef.h>
#include <stdint.h>

#include "store.h"

/* One row; strings malloc'd (NULL when the column is NULL). */
struct store_grinding {
    int64_t id, job_id;
    char state[16]; /* pending | done | failed */
    char *request, *kinetics, *error;
    char *job_ids;                   /* fits only: JSON array of job ids */
    int64_t created_at, finished_at; /* ms; 0 = not yet */
};
void store_grinding_cleanup(struct store_grinding *g);

/* Called inside the insert's transaction with the new row's id (e.g. to
 * settle a row whose jobs were final before it existed); an error rolls
 * the insert back. */
typedef enum store_err (*store_grinding_settle_fn)(void *ctx,
                                                   struct store_conn *c,
                                                   int64_t id);

/* Insert a pending row for job_id with the request JSON text, then
 * settle(ctx, c, id) (may be NULL), in one transaction; the id into
 * *out_id. */
STORE_MUST_CHECK enum store_err
store_grinding_put(struct store_conn *c, int64_t job_id, const char *request,
                   store_grinding_settle_fn settle, void *ctx, int64_t *out_id);

/* Read row id (ENOTFOUND when none). */
STORE_MUST_CHECK enum store_err store_grinding_get(struct store_conn *c,
                                                   int64_t id,
                                                   struct store_grinding *out);

/* The fits (schema/0015_grinding_fits.sql): the same life. In a fit row,
 * job_id is 0, job_ids the JSON array of its jobs and kinetics the fit. */
STORE_MUST_CHECK enum store_err
store_grinding_fit_put(struct store_conn *c, const char *request,
                       const char *job_ids, store_grinding_settle_fn settle,
                       void *ctx, int64_t *out_id);
STORE_MUST_CHECK enum store_err
store_grinding_fit_get(struct store_conn *c, int64_t id,
                       struct store_grinding *out);

/* Inside the caller's write transaction: settle pending row id of the
 * grindings (fit 0) or the fits (fit 1) once, done with answer (the
 * kinetics or the fit, JSON text) or failed with error (exactly one of
 * the two non-NULL). A row already settled is left alone. */
STORE_MUST_CHECK enum store_err store_grinding_settle_tx(struct store_conn *c,
                                                         int fit, int64_t id,
                                                         const char *answer,
                                                         const char *error);

/* The ids of the pending grindings (fit 0) or fits (fit 1) that need job
 * job_id, or of all pending rows when job_id is 0; malloc'd into
 * *out_ids (NULL when none), count in *out_n. */
STORE_MUST_CHECK enum store_err store_grinding_pending(struct store_conn *c,
                                                       int fit, int64_t job_id,
                                                       int64_t **out_ids,
                                                       size_t *out_n);

/* One row of the list: no request, no kinetics. */
struct store_grinding_row {
    int64_t id, job_id;
    char state[16];     /* pending | done | failed */
    char job_state[16]; /* its job's ("" when the job is gone) */
    int64_t created_at, finished_at;
};
/* Called per row; nonzero stops the list (STORE_ENOMEM). */
typedef int (*store_grinding_row_fn)(void *ctx,
                                     const struct store_grinding_row *r);

/* The newest limit kinetics rows, newest first. */
STORE_MUST_CHECK enum store_err store_grinding_list(struct store_conn *c,
                                                    int limit,
                                                    store_grinding_row_fn fn,
                                                    void *ctx);

#endif /* MS_STORE_GRINDING_H */
