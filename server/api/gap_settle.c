/*
 * gap_settle.c — see gap_settle.h.
 *
 * How long the write lock is held: step 1 is a few indexed reads and at
 * most one UPDATE; the report worker's two transactions (the pending list,
 * the report's UPDATE) are as short. A report itself takes 33-79 ms for a
 * 12-condition power set and 1-2.5 min for a size set whose fit varies
 * the kinetics (docs/gap.md "What a diagnosis costs"); it holds no lock
 * and no connection while it is computed.
 */
#include "gap_settle.h"

#include <jansson.h>
#include <pthread.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "jobs.h"
#include "log.h"
#include "metrics.h"
#include "millsim/codec/codec.h"
#include "millsim/gap/gap.h"
#include "millsim/codec/gap_json.h"
#include "millsim/codec/jsonout.h"
#include "millsim/codec/warn_json.h"
#include "millsim/dem/millsim.h"
#include "store_gap.h"

/* The inputs of a report, rebuilt from what is stored. */
struct gap_settle_in {
    struct gap_set set;
    struct gap_opts opts;
    struct gap_plan plan;
    struct ms_result *res;
    size_t nres;
    char msg[512]; /* why no report can be made */
};

static void gap_settle_in_cleanup(struct gap_settle_in *in)
{
    gap_plan_cleanup(&in->plan);
    gap_set_cleanup(&in->set);
    free(in->res);
}

/* store_gap_result_fn: the result of run i. */
static int gap_settle_result(void *ctx, size_t run, int64_t job_id,
                             const char *body)
{
    struct gap_settle_in *in = ctx;
    json_t *o = json_loads(body, 0, NULL);
    int bad = o == NULL || run >= in->plan.n_runs ||
              codec_result_from_json(o, &in->res[run]) != 0;

    json_decref(o);
    if (bad) {
        snprintf(in->msg, sizeof in->msg,
                 "the result of job %lld is unreadable", (long long)job_id);
        return 1;
    }
    in->nres++;
    return 0;
}

/* Re-make the plan of d from its stored set and options and check it
 * against the runs' jobs. STORE_OK with in->msg "" when it matches, with
 * in->msg saying why when it cannot be used; else a store error. */
static enum store_err gap_settle_plan(struct store_conn *c,
                                      const struct store_gap_diag *d,
                                      const struct store_gap_runs *runs,
                                      struct gap_settle_in *in)
{
    struct store_gap_exp e = {0};
    struct codec_error ce;
    json_t *root = NULL, *oj = NULL;
    char omsg[256];
    enum store_err err = store_gap_exp_get(c, d->experiment_id, &e);

    if (err != STORE_OK)
        return err;
    root = json_loads(e.body, 0, NULL);
    oj = json_loads(d->options, 0, NULL);
    if (root == NULL || gap_json_set_from(root, &in->set, &ce) != 0)
        snprintf(in->msg, sizeof in->msg,
                 "experiment set %lld no longer validates: %s: %s",
                 (long long)e.id, root ? ce.field : "", root ? ce.message : "");
    else if (oj == NULL || gap_json_opts_from(oj, &in->opts, &ce) != 0)
        snprintf(in->msg, sizeof in->msg, "stored options unreadable");
    else if (gap_plan_make(&in->set, &in->opts, &in->plan, omsg, sizeof omsg) !=
             MS_OK)
        snprintf(in->msg, sizeof in->msg, "cannot plan: %s", omsg);
    else if (in->plan.n_runs != runs->n)
        snprintf(in->msg, sizeof in->msg,
                 "the gap method now plans %zu DEM runs for this set, the "
                 "diagnosis queued %zu; POST the diagnosis again",
                 in->plan.n_runs, runs->n);
    for (size_t i = 0; in->msg[0] == '\0' && i < in->plan.n_runs; i++) {
        char *json = NULL, hash[65];
        if (jobs_spec_encode(&in->plan.runs[i].spec, &json, hash) != 0) {
            err = STORE_ENOMEM;
            break;
        }
        free(json);
        if (strcmp(hash, runs->v[i].spec_hash) != 0)
            snprintf(in->msg, sizeof in->msg,
                     "run %zu no longer plans the spec of job %lld (the gap "
                     "method changed); POST the diagnosis again",
                     i, (long long)runs->v[i].job_id);
    }
    json_decref(root);
    json_decref(oj);
    store_gap_exp_cleanup(&e);
    return err;
}

/* The runs' warnings into the report (docs/gap.md#warnings): the entries
 * `millsim diagnose` gives, tagged by run index, with the distinct job ids
 * of those runs added here, where they are known. 0, or -1 when out of
 * memory. */
static int gap_settle_warnings(json_t *report, const struct gap_settle_in *in,
                               const struct store_gap_runs *runs)
{
    json_t *w = warn_json_results(in->res, in->plan.n_runs, "runs", "runs");
    json_t *e, *r;
    size_t i, j;

    if (w == NULL)
        return -1;
    json_array_foreach(w, i, e)
    {
        json_t *jobs = json_array(), *id, *have;
        json_array_foreach(json_object_get(e, "runs"), j, r)
        {
            json_int_t run = json_integer_value(r);
            size_t k;
            int seen = 0;
            if (run < 0 || (size_t)run >= runs->n)
                continue;
            id = json_integer((json_int_t)runs->v[run].job_id);
            json_array_foreach(jobs, k, have) seen |= json_equal(have, id);
            if (seen)
                json_decref(id);
            else
                json_array_append_new(jobs, id);
        }
        if (json_object_set_new(e, "jobs", jobs) != 0) {
            json_decref(w);
            return -1;
        }
    }
    return json_object_set_new(report, "warnings", w);
}

/*
 * The inputs of the report of diagnosis d, whose jobs are all done, read
 * from c: STORE_OK with in->msg "" when they are complete, with in->msg
 * saying why no report can be made otherwise; else a store error.
 */
static enum store_err gap_settle_inputs(struct store_conn *c,
                                        const struct store_gap_diag *d,
                                        const struct store_gap_runs *runs,
                                        struct gap_settle_in *in)
{
    enum store_err err = gap_settle_plan(c, d, runs, in);

    if (err != STORE_OK || in->msg[0] != '\0')
        return err;
    if ((in->res = calloc(in->plan.n_runs, sizeof *in->res)) == NULL)
        return STORE_ENOMEM;
    err = store_gap_diag_results(c, d->id, gap_settle_result, in);
    if (err == STORE_ECONFLICT) /* in->msg says which */
        return STORE_OK;
    if (err == STORE_OK && in->nres != in->plan.n_runs)
        snprintf(in->msg, sizeof in->msg, "%zu of %zu results found", in->nres,
                 in->plan.n_runs);
    return err;
}

static int gap_settle_unwanted(void *ctx); /* the report worker's, below */

/*
 * The report from complete inputs, touching no store: *out_report (its
 * JSON text) or, when it cannot be made, *out_error (why); both malloc'd.
 * *out_cause gets the cause's name for the log. 0; 1 when the report is
 * no longer wanted (gap_settle_unwanted said so: nothing to store); -1
 * when out of memory.
 */
static int gap_settle_compute(struct gap_settle_in *in,
                              const struct store_gap_runs *runs,
                              char **out_report, char **out_error,
                              const char **out_cause)
{
    struct gap_report rep = {0};
    char omsg[256];
    ms_err e;

    *out_cause = "none";
    if (in->msg[0] == '\0') {
        e = gap_diagnose_until(&in->set, &in->opts, &in->plan, in->res,
                               gap_settle_unwanted, NULL, &rep, omsg,
                               sizeof omsg);
        if (e == MS_ECANCELLED)
            return 1;
        if (e != MS_OK)
            snprintf(in->msg, sizeof in->msg, "diagnosis: %s", omsg);
        else {
            json_t *j = gap_json_report_to(&rep);
            if (j != NULL && gap_settle_warnings(j, in, runs) != 0) {
                json_decref(j);
                j = NULL;
            }
            *out_report = j ? jsonout_dump(j, NULL) : NULL;
            json_decref(j);
            if (rep.cause >= 0)
                *out_cause = gap_effect_name((enum gap_effect)rep.cause);
            if (*out_report == NULL) {
                gap_report_cleanup(&rep);
                return -1;
            }
        }
    }
    gap_report_cleanup(&rep);
    if (*out_report == NULL && (*out_error = strdup(in->msg)) == NULL)
        return -1;
    return 0;
}

/* The first failed or cancelled distinct job, and whether every distinct
 * job is done. */
static const struct store_gap_run *
gap_settle_scan(const struct store_gap_runs *runs, int *all_done)
{
    *all_done = runs->n > 0;
    for (size_t i = 0; i < runs->n; i++) {
        enum store_state s = runs->v[i].state;
        if (s == STORE_FAILED || s == STORE_CANCELLED)
            return &runs->v[i];
        if (s != STORE_DONE)
            *all_done = 0;
    }
    return NULL;
}

/* ----------------------------------------------------- report worker */

/*
 * The report worker: one thread that computes the reports of diagnoses
 * whose jobs are all done. wake says a pass is due (set under mu by
 * whoever finds such a diagnosis, and at start); busy says a pass is under
 * way, in_store that the thread is using the store (or the log);
 * computing and abandoned which report is computed and whether a DELETE
 * cancelled it (gap_settle_abandon); gap_settle_stop waits
 * until the thread has exited or is computing (busy, not in_store), and
 * after stop it never uses the store again. A report's computation itself
 * touches no store, so a stop does not wait for it: the thread is detached, the
 * diagnosis stays pending and the next start computes it again.
 */
static struct {
    pthread_mutex_t mu;
    pthread_cond_t cv;
    pthread_t thread;
    int started, stop, wake, busy, in_store, exited;
    int64_t computing; /* the diagnosis whose report is computed, or 0 */
    int abandoned;     /* a DELETE cancelled it meanwhile */
    struct store *st;
} g_rep = {.mu = PTHREAD_MUTEX_INITIALIZER, .cv = PTHREAD_COND_INITIALIZER};

/* gap_stop_fn (ctx unused): the report being computed is no longer
 * wanted, because the daemon stops or a DELETE cancelled its diagnosis. */
static int gap_settle_unwanted(void *ctx)
{
    int r;

    (void)ctx;
    pthread_mutex_lock(&g_rep.mu);
    r = g_rep.stop || g_rep.abandoned;
    pthread_mutex_unlock(&g_rep.mu);
    return r;
}

/* Which report the worker computes (0: none), a fresh abandoned flag. */
static void gap_settle_computing(int64_t id)
{
    pthread_mutex_lock(&g_rep.mu);
    g_rep.computing = id;
    g_rep.abandoned = 0;
    pthread_mutex_unlock(&g_rep.mu);
}

void gap_settle_abandon(int64_t diag_id)
{
    pthread_mutex_lock(&g_rep.mu);
    if (diag_id != 0 && g_rep.computing == diag_id)
        g_rep.abandoned = 1;
    pthread_mutex_unlock(&g_rep.mu);
}

static void gap_settle_wake(void)
{
    pthread_mutex_lock(&g_rep.mu);
    g_rep.wake = 1;
    pthread_cond_broadcast(&g_rep.cv);
    pthread_mutex_unlock(&g_rep.mu);
}

/* Before the worker uses the store: 1, or 0 once stopping. */
static int gap_settle_enter(void)
{
    int ok;

    pthread_mutex_lock(&g_rep.mu);
    ok = !g_rep.stop;
    g_rep.in_store = ok;
    pthread_mutex_unlock(&g_rep.mu);
    return ok;
}

static void gap_settle_leave(void)
{
    pthread_mutex_lock(&g_rep.mu);
    g_rep.in_store = 0;
    pthread_cond_broadcast(&g_rep.cv);
    pthread_mutex_unlock(&g_rep.mu);
}

/* The outcome of one report, stored by gap_settle_store. */
struct gap_settle_out {
    int64_t id;
    const char *report, *error;
};

/* store_tx_fn: store a report (or why there is none) unless the
 * diagnosis stopped being pending meanwhile (a DELETE cancelled it). */
static enum store_err gap_settle_store(void *ctx, struct store_conn *c)
{
    const struct gap_settle_out *o = ctx;

    return store_gap_diag_settle_tx(
        c, o->id, o->report ? STORE_GAP_DONE : STORE_GAP_FAILED, o->report,
        o->error);
}

/*
 * Compute and store the report of pending diagnosis id if its jobs are
 * all done: read its inputs, compute outside any transaction and without
 * a connection, then store the outcome in one short transaction. 0, or -1
 * once stopping (nothing stored, the diagnosis stays pending).
 */
static int gap_settle_one_report(int64_t id)
{
    struct store_gap_diag d = {0};
    struct store_gap_runs runs = {0};
    struct gap_settle_in in = {0};
    struct gap_settle_out o = {.id = id};
    struct store_conn *c;
    char *report = NULL, *error = NULL;
    const char *cause = "none";
    int all_done = 0, ret = 0, computed = 0;
    double t0;
    enum store_err err;

    if (!gap_settle_enter())
        return -1;
    c = store_acquire(g_rep.st);
    err = store_gap_diag_get(c, id, &d, &runs);
    if (err == STORE_OK && d.state == STORE_GAP_PENDING &&
        gap_settle_scan(&runs, &all_done) == NULL && all_done) {
        err = gap_settle_inputs(c, &d, &runs, &in);
        computed = err == STORE_OK;
    }
    store_release(g_rep.st, c);
    gap_settle_leave();
    if (err != STORE_OK && err != STORE_ENOTFOUND)
        log_msg(LOG_WARN, "diagnosis",
                "diagnosis %lld: cannot read its inputs: %s (retried at the "
                "next finished diagnosis or start)",
                (long long)id, store_strerror(err));
    if (!computed)
        goto out;
    log_msg(LOG_INFO, "diagnosis", "diagnosis %lld: computing its report",
            (long long)id);
    t0 = ms_mono_s();
    metrics_report_computing(1, 0.0);
    gap_settle_computing(id);
    int cret = gap_settle_compute(&in, &runs, &report, &error, &cause);
    gap_settle_computing(0);
    metrics_report_computing(-1, cret == 0 ? ms_mono_s() - t0 : -1.0);
    if (cret > 0) {
        /* Cancelled, or the daemon stops: then say nothing (the stop has
         * logged that this diagnosis stays pending) and touch nothing. */
        if (gap_settle_enter())
            log_msg(LOG_INFO, "diagnosis",
                    "diagnosis %lld: report abandoned after %.1f ms: "
                    "cancelled",
                    (long long)id, 1e3 * (ms_mono_s() - t0));
        gap_settle_leave();
        goto out;
    }
    if (cret != 0) {
        log_msg(LOG_WARN, "diagnosis",
                "diagnosis %lld: out of memory computing its report (retried "
                "at the next finished diagnosis or start)",
                (long long)id);
        goto out;
    }
    if (!gap_settle_enter()) {
        ret = -1;
        goto out;
    }
    o.report = report;
    o.error = error;
    c = store_acquire(g_rep.st);
    err = store_transact(c, gap_settle_store, &o);
    store_release(g_rep.st, c);
    if (err != STORE_OK)
        log_msg(LOG_WARN, "diagnosis",
                "diagnosis %lld: cannot store its report: %s (computed again "
                "at the next start)",
                (long long)id, store_strerror(err));
    else
        log_msg(LOG_INFO, "diagnosis",
                "diagnosis %lld: %zu runs, cause %s, computed in %.1f ms%s%s",
                (long long)id, in.plan.n_runs, cause, 1e3 * (ms_mono_s() - t0),
                error ? "; failed: " : "", error ? error : "");
    gap_settle_leave();
out:
    free(report);
    free(error);
    gap_settle_in_cleanup(&in);
    store_gap_runs_cleanup(&runs);
    store_gap_diag_cleanup(&d);
    return ret;
}

/* store_tx_fn: the diagnoses whose report is due into
 * *(struct gap_settle_ids *). */
struct gap_settle_ids {
    int64_t *v;
    size_t n;
};
static enum store_err gap_settle_list(void *ctx, struct store_conn *c)
{
    struct gap_settle_ids *ids = ctx;

    return store_gap_diag_ready(c, &ids->v, &ids->n);
}

/*
 * One pass over the diagnoses whose jobs are all done (one query; those
 * still waiting for a job are not read). The list is read in a write
 * transaction: it starts only after the transaction that woke the worker
 * (a job-final hook, a diagnosis's insert) has committed, so it sees that
 * transaction's diagnosis.
 */
static void gap_settle_pass(void)
{
    struct gap_settle_ids ids = {0};
    struct store_conn *c;
    enum store_err err;

    if (!gap_settle_enter())
        return;
    c = store_acquire(g_rep.st);
    err = store_transact(c, gap_settle_list, &ids);
    store_release(g_rep.st, c);
    gap_settle_leave();
    if (err != STORE_OK)
        log_msg(LOG_WARN, "diagnosis",
                "cannot list the diagnoses due a report: %s (retried at the "
                "next finished diagnosis or start)",
                store_strerror(err));
    for (size_t i = 0; err == STORE_OK && i < ids.n; i++)
        if (gap_settle_one_report(ids.v[i]) != 0)
            break;
    free(ids.v);
}

static void *gap_settle_main(void *arg)
{
    (void)arg;
    pthread_mutex_lock(&g_rep.mu);
    while (!g_rep.stop) {
        if (!g_rep.wake) {
            pthread_cond_wait(&g_rep.cv, &g_rep.mu);
            continue;
        }
        g_rep.wake = 0;
        g_rep.busy = 1;
        pthread_mutex_unlock(&g_rep.mu);
        gap_settle_pass();
        pthread_mutex_lock(&g_rep.mu);
        g_rep.busy = 0;
    }
    g_rep.exited = 1;
    pthread_cond_broadcast(&g_rep.cv);
    pthread_mutex_unlock(&g_rep.mu);
    return NULL;
}

/* ------------------------------------------------------------ settle */

enum store_err gap_settle_tx(void *ctx, struct store_conn *c, int64_t diag_id)
{
    struct store_gap_diag d = {0};
    struct store_gap_runs runs = {0};
    const struct store_gap_run *bad;
    int all_done = 0;
    enum store_err err = store_gap_diag_get(c, diag_id, &d, &runs);

    (void)ctx;
    if (err != STORE_OK)
        return err == STORE_ENOTFOUND ? STORE_OK : err;
    if (d.state != STORE_GAP_PENDING)
        goto out;
    if ((bad = gap_settle_scan(&runs, &all_done)) != NULL) {
        char why[512];
        snprintf(why, sizeof why, "job %lld %s%s%.400s", (long long)bad->job_id,
                 store_state_name(bad->state), bad->error ? ": " : "",
                 bad->error ? bad->error : "");
        err = store_gap_diag_settle_tx(c, d.id, STORE_GAP_FAILED, NULL, why);
    } else if (all_done)
        gap_settle_wake(); /* its pass begins after this commit */
out:
    store_gap_runs_cleanup(&runs);
    store_gap_diag_cleanup(&d);
    return err;
}

enum store_err gap_settle_job_final(void *ctx, struct store_conn *c,
                                    int64_t job_id, enum store_state state)
{
    int64_t *ids = NULL;
    size_t n = 0;
    enum store_err err = store_gap_diag_pending_of_job_tx(c, job_id, &ids, &n);

    (void)state; /* settling reads every run's state itself */
    for (size_t i = 0; err == STORE_OK && i < n; i++)
        err = gap_settle_tx(ctx, c, ids[i]);
    free(ids);
    return err;
}

/* store_tx_fn: settle the diagnosis *ctx. */
static enum store_err gap_settle_one(void *ctx, struct store_conn *c)
{
    return gap_settle_tx(NULL, c, *(const int64_t *)ctx);
}

enum store_err gap_settle_start(struct store *st, size_t *out_checked)
{
    struct store_conn *c = store_acquire(st);
    int64_t *ids = NULL;
    size_t n = 0;
    enum store_err err = store_gap_diag_pending(c, &ids, &n);

    for (size_t i = 0; err == STORE_OK && i < n; i++)
        err = store_transact(c, gap_settle_one, &ids[i]);
    store_release(st, c);
    free(ids);
    if (err != STORE_OK)
        return err;
    *out_checked = n;
    pthread_mutex_lock(&g_rep.mu);
    g_rep.st = st;
    g_rep.stop = g_rep.exited = g_rep.busy = g_rep.in_store = 0;
    g_rep.wake = 1; /* the pending diagnoses whose jobs are all done */
    if (pthread_create(&g_rep.thread, NULL, gap_settle_main, NULL) != 0)
        err = STORE_ENOMEM;
    else
        g_rep.started = 1;
    pthread_mutex_unlock(&g_rep.mu);
    return err;
}

void gap_settle_stop(void)
{
    pthread_mutex_lock(&g_rep.mu);
    if (!g_rep.started) {
        pthread_mutex_unlock(&g_rep.mu);
        return;
    }
    g_rep.stop = 1;
    pthread_cond_broadcast(&g_rep.cv);
    while (!g_rep.exited && (g_rep.in_store || !g_rep.busy))
        pthread_cond_wait(&g_rep.cv, &g_rep.mu);
    g_rep.started = 0;
    if (g_rep.exited) {
        pthread_mutex_unlock(&g_rep.mu);
        pthread_join(g_rep.thread, NULL);
        return;
    }
    /* computing a report: it will find stop set and touch no store */
    pthread_detach(g_rep.thread);
    pthread_mutex_unlock(&g_rep.mu);
    log_msg(LOG_INFO, "diagnosis",
            "stopped while a report was being computed: its diagnosis stays "
            "pending and is computed again at the next start");
}
