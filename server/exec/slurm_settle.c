/*
 * slurm_settle.c — the Slurm executor's step 3 (executor_slurm.c): ask
 * Slurm what became of every submitted job of the in-flight set and
 * settle the ones that ended. The spool is the truth about results, Slurm
 * about everything else:
 *
 *   still PENDING, RUNNING, ... in Slurm   leave it (scancel it first if
 *                                          its DELETE came in);
 *   a result file in its spool directory   import it: result and state
 *                                          done in one transaction (with
 *                                          the job-final hooks), then
 *                                          remove its spool files — also
 *                                          when Slurm has long forgotten
 *                                          the job (the daemon was down);
 *   an {"error": ...} file                 the run failed on the node for
 *                                          a reason of its spec: failed;
 *   no result, its DELETE came in          cancelled;
 *   CANCELLED, not by the daemon           failed: "cancelled in Slurm";
 *   FAILED, NODE_FAIL, PREEMPTED, TIMEOUT, an attempt lost: back to the
 *   OUT_OF_MEMORY, ..., or COMPLETED       queue with the reason in error
 *   without a result                       (failed after --max-attempts).
 *
 * squeue is asked first (it knows every job the controller still holds,
 * MinJobAge after its end); a job it no longer knows is asked of sacct
 * where accounting is on, else judged by the spool alone. An ended job
 * Slurm still lists, without a visible result, is given
 * SLURM_RESULT_GRACE_S (an NFS client's cache) before its attempt counts
 * as lost; one Slurm no longer knows ended at least MinJobAge ago and is
 * judged at once (this assumes MinJobAge >= the grace, as Slurm's default
 * of 300 s is). A store write that fails
 * leaves the job and its spool files as they are, to be retried.
 *
 * The jobs that ended in one cycle are settled in one store batch
 * (store_batch_begin: a savepoint per job, one commit, one fsync, for up
 * to SLURM_SETTLE_PER_COMMIT jobs), after every Slurm command of the
 * cycle has run, so no command runs while the write lock is held; the
 * spool files of a batch's jobs (result, claim, log tail) are read before
 * it begins, so no file is read under the lock either (a spool on NFS
 * answers in milliseconds per file). Spool files are removed only once the
 * commit that settled their job succeeded, and so are the log line and the
 * metrics of a settled job (nothing is reported done before it is); when the
 * commit fails, the jobs of that batch stay running in the store, their reports
 * are dropped, and they are settled again in the next cycle.
 */
#include <inttypes.h>
#include <stdarg.h>
#include <jansson.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include "log.h"
#include "metrics.h"
#include "millsim/codec/codec.h"
#include "millsim/codec/jsonout.h"
#include "millsim/codec/out_json.h"
#include "millsim/dem/millsim.h"
#include "slurm_int.h"
#include "util.h"

#define SLURM_NAMES_PER_CALL    100
#define SLURM_SETTLE_PER_COMMIT 256

/* The rows Slurm printed in this cycle. */
struct slurm_rows {
    struct slurm_row *r;
    size_t n, cap;
};

static int slurm_rows_add(struct slurm_rows *rows, const char *text)
{
    size_t lines = 1;

    for (const char *p = text; *p != '\0'; p++)
        lines += *p == '\n';
    if (rows->n + lines > rows->cap) {
        size_t ncap = rows->cap ? rows->cap : 256;
        while (ncap < rows->n + lines)
            ncap *= 2;
        void *p = realloc(rows->r, ncap * sizeof *rows->r);
        if (p == NULL)
            return -1;
        rows->r = p;
        rows->cap = ncap;
    }
    rows->n += slurm_parse_rows(text, rows->r + rows->n, rows->cap - rows->n);
    return 0;
}

/* The row of Slurm job id: a binary search of the sorted rows, or (for
 * the few rows sacct adds unsorted past sorted_n) a scan. */
static const struct slurm_row *slurm_rows_find(const struct slurm_rows *rows,
                                               size_t sorted_n, const char *id)
{
    size_t lo = 0, hi = sorted_n;

    while (lo < hi) {
        size_t mid = lo + (hi - lo) / 2;
        int c = strcmp(rows->r[mid].id, id);
        if (c == 0)
            return &rows->r[mid];
        if (c < 0)
            lo = mid + 1;
        else
            hi = mid;
    }
    for (size_t i = sorted_n; i < rows->n; i++)
        if (strcmp(rows->r[i].id, id) == 0)
            return &rows->r[i];
    return NULL;
}

/* Run one query; on success its rows are added. 0, or -1 (with
 * health: the health set; without: logged). */
static int slurm_query(struct slurm_x *x, enum slurm_bin b,
                       const char *const *args, struct slurm_rows *rows,
                       int health)
{
    struct slurm_out o;
    char line[200];
    int rc = slurm_run(x, b, args, &o);

    if (rc == 0 && o.status == 0) {
        rc = slurm_rows_add(rows, o.out);
        slurm_out_cleanup(&o);
        return rc;
    }
    slurm_cmd_last_line(o.err[0] ? o.err : o.out, line, sizeof line);
    if (health)
        slurm_health_bad(
            x, slurm_cmd_unreachable(&o) ? "unreachable" : "refusing", line);
    else
        log_msg(LOG_WARN, "slurm", "%s failed: %s", x->bin[b], line);
    slurm_out_cleanup(&o);
    return -1;
}

static int slurm_row_cmp(const void *a, const void *b)
{
    return strcmp(((const struct slurm_row *)a)->id,
                  ((const struct slurm_row *)b)->id);
}

/* squeue for every batch of the set with a stored id, 100 names a call;
 * the rows sorted by id for slurm_rows_find. */
static int slurm_squeue(struct slurm_x *x, struct slurm_rows *rows)
{
    char names[SLURM_NAMES_PER_CALL * 40 + 16], name[64];
    const char *args[] = {"-h",  "-r", "-t",       "all",
                          names, "-o", "%i|%T|%r", NULL};
    int64_t *b = NULL;
    size_t nb = slurm_set_batches(x, SW_SUBMITTED, &b), len = 0;
    double t0 = ms_mono_s();
    int rc = 0;

    for (size_t i = 0; i < nb && rc == 0; i++) {
        slurm_batch_name(x, b[i], name, sizeof name);
        len += (size_t)snprintf(names + len, sizeof names - len, "%s%s",
                                len ? "," : "--name=", name);
        if ((i + 1) % SLURM_NAMES_PER_CALL == 0 || i + 1 == nb) {
            rc = slurm_query(x, SB_SQUEUE, args, rows, 1);
            len = 0;
        }
    }
    free(b);
    if (rc != 0)
        return -1;
    if (rows->n > 1)
        qsort(rows->r, rows->n, sizeof *rows->r, slurm_row_cmp);
    atomic_store(&x->m_poll_us, (long long)((ms_mono_s() - t0) * 1e6));
    return 0;
}

int slurm_accounting(struct slurm_x *x)
{
    const char *args[] = {"-n", "-X", "-P", "-o", "JobID", "-j", "1", NULL};
    struct slurm_out o;

    if (x->accounting >= 0)
        return x->accounting;
    if (slurm_run(x, SB_SACCT, args, &o) == 0) {
        if (o.status == 0)
            x->accounting = 1;
        else if (strstr(o.err, "disabled") != NULL ||
                 strstr(o.err, "accounting_storage/none") != NULL)
            x->accounting = 0;
        if (x->accounting >= 0)
            log_msg(LOG_INFO, "slurm",
                    "accounting is %s: jobs squeue forgot are %s",
                    x->accounting ? "on" : "off",
                    x->accounting ? "asked of sacct"
                                  : "judged by the spool alone");
    }
    slurm_out_cleanup(&o);
    return x->accounting == 1;
}

/* sacct for the jobs squeue did not list (absent[], n of them). */
static void slurm_sacct(struct slurm_x *x, const size_t *absent, size_t n,
                        struct slurm_rows *rows)
{
    char ids[SLURM_NAMES_PER_CALL * (SLURM_ID_MAX + 1) + 8], since[32];
    const char *args[] = {"-n", "-X",  "-P", "-o", "JobID,State,ExitCode",
                          "-S", since, "-j", ids,  NULL};

    for (size_t i = 0; i < n; i += SLURM_NAMES_PER_CALL) {
        size_t len = 0;
        time_t t =
            (time_t)(x->set.j[absent[i]].batch_created_at / 1000) - 86400;
        struct tm tm;
        localtime_r(&t, &tm);
        strftime(since, sizeof since, "%Y-%m-%dT%H:%M:%S", &tm);
        for (size_t k = i; k < n && k < i + SLURM_NAMES_PER_CALL; k++)
            len += (size_t)snprintf(ids + len, sizeof ids - len, "%s%s",
                                    len ? "," : "",
                                    x->set.j[absent[k]].slurm_job_id);
        if (slurm_query(x, SB_SACCT, args, rows, 0) != 0)
            return; /* slurmdbd down: the spool decides, after the grace */
    }
}

/* ------------------------------------------------------- settling */

static double slurm_age_s(const struct store_slurm_job *j)
{
    return (double)(util_now_ms() - j->batch_created_at) / 1000.0;
}

/* What a settled job reports once its batch committed. */
struct slurm_report {
    enum log_level level;
    const char *event;  /* log_job's event; NULL: nothing to report */
    const char *metric; /* metrics_job_finished's state, or NULL */
    double age_s;
    uint64_t psteps;
    int imported, requeued; /* the executor's own counters */
    char *msg;              /* malloc'd; NULL when out of memory */
};

/* Set job i is settled in the open store batch (2 until it commits);
 * rep: what it reports after the commit, or NULL (nothing: its state had
 * already been changed by someone else). */
static void slurm_settled(struct slurm_x *x, size_t i,
                          const struct slurm_report *rep)
{
    x->set.settled[i] = 2;
    if (rep != NULL && x->set.report != NULL) {
        free(x->set.report[i].msg);
        x->set.report[i] = *rep;
    } else if (rep != NULL) {
        free(rep->msg);
    }
}

/* A report of set job i (the message formatted now). */
static struct slurm_report slurm_report(enum log_level level, const char *event,
                                        const char *metric,
                                        const struct store_slurm_job *j,
                                        uint64_t psteps, const char *fmt, ...)
    __attribute__((format(printf, 6, 7)));

static struct slurm_report slurm_report(enum log_level level, const char *event,
                                        const char *metric,
                                        const struct store_slurm_job *j,
                                        uint64_t psteps, const char *fmt, ...)
{
    struct slurm_report r = {.level = level,
                             .event = event,
                             .metric = metric,
                             .age_s = slurm_age_s(j),
                             .psteps = psteps};
    char buf[1024];
    va_list ap;

    va_start(ap, fmt);
    vsnprintf(buf, sizeof buf, fmt, ap);
    va_end(ap);
    r.msg = strdup(buf);
    return r;
}

/* A job of the set that ended, to settle once Slurm was asked, with what
 * its spool holds (read by slurm_peek before the store batch begins). */
struct slurm_end {
    size_t i;
    int held;
    int result;  /* slurm_spool_read_result: 1 text, 0 none, -1 error */
    char *text;  /* the result file's text when result is 1 */
    int claimed; /* slurm_spool_claim: 1 owner, 0 none, -1 error */
    char owner[SLURM_ID_MAX];
    char tail[200]; /* the last line of its log ("" if none) */
};

/* Read the spool files of ended job e (outside any transaction). */
static void slurm_peek(struct slurm_x *x, struct slurm_end *e)
{
    const struct store_slurm_job *j = &x->set.j[e->i];

    e->text = NULL;
    e->result = slurm_spool_read_result(&x->spool, j->batch, j->task, &e->text);
    e->claimed = slurm_spool_claim(&x->spool, j->batch, j->task, e->owner,
                                   sizeof e->owner);
    slurm_spool_log_tail(&x->spool, j->batch, j->task, e->tail, sizeof e->tail);
}

/* An attempt that ended without a result: requeue, or fail at the last
 * (tail: the last line of its log). */
static void slurm_lost(struct slurm_x *x, size_t i, const char *why,
                       const char *tail)
{
    const struct store_slurm_job *j = &x->set.j[i];
    char reason[600];
    enum store_err e;

    if (j->attempts >= j->max_attempts) {
        snprintf(reason, sizeof reason,
                 "failed on Slurm %d time%s; last: %s%s%s", j->attempts,
                 j->attempts == 1 ? "" : "s", why, tail[0] ? "; log: " : "",
                 tail);
        e = store_job_fail(x->conn, j->id, reason);
    } else {
        snprintf(reason, sizeof reason, "attempt %d of %d: %s%s%s; requeued",
                 j->attempts, j->max_attempts, why, tail[0] ? "; log: " : "",
                 tail);
        e = store_slurm_requeue(x->conn, j->id, reason);
    }
    if (e != STORE_OK && e != STORE_ECONFLICT) {
        slurm_store_failed(x, j->id, "a lost attempt", e);
        return;
    }
    {
        int last = j->attempts >= j->max_attempts;
        struct slurm_report rep = slurm_report(
            LOG_WARN, last ? "job_failed" : "job_requeued",
            e == STORE_OK && last ? "failed" : NULL, j, 0, "%s", reason);
        rep.requeued = e == STORE_OK && !last;
        slurm_settled(x, i, &rep);
    }
}

/* Import the result file's text of set job i (tail: its log's last
 * line, for a result that cannot be read). */
static void slurm_import(struct slurm_x *x, size_t i, char *text,
                         const char *tail)
{
    const struct store_slurm_job *j = &x->set.j[i];
    char msg[400], why[700];
    struct out_json doc;
    enum store_err e;
    /* the --out document: written by the command's out_json_encode */
    int rc = out_json_decode(text, &doc, msg, sizeof msg);
    char *spectrum = doc.spectrum;
    int64_t psteps = doc.psteps;

    if (rc < 0) {
        snprintf(why, sizeof why, "Slurm job %s: %s", j->slurm_job_id, msg);
        slurm_lost(x, i, why, tail);
        return;
    }
    struct slurm_report rep = {0};
    if (rc == 1) {
        snprintf(why, sizeof why, "on Slurm (job %s): %s", j->slurm_job_id,
                 doc.error);
        e = store_job_fail(x->conn, j->id, why);
        if (e == STORE_OK)
            rep =
                slurm_report(LOG_WARN, "job_failed", "failed", j, 0, "%s", why);
    } else {
        e = store_job_finish(x->conn, j->id, text, spectrum, psteps);
        if (e == STORE_OK) {
            rep = slurm_report(
                LOG_INFO, "job_done", "done", j, (uint64_t)psteps,
                "Slurm job %s, %.3f s since its claim, %lld "
                "particle-steps",
                j->slurm_job_id, slurm_age_s(j), (long long)psteps);
            rep.imported = 1;
        }
    }
    free(spectrum);
    if (e != STORE_OK && e != STORE_ECONFLICT) {
        slurm_store_failed(x, j->id, rc == 1 ? "the failure" : "the result", e);
        return;
    }
    slurm_settled(x, i, e == STORE_OK ? &rep : NULL);
}

/* Set job en->i is no longer live in Slurm (row: what Slurm says, NULL
 * when Slurm no longer knows it; en->held: squeue still lists it, else the
 * row is sacct's), with its spool files as slurm_peek read them. */
static void slurm_ended(struct slurm_x *x, const struct slurm_end *en,
                        const struct slurm_row *row)
{
    size_t i = en->i;
    struct store_slurm_job *j = &x->set.j[i];
    struct slurm_mem *mem = &x->set.mem[i];
    enum slurm_phase ph = row ? slurm_phase_of(row->state) : SLURM_ENDED;
    const char *owner = en->owner;
    char why[300];
    enum store_err e;
    int r = en->result, held = en->held;

    if (en->claimed == 1 && strcmp(owner, j->slurm_job_id) != 0) {
        /* Another Slurm job of this attempt claimed it (a duplicate
         * submission): follow that one, and import its result if ready. */
        if ((e = store_slurm_track(x->conn, j->id, owner)) != STORE_OK) {
            slurm_store_failed(x, j->id, "the Slurm job running it", e);
            return;
        }
        log_job(LOG_WARN, "slurm_track", j->id,
                "Slurm job %s ran it, not %s (a duplicate submission)", owner,
                j->slurm_job_id);
        snprintf(j->slurm_job_id, sizeof j->slurm_job_id, "%s", owner);
        if (r != 1)
            return;
    }
    if (r == 1) {
        slurm_import(x, i, en->text, en->tail);
        return;
    }
    if (r < 0)
        return; /* unreadable now: try again in the next cycle */
    /* The grace runs from when the end was first seen, and only while
     * squeue still lists the job: one squeue no longer knows (whatever
     * sacct says of it) ended at least MinJobAge (300 s by default) ago,
     * far longer than any NFS cache, so its missing result is missing.
     * Waiting for those too held every lost task of a restart for 30 s
     * before its requeue. */
    if (ph == SLURM_ENDED && !j->cancel_requested && held) {
        if (mem->ended_at == 0)
            mem->ended_at = ms_mono_s();
        if (ms_mono_s() - mem->ended_at < SLURM_RESULT_GRACE_S)
            return; /* its result may not be visible here yet */
    }
    if (j->cancel_requested) {
        e = store_job_cancelled(x->conn, j->id);
        if (e != STORE_OK && e != STORE_ECONFLICT) {
            slurm_store_failed(x, j->id, "the cancellation", e);
            return;
        }
        if (e == STORE_OK) {
            struct slurm_report rep =
                slurm_report(LOG_INFO, "job_cancelled", "cancelled", j, 0,
                             "by request (Slurm %s)", j->slurm_job_id);
            slurm_settled(x, i, &rep);
        } else {
            slurm_settled(x, i, NULL);
        }
        return;
    }
    if (ph == SLURM_CANCELED) {
        snprintf(why, sizeof why,
                 "cancelled in Slurm, not through millsimd (Slurm job %s "
                 "CANCELLED%s%s)",
                 j->slurm_job_id, row->reason[0] ? ", " : "", row->reason);
        e = store_job_fail(x->conn, j->id, why);
        if (e != STORE_OK && e != STORE_ECONFLICT) {
            slurm_store_failed(x, j->id, "the failure", e);
            return;
        }
        if (e == STORE_OK) {
            struct slurm_report rep =
                slurm_report(LOG_WARN, "job_failed", "failed", j, 0, "%s", why);
            slurm_settled(x, i, &rep);
        } else {
            slurm_settled(x, i, NULL);
        }
        return;
    }
    if (row != NULL)
        snprintf(why, sizeof why, "Slurm job %s ended %s (%s) without a result",
                 j->slurm_job_id, row->state, row->reason);
    else
        snprintf(why, sizeof why,
                 "Slurm job %s is no longer known to Slurm and left no result",
                 j->slurm_job_id);
    slurm_lost(x, i, why, en->tail);
}

/* Set job i is live in Slurm: send its scancel once its DELETE came in. */
static int slurm_live(struct slurm_x *x, size_t i)
{
    const struct store_slurm_job *j = &x->set.j[i];
    struct slurm_mem *mem = &x->set.mem[i];
    const char *args[] = {j->slurm_job_id, NULL};
    struct slurm_out o;
    char line[200];

    mem->ended_at = 0;
    if (!j->cancel_requested || mem->cancel_sent)
        return 0;
    if (slurm_run(x, SB_SCANCEL, args, &o) == 0 &&
        (o.status == 0 || !slurm_cmd_unreachable(&o))) {
        mem->cancel_sent = 1;
        log_job(LOG_INFO, "slurm_scancel", j->id, "Slurm job %s",
                j->slurm_job_id);
        slurm_out_cleanup(&o);
        return 0;
    }
    slurm_cmd_last_line(o.err, line, sizeof line);
    slurm_health_bad(x, "unreachable", line);
    slurm_out_cleanup(&o);
    return -1;
}

/* Remove the directory of every batch whose jobs all settled now. */
static void slurm_drop_batches(struct slurm_x *x)
{
    int64_t *all = NULL, *open_ = NULL;
    size_t na = slurm_set_batches(x, SW_ALL, &all);
    size_t no = slurm_set_batches(x, SW_UNSETTLED, &open_), k = 0;

    for (size_t i = 0; i < na; i++) {
        while (k < no && open_[k] < all[i])
            k++;
        if (k == no || open_[k] != all[i])
            slurm_spool_remove_batch(&x->spool, all[i]);
    }
    free(all);
    free(open_);
}

/* Commit the store batch of the jobs settled since it began: remove
 * their spool files once it committed, else leave them running. */
static void slurm_commit(struct slurm_x *x)
{
    enum store_err e = store_batch_end(x->conn);
    size_t n = 0;

    for (size_t i = 0; i < x->set.n; i++) {
        const struct store_slurm_job *j = &x->set.j[i];
        struct slurm_report *r = x->set.report ? &x->set.report[i] : NULL;
        if (x->set.settled[i] != 2)
            continue;
        n++;
        x->set.settled[i] = e == STORE_OK ? 1 : 0;
        if (e == STORE_OK)
            slurm_spool_remove_task(&x->spool, j->batch, j->task);
        if (e == STORE_OK && r != NULL && r->event != NULL) {
            if (r->metric != NULL)
                metrics_job_finished(r->metric, r->age_s, r->psteps);
            if (r->imported)
                atomic_fetch_add(&x->m_imported, 1);
            if (r->requeued)
                atomic_fetch_add(&x->m_requeued, 1);
            log_job(r->level, r->event, j->id, "%s", r->msg ? r->msg : "");
        }
        if (r != NULL) {
            free(r->msg);
            memset(r, 0, sizeof *r);
        }
    }
    if (e != STORE_OK && n > 0)
        slurm_store_failed(x, 0, "the settled jobs of a poll cycle", e);
}

/* Settle the ended jobs, SLURM_SETTLE_PER_COMMIT a store batch, each
 * batch's spool files read before it begins. */
static void slurm_settle_all(struct slurm_x *x, const struct slurm_rows *rows,
                             size_t sorted, struct slurm_end *end, size_t ne)
{
    for (size_t k = 0; k < ne; k += SLURM_SETTLE_PER_COMMIT) {
        size_t kn =
            ne - k < SLURM_SETTLE_PER_COMMIT ? ne : k + SLURM_SETTLE_PER_COMMIT;
        enum store_err e;

        for (size_t m = k; m < kn; m++)
            slurm_peek(x, &end[m]);
        e = store_batch_begin(x->conn);
        if (e != STORE_OK)
            slurm_store_failed(x, 0, "opening a poll cycle's batch", e);
        for (size_t m = k; e == STORE_OK && m < kn; m++) {
            const struct store_slurm_job *j = &x->set.j[end[m].i];
            slurm_ended(x, &end[m],
                        slurm_rows_find(rows, sorted, j->slurm_job_id));
        }
        if (e == STORE_OK)
            slurm_commit(x);
        for (size_t m = k; m < kn; m++) {
            free(end[m].text);
            end[m].text = NULL;
        }
        if (e != STORE_OK)
            return;
    }
}

int slurm_follow(struct slurm_x *x)
{
    struct slurm_rows rows = {0};
    size_t *absent = calloc(x->set.n + 1, sizeof *absent), na = 0, sorted;
    struct slurm_end *end = calloc(x->set.n + 1, sizeof *end);
    size_t ne = 0;
    int rc = -1;

    x->set.report = calloc(x->set.n + 1, sizeof *x->set.report);
    if (absent == NULL || end == NULL || x->set.report == NULL ||
        slurm_squeue(x, &rows) != 0)
        goto out;
    slurm_health_ok(x);
    sorted = rows.n;
    for (size_t i = 0; i < x->set.n; i++) {
        const struct store_slurm_job *j = &x->set.j[i];
        const struct slurm_row *row;
        if (x->set.settled[i] || j->slurm_job_id[0] == '\0')
            continue;
        row = slurm_rows_find(&rows, sorted, j->slurm_job_id);
        if (row == NULL)
            absent[na++] = i;
        else if (slurm_phase_of(row->state) != SLURM_LIVE)
            end[ne++] = (struct slurm_end){.i = i, .held = 1};
        else if (slurm_live(x, i) != 0)
            goto out;
    }
    if (na > 0 && slurm_accounting(x))
        slurm_sacct(x, absent, na, &rows);
    for (size_t k = 0; k < na; k++) {
        const struct slurm_row *row =
            slurm_rows_find(&rows, sorted, x->set.j[absent[k]].slurm_job_id);
        if (row != NULL && slurm_phase_of(row->state) == SLURM_LIVE) {
            if (slurm_live(x, absent[k]) != 0)
                goto out;
        } else {
            end[ne++] = (struct slurm_end){.i = absent[k], .held = 0};
        }
    }
    slurm_settle_all(x, &rows, sorted, end, ne);
    rc = 0;
out:
    slurm_drop_batches(x);
    for (size_t i = 0; x->set.report != NULL && i < x->set.n; i++)
        free(x->set.report[i].msg);
    free(x->set.report);
    x->set.report = NULL;
    free(end);
    free(absent);
    free(rows.r);
    return rc;
}
