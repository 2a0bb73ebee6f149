/*
 * grinding_settle.c — see grinding_settle.h.
 *
 * Invariant: a row's answer is a pure function of its stored request and
 * its jobs' stored specs and results, written once, in the transaction
 * that made the last of its jobs final (or of its insert when they were
 * final already). So `millsim grind` / `millsim grind-fit` on the same
 * specs (one-thread DEM, the workers' canonical result) and the service
 * give the same numbers, and no reader sees every job done and the row
 * pending.
 *
 * How long the write lock is held: a kinetics row is one grind_run (well
 * under a millisecond for 30 classes and a few times); a fit is the
 * 13 x 13 start grid plus Levenberg–Marquardt, then the same once per
 * held-out condition, every step a grind_run per measurement. 8
 * measurements on 2 jobs took 643 ms (f_mat, x W_min) and 850 ms (with φ,
 * γ, β) at load 24 on the shared 2 cores (the "grinding fit N ... computed
 * in" log line gives it for every fit). The time grows with measurements
 * x conditions, so the largest fits (128 measurements, 16 conditions) can
 * hold the lock past other writers' busy timeout (--busy-timeout, 5 s):
 * those answer 503 and are retried; readers never wait (WAL).
 */
#include "grinding_settle.h"

#include <jansson.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "grinding_req.h"
#include "log.h"
#include "millsim/codec/grind_json.h"
#include "millsim/codec/jsonout.h"
#include "millsim/dem/millsim.h"
#include "millsim/grind/grind_fit.h"
#include "store_grinding.h"

/* The kinetics of a stored request on a done job: JSON text into *out, or
 * -1 with the reason in msg. */
static int grinding_settle_kinetics(const char *request,
                                    const struct store_job *job, char **out,
                                    char *msg, size_t len)
{
    struct grinding_req *r = malloc(sizeof *r);
    struct grind_report *rep = malloc(sizeof *rep);
    json_t *rq = json_loads(request, 0, NULL), *k = NULL;
    struct grind_mill mill;
    struct codec_error ce;
    int rc = -1;

    if (r == NULL || rep == NULL || rq == NULL ||
        grinding_req_decode(rq, r, &ce) != 0)
        snprintf(msg, len, "the stored request could not be read");
    else if (grinding_req_mill(job, &mill, msg, len) == 0 &&
             grind_run(&r->powder, &mill, r->times, r->ntimes, r->target, rep,
                       msg, len) == 0) {
        if ((k = grind_json_report(rep)) != NULL &&
            (*out = jsonout_dump(k, NULL)) != NULL)
            rc = 0;
        else
            snprintf(msg, len, "out of memory");
    }
    json_decref(k);
    json_decref(rq);
    free(r);
    free(rep);
    return rc;
}

enum store_err grinding_settle_row(void *ctx, struct store_conn *c, int64_t id)
{
    struct store_grinding g = {0};
    struct store_job job = {0};
    char msg[512] = "", *text = NULL;
    enum store_err err = store_grinding_get(c, id, &g);

    (void)ctx;
    if (err != STORE_OK || strcmp(g.state, "pending") != 0)
        goto out;
    err = store_job_get(c, g.job_id, 1, &job);
    if (err == STORE_ENOTFOUND) {
        snprintf(msg, sizeof msg, "the DEM job %lld no longer exists",
                 (long long)g.job_id);
        err = STORE_OK;
    } else if (err != STORE_OK || job.state == STORE_QUEUED ||
               job.state == STORE_RUNNING) {
        goto out;
    } else if (job.state != STORE_DONE) {
        snprintf(msg, sizeof msg, "the DEM job %lld %s%s%.400s",
                 (long long)job.id, store_state_name(job.state),
                 job.error ? ": " : "", job.error ? job.error : "");
    } else {
        (void)grinding_settle_kinetics(g.request, &job, &text, msg, sizeof msg);
    }
    err = store_grinding_settle_tx(c, 0, id, text, text ? NULL : msg);
out:
    free(text);
    store_job_cleanup(&job);
    store_grinding_cleanup(&g);
    return err == STORE_ENOTFOUND ? STORE_OK : err;
}

/* The measurements of a stored fit request (conditions: job ids) into
 * w->meas, their conditions indexing w->jobs; the count into *nmeas.
 * -1 with msg. */
static int grinding_settle_meas(const json_t *list, struct grinding_fit_work *w,
                                int *nmeas, char *msg, size_t len)
{
    size_t i;
    json_t *e;

    w->njobs = 0;
    json_array_foreach(list, i, e)
    {
        struct codec_error ce = {0};
        const json_t *cond = NULL;
        char path[48];
        snprintf(path, sizeof path, "measurements[%zu]", i);
        if (i >= GRIND_FIT_MAX_MEAS ||
            grind_json_measurement(e, path, &w->meas[i], &cond, &ce) != 0 ||
            !json_is_integer(cond) ||
            (w->meas[i].condition =
                 grinding_req_fit_cond(w, json_integer_value(cond))) < 0) {
            snprintf(msg, len, "the stored request: %s: %s", path,
                     ce.field[0] ? ce.message : "unreadable conditions");
            return -1;
        }
    }
    *nmeas = (int)json_array_size(list);
    return 0;
}

/* The fit of a stored request whose jobs are all done: its JSON text into
 * *out, or *out left NULL and the reason in msg. STORE_OK either way;
 * another error only when the store failed or memory ran out. */
static enum store_err grinding_settle_fit(struct store_conn *c, int64_t id,
                                          const char *request, char **out,
                                          char *msg, size_t len)
{
    struct grinding_fit_work *w = malloc(sizeof *w);
    struct grind_fit_result *fit = malloc(sizeof *fit);
    struct grind_fit_curves *cv = NULL;
    json_t *rq = json_loads(request, 0, NULL), *f = NULL;
    enum store_err err = STORE_OK;
    double t0 = ms_mono_s();
    int nmeas = 0;

    if (w == NULL || fit == NULL || rq == NULL) {
        snprintf(msg, len, "the stored request could not be read");
        goto out;
    }
    if (grinding_settle_meas(json_object_get(rq, "measurements"), w, &nmeas,
                             msg, len) != 0)
        goto out;
    struct grind_fit_params params;
    struct codec_error ce = {0};
    if (grind_json_fit_params(json_object_get(rq, "fit"), "fit", &params,
                              &ce) != 0) {
        snprintf(msg, len, "the stored request: %s: %s", ce.field, ce.message);
        goto out;
    }
    for (int k = 0; k < w->njobs; k++) {
        struct store_job job = {0};
        int bad;
        if ((err = store_job_get(c, w->jobs[k], 1, &job)) != STORE_OK)
            goto out;
        bad = grinding_req_mill(&job, &w->mills[k], msg, len);
        store_job_cleanup(&job);
        if (bad)
            goto out;
    }
    struct grind_fit_problem pr = {.nconditions = w->njobs,
                                   .mills = w->mills,
                                   .nmeas = nmeas,
                                   .meas = w->meas,
                                   .params = params};
    if (grind_fit_run(&pr, fit, msg, len) != 0)
        goto out;
    if ((cv = malloc(sizeof *cv)) == NULL) {
        err = STORE_ENOMEM;
        goto out;
    }
    if (grind_fit_curves(&pr, fit, cv, msg, len) != 0)
        goto out;
    if ((f = grind_json_fit(fit, &pr, cv)) == NULL ||
        (*out = jsonout_dump(f, NULL)) == NULL) {
        err = STORE_ENOMEM;
        goto out;
    }
    log_msg(LOG_INFO, "grinding",
            "grinding fit %lld: %d measurements, %d conditions, computed in "
            "%.1f ms",
            (long long)id, nmeas, w->njobs, 1e3 * (ms_mono_s() - t0));
out:
    json_decref(f);
    json_decref(rq);
    free(cv);
    free(fit);
    free(w);
    return err;
}

enum store_err grinding_settle_fit_row(void *ctx, struct store_conn *c,
                                       int64_t id)
{
    struct store_grinding g = {0};
    char msg[512] = "", *text = NULL;
    int pending = 0;
    enum store_err err = store_grinding_fit_get(c, id, &g);

    (void)ctx;
    if (err != STORE_OK || strcmp(g.state, "pending") != 0)
        goto out;
    if ((err = grinding_req_fit_scan(c, g.job_ids, &pending, NULL, msg,
                                     sizeof msg)) != STORE_OK)
        goto out;
    if (msg[0] == '\0' && pending)
        goto out;
    if (msg[0] == '\0' &&
        (err = grinding_settle_fit(c, id, g.request, &text, msg, sizeof msg)) !=
            STORE_OK)
        goto out;
    err = store_grinding_settle_tx(c, 1, id, text, text ? NULL : msg);
out:
    free(text);
    store_grinding_cleanup(&g);
    return err == STORE_ENOTFOUND ? STORE_OK : err;
}

/* The two kinds of row: index = the store's fit flag. */
static const store_grinding_settle_fn grinding_settle_kinds[2] = {
    grinding_settle_row, grinding_settle_fit_row};

enum store_err grinding_settle_job_final(void *ctx, struct store_conn *c,
                                         int64_t job_id, enum store_state state)
{
    enum store_err err = STORE_OK;

    (void)state; /* settling reads the jobs' states itself */
    for (int fit = 0; err == STORE_OK && fit < 2; fit++) {
        int64_t *ids = NULL;
        size_t n = 0;
        err = store_grinding_pending(c, fit, job_id, &ids, &n);
        for (size_t i = 0; err == STORE_OK && i < n; i++)
            err = grinding_settle_kinds[fit](ctx, c, ids[i]);
        free(ids);
    }
    return err;
}

/* One pending row for store_transact. */
struct grinding_settle_one {
    int fit;
    int64_t id;
};

static enum store_err grinding_settle_tx(void *ctx, struct store_conn *c)
{
    const struct grinding_settle_one *o = ctx;

    return grinding_settle_kinds[o->fit](NULL, c, o->id);
}

enum store_err grinding_settle_pending(struct store *st, size_t *out_checked)
{
    struct store_conn *c = store_acquire(st);
    enum store_err err = STORE_OK;
    size_t checked = 0;

    for (int fit = 0; err == STORE_OK && fit < 2; fit++) {
        int64_t *ids = NULL;
        size_t n = 0;
        err = store_grinding_pending(c, fit, 0, &ids, &n);
        for (size_t i = 0; err == STORE_OK && i < n; i++) {
            struct grinding_settle_one o = {fit, ids[i]};
            err = store_transact(c, grinding_settle_tx, &o);
        }
        checked += n;
        free(ids);
    }
    store_release(st, c);
    if (err == STORE_OK)
        *out_checked = checked;
    return err;
}
