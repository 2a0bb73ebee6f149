/*
 * store_jobs.c — the client's side of the jobs table: reading job rows
 * and spectra, submitting (live-spec reuse, Idempotency-Key replay, the
 * client-requested mark), sweeps, lists and cancellation. The rules are
 * those at the top of store.c; the workers' side is store_queue.c.
 */
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "millsim/dem/millsim.h"
#include "store.h"
#include "store_int.h"
#include "store_outputs.h"
#include "util.h"

static const char *const q_sql[Q_COUNT] = {
    [Q_JOB_GET] = "SELECT " STORE_JOB_COLS
                  "FROM jobs j LEFT JOIN results r ON r.job_id = j.id "
                  "WHERE j.id = ?1",
    [Q_JOB_SPECTRUM] = "SELECT j.state, r.spectrum FROM jobs j "
                       "LEFT JOIN results r ON r.job_id = j.id "
                       "WHERE j.id = ?1",
    [Q_FIND_LIVE] = "SELECT id, client_requested FROM jobs "
                    "WHERE spec_hash = ?1 "
                    "AND state IN ('queued', 'running', 'done')",
    [Q_IDEM_GET] = "SELECT fingerprint, job_id, outcome, created_at "
                   "FROM idempotency_keys WHERE principal = ?1 AND key = ?2",
    [Q_IDEM_DEL] = "DELETE FROM idempotency_keys "
                   "WHERE principal = ?1 AND key = ?2",
    [Q_IDEM_INS] = "INSERT INTO idempotency_keys(principal, key, "
                   "fingerprint, job_id, outcome, created_at) "
                   "VALUES (?1, ?2, ?3, ?4, ?5, ?6)",
    [Q_COUNT_QUEUED] = "SELECT count(*) FROM jobs WHERE state = 'queued'",
    [Q_JOB_INS] = "INSERT INTO jobs(state, mill, spec, spec_hash, "
                  "max_attempts, created_at, core_version, "
                  "client_requested, cost, owner, frames_bytes, "
                  "collisions_bytes) "
                  "VALUES ('queued', ?1, ?2, ?3, ?4, ?5, ?6, ?7, ?8, ?9, "
                  "?10, ?11)",
    [Q_MARK_CLIENT] = "UPDATE jobs SET client_requested = 1 "
                      "WHERE id = ?1 AND client_requested = 0",
    [Q_SWEEP_INS] = "INSERT INTO sweeps(mill, grid, created_at) "
                    "VALUES (?1, ?2, ?3)",
    [Q_SWEEP_JOB_INS] = "INSERT INTO sweep_jobs(sweep_id, idx, job_id) "
                        "VALUES (?1, ?2, ?3)",
    [Q_SWEEP_GET] = "SELECT id, mill, grid, created_at FROM sweeps "
                    "WHERE id = ?1",
    [Q_SWEEP_JOBS] = "SELECT " STORE_JOB_COLS
                     "FROM sweep_jobs s JOIN jobs j ON j.id = s.job_id "
                     "LEFT JOIN results r ON r.job_id = j.id "
                     "WHERE s.sweep_id = ?1 ORDER BY s.idx",
    [Q_SWEEP_LIST] =
        "SELECT s.id, s.mill, s.grid, s.created_at, count(*), "
        "sum(j.state = 'queued'), sum(j.state = 'running'), "
        "sum(j.state = 'done'), sum(j.state = 'failed'), "
        "sum(j.state = 'cancelled'), sum(coalesce(r.warnings, 0) > 0) "
        "FROM sweeps s JOIN sweep_jobs sj ON sj.sweep_id = s.id "
        "JOIN jobs j ON j.id = sj.job_id "
        "LEFT JOIN results r ON r.job_id = j.id "
        "WHERE s.id < ?1 GROUP BY s.id ORDER BY s.id DESC LIMIT ?2",
    [Q_LIST] = "SELECT " STORE_JOB_COLS
               "FROM jobs j LEFT JOIN results r ON r.job_id = j.id "
               "WHERE (?1 IS NULL OR j.state = ?1) "
               "AND (?2 IS NULL OR j.mill = ?2) AND j.id < ?3 "
               "AND (?5 IS NULL OR j.id IN (SELECT job_id FROM sweep_jobs "
               "WHERE sweep_id = ?5)) "
               "AND (?6 IS NULL OR (coalesce(r.warnings, 0) > 0) = ?6) "
               "ORDER BY j.id DESC LIMIT ?4",
    [Q_CANCEL_QUEUED] = "UPDATE jobs SET state = 'cancelled', "
                        "finished_at = ?2, row_version = row_version + 1 "
                        "WHERE id = ?1 AND state = 'queued'",
    [Q_CANCEL_RUNNING] = "UPDATE jobs SET cancel_requested = 1, "
                         "row_version = row_version + 1 "
                         "WHERE id = ?1 AND state = 'running'",
    [Q_STATE] = "SELECT state FROM jobs WHERE id = ?1",
    [Q_OWNER_COST] = "SELECT coalesce(sum(cost), 0) FROM jobs "
                     "WHERE state = 'queued' AND owner = ?1",
};

#define STMT(c, q) store_stmt((c), (q), q_sql[q])

/* ------------------------------------------------------------ job rows */

void store_job_cleanup(struct store_job *job)
{
    if (job == NULL)
        return;
    free(job->spec);
    free(job->error);
    free(job->result);
    job->spec = job->error = job->result = NULL;
}

enum store_err store_read_job(sqlite3_stmt *s, int with_result,
                              struct store_job *out)
{
    struct store_job job;

    memset(&job, 0, sizeof job);
    job.id = sqlite3_column_int64(s, 0);
    job.state = (enum store_state)store_state_parse(
        (const char *)sqlite3_column_text(s, 1));
    store_copy_col(s, 2, job.mill, sizeof job.mill);
    job.progress = sqlite3_column_double(s, 3);
    job.attempts = sqlite3_column_int(s, 4);
    job.cancel_requested = sqlite3_column_int(s, 5);
    job.created_at = sqlite3_column_int64(s, 6);
    job.started_at = sqlite3_column_int64(s, 7);
    job.finished_at = sqlite3_column_int64(s, 8);
    store_copy_col(s, 14, job.executor, sizeof job.executor);
    store_copy_col(s, 15, job.run_id, sizeof job.run_id);
    job.max_attempts = sqlite3_column_int(s, 16);
    job.cost = sqlite3_column_type(s, 17) == SQLITE_NULL
                   ? -1
                   : sqlite3_column_int64(s, 17);
    if (store_dup_col(s, 9, &job.spec) != 0 ||
        store_dup_col(s, 10, &job.error) != 0 ||
        (with_result && store_dup_col(s, 11, &job.result) != 0)) {
        store_job_cleanup(&job);
        return STORE_ENOMEM;
    }
    /* the log's summary: "events kept complete", or NULL (none) */
    if (sqlite3_column_type(s, 18) == SQLITE_TEXT) {
        long long ev, kept;
        int complete;
        if (sscanf((const char *)sqlite3_column_text(s, 18), "%lld %lld %d",
                   &ev, &kept, &complete) == 3) {
            job.has_coll_log = 1;
            job.coll_events = ev;
            job.coll_kept = kept;
            job.coll_complete = complete;
        }
    }
    job.outputs_removed_at = sqlite3_column_int64(s, 19);
    job.queue_position = sqlite3_column_int64(s, 12);
    job.warnings = sqlite3_column_int(s, 13);
    *out = job;
    return STORE_OK;
}

enum store_err store_job_get(struct store_conn *c, int64_t id, int with_result,
                             struct store_job *out)
{
    sqlite3_stmt *s = STMT(c, Q_JOB_GET);
    enum store_err err;
    int rc;

    if (s == NULL)
        return STORE_EIO;
    sqlite3_bind_int64(s, 1, id);
    rc = sqlite3_step(s);
    if (rc == SQLITE_ROW)
        err = store_read_job(s, with_result, out);
    else if (rc == SQLITE_DONE)
        err = STORE_ENOTFOUND;
    else
        err = store_map(c, rc, "job_get");
    store_done(s);
    return err;
}

enum store_err store_job_spectrum(struct store_conn *c, int64_t id,
                                  enum store_state *out_state,
                                  char **out_spectrum)
{
    sqlite3_stmt *s = STMT(c, Q_JOB_SPECTRUM);
    enum store_err err;
    int rc;

    if (s == NULL)
        return STORE_EIO;
    sqlite3_bind_int64(s, 1, id);
    rc = sqlite3_step(s);
    if (rc == SQLITE_ROW) {
        int st = store_state_parse((const char *)sqlite3_column_text(s, 0));
        *out_state = (enum store_state)st;
        if (st != STORE_DONE || sqlite3_column_type(s, 1) == SQLITE_NULL) {
            err = STORE_ECONFLICT;
        } else {
            char *sp = NULL;
            err = store_dup_col(s, 1, &sp) == 0 ? STORE_OK : STORE_ENOMEM;
            if (err == STORE_OK)
                *out_spectrum = sp;
        }
    } else if (rc == SQLITE_DONE) {
        err = STORE_ENOTFOUND;
    } else {
        err = store_map(c, rc, "job_spectrum");
    }
    store_done(s);
    return err;
}

enum store_err store_job_find_live(struct store_conn *c, const char *spec_hash,
                                   int64_t *out_id, int *out_client)
{
    sqlite3_stmt *s = STMT(c, Q_FIND_LIVE);
    enum store_err err;
    int rc;

    if (s == NULL)
        return STORE_EIO;
    sqlite3_bind_text(s, 1, spec_hash, -1, SQLITE_STATIC);
    rc = sqlite3_step(s);
    if (rc == SQLITE_ROW) {
        *out_id = sqlite3_column_int64(s, 0);
        if (out_client != NULL)
            *out_client = sqlite3_column_int(s, 1);
        err = STORE_OK;
    } else {
        err =
            rc == SQLITE_DONE ? STORE_ENOTFOUND : store_map(c, rc, "find_live");
    }
    store_done(s);
    return err;
}

static enum store_err store_count_queued(struct store_conn *c, long long *out)
{
    sqlite3_stmt *s = STMT(c, Q_COUNT_QUEUED);
    enum store_err err;
    int rc;

    if (s == NULL)
        return STORE_EIO;
    rc = sqlite3_step(s);
    if (rc == SQLITE_ROW) {
        *out = sqlite3_column_int64(s, 0);
        err = STORE_OK;
    } else {
        err = store_map(c, rc, "count_queued");
    }
    store_done(s);
    return err;
}

/* ------------------------------------------------------------- submit */

/* The cost of owner's queued jobs (inside the caller's transaction). */
static enum store_err store_owner_cost(struct store_conn *c, const char *owner,
                                       int64_t *out)
{
    sqlite3_stmt *s = STMT(c, Q_OWNER_COST);
    enum store_err err;
    int rc;

    if (s == NULL)
        return STORE_EIO;
    sqlite3_bind_text(s, 1, owner, -1, SQLITE_STATIC);
    rc = sqlite3_step(s);
    if (rc == SQLITE_ROW) {
        *out = sqlite3_column_int64(s, 0);
        err = STORE_OK;
    } else {
        err = store_map(c, rc, "owner_cost");
    }
    store_done(s);
    return err;
}

/* STORE_EQUOTA when adding cost to owner's queued jobs would pass the
 * charge's cap; *queued (may be NULL) caches the owner's sum within one
 * transaction (-1: not read yet). */
static enum store_err store_charge_check(struct store_conn *c,
                                         const struct store_charge *ch,
                                         int64_t cost, int64_t *queued)
{
    int64_t have = queued != NULL ? *queued : -1;
    enum store_err err;

    if (ch == NULL || ch->owner == NULL || ch->max_owner_cost <= 0)
        return STORE_OK;
    if (have < 0 && (err = store_owner_cost(c, ch->owner, &have)) != STORE_OK)
        return err;
    if (cost > 0 && (have > ch->max_owner_cost - cost))
        return STORE_EQUOTA;
    if (queued != NULL)
        *queued = have + (cost > 0 ? cost : 0);
    return STORE_OK;
}

/* Insert one queued job (inside the caller's transaction); cost < 0 is
 * not recorded, owner NULL charges nobody; out (NULL: none) is what its
 * frames and collision log are charged (store_outputs.h). */
static enum store_err store_insert_job(struct store_conn *c, const char *mill,
                                       const char *spec, const char *hash,
                                       int max_attempts, int client,
                                       int64_t cost, const char *owner,
                                       const int64_t *out, int64_t now,
                                       int64_t *out_id)
{
    sqlite3_stmt *s = STMT(c, Q_JOB_INS);
    enum store_err err;

    if (s == NULL)
        return STORE_EIO;
    sqlite3_bind_int64(s, 10, out ? out[0] : 0);
    sqlite3_bind_int64(s, 11, out ? out[1] : 0);
    if (cost >= 0)
        sqlite3_bind_int64(s, 8, cost);
    if (owner != NULL)
        sqlite3_bind_text(s, 9, owner, -1, SQLITE_STATIC);
    sqlite3_bind_text(s, 1, mill, -1, SQLITE_STATIC);
    sqlite3_bind_text(s, 2, spec, -1, SQLITE_STATIC);
    sqlite3_bind_text(s, 3, hash, -1, SQLITE_STATIC);
    sqlite3_bind_int(s, 4, max_attempts);
    sqlite3_bind_int64(s, 5, now);
    sqlite3_bind_text(s, 6, MS_VERSION, -1, SQLITE_STATIC);
    sqlite3_bind_int(s, 7, client ? 1 : 0);
    err = store_step_done(c, s, "job_insert");
    if (err == STORE_OK)
        *out_id = store_last_id(c);
    return err;
}

/* Record that a client asked for job id (inside the caller's
 * transaction; a no-op when it is recorded already). */
static enum store_err store_mark_client(struct store_conn *c, int64_t id)
{
    sqlite3_stmt *s = STMT(c, Q_MARK_CLIENT);

    if (s == NULL)
        return STORE_EIO;
    sqlite3_bind_int64(s, 1, id);
    return store_step_done(c, s, "mark_client");
}

/* idempotency_keys.outcome (schema/0013_outcomes.sql) of an outcome. */
static const char *store_outcome_name(enum store_outcome o)
{
    return o == STORE_EXISTING ? "existing" : "new";
}

/* The outcome of idempotency_keys.outcome text (the CHECK admits only
 * "new" and "existing"). */
static enum store_outcome store_outcome_parse(const char *name)
{
    return name != NULL && strcmp(name, "existing") == 0 ? STORE_EXISTING
                                                         : STORE_NEW;
}

/* Look up an idempotency record: STORE_OK with fields, ENOTFOUND, or an
 * error. An expired record is deleted and reported as ENOTFOUND. */
static enum store_err store_idem_get(struct store_conn *c,
                                     const struct store_submit *in, int64_t now,
                                     char fp[65], int64_t *job_id,
                                     enum store_outcome *outcome)
{
    sqlite3_stmt *s = STMT(c, Q_IDEM_GET);
    enum store_err err;
    int expired = 0;
    int rc;

    if (s == NULL)
        return STORE_EIO;
    sqlite3_bind_text(s, 1, in->idem_principal, -1, SQLITE_STATIC);
    sqlite3_bind_text(s, 2, in->idem_key, -1, SQLITE_STATIC);
    rc = sqlite3_step(s);
    if (rc == SQLITE_ROW) {
        store_copy_col(s, 0, fp, 65);
        *job_id = sqlite3_column_int64(s, 1);
        *outcome = store_outcome_parse((const char *)sqlite3_column_text(s, 2));
        expired = sqlite3_column_int64(s, 3) < now - in->idem_ttl_s * 1000;
        err = STORE_OK;
    } else {
        err =
            rc == SQLITE_DONE ? STORE_ENOTFOUND : store_map(c, rc, "idem_get");
    }
    store_done(s);
    if (err == STORE_OK && expired) {
        s = STMT(c, Q_IDEM_DEL);
        if (s == NULL)
            return STORE_EIO;
        sqlite3_bind_text(s, 1, in->idem_principal, -1, SQLITE_STATIC);
        sqlite3_bind_text(s, 2, in->idem_key, -1, SQLITE_STATIC);
        err = store_step_done(c, s, "idem_del");
        if (err == STORE_OK)
            err = STORE_ENOTFOUND;
    }
    return err;
}

static enum store_err store_idem_put(struct store_conn *c,
                                     const struct store_submit *in,
                                     int64_t job_id, enum store_outcome outcome,
                                     int64_t now)
{
    sqlite3_stmt *s = STMT(c, Q_IDEM_INS);

    if (s == NULL)
        return STORE_EIO;
    sqlite3_bind_text(s, 1, in->idem_principal, -1, SQLITE_STATIC);
    sqlite3_bind_text(s, 2, in->idem_key, -1, SQLITE_STATIC);
    sqlite3_bind_text(s, 3, in->spec_hash, -1, SQLITE_STATIC);
    sqlite3_bind_int64(s, 4, job_id);
    sqlite3_bind_text(s, 5, store_outcome_name(outcome), -1, SQLITE_STATIC);
    sqlite3_bind_int64(s, 6, now);
    return store_step_done(c, s, "idem_put");
}

/* The replay of an Idempotency-Key inside the submit transaction:
 * STORE_OK with *res filled, ENOTFOUND for no (live) record, ECONFLICT
 * for a key used with another spec. */
static enum store_err store_submit_replay(struct store_conn *c,
                                          const struct store_submit *in,
                                          int64_t now,
                                          struct store_submit_out *res)
{
    char fp[65];
    int64_t jid = 0;
    enum store_outcome outcome = STORE_NEW;
    enum store_err err = store_idem_get(c, in, now, fp, &jid, &outcome);

    if (err != STORE_OK)
        return err;
    if (strcmp(fp, in->spec_hash) != 0)
        return STORE_ECONFLICT;
    if (in->client && (err = store_mark_client(c, jid)) != STORE_OK)
        return err;
    res->id = jid;
    res->replayed = 1;
    res->outcome = outcome;
    return STORE_OK;
}

enum store_err store_job_submit(struct store_conn *c,
                                const struct store_submit *in,
                                struct store_submit_out *out)
{
    int64_t now = util_now_ms();
    struct store_submit_out res = {0};
    enum store_err err;
    long long queued = 0;
    int client = 0;

    if ((err = store_begin(c)) != STORE_OK)
        return err;
    if (in->idem_key != NULL) {
        err = store_submit_replay(c, in, now, &res);
        if (err == STORE_OK)
            goto commit;
        if (err != STORE_ENOTFOUND)
            goto out;
    }
    err = store_job_find_live(c, in->spec_hash, &res.id, &client);
    if (err == STORE_OK) {
        res.outcome = STORE_EXISTING;
        if (in->client && !client &&
            (err = store_mark_client(c, res.id)) != STORE_OK)
            goto out;
    } else if (err == STORE_ENOTFOUND) {
        struct store_charge ch = {.owner = in->owner,
                                  .max_owner_cost = in->max_owner_cost};

        if ((err = store_count_queued(c, &queued)) != STORE_OK)
            goto out;
        if (queued >= in->max_queue) {
            err = STORE_EFULL;
            goto out;
        }
        if ((err = store_charge_check(c, &ch, in->cost, NULL)) != STORE_OK)
            goto out;
        err = store_insert_job(c, in->mill, in->spec_json, in->spec_hash,
                               in->max_attempts, in->client, in->cost,
                               in->owner, in->out_bytes, now, &res.id);
        if (err != STORE_OK)
            goto out;
        /* the new row counts: the sums say whether it fits */
        if (in->out_bytes[0] + in->out_bytes[1] > 0 &&
            (err = store_outputs_check(c, in->owner, in->out_quota,
                                       in->out_over)) != STORE_OK)
            goto out;
        res.outcome = STORE_NEW;
    } else {
        goto out;
    }
    if (in->idem_key != NULL &&
        (err = store_idem_put(c, in, res.id, res.outcome, now)) != STORE_OK)
        goto out;
commit:
    if ((err = store_commit(c)) != STORE_OK)
        return err;
    *out = res;
    return STORE_OK;
out:
    store_rollback(c);
    return err;
}

/* ------------------------------------------------------------- sweeps */

/* Point i of a sweep: reuse the live job with its hash or insert a queued
 * one (counted in *queued and *fresh), then link it. */
struct store_sweep_tally {
    long long queued;   /* jobs queued, with the ones inserted so far */
    int64_t owner_cost; /* the owner's queued cost so far (-1: unread) */
    size_t fresh;       /* jobs inserted */
    int64_t out_bytes;  /* bytes of outputs the inserted jobs are charged */
};

static enum store_err store_sweep_point(
    struct store_conn *c, int64_t sweep_id, size_t i, const char *spec,
    const char *hash, const char *mill, int64_t cost, const int64_t *out,
    const struct store_charge *ch, long long max_queue, int max_attempts,
    int64_t now, struct store_sweep_tally *t, int64_t *job_id)
{
    enum store_err err = store_job_find_live(c, hash, job_id, NULL);
    sqlite3_stmt *s;

    if (err == STORE_ENOTFOUND) {
        if (t->queued + 1 > max_queue)
            return STORE_EFULL;
        if ((err = store_charge_check(c, ch, cost, &t->owner_cost)) != STORE_OK)
            return err;
        err = store_insert_job(c, mill, spec, hash, max_attempts, 0, cost,
                               ch ? ch->owner : NULL, out, now, job_id);
        t->queued++;
        t->fresh++;
        if (out != NULL)
            t->out_bytes += out[0] + out[1];
    }
    if (err != STORE_OK)
        return err;
    if ((s = STMT(c, Q_SWEEP_JOB_INS)) == NULL)
        return STORE_EIO;
    sqlite3_bind_int64(s, 1, sweep_id);
    sqlite3_bind_int64(s, 2, (sqlite3_int64)i);
    sqlite3_bind_int64(s, 3, *job_id);
    return store_step_done(c, s, "sweep_job_insert");
}

enum store_err store_sweep_create(
    struct store_conn *c, const char *mill, const char *grid_json, size_t n,
    const char *const *specs, const char *const *hashes,
    const char *const *mills, const int64_t *costs, const int64_t *out_bytes,
    const struct store_charge *charge, long long max_queue, int max_attempts,
    int64_t *out_sweep_id, int64_t *job_ids, size_t *out_new)
{
    int64_t now = util_now_ms();
    int64_t sweep_id = 0;
    struct store_sweep_tally t = {.queued = 0, .owner_cost = -1, .fresh = 0};
    enum store_err err;
    sqlite3_stmt *s;

    if ((err = store_begin(c)) != STORE_OK)
        return err;
    if ((err = store_count_queued(c, &t.queued)) != STORE_OK)
        goto out;
    if ((s = STMT(c, Q_SWEEP_INS)) == NULL) {
        err = STORE_EIO;
        goto out;
    }
    sqlite3_bind_text(s, 1, mill, -1, SQLITE_STATIC);
    sqlite3_bind_text(s, 2, grid_json, -1, SQLITE_STATIC);
    sqlite3_bind_int64(s, 3, now);
    if ((err = store_step_done(c, s, "sweep_insert")) != STORE_OK)
        goto out;
    sweep_id = store_last_id(c);
    for (size_t i = 0; i < n; i++) {
        err = store_sweep_point(c, sweep_id, i, specs[i], hashes[i], mills[i],
                                costs ? costs[i] : -1,
                                out_bytes ? &out_bytes[2 * i] : NULL, charge,
                                max_queue, max_attempts, now, &t, &job_ids[i]);
        if (err != STORE_OK)
            goto out;
    }
    if (t.out_bytes > 0 && charge != NULL &&
        (err = store_outputs_check(c, charge->owner, charge->out,
                                   charge->over)) != STORE_OK)
        goto out;
    if ((err = store_commit(c)) != STORE_OK)
        return err;
    *out_sweep_id = sweep_id;
    *out_new = t.fresh;
    return STORE_OK;
out:
    store_rollback(c);
    return err;
}

void store_sweep_cleanup(struct store_sweep *sw)
{
    if (sw != NULL) {
        free(sw->grid);
        sw->grid = NULL;
    }
}

/* Step s and hand each job row to fn (at most limit rows when limit >= 0;
 * *out_more = 1 when there were more). */
static enum store_err store_walk(struct store_conn *c, sqlite3_stmt *s,
                                 store_job_fn fn, void *ctx, int limit,
                                 int *out_more)
{
    enum store_err err = STORE_OK;
    int rows = 0;
    int rc;

    while ((rc = sqlite3_step(s)) == SQLITE_ROW) {
        struct store_job job;

        if (limit >= 0 && rows == limit) {
            if (out_more != NULL)
                *out_more = 1;
            break;
        }
        if ((err = store_read_job(s, 1, &job)) != STORE_OK)
            break;
        rows++;
        int stop = fn(ctx, &job);
        store_job_cleanup(&job);
        if (stop) {
            err = STORE_ENOMEM;
            break;
        }
    }
    if (rc != SQLITE_ROW && rc != SQLITE_DONE)
        err = store_map(c, rc, "walk");
    return err;
}

enum store_err store_sweep_get(struct store_conn *c, int64_t id,
                               struct store_sweep *out, store_job_fn fn,
                               void *ctx)
{
    sqlite3_stmt *s = STMT(c, Q_SWEEP_GET);
    struct store_sweep sw = {0};
    enum store_err err;
    int rc;

    if (s == NULL)
        return STORE_EIO;
    /* One read transaction, so the sweep and its jobs are one snapshot. */
    if ((err = store_begin_read(c)) != STORE_OK)
        return err;
    sqlite3_bind_int64(s, 1, id);
    rc = sqlite3_step(s);
    if (rc == SQLITE_ROW) {
        sw.id = sqlite3_column_int64(s, 0);
        store_copy_col(s, 1, sw.mill, sizeof sw.mill);
        sw.created_at = sqlite3_column_int64(s, 3);
        err = store_dup_col(s, 2, &sw.grid) == 0 ? STORE_OK : STORE_ENOMEM;
    } else {
        err =
            rc == SQLITE_DONE ? STORE_ENOTFOUND : store_map(c, rc, "sweep_get");
    }
    store_done(s);
    if (err != STORE_OK)
        goto out;
    if ((s = STMT(c, Q_SWEEP_JOBS)) == NULL) {
        err = STORE_EIO;
        goto out;
    }
    sqlite3_bind_int64(s, 1, id);
    err = store_walk(c, s, fn, ctx, -1, NULL);
    store_done(s);
out:
    store_rollback(c);
    if (err == STORE_OK)
        *out = sw;
    else
        store_sweep_cleanup(&sw);
    return err;
}

/* -------------------------------------------------------------- lists */

enum store_err store_job_list_where(struct store_conn *c,
                                    const struct store_job_filter *f,
                                    int64_t before_id, int limit,
                                    store_job_fn fn, void *ctx, int *out_more)
{
    sqlite3_stmt *s = STMT(c, Q_LIST);
    enum store_err err;
    int more = 0;

    if (s == NULL)
        return STORE_EIO;
    if (f->state >= 0)
        sqlite3_bind_text(s, 1, store_state_name((enum store_state)f->state),
                          -1, SQLITE_STATIC);
    if (f->mill != NULL)
        sqlite3_bind_text(s, 2, f->mill, -1, SQLITE_STATIC);
    sqlite3_bind_int64(s, 3, before_id > 0 ? before_id : INT64_MAX);
    sqlite3_bind_int(s, 4, limit + 1);
    if (f->sweep_id > 0)
        sqlite3_bind_int64(s, 5, f->sweep_id);
    if (f->warned >= 0)
        sqlite3_bind_int(s, 6, f->warned ? 1 : 0);
    err = store_walk(c, s, fn, ctx, limit, &more);
    store_done(s);
    if (err == STORE_OK)
        *out_more = more;
    return err;
}

enum store_err store_job_list(struct store_conn *c, int state, const char *mill,
                              int64_t before_id, int limit, store_job_fn fn,
                              void *ctx, int *out_more)
{
    struct store_job_filter f = {
        .state = state, .mill = mill, .sweep_id = 0, .warned = -1};

    return store_job_list_where(c, &f, before_id, limit, fn, ctx, out_more);
}

enum store_err store_sweep_list(struct store_conn *c, int64_t before_id,
                                int limit, store_sweep_fn fn, void *ctx,
                                int *out_more)
{
    sqlite3_stmt *s = STMT(c, Q_SWEEP_LIST);
    enum store_err err = STORE_OK;
    int rows = 0, more = 0, rc;

    if (s == NULL)
        return STORE_EIO;
    sqlite3_bind_int64(s, 1, before_id > 0 ? before_id : INT64_MAX);
    sqlite3_bind_int(s, 2, limit + 1);
    while ((rc = sqlite3_step(s)) == SQLITE_ROW) {
        struct store_sweep_row row;

        if (rows == limit) {
            more = 1;
            break;
        }
        memset(&row, 0, sizeof row);
        row.sweep.id = sqlite3_column_int64(s, 0);
        store_copy_col(s, 1, row.sweep.mill, sizeof row.sweep.mill);
        row.sweep.grid = (char *)sqlite3_column_text(s, 2);
        row.sweep.created_at = sqlite3_column_int64(s, 3);
        row.points = sqlite3_column_int(s, 4);
        for (int i = 0; i < STORE_NSTATES; i++)
            row.counts[i] = sqlite3_column_int64(s, 5 + i);
        row.warned = sqlite3_column_int(s, 5 + STORE_NSTATES);
        rows++;
        if (fn(ctx, &row) != 0) {
            err = STORE_ENOMEM;
            break;
        }
    }
    if (rc != SQLITE_ROW && rc != SQLITE_DONE)
        err = store_map(c, rc, "sweep_list");
    store_done(s);
    if (err == STORE_OK)
        *out_more = more;
    return err;
}

/* ------------------------------------------------------------- cancel */

static enum store_err store_state_of(struct store_conn *c, int64_t id,
                                     enum store_state *out)
{
    sqlite3_stmt *s = STMT(c, Q_STATE);
    enum store_err err;
    int rc;

    if (s == NULL)
        return STORE_EIO;
    sqlite3_bind_int64(s, 1, id);
    rc = sqlite3_step(s);
    if (rc == SQLITE_ROW) {
        *out = (enum store_state)store_state_parse(
            (const char *)sqlite3_column_text(s, 0));
        err = STORE_OK;
    } else {
        err = rc == SQLITE_DONE ? STORE_ENOTFOUND : store_map(c, rc, "state");
    }
    store_done(s);
    return err;
}

enum store_err store_update_job(struct store_conn *c, enum store_q q,
                                const char *sql, int64_t id, int64_t ms,
                                const char *text, int *changed)
{
    sqlite3_stmt *s = store_stmt(c, q, sql);
    enum store_err err;

    if (s == NULL)
        return STORE_EIO;
    sqlite3_bind_int64(s, 1, id);
    if (sqlite3_bind_parameter_count(s) >= 2)
        sqlite3_bind_int64(s, 2, ms);
    if (text != NULL)
        sqlite3_bind_text(s, 3, text, -1, SQLITE_STATIC);
    err = store_map(c, sqlite3_step(s), "update");
    if (changed != NULL)
        *changed = store_changes(c);
    store_done(s);
    return err;
}

enum store_err store_cancel_job_tx(struct store_conn *c, int64_t id,
                                   enum store_state *out_state)
{
    enum store_state st = STORE_QUEUED;
    enum store_err err;
    int changed = 0;

    if ((err = store_in_tx(c, "store_cancel_job_tx")) != STORE_OK ||
        (err = store_state_of(c, id, &st)) != STORE_OK)
        return err;
    if (st == STORE_QUEUED) {
        err = store_update_job(c, Q_CANCEL_QUEUED, q_sql[Q_CANCEL_QUEUED], id,
                               util_now_ms(), NULL, &changed);
        if (err == STORE_OK && changed)
            err = store_final(c, id, STORE_CANCELLED);
        st = STORE_CANCELLED;
    } else if (st == STORE_RUNNING) {
        err = store_update_job(c, Q_CANCEL_RUNNING, q_sql[Q_CANCEL_RUNNING], id,
                               0, NULL, &changed);
    } else {
        *out_state = st;
        return STORE_ECONFLICT;
    }
    if (err == STORE_OK)
        *out_state = st;
    return err;
}

enum store_err store_job_cancel(struct store_conn *c, int64_t id,
                                enum store_state *out_state)
{
    enum store_state st = STORE_QUEUED;
    enum store_err err;

    if ((err = store_begin(c)) != STORE_OK)
        return err;
    err = store_cancel_job_tx(c, id, &st);
    if (err == STORE_OK && (err = store_commit(c)) == STORE_OK) {
        *out_state = st;
        return STORE_OK;
    }
    store_rollback(c);
    if (err == STORE_ECONFLICT)
        *out_state = st; /* the state that refused it */
    return err;
}
