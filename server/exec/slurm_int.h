/*
 * slurm_int.h — what the files of the Slurm executor share and nothing
 * else sees: executor_slurm.c (start, stop, the dispatcher loop, claiming
 * and submitting batches), slurm_settle.c (following submitted jobs with
 * squeue/sacct and settling each one: importing its result, requeueing or
 * failing it, cancelling it) and slurm_x.c (the helpers both call: health,
 * store failures, the set's batches, running a command). Calls run one
 * way: executor_slurm.c -> slurm_settle.c -> slurm_x.c.
 *
 * Everything here is used by the dispatcher thread only, except the
 * fields marked "under mu" (health, read by /healthz) and the atomics
 * (metrics).
 */
#ifndef MS_SLURM_INT_H
#define MS_SLURM_INT_H

#include <pthread.h>
#include <stdatomic.h>
#include <stddef.h>
#include <stdint.h>

#include "config.h"
#include "slurm_cmd.h"
#include "slurm_spool.h"
#include "store.h"
#include "store_slurm.h"

/* A COMPLETED task whose result file cannot be seen yet is given this
 * long (an NFS client may cache "no such file" for up to acdirmax, 30 to
 * 60 s by default) before its attempt counts as failed. */
#define SLURM_RESULT_GRACE_S 30.0
#define SLURM_CMD_TIMEOUT_S  60.0

enum slurm_bin { SB_SBATCH, SB_SQUEUE, SB_SCANCEL, SB_SACCT, SB_N };

/* What the dispatcher remembers of one running job between cycles. */
struct slurm_mem {
    double ended_at; /* first seen ended without a result (grace) */
    int cancel_sent; /* scancel was answered */
};

struct slurm_report;

/* The running jobs of one cycle, read from the database, by job id. */
struct slurm_set {
    struct store_slurm_job *j;
    int *settled;          /* 1 once this cycle ended it (or requeued it) */
    struct slurm_mem *mem; /* carried over from the last cycle by id */
    /* slurm_settle.c, during slurm_follow: what each job settled in the
     * open store batch reports once it committed (n entries) */
    struct slurm_report *report;
    size_t n, cap;
};

/* Which jobs of the set slurm_set_batches() looks at. */
enum slurm_which {
    SW_UNSUBMITTED, /* not settled, no array id stored */
    SW_SUBMITTED,   /* not settled, array id stored */
    SW_UNSETTLED,   /* not settled */
    SW_ALL
};

struct slurm_x {
    const struct config *cfg;
    struct store *store;
    struct store_conn *conn;
    struct slurm_spool spool;
    char instance[16];
    char bin[SB_N][CONFIG_PATH_MAX]; /* "" for a missing sacct */
    char extra_buf[1024];            /* --slurm-sbatch-args, split */
    const char *extra[64];
    int nextra;
    int accounting; /* sacct: -1 not known yet, 0 off, 1 on */

    pthread_t thread;
    int started;
    pthread_mutex_t mu;
    pthread_cond_t cv;
    int rung;
    atomic_int stopping;

    /* health, under mu */
    char health[16]; /* "ok", "unreachable", "refusing", "spool" */
    int64_t since_ms;
    char detail[200];
    /* back-off of contacts with Slurm and of failed store writes */
    double next_contact, backoff;
    double store_backoff;
    int store_failed; /* a store write failed in this cycle */

    /* dispatcher thread only */
    int64_t *fresh; /* batches claimed here and never given to sbatch */
    size_t nfresh, capfresh;
    struct slurm_set set;

    /* metrics */
    atomic_int inflight;
    atomic_ullong m_sbatch, m_submitted, m_imported, m_requeued;
    atomic_ullong m_cmd_fail[SB_N], m_unreachable;
    atomic_llong m_poll_us;
};

/* slurm_x.c. Health: the back end answered (resets the back-off), or a contact
 * failed (kind "unreachable", "refusing" or "spool"; logged when the
 * state changes; the next contact is backed off). */
void slurm_health_ok(struct slurm_x *x);
void slurm_health_bad(struct slurm_x *x, const char *kind, const char *detail);

/* A store write failed (logged, counted; the cycle backs off). */
void slurm_store_failed(struct slurm_x *x, int64_t job_id, const char *what,
                        enum store_err e);

/* The distinct batches of the set's jobs of kind which, ascending, into
 * *out (malloc'd; NULL when none or out of memory); their number. */
size_t slurm_set_batches(const struct slurm_x *x, enum slurm_which which,
                         int64_t **out);

/* Run Slurm command b with the arguments args (NULL-terminated, without
 * argv[0]); counts failures. 0 ran (see o->status), -1 could not. */
int slurm_run(struct slurm_x *x, enum slurm_bin b, const char *const *args,
              struct slurm_out *o);

/* "ms-<instance>-b<batch>", the --job-name of batch. */
void slurm_batch_name(const struct slurm_x *x, int64_t batch, char *out,
                      size_t n);

/* slurm_settle.c: query Slurm for every submitted job of the set and
 * settle those that ended. 0, or -1 when Slurm could not be reached (the
 * cycle stops; nothing was decided). */
int slurm_follow(struct slurm_x *x);

/* slurm_settle.c: whether sacct can be asked (detected on first use). */
int slurm_accounting(struct slurm_x *x);

#endif /* MS_SLURM_INT_H */
