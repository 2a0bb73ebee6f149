/*
 * executor_local.c — the local executor (executor.h): a fixed pool of
 * --workers DEM worker threads in this process.
 *
 * Each worker owns a database connection and loops: claim the oldest
 * queued job (BEGIN IMMEDIATE, store_job_claim), run it with job_run()
 * (millsim_job: the run every door makes), store its outcome. Idle workers
 * sleep on a condition variable and are woken by the doorbell (ring, called
 * after every insert), so a job submitted to an idle pool starts within
 * milliseconds. The database stays the queue: a ring with nothing to claim is
 * harmless.
 *
 * Wake-up protocol (no lost wake-ups, no polling): a worker reads the
 * doorbell counter 'bell' under the mutex *before* it tries to claim; if
 * the claim finds nothing it sleeps until 'bell' differs from what it read.
 * A submit that commits after the worker's claim attempt necessarily rings
 * after the worker read 'bell', so the worker wakes and claims it. A
 * 30 s timed wait backs this up (e.g. a job inserted by another process).
 *
 * Cancellation: the progress callback of ms_run() returns nonzero when
 * the job's cancel flag (cancel, or cancel_requested read back from the
 * database every ~0.5 s with the progress) or the stop flag is set;
 * ms_run() then returns within milliseconds.
 *
 * Stop protocol: stop sets 'stopping', raises every slot's stop flag (the
 * progress callback sees it within progress_interval_s) and broadcasts; a
 * job interrupted that way goes back to queued.
 *
 * Finishing protocol: a job's end is one store call — store_job_finish
 * (result + done), store_job_fail, store_job_cancelled or
 * store_job_requeue — whose one transaction also runs the job-final hooks
 * the modules registered at start (store_on_final), so a worker knows
 * nothing of the modules and what they write commits with the job's state
 * or not at all. Any failure of that write (a busy, full or failing
 * database, a hook's error) is retried by the workers' one policy for
 * store writes (job_retry.h: 0.1 s doubling to 30 s, no budget; logged
 * every 30 s) while the worker keeps the outcome in memory
 * and claims nothing else; job_done is logged and counted only once it
 * committed. If the daemon stops first, the row stays running and the
 * next start requeues it (store_recover) and runs it again.
 */
#include <errno.h>
#include <pthread.h>
#include <stdatomic.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include "app.h"
#include "config.h"
#include "executor.h"
#include "job_collisions.h"
#include "job_frames.h"
#include "job_mesh.h"
#include "job_retry.h"
#include "log.h"
#include "metrics.h"
#include "millsim/codec/codec.h"
#include "millsim/codec/jsonout.h"
#include "millsim/dem/millsim.h"
#include "millsim/job/job_run.h"
#include "store.h"
#include "store_collisions.h"
#include "store_frames.h"
#include "util.h"

#define LOCAL_PROGRESS_DB_S 0.5     /* progress written to the DB */
#define LOCAL_PROGRESS_CB_S 0.05    /* ms_run callback interval */
#define LOCAL_RETRY_LOG_S   30.0    /* a still failing write is logged again */
#define LOCAL_NAME          "local" /* jobs.executor of its claims */

struct worker_slot {
    struct workers *pool;
    pthread_t thread;
    int started;
    atomic_llong job_id; /* 0 when idle */
    atomic_int cancel;   /* the user cancelled job_id */
    struct store_conn *conn;
    /* progress throttling, worker thread only */
    double last_db;
    int db_cancel;
};

struct workers {
    struct store *store;
    const struct config *cfg;
    pthread_mutex_t mu;
    pthread_cond_t bell_cv;
    uint64_t bell;
    atomic_int stopping;
    atomic_int busy;
    int n;
    struct worker_slot *slots;
};

static void local_ring(void *state)
{
    struct workers *w = state;

    pthread_mutex_lock(&w->mu);
    w->bell++;
    pthread_cond_broadcast(&w->bell_cv);
    pthread_mutex_unlock(&w->mu);
}

static void local_cancel(void *state, int64_t job_id)
{
    struct workers *w = state;

    for (int i = 0; i < w->n; i++)
        if (atomic_load(&w->slots[i].job_id) == job_id)
            atomic_store(&w->slots[i].cancel, 1);
}

static void local_status(void *state, struct executor_status *out)
{
    struct workers *w = state;

    out->busy = atomic_load(&w->busy);
    out->capacity = w->n;
}

/* ms_run progress callback: record progress, report cancellation. */
static int local_progress(void *ctx, double fraction)
{
    struct worker_slot *s = ctx;
    double now;

    if (atomic_load(&s->cancel) || atomic_load(&s->pool->stopping) ||
        s->db_cancel)
        return 1;
    now = ms_mono_s();
    if (now - s->last_db >= LOCAL_PROGRESS_DB_S) {
        int cancel = 0;
        s->last_db = now;
        if (store_job_progress(s->conn, atomic_load(&s->job_id), fraction,
                               &cancel) == STORE_OK &&
            cancel)
            s->db_cancel = 1; /* DELETE landed before we registered */
    }
    return s->db_cancel;
}

/* ------------------------------------------------- recording outcomes */

enum local_outcome { LO_DONE, LO_FAILED, LO_CANCELLED, LO_REQUEUE };

struct local_write {
    enum local_outcome kind;
    const char *error;    /* LO_FAILED */
    int clear_frames;     /* LO_FAILED: delete the frames written so far */
    const char *result;   /* LO_DONE */
    const char *spectrum; /* LO_DONE */
    int64_t psteps;       /* LO_DONE */
};

static const char *const local_outcome_names[] = {[LO_DONE] = "the result",
                                                  [LO_FAILED] = "the failure",
                                                  [LO_CANCELLED] =
                                                      "the cancellation",
                                                  [LO_REQUEUE] = "the requeue"};

static enum store_err local_write_once(struct store_conn *c, int64_t id,
                                       const struct local_write *o)
{
    switch (o->kind) {
    case LO_DONE:
        return store_job_finish(c, id, o->result, o->spectrum, o->psteps);
    case LO_FAILED:
        if (o->clear_frames) {
            /* idempotent, so a retry of the pair is safe */
            enum store_err e = store_frames_clear(c, id);
            if (e != STORE_OK)
                return e;
        }
        {
            /* a failed run's log is a part of one: never kept */
            enum store_err e = store_collisions_clear(c, id);
            if (e != STORE_OK)
                return e;
        }
        return store_job_fail(c, id, o->error);
    case LO_CANCELLED: {
        enum store_err e = store_collisions_clear(c, id);
        if (e != STORE_OK)
            return e;
        return store_job_cancelled(c, id);
    }
    case LO_REQUEUE:
        return store_job_requeue(c, id);
    }
    return STORE_EIO;
}

/* Sleep up to s seconds, or until the pool stops (or rings). */
static void local_nap(struct workers *w, double s)
{
    struct timespec until;

    clock_gettime(CLOCK_REALTIME, &until);
    until.tv_sec += (time_t)s;
    until.tv_nsec += (long)((s - (double)(time_t)s) * 1e9);
    if (until.tv_nsec >= 1000000000L) {
        until.tv_sec++;
        until.tv_nsec -= 1000000000L;
    }
    pthread_mutex_lock(&w->mu);
    if (!atomic_load(&w->stopping))
        pthread_cond_timedwait(&w->bell_cv, &w->mu, &until);
    pthread_mutex_unlock(&w->mu);
}

/*
 * Record job id's outcome: STORE_OK once it committed. A failed write is
 * retried with backoff until it commits, and given up only when the row
 * is no longer this worker's (ECONFLICT, ENOTFOUND: someone else ended
 * it) or the pool stops (the row stays running; the next start requeues
 * it). Returns the last error.
 */
static enum store_err local_record(struct worker_slot *s, int64_t id,
                                   const struct local_write *o)
{
    /* the workers' one retry policy, without a budget (job_retry.h) */
    struct job_retry r = job_retry_start(0.0);
    double logged = -1e9;

    for (;;) {
        enum store_err e = local_write_once(s->conn, id, o);
        if (e == STORE_OK || e == STORE_ECONFLICT || e == STORE_ENOTFOUND) {
            if (e != STORE_OK)
                log_job(LOG_WARN, "job_store", id,
                        "%s was not recorded: the job is no longer running",
                        local_outcome_names[o->kind]);
            else if (r.tries > 0)
                log_job(LOG_INFO, "job_store", id,
                        "%s recorded after %d failed tries",
                        local_outcome_names[o->kind], r.tries);
            return e;
        }
        metrics_store_retry();
        if (atomic_load(&s->pool->stopping)) {
            log_job(LOG_ERROR, "job_store", id,
                    "%s could not be recorded before shutdown (%s); the job "
                    "stays running and the next start runs it again",
                    local_outcome_names[o->kind], store_strerror(e));
            return e;
        }
        if (ms_mono_s() - logged >= LOCAL_RETRY_LOG_S) {
            logged = ms_mono_s();
            log_job(LOG_ERROR, "job_store", id,
                    "%s could not be recorded (%s); retrying with backoff, "
                    "the job stays running until it is",
                    local_outcome_names[o->kind], store_strerror(e));
        }
        local_nap(s->pool, job_retry_next(&r));
    }
}

/* Record a failure; counted and logged once it committed. */
static void local_fail(struct worker_slot *s, int64_t id, const char *reason,
                       double t0)
{
    struct local_write o = {.kind = LO_FAILED, .error = reason};

    if (local_record(s, id, &o) != STORE_OK)
        return;
    metrics_job_finished("failed", ms_mono_s() - t0, 0);
    log_job(LOG_WARN, "job_failed", id, "%s", reason);
}

/* ms_run said cancelled: by the user (cancelled) or by the stop (back to
 * the queue, the claim not counted). */
static void local_interrupted(struct worker_slot *s, int64_t id, double t0)
{
    struct local_write o = {.kind = LO_REQUEUE};

    if (atomic_load(&s->cancel) || s->db_cancel) {
        o.kind = LO_CANCELLED;
        if (local_record(s, id, &o) != STORE_OK)
            return;
        metrics_job_finished("cancelled", ms_mono_s() - t0, 0);
        log_job(LOG_INFO, "job_cancelled", id, "by request");
        return;
    }
    if (local_record(s, id, &o) == STORE_OK)
        log_job(LOG_INFO, "job_requeued", id, "shutting down");
}

/* Record a finished run (job_run encoded it). */
static void local_done(struct worker_slot *s, int64_t id,
                       const struct job_outcome *oc, double t0)
{
    uint64_t psteps = oc->psteps;
    struct local_write o = {.kind = LO_DONE,
                            .result = oc->result_text,
                            .spectrum = oc->spectrum_text,
                            .psteps = (int64_t)psteps};

    if (oc->result_text == NULL || oc->spectrum_text == NULL) {
        local_fail(s, id, "result could not be encoded (a non-finite number?)",
                   t0);
    } else if (local_record(s, id, &o) == STORE_OK) {
        metrics_job_finished("done", ms_mono_s() - t0, psteps);
        log_job(LOG_INFO, "job_done", id, "%.3f s, %llu particle-steps",
                ms_mono_s() - t0, (unsigned long long)psteps);
    }
}

/* Record what job_run said of a job that ran (or tried to). */
static void local_settle(struct worker_slot *s, int64_t id,
                         const struct job_outcome *oc, int frames_on, double t0)
{
    if (oc->cls == JOB_OUTPUT) {
        /* an output sink stopped the run: the job fails, saying why */
        struct local_write o = {
            .kind = LO_FAILED, .error = oc->error, .clear_frames = frames_on};
        if (local_record(s, id, &o) == STORE_OK) {
            metrics_job_finished("failed", ms_mono_s() - t0, 0);
            log_job(LOG_WARN, "job_failed", id, "%s", oc->error);
        }
    } else if (oc->cls == JOB_CANCELLED) {
        local_interrupted(s, id, t0);
    } else if (oc->cls != JOB_DONE) {
        char reason[900];
        snprintf(reason, sizeof reason, "%s: %s", ms_strerror(oc->rc),
                 oc->error[0] ? oc->error : "simulation failed");
        local_fail(s, id, reason, t0);
    } else {
        local_done(s, id, oc, t0);
    }
}

static void local_run_job(struct worker_slot *s, struct store_job *job)
{
    const struct config *cfg = s->pool->cfg;
    struct ms_spec spec;
    struct job_outcome *oc = NULL;
    json_t *parsed = NULL;
    char msg[1024] = "";
    json_error_t jerr;
    double t0 = ms_mono_s();
    const struct job_opts opts = {
        /* --sim-threads, else the charge rule of `millsim run` capped at
         * the cores of one worker (busy workers never oversubscribe) */
        .threads = cfg->sim_threads > 0 ? cfg->sim_threads : MS_THREADS_AUTO,
        .max_threads = config_threads_cap(cfg),
        .progress = local_progress,
        .progress_ctx = s,
        .progress_interval_s = LOCAL_PROGRESS_CB_S,
    };
    struct job_frames jf;
    struct job_collisions jc;
    struct job_output outs[2];
    size_t nout = 0;
    int frames_on = 0;
    struct ms_mesh mesh = {0};

    log_job(LOG_INFO, "job_start", job->id, "attempt %d, waited %lld ms",
            job->attempts, (long long)(job->started_at - job->created_at));
    parsed = json_loads(job->spec, JSON_REJECT_DUPLICATES, &jerr);
    /* a mesh chamber: the stored mesh the spec names (docs/meshes.md) */
    char mesh_id[65];
    enum store_err merr = STORE_OK;
    if (parsed != NULL && job_mesh_load(s->conn, parsed, &mesh, mesh_id, &merr,
                                        msg, sizeof msg) > JOB_MESH_OK) {
        local_fail(s, job->id,
                   msg[0] ? msg : "chamber.mesh: the stored mesh is gone", t0);
        goto out;
    }
    oc = calloc(1, sizeof *oc);
    if (oc == NULL) {
        struct local_write o = {.kind = LO_REQUEUE};
        (void)local_record(s, job->id, &o);
        goto out;
    }
    if (parsed == NULL ||
        job_decode(parsed, mesh.nt ? &mesh : NULL, &spec, oc) != 0) {
        snprintf(msg, sizeof msg, "stored spec no longer valid: %s%s%s",
                 parsed ? oc->field : jerr.text, parsed ? ": " : "",
                 parsed ? oc->error : "");
        local_fail(s, job->id, msg, t0);
        goto out;
    }
    s->last_db = ms_mono_s();
    s->db_cancel = 0;
    if (spec.output.frames) {
        frames_on = 1;
        outs[nout++] = job_frames_output(&jf, s->conn, job->id,
                                         cfg->frames_quota_mb << 20);
    }
    if (spec.output.collisions)
        outs[nout++] = job_collisions_output(&jc, s->conn, job->id,
                                             cfg->max_collision_events);
    struct job_opts o = opts;
    o.frame_every_s = spec.output.frames_every_s;
    job_run(&spec, &o, outs, nout, oc);
    local_settle(s, job->id, oc, frames_on, t0);
out:
    json_decref(parsed);
    ms_mesh_free(&mesh);
    job_outcome_free(oc);
    free(oc);
}

static void *local_main(void *arg)
{
    struct worker_slot *s = arg;
    struct workers *w = s->pool;

    while (!atomic_load(&w->stopping)) {
        struct store_job job;
        enum store_err e;
        uint64_t seen;

        pthread_mutex_lock(&w->mu);
        seen = w->bell;
        pthread_mutex_unlock(&w->mu);
        e = store_job_claim(s->conn, LOCAL_NAME, &job);
        if (e == STORE_OK) {
            atomic_store(&s->cancel, 0);
            atomic_store(&s->job_id, job.id);
            atomic_fetch_add(&w->busy, 1);
            local_run_job(s, &job);
            atomic_fetch_sub(&w->busy, 1);
            atomic_store(&s->job_id, 0);
            store_job_cleanup(&job);
            continue;
        }
        if (e != STORE_ENOTFOUND) /* busy or broken: back off a little */
            nanosleep(&(struct timespec){0, 200000000}, NULL);
        pthread_mutex_lock(&w->mu);
        while (!atomic_load(&w->stopping) && w->bell == seen) {
            struct timespec until;
            clock_gettime(CLOCK_REALTIME, &until);
            until.tv_sec += 30;
            if (pthread_cond_timedwait(&w->bell_cv, &w->mu, &until) ==
                ETIMEDOUT)
                break;
        }
        pthread_mutex_unlock(&w->mu);
    }
    return NULL;
}

static void local_stop(void *state)
{
    struct workers *w = state;

    if (w == NULL)
        return;
    pthread_mutex_lock(&w->mu);
    atomic_store(&w->stopping, 1);
    pthread_cond_broadcast(&w->bell_cv);
    pthread_mutex_unlock(&w->mu);
    for (int i = 0; i < w->n; i++) {
        if (w->slots[i].started)
            pthread_join(w->slots[i].thread, NULL);
        store_conn_close(w->slots[i].conn);
    }
    free(w->slots);
    pthread_cond_destroy(&w->bell_cv);
    pthread_mutex_destroy(&w->mu);
    free(w);
}

static int local_start(struct app *app, void **state, char *err, size_t errlen)
{
    const struct config *cfg = app->cfg;
    struct workers *w;

    if ((w = calloc(1, sizeof *w)) == NULL) {
        snprintf(err, errlen, "workers: out of memory");
        return -1;
    }
    w->store = app->store;
    w->cfg = cfg;
    pthread_mutex_init(&w->mu, NULL);
    pthread_cond_init(&w->bell_cv, NULL);
    w->slots = calloc((size_t)cfg->workers, sizeof *w->slots);
    if (w->slots == NULL) {
        local_stop(w);
        snprintf(err, errlen, "workers: out of memory");
        return -1;
    }
    w->n = cfg->workers;
    for (int i = 0; i < w->n; i++) {
        struct worker_slot *s = &w->slots[i];
        s->pool = w;
        if (store_conn_open(app->store, &s->conn) != STORE_OK ||
            pthread_create(&s->thread, NULL, local_main, s) != 0) {
            snprintf(err, errlen, "cannot start worker %d", i);
            local_stop(w);
            return -1;
        }
        s->started = 1;
    }
    *state = w;
    return 0;
}

const struct executor_ops executor_local = {
    .name = LOCAL_NAME,
    .caps = EXECUTOR_CAN_FRAMES | EXECUTOR_CAN_COLLISIONS | EXECUTOR_CAN_MESH,
    .start = local_start,
    .ring = local_ring,
    .cancel = local_cancel,
    .stop = local_stop,
    .status = local_status,
};
