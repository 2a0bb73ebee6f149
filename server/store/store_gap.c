/*
 * store_gap.c — see store_gap.h. The rules are those at the top of
 * store.c: constant SQL with bound values, cached statements, one
 * BEGIN IMMEDIATE transaction per state change (or the caller's, for the
 * _tx functions), out-params written only on success.
 */
#include "store_gap.h"

#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "store_int.h"
#include "util.h"

static const char *const q_sql[Q_COUNT] = {
    [Q_EXP_GET] = "SELECT name, body, n_measurements, n_conditions, "
                  "created_at FROM experiments WHERE id = ?1",
    [Q_EXP_FIND] = "SELECT id FROM experiments WHERE body_hash = ?1",
    [Q_EXP_INS] = "INSERT INTO experiments (name, body, body_hash, "
                  "n_measurements, n_conditions, created_at) "
                  "VALUES (?1, ?2, ?3, ?4, ?5, ?6)",
    [Q_EXP_DIAGS] = "SELECT id FROM diagnoses WHERE experiment_id = ?1 "
                    "ORDER BY id DESC LIMIT ?2",
    [Q_EXP_LIST] = "SELECT id, name, n_measurements, n_conditions, "
                   "created_at FROM experiments WHERE ?1 = 0 OR id < ?1 "
                   "ORDER BY id DESC LIMIT ?2",
    [Q_DIAG_GET] = "SELECT experiment_id, options, state, report, error, "
                   "created_at, finished_at FROM diagnoses WHERE id = ?1",
    [Q_DIAG_RUNS] = "SELECT dj.job_id, dj.condition, dj.kind, dj.value, "
                    "j.state, j.spec_hash, j.error "
                    "FROM diagnosis_jobs dj JOIN jobs j ON j.id = dj.job_id "
                    "WHERE dj.diagnosis_id = ?1 ORDER BY dj.run_index",
    [Q_DIAG_RESULTS] = "SELECT dj.run_index, dj.job_id, r.body "
                       "FROM diagnosis_jobs dj "
                       "JOIN results r ON r.job_id = dj.job_id "
                       "WHERE dj.diagnosis_id = ?1 ORDER BY dj.run_index",
    [Q_DIAG_SETTLE] = "UPDATE diagnoses SET state = ?2, report = ?3, "
                      "error = ?4, finished_at = ?5 "
                      "WHERE id = ?1 AND state = 'pending'",
    [Q_DIAG_FIND] =
        "SELECT d.id FROM diagnoses d WHERE d.experiment_id = ?1 "
        "AND d.options = ?2 AND d.state IN ('pending', 'done') "
        "AND NOT EXISTS (SELECT 1 FROM diagnosis_jobs dj "
        "JOIN jobs j ON j.id = dj.job_id WHERE dj.diagnosis_id = d.id "
        "AND j.state IN ('failed', 'cancelled')) ORDER BY d.id DESC LIMIT 1",
    [Q_DIAG_INS] = "INSERT INTO diagnoses (experiment_id, options, "
                   "created_at) VALUES (?1, ?2, ?3)",
    [Q_DIAG_JOB_INS] = "INSERT INTO diagnosis_jobs (diagnosis_id, "
                       "run_index, job_id, condition, kind, value) "
                       "VALUES (?1, ?2, ?3, ?4, ?5, ?6)",
    /* The API state of a pending diagnosis comes from its distinct jobs. */
    [Q_DIAG_LIST] =
        "WITH d AS (SELECT d.id, d.experiment_id, d.state, d.created_at, "
        "  d.finished_at, d.error, json_extract(d.report, '$.cause') AS cause, "
        "  json_extract(d.report, '$.holdout.shrink') AS shrink, "
        "  (SELECT COUNT(DISTINCT job_id) FROM diagnosis_jobs "
        "   WHERE diagnosis_id = d.id) AS total, "
        "  (SELECT COUNT(DISTINCT dj.job_id) FROM diagnosis_jobs dj "
        "   JOIN jobs j ON j.id = dj.job_id WHERE dj.diagnosis_id = d.id "
        "   AND j.state = 'done') AS done, "
        "  (SELECT COUNT(DISTINCT dj.job_id) FROM diagnosis_jobs dj "
        "   JOIN jobs j ON j.id = dj.job_id WHERE dj.diagnosis_id = d.id "
        "   AND j.state = 'running') AS running "
        "  FROM diagnoses d WHERE (?1 = 0 OR d.experiment_id = ?1) "
        "  AND (?2 = 0 OR d.id < ?2)), "
        "s AS (SELECT *, CASE WHEN state <> 'pending' THEN state "
        "  WHEN running + done > 0 THEN 'running' ELSE 'queued' END AS api "
        "  FROM d) "
        "SELECT id, experiment_id, api, created_at, finished_at, error, cause, "
        "shrink, total, done FROM s WHERE ?3 IS NULL OR api = ?3 "
        "ORDER BY id DESC LIMIT ?4",
    [Q_DIAG_OF_JOB] = "SELECT DISTINCT dj.diagnosis_id FROM diagnosis_jobs dj "
                      "JOIN diagnoses d ON d.id = dj.diagnosis_id "
                      "WHERE dj.job_id = ?1 AND d.state = 'pending' "
                      "ORDER BY 1",
    [Q_DIAG_PENDING] = "SELECT id FROM diagnoses WHERE state = 'pending' "
                       "ORDER BY id",
    /* The pending diagnoses with at least one job and every job done:
     * those whose report is due (a failed or cancelled job fails its
     * diagnosis in the transaction that ends the job). */
    [Q_DIAG_READY] = "SELECT d.id FROM diagnoses d WHERE d.state = 'pending' "
                     "AND EXISTS (SELECT 1 FROM diagnosis_jobs dj "
                     "  WHERE dj.diagnosis_id = d.id) "
                     "AND NOT EXISTS (SELECT 1 FROM diagnosis_jobs dj "
                     "  JOIN jobs j ON j.id = dj.job_id "
                     "  WHERE dj.diagnosis_id = d.id AND j.state <> 'done') "
                     "ORDER BY d.id",
    [Q_DIAG_CANCEL] = "UPDATE diagnoses SET state = 'cancelled', "
                      "finished_at = ?2 WHERE id = ?1 AND state = 'pending'",
    /* The unfinished jobs of diagnosis ?1 and whether anyone else wants
     * them: a client, a sweep, or another pending diagnosis. */
    [Q_DIAG_CANCEL_JOBS] =
        "SELECT DISTINCT j.id, (j.client_requested = 1 "
        "  OR EXISTS (SELECT 1 FROM sweep_jobs s WHERE s.job_id = j.id) "
        "  OR EXISTS (SELECT 1 FROM diagnosis_jobs o "
        "    JOIN diagnoses od ON od.id = o.diagnosis_id "
        "    WHERE o.job_id = j.id AND od.id <> ?1 "
        "    AND od.state = 'pending')) AS wanted "
        "FROM diagnosis_jobs dj JOIN jobs j ON j.id = dj.job_id "
        "WHERE dj.diagnosis_id = ?1 AND j.state IN ('queued', 'running') "
        "ORDER BY j.id",
};

#define STMT(c, q) store_stmt((c), (q), q_sql[q])

static const char *const gap_state_names[STORE_GAP_NSTATES] = {
    "pending", "done", "failed", "cancelled"};

const char *store_gap_state_name(enum store_gap_state s)
{
    return (unsigned)s < STORE_GAP_NSTATES ? gap_state_names[s] : NULL;
}

static enum store_gap_state store_gap_state_parse(const unsigned char *name)
{
    for (int i = 0; i < STORE_GAP_NSTATES; i++)
        if (name != NULL && strcmp((const char *)name, gap_state_names[i]) == 0)
            return (enum store_gap_state)i;
    return STORE_GAP_FAILED; /* the CHECK constraint allows no other */
}

/* ------------------------------------------------------ experiments */

void store_gap_exp_cleanup(struct store_gap_exp *e)
{
    if (e == NULL)
        return;
    free(e->name);
    free(e->body);
    memset(e, 0, sizeof *e);
}

enum store_err store_gap_exp_get(struct store_conn *c, int64_t id,
                                 struct store_gap_exp *out)
{
    sqlite3_stmt *s = STMT(c, Q_EXP_GET);
    struct store_gap_exp e = {0};
    enum store_err err;
    int rc;

    if (s == NULL)
        return STORE_EIO;
    sqlite3_bind_int64(s, 1, id);
    rc = sqlite3_step(s);
    if (rc == SQLITE_ROW) {
        e.id = id;
        e.n_measurements = sqlite3_column_int64(s, 2);
        e.n_conditions = sqlite3_column_int64(s, 3);
        e.created_at = sqlite3_column_int64(s, 4);
        err = store_dup_col(s, 0, &e.name) == 0 &&
                      store_dup_col(s, 1, &e.body) == 0 && e.body != NULL
                  ? STORE_OK
                  : STORE_ENOMEM;
    } else {
        err = rc == SQLITE_DONE ? STORE_ENOTFOUND : store_map(c, rc, "exp_get");
    }
    store_done(s);
    if (err != STORE_OK) {
        store_gap_exp_cleanup(&e);
        return err;
    }
    *out = e;
    return STORE_OK;
}

enum store_err store_gap_exp_put(struct store_conn *c, const char *name,
                                 const char *body, const char *hash,
                                 size_t n_measurements, size_t n_conditions,
                                 int64_t *out_id, int *out_existing)
{
    sqlite3_stmt *s;
    enum store_err err;
    int64_t id = 0;
    int existing = 0, rc;

    if ((err = store_begin(c)) != STORE_OK)
        return err;
    if ((s = STMT(c, Q_EXP_FIND)) == NULL) {
        err = STORE_EIO;
        goto out;
    }
    sqlite3_bind_text(s, 1, hash, -1, SQLITE_STATIC);
    rc = sqlite3_step(s);
    if (rc == SQLITE_ROW) {
        id = sqlite3_column_int64(s, 0);
        existing = 1;
    }
    err = rc == SQLITE_ROW ? STORE_OK : store_map(c, rc, "exp_find");
    store_done(s);
    if (err != STORE_OK || existing)
        goto out;
    if ((s = STMT(c, Q_EXP_INS)) == NULL) {
        err = STORE_EIO;
        goto out;
    }
    sqlite3_bind_text(s, 1, name, -1, SQLITE_STATIC);
    sqlite3_bind_text(s, 2, body, -1, SQLITE_STATIC);
    sqlite3_bind_text(s, 3, hash, -1, SQLITE_STATIC);
    sqlite3_bind_int64(s, 4, (sqlite3_int64)n_measurements);
    sqlite3_bind_int64(s, 5, (sqlite3_int64)n_conditions);
    sqlite3_bind_int64(s, 6, util_now_ms());
    if ((err = store_step_done(c, s, "exp_insert")) != STORE_OK)
        goto out;
    id = store_last_id(c);
    if ((err = store_commit(c)) != STORE_OK)
        return err;
    *out_id = id;
    *out_existing = 0;
    return STORE_OK;
out:
    store_rollback(c); /* read-only when the set was stored already */
    if (err == STORE_OK) {
        *out_id = id;
        *out_existing = existing;
    }
    return err;
}

enum store_err store_gap_exp_diagnoses(struct store_conn *c, int64_t exp_id,
                                       size_t max, int64_t *ids, size_t *out_n)
{
    sqlite3_stmt *s = STMT(c, Q_EXP_DIAGS);
    enum store_err err = STORE_OK;
    size_t n = 0;
    int rc;

    if (s == NULL)
        return STORE_EIO;
    sqlite3_bind_int64(s, 1, exp_id);
    sqlite3_bind_int64(s, 2, (sqlite3_int64)max);
    while ((rc = sqlite3_step(s)) == SQLITE_ROW && n < max)
        ids[n++] = sqlite3_column_int64(s, 0);
    if (rc != SQLITE_ROW && rc != SQLITE_DONE)
        err = store_map(c, rc, "exp_diagnoses");
    store_done(s);
    if (err == STORE_OK)
        *out_n = n;
    return err;
}

/* Step a list statement whose LIMIT is limit + 1: at most limit rows to
 * row(), *out_more when there was one more. */
static enum store_err store_gap_page(struct store_conn *c, sqlite3_stmt *s,
                                     int limit,
                                     int (*row)(sqlite3_stmt *s, void *ctx),
                                     void *ctx, int *out_more)
{
    enum store_err err = STORE_OK;
    int n = 0, more = 0, rc;

    while ((rc = sqlite3_step(s)) == SQLITE_ROW) {
        if (n == limit) {
            more = 1;
            rc = SQLITE_DONE;
            break;
        }
        n++;
        if (row(s, ctx) != 0) {
            err = STORE_ENOMEM;
            break;
        }
    }
    if (err == STORE_OK && rc != SQLITE_DONE)
        err = store_map(c, rc, "list");
    store_done(s);
    if (err == STORE_OK)
        *out_more = more;
    return err;
}

struct store_gap_exp_walk {
    store_gap_exp_fn fn;
    void *ctx;
};

static int store_gap_exp_row(sqlite3_stmt *s, void *ctx)
{
    struct store_gap_exp_walk *w = ctx;
    const unsigned char *name = sqlite3_column_text(s, 1);
    struct store_gap_exp_row r = {
        .id = sqlite3_column_int64(s, 0),
        .name = name ? (const char *)name : "",
        .n_measurements = sqlite3_column_int64(s, 2),
        .n_conditions = sqlite3_column_int64(s, 3),
        .created_at = sqlite3_column_int64(s, 4),
    };
    return w->fn(w->ctx, &r);
}

enum store_err store_gap_exp_list(struct store_conn *c, int64_t before,
                                  int limit, store_gap_exp_fn fn, void *ctx,
                                  int *out_more)
{
    sqlite3_stmt *s = STMT(c, Q_EXP_LIST);
    struct store_gap_exp_walk w = {fn, ctx};

    if (s == NULL)
        return STORE_EIO;
    sqlite3_bind_int64(s, 1, before);
    sqlite3_bind_int64(s, 2, (sqlite3_int64)limit + 1);
    return store_gap_page(c, s, limit, store_gap_exp_row, &w, out_more);
}

/* -------------------------------------------------------- diagnoses */

void store_gap_diag_cleanup(struct store_gap_diag *d)
{
    if (d == NULL)
        return;
    free(d->options);
    free(d->report);
    free(d->error);
    memset(d, 0, sizeof *d);
}

void store_gap_runs_cleanup(struct store_gap_runs *r)
{
    if (r == NULL)
        return;
    for (size_t i = 0; i < r->n; i++)
        free(r->v[i].error);
    free(r->v);
    r->v = NULL;
    r->n = 0;
}

static enum store_err store_gap_diag_row(struct store_conn *c, int64_t id,
                                         struct store_gap_diag *out)
{
    sqlite3_stmt *s = STMT(c, Q_DIAG_GET);
    struct store_gap_diag d = {0};
    enum store_err err;
    int rc;

    if (s == NULL)
        return STORE_EIO;
    sqlite3_bind_int64(s, 1, id);
    rc = sqlite3_step(s);
    if (rc == SQLITE_ROW) {
        d.id = id;
        d.experiment_id = sqlite3_column_int64(s, 0);
        d.state = store_gap_state_parse(sqlite3_column_text(s, 2));
        d.created_at = sqlite3_column_int64(s, 5);
        d.finished_at = sqlite3_column_int64(s, 6);
        err = store_dup_col(s, 1, &d.options) == 0 && d.options != NULL &&
                      store_dup_col(s, 3, &d.report) == 0 &&
                      store_dup_col(s, 4, &d.error) == 0
                  ? STORE_OK
                  : STORE_ENOMEM;
    } else {
        err =
            rc == SQLITE_DONE ? STORE_ENOTFOUND : store_map(c, rc, "diag_get");
    }
    store_done(s);
    if (err != STORE_OK) {
        store_gap_diag_cleanup(&d);
        return err;
    }
    *out = d;
    return STORE_OK;
}

/* Read the current row of Q_DIAG_RUNS into *x. */
static enum store_err store_gap_run_read(sqlite3_stmt *s,
                                         struct store_gap_run *x)
{
    int st = store_state_parse((const char *)sqlite3_column_text(s, 4));

    memset(x, 0, sizeof *x);
    x->job_id = sqlite3_column_int64(s, 0);
    x->condition = sqlite3_column_int64(s, 1);
    store_copy_col(s, 2, x->kind, sizeof x->kind);
    x->value = sqlite3_column_double(s, 3);
    x->state = st < 0 ? STORE_FAILED : (enum store_state)st;
    store_copy_col(s, 5, x->spec_hash, sizeof x->spec_hash);
    return store_dup_col(s, 6, &x->error) == 0 ? STORE_OK : STORE_ENOMEM;
}

static enum store_err store_gap_runs_read(struct store_conn *c, int64_t id,
                                          struct store_gap_runs *out)
{
    sqlite3_stmt *s = STMT(c, Q_DIAG_RUNS);
    struct store_gap_runs r = {0};
    size_t cap = 0;
    enum store_err err = STORE_OK;
    int rc;

    if (s == NULL)
        return STORE_EIO;
    sqlite3_bind_int64(s, 1, id);
    while ((rc = sqlite3_step(s)) == SQLITE_ROW) {
        if (r.n == cap) {
            size_t ncap = cap ? 2 * cap : 64;
            struct store_gap_run *v = realloc(r.v, ncap * sizeof *v);
            if (v == NULL) {
                err = STORE_ENOMEM;
                break;
            }
            r.v = v;
            cap = ncap;
        }
        err = store_gap_run_read(s, &r.v[r.n]);
        r.n++;
        if (err != STORE_OK)
            break;
    }
    if (err == STORE_OK && rc != SQLITE_DONE)
        err = store_map(c, rc, "diag_runs");
    store_done(s);
    if (err != STORE_OK) {
        store_gap_runs_cleanup(&r);
        return err;
    }
    *out = r;
    return STORE_OK;
}

enum store_err store_gap_diag_get(struct store_conn *c, int64_t id,
                                  struct store_gap_diag *out,
                                  struct store_gap_runs *runs)
{
    struct store_gap_diag d = {0};
    struct store_gap_runs r = {0};
    int own = sqlite3_get_autocommit(c->db); /* else: the caller's snapshot */
    enum store_err err = own ? store_begin_read(c) : STORE_OK;

    if (err != STORE_OK)
        return err;
    err = store_gap_diag_row(c, id, &d);
    if (err == STORE_OK && runs != NULL)
        err = store_gap_runs_read(c, id, &r);
    if (own)
        store_rollback(c);
    if (err != STORE_OK) {
        store_gap_diag_cleanup(&d);
        return err;
    }
    *out = d;
    if (runs != NULL)
        *runs = r;
    return STORE_OK;
}

enum store_err store_gap_diag_results(struct store_conn *c, int64_t id,
                                      store_gap_result_fn fn, void *ctx)
{
    sqlite3_stmt *s = STMT(c, Q_DIAG_RESULTS);
    enum store_err err = STORE_OK;
    int rc;

    if (s == NULL)
        return STORE_EIO;
    sqlite3_bind_int64(s, 1, id);
    while ((rc = sqlite3_step(s)) == SQLITE_ROW) {
        const unsigned char *body = sqlite3_column_text(s, 2);
        if (fn(ctx, (size_t)sqlite3_column_int64(s, 0),
               sqlite3_column_int64(s, 1),
               body ? (const char *)body : "") != 0) {
            err = STORE_ECONFLICT;
            break;
        }
    }
    if (err == STORE_OK && rc != SQLITE_DONE)
        err = store_map(c, rc, "diag_results");
    store_done(s);
    return err;
}

enum store_err store_gap_diag_find(struct store_conn *c, int64_t exp_id,
                                   const char *options, int64_t *out_id)
{
    sqlite3_stmt *s = STMT(c, Q_DIAG_FIND);
    enum store_err err;
    int rc;

    if (s == NULL)
        return STORE_EIO;
    sqlite3_bind_int64(s, 1, exp_id);
    sqlite3_bind_text(s, 2, options, -1, SQLITE_STATIC);
    rc = sqlite3_step(s);
    if (rc == SQLITE_ROW) {
        *out_id = sqlite3_column_int64(s, 0);
        err = STORE_OK;
    } else {
        err =
            rc == SQLITE_DONE ? STORE_ENOTFOUND : store_map(c, rc, "diag_find");
    }
    store_done(s);
    return err;
}

enum store_err store_gap_diag_create(struct store_conn *c, int64_t exp_id,
                                     const char *options,
                                     const struct store_gap_link *links,
                                     size_t n, store_gap_settle_fn settle,
                                     void *ctx, int64_t *out_id)
{
    sqlite3_stmt *s;
    enum store_err err;
    int64_t id;

    if ((err = store_begin(c)) != STORE_OK)
        return err;
    if ((s = STMT(c, Q_DIAG_INS)) == NULL) {
        err = STORE_EIO;
        goto out;
    }
    sqlite3_bind_int64(s, 1, exp_id);
    sqlite3_bind_text(s, 2, options, -1, SQLITE_STATIC);
    sqlite3_bind_int64(s, 3, util_now_ms());
    if ((err = store_step_done(c, s, "diag_insert")) != STORE_OK)
        goto out;
    id = store_last_id(c);
    for (size_t i = 0; i < n; i++) {
        if ((s = STMT(c, Q_DIAG_JOB_INS)) == NULL) {
            err = STORE_EIO;
            goto out;
        }
        sqlite3_bind_int64(s, 1, id);
        sqlite3_bind_int64(s, 2, (sqlite3_int64)i);
        sqlite3_bind_int64(s, 3, links[i].job_id);
        sqlite3_bind_int64(s, 4, links[i].condition);
        sqlite3_bind_text(s, 5, links[i].kind, -1, SQLITE_STATIC);
        sqlite3_bind_double(s, 6, links[i].value);
        if ((err = store_step_done(c, s, "diag_job_insert")) != STORE_OK)
            goto out;
    }
    if (settle != NULL && (err = settle(ctx, c, id)) != STORE_OK)
        goto out;
    if ((err = store_commit(c)) != STORE_OK)
        return err;
    *out_id = id;
    return STORE_OK;
out:
    store_rollback(c);
    return err;
}

enum store_err store_gap_diag_settle_tx(struct store_conn *c, int64_t id,
                                        enum store_gap_state state,
                                        const char *report, const char *error)
{
    enum store_err err = store_in_tx(c, "store_gap_diag_settle_tx");
    sqlite3_stmt *s;

    if (err != STORE_OK)
        return err;
    if ((s = STMT(c, Q_DIAG_SETTLE)) == NULL)
        return STORE_EIO;
    sqlite3_bind_int64(s, 1, id);
    sqlite3_bind_text(s, 2, store_gap_state_name(state), -1, SQLITE_STATIC);
    sqlite3_bind_text(s, 3, report, -1, SQLITE_STATIC);
    sqlite3_bind_text(s, 4, error, -1, SQLITE_STATIC);
    sqlite3_bind_int64(s, 5, util_now_ms());
    return store_step_done(c, s, "diag_settle");
}

enum store_err store_gap_diag_pending_of_job_tx(struct store_conn *c,
                                                int64_t job_id,
                                                int64_t **out_ids,
                                                size_t *out_n)
{
    enum store_err err = store_in_tx(c, "store_gap_diag_pending_of_job_tx");
    sqlite3_stmt *s;

    if (err != STORE_OK)
        return err;
    if ((s = STMT(c, Q_DIAG_OF_JOB)) == NULL)
        return STORE_EIO;
    sqlite3_bind_int64(s, 1, job_id);
    return store_ids(c, s, out_ids, out_n);
}

enum store_err store_gap_diag_pending(struct store_conn *c, int64_t **out_ids,
                                      size_t *out_n)
{
    return store_ids(c, STMT(c, Q_DIAG_PENDING), out_ids, out_n);
}

enum store_err store_gap_diag_ready(struct store_conn *c, int64_t **out_ids,
                                    size_t *out_n)
{
    return store_ids(c, STMT(c, Q_DIAG_READY), out_ids, out_n);
}

/* ------------------------------------------------------------ cancel */

void store_gap_cancel_cleanup(struct store_gap_cancel *x)
{
    if (x == NULL)
        return;
    free(x->cancelled);
    free(x->stopping);
    free(x->kept);
    memset(x, 0, sizeof *x);
}

/* The unfinished jobs of diagnosis id, split into those someone else
 * wants (kept) and the others (mine); both malloc'd. */
static enum store_err store_gap_cancel_jobs(struct store_conn *c, int64_t id,
                                            int64_t **mine, size_t *nmine,
                                            int64_t **kept, size_t *nkept)
{
    sqlite3_stmt *s = STMT(c, Q_DIAG_CANCEL_JOBS);
    size_t n = 0;
    int64_t *v = NULL;
    int *wanted = NULL;
    enum store_err err = STORE_OK;
    int rc;

    if (s == NULL)
        return STORE_EIO;
    sqlite3_bind_int64(s, 1, id);
    while ((rc = sqlite3_step(s)) == SQLITE_ROW) {
        int64_t *nv = realloc(v, (n + 1) * sizeof *nv);
        int *nw = nv ? realloc(wanted, (n + 1) * sizeof *nw) : NULL;
        if (nv != NULL)
            v = nv;
        if (nw == NULL) {
            err = STORE_ENOMEM;
            break;
        }
        wanted = nw;
        v[n] = sqlite3_column_int64(s, 0);
        wanted[n++] = sqlite3_column_int(s, 1);
    }
    if (err == STORE_OK && rc != SQLITE_DONE)
        err = store_map(c, rc, "diag_cancel_jobs");
    store_done(s);
    *mine = *kept = NULL;
    *nmine = *nkept = 0;
    if (err == STORE_OK && n > 0) {
        *mine = malloc(n * sizeof **mine);
        *kept = malloc(n * sizeof **kept);
        if (*mine == NULL || *kept == NULL)
            err = STORE_ENOMEM;
        for (size_t i = 0; err == STORE_OK && i < n; i++) {
            if (wanted[i])
                (*kept)[(*nkept)++] = v[i];
            else
                (*mine)[(*nmine)++] = v[i];
        }
    }
    free(v);
    free(wanted);
    return err;
}

/* Inside the cancel transaction: cancel each job of mine. */
static enum store_err store_gap_cancel_mine(struct store_conn *c,
                                            const int64_t *mine, size_t n,
                                            struct store_gap_cancel *x)
{
    x->cancelled = malloc((n ? n : 1) * sizeof *x->cancelled);
    x->stopping = malloc((n ? n : 1) * sizeof *x->stopping);
    if (x->cancelled == NULL || x->stopping == NULL)
        return STORE_ENOMEM;
    for (size_t i = 0; i < n; i++) {
        enum store_state st = STORE_QUEUED;
        enum store_err err = store_cancel_job_tx(c, mine[i], &st);

        if (err != STORE_OK)
            return err;
        if (st == STORE_RUNNING)
            x->stopping[x->nstopping++] = mine[i];
        else
            x->cancelled[x->ncancelled++] = mine[i];
    }
    return STORE_OK;
}

enum store_err store_gap_diag_cancel(struct store_conn *c, int64_t id,
                                     struct store_gap_cancel *out)
{
    struct store_gap_cancel x = {0};
    struct store_gap_diag d = {0};
    int64_t *mine = NULL;
    size_t nmine = 0;
    sqlite3_stmt *s;
    enum store_err err;

    if ((err = store_begin(c)) != STORE_OK)
        return err;
    if ((err = store_gap_diag_row(c, id, &d)) != STORE_OK)
        goto out;
    if (d.state != STORE_GAP_PENDING) {
        out->state = d.state;
        err = STORE_ECONFLICT;
        goto out;
    }
    if ((err = store_gap_cancel_jobs(c, id, &mine, &nmine, &x.kept,
                                     &x.nkept)) != STORE_OK)
        goto out;
    if ((s = STMT(c, Q_DIAG_CANCEL)) == NULL) {
        err = STORE_EIO;
        goto out;
    }
    sqlite3_bind_int64(s, 1, id);
    sqlite3_bind_int64(s, 2, util_now_ms());
    if ((err = store_step_done(c, s, "diag_cancel")) != STORE_OK ||
        (err = store_gap_cancel_mine(c, mine, nmine, &x)) != STORE_OK)
        goto out;
    if ((err = store_commit(c)) == STORE_OK) {
        x.state = STORE_GAP_CANCELLED;
        *out = x;
        memset(&x, 0, sizeof x);
    }
out:
    store_rollback(c);
    store_gap_diag_cleanup(&d);
    store_gap_cancel_cleanup(&x);
    free(mine);
    return err;
}

/* ------------------------------------------------------------ lists */

struct store_gap_diag_walk {
    store_gap_diag_fn fn;
    void *ctx;
};

static const char *store_gap_text(sqlite3_stmt *s, int col)
{
    return (const char *)sqlite3_column_text(s, col);
}

static int store_gap_diag_list_row(sqlite3_stmt *s, void *ctx)
{
    struct store_gap_diag_walk *w = ctx;
    const char *state = store_gap_text(s, 2);
    struct store_gap_diag_row r = {
        .id = sqlite3_column_int64(s, 0),
        .experiment_id = sqlite3_column_int64(s, 1),
        .state = state ? state : "queued",
        .created_at = sqlite3_column_int64(s, 3),
        .finished_at = sqlite3_column_int64(s, 4),
        .error = store_gap_text(s, 5),
        .cause = store_gap_text(s, 6),
        .shrink = sqlite3_column_type(s, 7) == SQLITE_NULL
                      ? NAN
                      : sqlite3_column_double(s, 7),
        .jobs_total = sqlite3_column_int64(s, 8),
        .jobs_done = sqlite3_column_int64(s, 9),
    };
    return w->fn(w->ctx, &r);
}

enum store_err store_gap_diag_list(struct store_conn *c, int64_t exp_id,
                                   const char *state, int64_t before, int limit,
                                   store_gap_diag_fn fn, void *ctx,
                                   int *out_more)
{
    sqlite3_stmt *s = STMT(c, Q_DIAG_LIST);
    struct store_gap_diag_walk w = {fn, ctx};

    if (s == NULL)
        return STORE_EIO;
    sqlite3_bind_int64(s, 1, exp_id);
    sqlite3_bind_int64(s, 2, before);
    if (state != NULL)
        sqlite3_bind_text(s, 3, state, -1, SQLITE_STATIC);
    sqlite3_bind_int64(s, 4, (sqlite3_int64)limit + 1);
    return store_gap_page(c, s, limit, store_gap_diag_list_row, &w, out_more);
}
