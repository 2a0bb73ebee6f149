/*
 * store_grinding.c — see store_grinding.h. The rules are those at the top
 * of store.c.
 *
 * Invariant: a row leaves 'pending' once, inside the write transaction
 * that decides it (its insert, or the one that made its last job final);
 * the settling UPDATE is guarded by state = 'pending', so a second settle
 * writes nothing.
 */
#include "store_grinding.h"

#include <stdlib.h>
#include <string.h>

#include "store_int.h"
#include "util.h"

static const char *const q_sql[Q_COUNT] = {
    [Q_GRIND_INS] = "INSERT INTO grindings (job_id, request, created_at) "
                    "VALUES (?1, ?2, ?3)",
    [Q_GRIND_GET] = "SELECT id, job_id, state, request, kinetics, error, "
                    "created_at, finished_at FROM grindings WHERE id = ?1",
    [Q_GRIND_SETTLE] = "UPDATE grindings SET state = ?2, kinetics = ?3, "
                       "error = ?4, finished_at = ?5 "
                       "WHERE id = ?1 AND state = 'pending'",
    [Q_GFIT_INS] = "INSERT INTO grinding_fits (request, job_ids, created_at) "
                   "VALUES (?1, ?2, ?3)",
    [Q_GFIT_GET] = "SELECT id, job_ids, state, request, fit, error, "
                   "created_at, finished_at FROM grinding_fits WHERE id = ?1",
    [Q_GFIT_SETTLE] = "UPDATE grinding_fits SET state = ?2, fit = ?3, "
                      "error = ?4, finished_at = ?5 "
                      "WHERE id = ?1 AND state = 'pending'",
    [Q_GRIND_OF_JOB] = "SELECT id FROM grindings "
                       "WHERE job_id = ?1 AND state = 'pending' ORDER BY id",
    [Q_GFIT_OF_JOB] = "SELECT f.id FROM grinding_fits AS f "
                      "WHERE f.state = 'pending' AND EXISTS (SELECT 1 FROM "
                      "json_each(f.job_ids) AS e WHERE e.value = ?1) "
                      "ORDER BY f.id",
    [Q_GRIND_PENDING] = "SELECT id FROM grindings WHERE state = 'pending' "
                        "ORDER BY id",
    [Q_GFIT_PENDING] = "SELECT id FROM grinding_fits WHERE state = 'pending' "
                       "ORDER BY id",
    [Q_GRIND_LIST] = "SELECT g.id, g.job_id, g.state, j.state, g.created_at, "
                     "g.finished_at FROM grindings AS g LEFT JOIN jobs AS j "
                     "ON j.id = g.job_id ORDER BY g.id DESC LIMIT ?1",
};

#define STMT(c, q) store_stmt((c), (q), q_sql[q])

void store_grinding_cleanup(struct store_grinding *g)
{
    free(g->request);
    free(g->kinetics);
    free(g->error);
    free(g->job_ids);
    g->request = g->kinetics = g->error = g->job_ids = NULL;
}

/* Insert through q (?1 the job id, or text a when a is not NULL; ?2 text
 * b; ?3 now), then settle(ctx, c, id) in the same transaction. */
static enum store_err put(struct store_conn *c, enum store_q q, int64_t job_id,
                          const char *a, const char *b,
                          store_grinding_settle_fn settle, void *ctx,
                          int64_t *out_id)
{
    enum store_err err = store_begin(c);
    sqlite3_stmt *s;
    int64_t id = 0;

    if (err != STORE_OK)
        return err;
    if ((s = STMT(c, q)) == NULL) {
        err = STORE_EIO;
        goto out;
    }
    if (a == NULL)
        sqlite3_bind_int64(s, 1, job_id);
    else
        sqlite3_bind_text(s, 1, a, -1, SQLITE_STATIC);
    sqlite3_bind_text(s, 2, b, -1, SQLITE_STATIC);
    sqlite3_bind_int64(s, 3, util_now_ms());
    if ((err = store_step_done(c, s, "grinding_insert")) != STORE_OK)
        goto out;
    id = store_last_id(c);
    if (settle != NULL)
        err = settle(ctx, c, id);
out:
    if (err != STORE_OK) {
        store_rollback(c);
        return err;
    }
    if ((err = store_commit(c)) == STORE_OK)
        *out_id = id;
    return err;
}

enum store_err store_grinding_put(struct store_conn *c, int64_t job_id,
                                  const char *request,
                                  store_grinding_settle_fn settle, void *ctx,
                                  int64_t *out_id)
{
    return put(c, Q_GRIND_INS, job_id, NULL, request, settle, ctx, out_id);
}

enum store_err store_grinding_fit_put(struct store_conn *c, const char *request,
                                      const char *job_ids,
                                      store_grinding_settle_fn settle,
                                      void *ctx, int64_t *out_id)
{
    return put(c, Q_GFIT_INS, 0, request, job_ids, settle, ctx, out_id);
}

/* Read a row through q (column 1: the job id, or the job ids of a fit). */
static enum store_err get(struct store_conn *c, enum store_q q, int64_t id,
                          struct store_grinding *out)
{
    sqlite3_stmt *s = STMT(c, q);
    struct store_grinding g;
    enum store_err err = STORE_OK;
    int rc;

    if (s == NULL)
        return STORE_EIO;
    memset(&g, 0, sizeof g);
    sqlite3_bind_int64(s, 1, id);
    rc = sqlite3_step(s);
    if (rc == SQLITE_ROW) {
        g.id = sqlite3_column_int64(s, 0);
        if (q == Q_GFIT_GET) {
            if (store_dup_col(s, 1, &g.job_ids) != 0)
                err = STORE_ENOMEM;
        } else {
            g.job_id = sqlite3_column_int64(s, 1);
        }
        store_copy_col(s, 2, g.state, sizeof g.state);
        if (store_dup_col(s, 3, &g.request) != 0 ||
            store_dup_col(s, 4, &g.kinetics) != 0 ||
            store_dup_col(s, 5, &g.error) != 0 || g.request == NULL)
            err = STORE_ENOMEM;
        g.created_at = sqlite3_column_int64(s, 6);
        g.finished_at = sqlite3_column_int64(s, 7);
    } else {
        err = rc == SQLITE_DONE ? STORE_ENOTFOUND
                                : store_map(c, rc, "grinding_get");
    }
    store_done(s);
    if (err != STORE_OK) {
        store_grinding_cleanup(&g);
        return err;
    }
    *out = g;
    return STORE_OK;
}

enum store_err store_grinding_get(struct store_conn *c, int64_t id,
                                  struct store_grinding *out)
{
    return get(c, Q_GRIND_GET, id, out);
}

enum store_err store_grinding_fit_get(struct store_conn *c, int64_t id,
                                      struct store_grinding *out)
{
    return get(c, Q_GFIT_GET, id, out);
}

enum store_err store_grinding_settle_tx(struct store_conn *c, int fit,
                                        int64_t id, const char *answer,
                                        const char *error)
{
    enum store_err err = store_in_tx(c, "store_grinding_settle_tx");
    sqlite3_stmt *s;

    if (err != STORE_OK)
        return err;
    if ((s = STMT(c, fit ? Q_GFIT_SETTLE : Q_GRIND_SETTLE)) == NULL)
        return STORE_EIO;
    sqlite3_bind_int64(s, 1, id);
    sqlite3_bind_text(s, 2, answer ? "done" : "failed", -1, SQLITE_STATIC);
    if (answer)
        sqlite3_bind_text(s, 3, answer, -1, SQLITE_STATIC);
    else
        sqlite3_bind_null(s, 3);
    if (error)
        sqlite3_bind_text(s, 4, error, -1, SQLITE_STATIC);
    else
        sqlite3_bind_null(s, 4);
    sqlite3_bind_int64(s, 5, util_now_ms());
    return store_step_done(c, s, "grinding_settle");
}

enum store_err store_grinding_pending(struct store_conn *c, int fit,
                                      int64_t job_id, int64_t **out_ids,
                                      size_t *out_n)
{
    sqlite3_stmt *s;

    if (job_id > 0)
        s = STMT(c, fit ? Q_GFIT_OF_JOB : Q_GRIND_OF_JOB);
    else
        s = STMT(c, fit ? Q_GFIT_PENDING : Q_GRIND_PENDING);
    if (s == NULL)
        return STORE_EIO;
    if (job_id > 0)
        sqlite3_bind_int64(s, 1, job_id);
    return store_ids(c, s, out_ids, out_n);
}

enum store_err store_grinding_list(struct store_conn *c, int limit,
                                   store_grinding_row_fn fn, void *ctx)
{
    sqlite3_stmt *s = STMT(c, Q_GRIND_LIST);
    enum store_err err = STORE_OK;
    int rc;

    if (s == NULL)
        return STORE_EIO;
    sqlite3_bind_int(s, 1, limit);
    while ((rc = sqlite3_step(s)) == SQLITE_ROW) {
        struct store_grinding_row r;
        memset(&r, 0, sizeof r);
        r.id = sqlite3_column_int64(s, 0);
        r.job_id = sqlite3_column_int64(s, 1);
        store_copy_col(s, 2, r.state, sizeof r.state);
        store_copy_col(s, 3, r.job_state, sizeof r.job_state);
        r.created_at = sqlite3_column_int64(s, 4);
        r.finished_at = sqlite3_column_int64(s, 5);
        if (fn(ctx, &r) != 0) {
            err = STORE_ENOMEM;
            break;
        }
    }
    if (err == STORE_OK && rc != SQLITE_DONE)
        err = store_map(c, rc, "grinding_list");
    store_done(s);
    return err;
}
