/*
 * executor_slurm.c — the Slurm executor (executor.h, docs/cluster.md):
 * one dispatcher thread that runs the daemon's jobs on a Slurm cluster.
 *
 * The database stays the queue and the record; Slurm runs what the
 * database says is running there. One cycle (every --slurm-poll seconds,
 * at once when rung) does, in order:
 *   1. read the running jobs of this executor from the database (the
 *      in-flight set; the database, not memory, is what is re-attached
 *      after a restart);
 *   2. resolve every batch whose sbatch answer is not stored: find it in
 *      Slurm by its unique --job-name (or by the claims its tasks left in
 *      the spool, or with sacct) and store that id; only a batch Slurm
 *      does not know is (re)submitted;
 *   3. follow the submitted jobs (squeue; sacct for the ones squeue has
 *      forgotten) and settle those that ended (slurm_settle.c);
 *   4. claim queued jobs into new batches up to --slurm-max-inflight,
 *      write their specs (and the stored mesh files their chambers name)
 *      into the spool and submit each batch with one sbatch call (a job
 *      array of up to --slurm-max-array tasks).
 *
 * Crash windows and how each is closed:
 *   - killed after a claim, before sbatch: the batch has no array id; the
 *     next start looks its name up, finds nothing and submits it;
 *   - killed while sbatch runs or after it answered, before the id is
 *     stored: sbatch dies with the daemon (PR_SET_PDEATHSIG), and the next
 *     start finds the submission by its name and stores its id instead of
 *     submitting again; a second Slurm job of the same attempt, should one
 *     ever exist, finds the attempt's spool directory claimed and exits
 *     without running (slurm_spool.h);
 *   - sbatch answered but the id cannot be written (a full disk): the
 *     next cycle finds the batch by its name again and retries the write,
 *     with backoff; nothing new is claimed meanwhile;
 *   - killed while Slurm jobs run: they keep running; the next start reads
 *     them from the database and follows them (re-attach);
 *   - a job finished while the daemon was down: its result waits in the
 *     spool and is imported at the next start;
 *   - killed after a result was imported, before its spool files were
 *     removed: the next start removes the directories of every batch with
 *     no running job.
 * Slurm unreachable (a command says so, or times out): nothing is decided,
 * no job is failed or requeued; /healthz says "degraded", the next contact
 * is backed off (poll interval doubling to 60 s), and the queue waits.
 */
#include <errno.h>
#include <inttypes.h>
#include <pthread.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <time.h>
#include <unistd.h>

#include <jansson.h>

#include "app.h"
#include "executor.h"
#include "log.h"
#include "metrics.h"
#include "millsim/dem/millsim.h"
#include "slurm_int.h"
#include "store_meshes.h"
#include "util.h"

#define SLURM_STORE_MAX_S 30.0

static const char *const slurm_bin_names[SB_N] = {"sbatch", "squeue", "scancel",
                                                  "sacct"};

static int slurm_is_fresh(const struct slurm_x *x, int64_t batch)
{
    for (size_t i = 0; i < x->nfresh; i++)
        if (x->fresh[i] == batch)
            return 1;
    return 0;
}

static void slurm_unfresh(struct slurm_x *x, int64_t batch)
{
    for (size_t i = 0; i < x->nfresh; i++)
        if (x->fresh[i] == batch) {
            x->fresh[i] = x->fresh[--x->nfresh];
            return;
        }
}

static int slurm_add_fresh(struct slurm_x *x, int64_t batch)
{
    if (x->nfresh == x->capfresh) {
        size_t ncap = x->capfresh ? 2 * x->capfresh : 16;
        void *p = realloc(x->fresh, ncap * sizeof *x->fresh);
        if (p == NULL)
            return -1;
        x->fresh = p;
        x->capfresh = ncap;
    }
    x->fresh[x->nfresh++] = batch;
    return 0;
}

/* ------------------------------------------------------- the set */

static int slurm_set_add(void *ctx, const struct store_slurm_job *j)
{
    struct slurm_set *s = ctx;

    if (s->n == s->cap) {
        size_t ncap = s->cap ? 2 * s->cap : 64;
        void *p = realloc(s->j, ncap * sizeof *s->j);
        void *q = p ? realloc(s->settled, ncap * sizeof *s->settled) : NULL;
        if (p != NULL)
            s->j = p;
        if (q == NULL)
            return -1;
        s->settled = q;
        s->cap = ncap;
    }
    s->j[s->n] = *j;
    s->settled[s->n] = 0;
    s->n++;
    return 0;
}

static void slurm_set_free(struct slurm_set *s)
{
    free(s->j);
    free(s->settled);
    free(s->mem);
    memset(s, 0, sizeof *s);
}

/* Step 1: the in-flight set; the memory of each job still in it is
 * carried over (both are ordered by job id). */
static int slurm_load(struct slurm_x *x)
{
    struct slurm_set nw = {0};
    enum store_err e = store_slurm_inflight(x->conn, slurm_set_add, &nw);
    size_t k = 0;

    if (e == STORE_OK && (nw.mem = calloc(nw.n + 1, sizeof *nw.mem)) == NULL)
        e = STORE_ENOMEM;
    if (e != STORE_OK) {
        slurm_set_free(&nw);
        slurm_store_failed(x, 0, "reading the jobs in flight", e);
        return -1;
    }
    for (size_t i = 0; i < nw.n; i++) {
        while (k < x->set.n && x->set.j[k].id < nw.j[i].id)
            k++;
        if (k < x->set.n && x->set.j[k].id == nw.j[i].id)
            nw.mem[i] = x->set.mem[k];
    }
    slurm_set_free(&x->set);
    x->set = nw;
    atomic_store(&x->inflight, (int)x->set.n);
    return 0;
}

/* ------------------------------------------------ submitting batches */

/* A task whose spec names a stored mesh (chamber.mesh). */
struct slurm_mesh_task {
    int task;
    char id[65];
};

/* Spec files of batch, the --array list of its running tasks, and those
 * of them that run on a stored mesh. */
struct slurm_specs {
    struct slurm_x *x;
    int64_t batch;
    char list[8192];
    size_t len;
    int prev, run_start, n, failed;
    struct slurm_mesh_task *mesh;
    size_t nmesh, capmesh;
};

/* The stored mesh a resolved spec's chamber names, into id: 1, or 0 when
 * it names none (the id is checked: 64 lowercase hex digits). */
static int slurm_spec_mesh(const char *spec, char id[65])
{
    json_t *o = json_loads(spec, 0, NULL);
    const json_t *ch = json_object_get(o, "chamber");
    const char *shape = json_string_value(json_object_get(ch, "shape"));
    const char *mesh = json_string_value(json_object_get(ch, "mesh"));
    int rc = shape != NULL && strcmp(shape, "mesh") == 0 && mesh != NULL &&
             strlen(mesh) == 64 && strspn(mesh, "0123456789abcdef") == 64;

    if (rc)
        memcpy(id, mesh, 65);
    json_decref(o);
    return rc;
}

static int slurm_specs_add_mesh(struct slurm_specs *s, int task, const char *id)
{
    if (s->nmesh == s->capmesh) {
        size_t ncap = s->capmesh ? 2 * s->capmesh : 8;
        void *p = realloc(s->mesh, ncap * sizeof *s->mesh);
        if (p == NULL)
            return -1;
        s->mesh = p;
        s->capmesh = ncap;
    }
    s->mesh[s->nmesh].task = task;
    memcpy(s->mesh[s->nmesh].id, id, 65);
    s->nmesh++;
    return 0;
}

/* The mesh files of batch's mesh tasks: each distinct mesh written once
 * beside the specs (bB/mesh-<id>, from the store, unless a whole one is
 * there from an earlier submission of this batch) and each task's tT/mesh
 * linked to it. A mesh no longer stored is not linked: the task's run
 * then fails naming chamber.mesh, and so does the job. 0, -1 the spool
 * failed (errno), -2 the store failed (recorded). */
static int slurm_write_meshes(struct slurm_x *x, int64_t batch,
                              const struct slurm_specs *s)
{
    for (size_t i = 0; i < s->nmesh; i++) {
        const char *id = s->mesh[i].id;
        char *data = NULL;
        size_t len = 0;
        enum store_err e;
        int rc;

        if (!slurm_spool_has_mesh(&x->spool, batch, id, 0)) {
            e = store_mesh_data(x->conn, id, &data, &len);
            if (e == STORE_ENOTFOUND)
                continue;
            if (e != STORE_OK) {
                slurm_store_failed(x, 0, "reading a batch's mesh", e);
                return -2;
            }
            rc = slurm_spool_write_mesh(&x->spool, batch, id, data, len);
            free(data);
            if (rc != 0)
                return -1;
        }
        if (slurm_spool_link_mesh(&x->spool, batch, s->mesh[i].task, id) != 0)
            return -1;
    }
    return 0;
}

static void slurm_list_flush(struct slurm_specs *s)
{
    int k;

    if (s->n == 0)
        return;
    k = s->prev == s->run_start
            ? snprintf(s->list + s->len, sizeof s->list - s->len, "%s%d",
                       s->len ? "," : "", s->prev)
            : snprintf(s->list + s->len, sizeof s->list - s->len, "%s%d-%d",
                       s->len ? "," : "", s->run_start, s->prev);
    if (k < 0 || (size_t)k >= sizeof s->list - s->len)
        s->failed = 1;
    else
        s->len += (size_t)k;
}

static int slurm_spec_cb(void *ctx, int task, int64_t job_id, const char *spec)
{
    struct slurm_specs *s = ctx;

    char mesh[65];

    (void)job_id;
    if (slurm_spool_write_spec(&s->x->spool, s->batch, task, spec) != 0 ||
        (slurm_spec_mesh(spec, mesh) &&
         slurm_specs_add_mesh(s, task, mesh) != 0)) {
        s->failed = 2;
        return 0;
    }
    if (s->n > 0 && task == s->prev + 1) {
        s->prev = task;
        return 0;
    }
    if (s->n > 0)
        slurm_list_flush(s);
    s->run_start = s->prev = task;
    s->n++;
    return 0;
}

/* sbatch of batch's running tasks. 0 submitted (*id), -1 not reached,
 * -2 refused or the spool failed (health set either way). */
static int slurm_sbatch(struct slurm_x *x, int64_t batch, char *id, size_t n)
{
    struct slurm_specs s = {.x = x, .batch = batch};
    char name[80], arr[8220], chdir_[CONFIG_PATH_MAX + 16],
        output[CONFIG_PATH_MAX + 32], cpus[32], part[96], acct[96],
        bdir[CONFIG_PATH_MAX], threads[16], line[200], tmp[64];
    const char *args[96];
    struct slurm_out o;
    enum store_err e;
    size_t k = 0;
    int rc;

    if ((e = store_slurm_batch_specs(x->conn, batch, slurm_spec_cb, &s)) !=
        STORE_OK) {
        free(s.mesh);
        slurm_store_failed(x, 0, "reading a batch's specs", e);
        return -2;
    }
    slurm_list_flush(&s);
    /* after the specs' statement is done: the meshes are read from the
     * store on the same connection */
    if (!s.failed && s.nmesh > 0 &&
        (rc = slurm_write_meshes(x, batch, &s)) != 0) {
        if (rc == -2) {
            free(s.mesh);
            return -2;
        }
        s.failed = 2;
    }
    free(s.mesh);
    if (s.failed || s.n == 0 ||
        slurm_spool_batch_dir(&x->spool, batch, bdir, sizeof bdir) != 0) {
        if (s.n == 0)
            return 0; /* every job of it was cancelled: nothing to run */
        snprintf(line, sizeof line,
                 "cannot write the specs of batch %" PRId64 " into %.100s: %s",
                 batch, x->spool.dir, strerror(errno));
        slurm_health_bad(x, "spool", line);
        return -2;
    }
    slurm_batch_name(x, batch, tmp, sizeof tmp);
    snprintf(name, sizeof name, "--job-name=%s", tmp);
    /* not given: one CPU a task (Slurm packs the tasks on the cores) */
    snprintf(threads, sizeof threads, "%d",
             x->cfg->sim_threads > 0 ? x->cfg->sim_threads : 1);
    args[k++] = "--parsable";
    args[k++] = name;
    snprintf(arr, sizeof arr, "--array=%s", s.list);
    args[k++] = arr;
    args[k++] = "--no-requeue"; /* requeues are the daemon's, counted */
    args[k++] = "--export=NONE";
    snprintf(chdir_, sizeof chdir_, "--chdir=%s", bdir);
    args[k++] = chdir_;
    snprintf(output, sizeof output, "--output=%s/t%%a.log", bdir);
    args[k++] = output;
    args[k++] = "--open-mode=append";
    snprintf(cpus, sizeof cpus, "--cpus-per-task=%s", threads);
    args[k++] = cpus;
    if (x->cfg->slurm_partition[0] != '\0') {
        snprintf(part, sizeof part, "--partition=%s", x->cfg->slurm_partition);
        args[k++] = part;
    }
    if (x->cfg->slurm_account[0] != '\0') {
        snprintf(acct, sizeof acct, "--account=%s", x->cfg->slurm_account);
        args[k++] = acct;
    }
    for (int i = 0; i < x->nextra; i++)
        args[k++] = x->extra[i];
    args[k++] = x->spool.script;
    args[k++] = x->cfg->slurm_millsim;
    args[k++] = bdir;
    args[k++] = threads;
    args[k] = NULL;
    rc = slurm_run(x, SB_SBATCH, args, &o);
    slurm_unfresh(x, batch); /* from now on its fate must be looked up */
    if (rc == 0 && o.status == 0 && slurm_parse_sbatch(o.out, id, n) == 0) {
        atomic_fetch_add(&x->m_sbatch, 1);
        atomic_fetch_add(&x->m_submitted, (unsigned long long)s.n);
        slurm_out_cleanup(&o);
        return 0;
    }
    slurm_cmd_last_line(o.err[0] ? o.err : o.out, line, sizeof line);
    rc = slurm_cmd_unreachable(&o) ? -1 : -2;
    slurm_health_bad(x, rc == -1 ? "unreachable" : "refusing", line);
    slurm_out_cleanup(&o);
    return rc;
}

/* Is batch known to Slurm (or to the spool)? 1 with its array job id, 0
 * no, -1 cannot tell now (health set). */
static int slurm_lookup(struct slurm_x *x, int64_t batch, char *id, size_t n)
{
    char name[64], opt[80], line[200], owner[SLURM_ID_MAX];
    const char *args[] = {"-h", "-r", "-t", "all", opt, "-o", "%F", NULL};
    struct slurm_out o;
    int rc;

    slurm_batch_name(x, batch, name, sizeof name);
    snprintf(opt, sizeof opt, "--name=%s", name);
    rc = slurm_run(x, SB_SQUEUE, args, &o);
    if (rc != 0 || o.status != 0) {
        slurm_cmd_last_line(o.err, line, sizeof line);
        slurm_health_bad(
            x, slurm_cmd_unreachable(&o) ? "unreachable" : "refusing", line);
        slurm_out_cleanup(&o);
        return -1;
    }
    rc = slurm_parse_sbatch(o.out, id, n) == 0;
    slurm_out_cleanup(&o);
    if (rc)
        return 1;
    /* Forgotten by squeue (MinJobAge): a task that started left its claim. */
    for (size_t i = 0; i < x->set.n; i++) {
        const struct store_slurm_job *j = &x->set.j[i];
        if (j->batch == batch &&
            slurm_spool_claim(&x->spool, batch, j->task, owner, sizeof owner) ==
                1 &&
            slurm_parse_sbatch(owner, id, n) == 0)
            return 1;
    }
    return 0;
}

/* Store sbatch's answer for batch; mark the set's jobs. */
static int slurm_record(struct slurm_x *x, int64_t batch, const char *id)
{
    enum store_err e = store_slurm_submitted(x->conn, batch, id);

    if (e != STORE_OK) {
        slurm_store_failed(x, 0, "a Slurm job id", e);
        return -1;
    }
    for (size_t i = 0; i < x->set.n; i++) {
        struct store_slurm_job *j = &x->set.j[i];
        if (j->batch == batch) {
            snprintf(j->array_job_id, sizeof j->array_job_id, "%s", id);
            snprintf(j->slurm_job_id, sizeof j->slurm_job_id, "%s_%d", id,
                     j->task);
        }
    }
    return 0;
}

/* Cancel, before its batch is submitted, every job of it whose DELETE
 * came in: the task has no spec then and does nothing. */
static void slurm_cancel_unsubmitted(struct slurm_x *x, int64_t batch)
{
    for (size_t i = 0; i < x->set.n; i++) {
        struct store_slurm_job *j = &x->set.j[i];
        enum store_err e;
        if (j->batch != batch || !j->cancel_requested || x->set.settled[i])
            continue;
        slurm_spool_drop_spec(&x->spool, batch, j->task);
        e = store_job_cancelled(x->conn, j->id);
        if (e != STORE_OK && e != STORE_ECONFLICT) {
            slurm_store_failed(x, j->id, "the cancellation", e);
            continue;
        }
        x->set.settled[i] = 1;
        metrics_job_finished("cancelled", 0, 0);
        log_job(LOG_INFO, "job_cancelled", j->id, "before it was submitted");
    }
}

/* Resolve or submit one batch without a stored id. 0, -1 stop the cycle. */
static int slurm_resolve(struct slurm_x *x, int64_t batch)
{
    char id[SLURM_ID_MAX];
    int r = 0;

    if (!slurm_is_fresh(x, batch)) {
        r = slurm_lookup(x, batch, id, sizeof id);
        if (r < 0)
            return -1;
        if (r == 1) {
            log_msg(LOG_INFO, "slurm_reattached",
                    "batch %" PRId64 " is Slurm job %s", batch, id);
            return slurm_record(x, batch, id);
        }
    }
    slurm_cancel_unsubmitted(x, batch);
    id[0] = '\0';
    r = slurm_sbatch(x, batch, id, sizeof id);
    if (r != 0)
        return -1;
    if (id[0] == '\0') { /* every job of it was cancelled */
        slurm_spool_remove_batch(&x->spool, batch);
        return 0;
    }
    log_msg(LOG_INFO, "slurm_submitted", "batch %" PRId64 " is Slurm job %s",
            batch, id);
    return slurm_record(x, batch, id);
}

/* Step 2: every batch of the set without a stored id. */
static int slurm_resolve_all(struct slurm_x *x)
{
    int64_t *b = NULL;
    size_t n = slurm_set_batches(x, SW_UNSUBMITTED, &b);
    int rc = 0;

    for (size_t i = 0; i < n && rc == 0; i++)
        rc = slurm_resolve(x, b[i]);
    free(b);
    return rc;
}

/* Step 4: claim new batches while there is room. */
static void slurm_claim_new(struct slurm_x *x)
{
    int room = x->cfg->slurm_max_inflight - atomic_load(&x->inflight);

    while (room > 0 && !atomic_load(&x->stopping) && x->next_contact == 0) {
        int want =
            room < x->cfg->slurm_max_array ? room : x->cfg->slurm_max_array;
        int64_t batch = 0;
        int got = 0;
        enum store_err e = store_slurm_claim(x->conn, want, &batch, &got);
        if (e == STORE_ENOTFOUND)
            return;
        if (e != STORE_OK) {
            slurm_store_failed(x, 0, "a claim", e);
            return;
        }
        room -= got;
        atomic_fetch_add(&x->inflight, got);
        if (slurm_add_fresh(x, batch) != 0 || slurm_load(x) != 0)
            return;
        if (slurm_resolve(x, batch) != 0)
            return;
    }
}

/* --------------------------------------------------------- the loop */

static void slurm_cycle(struct slurm_x *x)
{
    x->store_failed = 0;
    if (slurm_load(x) != 0)
        return;
    if (x->next_contact > ms_mono_s())
        return; /* backing off: Slurm did not answer */
    x->next_contact = 0;
    if (slurm_resolve_all(x) != 0 || slurm_follow(x) != 0)
        return;
    {
        int left = 0;
        for (size_t i = 0; i < x->set.n; i++)
            left += !x->set.settled[i];
        atomic_store(&x->inflight, left);
    }
    slurm_claim_new(x);
}

static void *slurm_main(void *arg)
{
    struct slurm_x *x = arg;

    while (!atomic_load(&x->stopping)) {
        double wait = x->cfg->slurm_poll_s, now;
        struct timespec until;

        slurm_cycle(x);
        x->store_backoff = x->store_failed
                               ? (x->store_backoff > 0 ? 2 * x->store_backoff
                                                       : x->cfg->slurm_poll_s)
                               : 0;
        if (x->store_backoff > SLURM_STORE_MAX_S)
            x->store_backoff = SLURM_STORE_MAX_S;
        if (x->store_backoff > wait)
            wait = x->store_backoff;
        now = ms_mono_s();
        if (x->next_contact > now && x->next_contact - now < wait)
            wait = x->next_contact - now;
        clock_gettime(CLOCK_REALTIME, &until);
        until.tv_sec += (time_t)wait;
        until.tv_nsec += (long)((wait - (double)(time_t)wait) * 1e9);
        if (until.tv_nsec >= 1000000000L) {
            until.tv_sec++;
            until.tv_nsec -= 1000000000L;
        }
        pthread_mutex_lock(&x->mu);
        while (!x->rung && !atomic_load(&x->stopping))
            if (pthread_cond_timedwait(&x->cv, &x->mu, &until) != 0)
                break;
        x->rung = 0;
        pthread_mutex_unlock(&x->mu);
    }
    return NULL;
}

/* ------------------------------------------------------- the ops */

static void slurm_ring(void *state)
{
    struct slurm_x *x = state;

    pthread_mutex_lock(&x->mu);
    x->rung = 1;
    pthread_cond_broadcast(&x->cv);
    pthread_mutex_unlock(&x->mu);
}

/* DELETE of a running job: the dispatcher sends scancel in its next
 * cycle (now) and records the job cancelled once Slurm says so. */
static void slurm_cancel(void *state, int64_t job_id)
{
    (void)job_id;
    slurm_ring(state);
}

static void slurm_status(void *state, struct executor_status *out)
{
    struct slurm_x *x = state;

    out->busy = atomic_load(&x->inflight);
    out->capacity = x->cfg->slurm_max_inflight;
    pthread_mutex_lock(&x->mu);
    out->reachable = strcmp(x->health, "ok") == 0;
    out->since_ms = x->since_ms;
    if (!out->reachable)
        snprintf(out->detail, sizeof out->detail, "%s: %s", x->health,
                 x->detail);
    pthread_mutex_unlock(&x->mu);
}

#define SLOAD(v) ((unsigned long long)atomic_load(&(v)))

static void slurm_metrics(void *state, struct strbuf *sb)
{
    struct slurm_x *x = state;

    strbuf_printf(
        sb,
        "# HELP millsim_slurm_inflight Jobs submitted to Slurm (or being "
        "submitted) and not yet settled.\n"
        "# TYPE millsim_slurm_inflight gauge\n"
        "millsim_slurm_inflight %d\n"
        "# HELP millsim_slurm_sbatch_total sbatch calls that submitted a "
        "batch (one job array).\n"
        "# TYPE millsim_slurm_sbatch_total counter\n"
        "millsim_slurm_sbatch_total %llu\n"
        "# HELP millsim_slurm_jobs_submitted_total Jobs submitted to Slurm.\n"
        "# TYPE millsim_slurm_jobs_submitted_total counter\n"
        "millsim_slurm_jobs_submitted_total %llu\n"
        "# HELP millsim_slurm_jobs_imported_total Results imported from the "
        "spool.\n"
        "# TYPE millsim_slurm_jobs_imported_total counter\n"
        "millsim_slurm_jobs_imported_total %llu\n"
        "# HELP millsim_slurm_jobs_requeued_total Failed, preempted or lost "
        "attempts put back in the queue.\n"
        "# TYPE millsim_slurm_jobs_requeued_total counter\n"
        "millsim_slurm_jobs_requeued_total %llu\n"
        "# HELP millsim_slurm_unreachable_total Times Slurm stopped "
        "answering (or started refusing).\n"
        "# TYPE millsim_slurm_unreachable_total counter\n"
        "millsim_slurm_unreachable_total %llu\n"
        "# HELP millsim_slurm_poll_seconds Wall time of the last squeue "
        "poll.\n"
        "# TYPE millsim_slurm_poll_seconds gauge\n"
        "millsim_slurm_poll_seconds %.6f\n"
        "# HELP millsim_slurm_command_failures_total Slurm commands that "
        "failed or could not run.\n"
        "# TYPE millsim_slurm_command_failures_total counter\n",
        atomic_load(&x->inflight), SLOAD(x->m_sbatch), SLOAD(x->m_submitted),
        SLOAD(x->m_imported), SLOAD(x->m_requeued), SLOAD(x->m_unreachable),
        (double)atomic_load(&x->m_poll_us) / 1e6);
    for (int b = 0; b < SB_N; b++)
        strbuf_printf(sb,
                      "millsim_slurm_command_failures_total{command=\"%s\"} "
                      "%llu\n",
                      slurm_bin_names[b], SLOAD(x->m_cmd_fail[b]));
}

static void slurm_free(struct slurm_x *x)
{
    store_conn_close(x->conn);
    free(x->fresh);
    slurm_set_free(&x->set);
    pthread_cond_destroy(&x->cv);
    pthread_mutex_destroy(&x->mu);
    free(x);
}

static void slurm_stop(void *state)
{
    struct slurm_x *x = state;

    if (x == NULL)
        return;
    pthread_mutex_lock(&x->mu);
    atomic_store(&x->stopping, 1);
    pthread_cond_broadcast(&x->cv);
    pthread_mutex_unlock(&x->mu);
    if (x->started)
        pthread_join(x->thread, NULL);
    if (atomic_load(&x->inflight) > 0)
        log_msg(LOG_INFO, "slurm",
                "%d job(s) left running on Slurm; the next start re-attaches "
                "to them",
                atomic_load(&x->inflight));
    slurm_free(x);
}

/* Start: binaries, instance, spool, connection. 0 or -1 with err. */
static int slurm_setup(struct slurm_x *x, const struct config *cfg, char *err,
                       size_t errlen)
{
    struct stat sb;
    enum store_err e;
    char *p;

    for (int b = 0; b < SB_N; b++)
        if (slurm_cmd_find(slurm_bin_names[b], x->bin[b], sizeof x->bin[b]) !=
                0 &&
            b != SB_SACCT) {
            snprintf(err, errlen,
                     "executor slurm: %s not found in PATH (install the Slurm "
                     "client commands)",
                     slurm_bin_names[b]);
            return -1;
        }
    x->accounting = x->bin[SB_SACCT][0] ? -1 : 0;
    if (store_conn_open(x->store, &x->conn) != STORE_OK) {
        snprintf(err, errlen, "executor slurm: cannot open the database");
        return -1;
    }
    if ((e = store_slurm_instance(x->conn, x->instance, sizeof x->instance)) !=
        STORE_OK) {
        snprintf(err, errlen, "executor slurm: no instance name (%s)",
                 store_strerror(e));
        return -1;
    }
    /* It names directories and Slurm jobs: hex digits only. */
    if (strlen(x->instance) != 12 ||
        strspn(x->instance, "0123456789abcdef") != 12) {
        snprintf(err, errlen,
                 "executor slurm: the database's instance name \"%.16s\" is "
                 "not 12 hex digits",
                 x->instance);
        return -1;
    }
    if (slurm_spool_open(&x->spool, cfg->slurm_spool, x->instance, err,
                         errlen) != 0)
        return -1;
    if (stat(cfg->slurm_millsim, &sb) != 0 || access(cfg->slurm_millsim, X_OK))
        log_msg(LOG_WARN, "slurm",
                "%s is not an executable here; it must be one on the nodes",
                cfg->slurm_millsim);
    /* --slurm-sbatch-args: words split on blanks, each one argument of
     * sbatch (no quoting: no shell ever reads them). */
    snprintf(x->extra_buf, sizeof x->extra_buf, "%s", cfg->slurm_sbatch_args);
    for (p = x->extra_buf; *p != '\0';) {
        while (*p == ' ' || *p == '\t')
            *p++ = '\0';
        if (*p == '\0')
            break;
        if (x->nextra == (int)(sizeof x->extra / sizeof x->extra[0])) {
            snprintf(err, errlen, "slurm-sbatch-args: at most 64 arguments");
            return -1;
        }
        x->extra[x->nextra++] = p;
        while (*p != '\0' && *p != ' ' && *p != '\t')
            p++;
    }
    return 0;
}

/* Keep a batch directory at start only while a running job uses it. */
static int slurm_keep_batch(void *ctx, int64_t batch)
{
    struct slurm_x *x = ctx;

    for (size_t i = 0; i < x->set.n; i++)
        if (x->set.j[i].batch == batch)
            return 1;
    return 0;
}

static int slurm_start(struct app *app, void **state, char *err, size_t errlen)
{
    struct slurm_x *x = calloc(1, sizeof *x);
    int swept;

    if (x == NULL) {
        snprintf(err, errlen, "executor slurm: out of memory");
        return -1;
    }
    x->cfg = app->cfg;
    x->store = app->store;
    pthread_mutex_init(&x->mu, NULL);
    pthread_cond_init(&x->cv, NULL);
    snprintf(x->health, sizeof x->health, "ok");
    if (slurm_setup(x, app->cfg, err, errlen) != 0 || slurm_load(x) != 0) {
        if (err[0] == '\0')
            snprintf(err, errlen, "executor slurm: cannot read the jobs");
        slurm_free(x);
        return -1;
    }
    swept = slurm_spool_sweep(&x->spool, slurm_keep_batch, x);
    log_msg(LOG_INFO, "slurm",
            "instance %s, spool %s: %zu job(s) in flight to re-attach, %d "
            "settled batch director%s removed",
            x->instance, x->spool.dir, x->set.n, swept,
            swept == 1 ? "y" : "ies");
    if (pthread_create(&x->thread, NULL, slurm_main, x) != 0) {
        snprintf(err, errlen, "executor slurm: cannot start its thread");
        slurm_free(x);
        return -1;
    }
    x->started = 1;
    *state = x;
    return 0;
}

/* The settings without which the executor cannot start. */
static int slurm_check_config(const struct config *cfg, char *err,
                              size_t errlen)
{
    if (cfg->slurm_spool[0] == '\0' || cfg->slurm_millsim[0] == '\0') {
        snprintf(err, errlen, "%s: required with executor slurm",
                 cfg->slurm_spool[0] == '\0' ? "slurm-spool" : "slurm-millsim");
        return -1;
    }
    return 0;
}

const struct executor_ops executor_slurm = {
    .name = "slurm",
    /* a node's run has no sink into the store (frames, collisions); a
     * stored mesh goes into the spool beside the spec */
    .caps = EXECUTOR_CAN_REATTACH | EXECUTOR_CAN_MESH,
    .runs_called = "Slurm jobs",
    .stop_hint = "scancel them",
    .check_config = slurm_check_config,
    .start = slurm_start,
    .ring = slurm_ring,
    .cancel = slurm_cancel,
    .stop = slurm_stop,
    .status = slurm_status,
    .metrics = slurm_metrics,
};
