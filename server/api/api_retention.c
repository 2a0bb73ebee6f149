/*
 * api_retention.c — the retention sweeper (--retain-outputs DAYS; issue
 * 19, item 4; docs/service.md#retention): a module without routes whose
 * start hook starts one thread and whose stop hook stops it. It lives with
 * the API modules because a job whose outputs it removed must leave the
 * cache of rendered jobs (job_view.h), which is theirs.
 *
 * Invariant: the sweeper only deletes through store_outputs_expire, one
 * job per transaction, and only outputs of jobs that are done or failed
 * and ended more than DAYS ago; meshes are never deleted (a mesh is an
 * input a spec names, bounded by the mesh quotas, and a finished job's
 * spec may be resubmitted). Each removal is logged; the job keeps
 * outputs_removed_at, which the job object and the output routes (410
 * outputs-removed) show.
 */
#include <pthread.h>
#include <stdint.h>
#include <stdio.h>
#include <time.h>

#include "app.h"
#include "config.h"
#include "job_view.h"
#include "log.h"
#include "router.h"
#include "store.h"
#include "store_outputs.h"
#include "util.h"

/* Jobs one pass removes at most before it lets the others have the
 * database's write lock again (each is its own transaction anyway). */
#define RETENTION_BATCH 64

static struct {
    pthread_mutex_t mu;
    pthread_cond_t cv;
    pthread_t thread;
    int started, stop;
    struct app *app;
    double period_s;
} g_ret = {.mu = PTHREAD_MUTEX_INITIALIZER};

/* One pass: remove the outputs of up to RETENTION_BATCH expired jobs. */
static void retention_pass(struct app *app)
{
    double days = app->cfg->retain_outputs_days;
    int64_t cutoff = util_now_ms() - (int64_t)(days * 86400e3);
    struct store_conn *c = store_acquire(app->store);

    for (int k = 0; k < RETENTION_BATCH; k++) {
        int64_t id = 0;
        long long bytes = 0;
        enum store_err e = store_outputs_expire(c, cutoff, &id, &bytes);

        if (e != STORE_OK) {
            if (e != STORE_ENOTFOUND)
                log_msg(LOG_WARN, "retention",
                        "could not remove expired outputs: %s (retried in "
                        "%.3g s)",
                        store_strerror(e), g_ret.period_s);
            break;
        }
        job_view_cache_drop(id);
        log_msg(LOG_INFO, "retention",
                "job %lld: frames and collision log removed (%lld bytes; "
                "--retain-outputs %g)",
                (long long)id, bytes, days);
    }
    store_release(app->store, c);
}

static void *retention_main(void *arg)
{
    struct app *app = arg;

    pthread_mutex_lock(&g_ret.mu);
    while (!g_ret.stop) {
        struct timespec until;
        clock_gettime(CLOCK_MONOTONIC, &until);
        long long ns = (long long)(g_ret.period_s * 1e9);
        until.tv_sec += (time_t)(ns / 1000000000LL);
        until.tv_nsec += (long)(ns % 1000000000LL);
        if (until.tv_nsec >= 1000000000L) {
            until.tv_sec++;
            until.tv_nsec -= 1000000000L;
        }
        while (!g_ret.stop &&
               pthread_cond_timedwait(&g_ret.cv, &g_ret.mu, &until) == 0)
            ;
        if (g_ret.stop)
            break;
        pthread_mutex_unlock(&g_ret.mu);
        retention_pass(app);
        pthread_mutex_lock(&g_ret.mu);
    }
    pthread_mutex_unlock(&g_ret.mu);
    return NULL;
}

static int retention_start(struct app *app, char *err, size_t errlen)
{
    pthread_condattr_t ca;
    double days = app->cfg->retain_outputs_days;

    if (!(days > 0))
        return 0; /* keep forever */
    /* a tenth of the retention, within [0.2 s, 60 s]: outputs go within
     * about 10 % of their time, and an idle daemon scans once a minute */
    g_ret.period_s = days * 86400.0 / 10.0;
    if (g_ret.period_s < 0.2)
        g_ret.period_s = 0.2;
    if (g_ret.period_s > 60.0)
        g_ret.period_s = 60.0;
    pthread_condattr_init(&ca);
    pthread_condattr_setclock(&ca, CLOCK_MONOTONIC);
    pthread_cond_init(&g_ret.cv, &ca);
    pthread_condattr_destroy(&ca);
    g_ret.app = app;
    g_ret.stop = 0;
    if (pthread_create(&g_ret.thread, NULL, retention_main, app) != 0) {
        snprintf(err, errlen, "cannot start the retention sweeper");
        pthread_cond_destroy(&g_ret.cv);
        return -1;
    }
    g_ret.started = 1;
    log_msg(LOG_INFO, "retention",
            "outputs of jobs ended more than %g days ago are removed "
            "(checked every %.3g s)",
            days, g_ret.period_s);
    return 0;
}

static void retention_stop(void)
{
    if (!g_ret.started)
        return;
    pthread_mutex_lock(&g_ret.mu);
    g_ret.stop = 1;
    pthread_cond_signal(&g_ret.cv);
    pthread_mutex_unlock(&g_ret.mu);
    pthread_join(g_ret.thread, NULL);
    pthread_cond_destroy(&g_ret.cv);
    g_ret.started = 0;
}

const struct route_module api_retention = {
    .name = "retention",
    .routes = NULL,
    .count = 0,
    .start = retention_start,
    .stop = retention_stop,
};
