/*
 * store.h — the SQLite store: connections, the pool, schema migrations,
 * start-up checks, the jobs table as the queue, results, sweeps and
 * idempotency keys. The experiment sets and diagnoses are store_gap.h,
 * fits and transfers store_models.h; every SQL statement of the daemon is
 * in store*.c (the rules they obey are at the top of store.c).
 *
 * Threading: SQLite runs in multi-thread mode; a struct store_conn is used
 * by one thread at a time. HTTP threads borrow a connection from the pool
 * (store_acquire/store_release); each worker owns one (store_conn_open).
 * Every write runs in one BEGIN IMMEDIATE transaction opened and ended by
 * the store function that makes it, so a transaction never fails half-way
 * with SQLITE_BUSY after reading, and a caller cannot leave one open.
 *
 * Errors: functions return enum store_err (0 = STORE_OK); out-params are
 * written only on success. http_reply_store_error() (http.h) is the one
 * mapping of these codes to HTTP answers.
 */
#ifndef MS_STORE_H
#define MS_STORE_H

#include <stddef.h>
#include <stdint.h>

/* The longest string or blob one value (and one row) may hold:
 * SQLITE_LIMIT_LENGTH of every connection. A longer one cannot be stored
 * at all; callers refuse it before they try (issue 19, defect 2). */
#define STORE_MAX_VALUE_BYTES (16 * 1024 * 1024)

enum store_err {
    STORE_OK = 0,
    STORE_ENOTFOUND, /* no such row (or nothing to claim) */
    STORE_EFULL,     /* queue at max_queue */
    STORE_ECONFLICT, /* state does not allow it / key reused with other body */
    STORE_EBUSY,     /* database locked past the busy timeout */
    STORE_ENOMEM,
    STORE_EIO, /* any other SQLite failure (logged) */
    /*
     * SQLITE_FULL: the disk holding the database (or its -wal file) is
     * full. The write failed as a whole — its transaction was rolled back,
     * nothing of it is stored — and the same call succeeds once space is
     * freed, so it is a transient error of the store, never of the input:
     * HTTP answers 503 disk-full with Retry-After; a worker must not
     * report a job done (or failed) whose final write returned it, but
     * keep the job's outcome and retry the write later or leave the job
     * to be requeued. store_disk_full() tells whether the last write
     * failed this way and there is no room yet (for /healthz and /metrics).
     */
    STORE_EDISKFULL,
    STORE_EQUOTA,  /* the owner's queued cost would pass max_owner_cost */
    STORE_ESTORAGE /* a new job's outputs would pass a storage quota
                      (struct store_out_quota; *over says which) */
};

const char *store_strerror(enum store_err err);

#define STORE_MUST_CHECK __attribute__((warn_unused_result))

enum store_state {
    STORE_QUEUED = 0,
    STORE_RUNNING,
    STORE_DONE,
    STORE_FAILED,
    STORE_CANCELLED,
    STORE_NSTATES
};

/* "queued", ... ; NULL for an invalid value. */
const char *store_state_name(enum store_state s);
/* -1 for an unknown name. */
int store_state_parse(const char *name);

struct store;
struct store_conn;

/*
 * Open (creating) the database, apply the embedded migrations whose number
 * is above PRAGMA user_version, each in its own transaction, and create a
 * pool of pool_size connections for HTTP threads. Refuses a database whose
 * user_version is newer than this binary or whose application_id is not
 * millsim's. err receives a one-line reason on failure.
 */
STORE_MUST_CHECK enum store_err store_open(const char *path, int pool_size,
                                           struct store **out, char *err,
                                           size_t errlen);
/* Close every connection (NULL-safe). All borrowed connections must have
 * been released and worker connections closed first. */
void store_close(struct store *st);

/* Process-wide SQLite settings (its error log into ours, a heap limit):
 * once, in main, before any thread or connection exists. */
void store_global_init(void);

/* How long a statement waits for another connection's write lock before
 * it fails with STORE_EBUSY (--busy-timeout; 5000 ms when never set).
 * Applies to the pool at once and to connections opened later; call from
 * main's thread before the pool is used. */
void store_set_busy_timeout(struct store *st, int ms);

/*
 * Job-final hooks: fn runs inside the transaction that makes a job final
 * (done, failed or cancelled), after the job's row changed and with the
 * connection that holds the write lock, so what it writes commits with
 * the state change or not at all. A hook error rolls the whole
 * transaction back and is returned by the store function that made the
 * change. Store functions that make jobs final: store_job_finish,
 * store_job_fail, store_job_cancelled (workers), store_job_cancel of a
 * queued job (DELETE /v1/jobs/{id}) and store_gap_diag_cancel. Not
 * store_recover, which runs before any module started: a module's start
 * hook settles what recovery made final. Register from main's thread
 * before workers and HTTP start (router_start runs the modules' start
 * hooks then). 0, or -1 when STORE_HOOKS_MAX hooks are registered.
 */
typedef enum store_err (*store_final_fn)(void *ctx, struct store_conn *c,
                                         int64_t job_id,
                                         enum store_state state);
int store_on_final(struct store *st, store_final_fn fn, void *ctx);

/* Run fn(ctx, c) in one BEGIN IMMEDIATE transaction: committed when fn
 * returns STORE_OK, else rolled back and fn's error returned. For a
 * module's state change that is decided by reads (e.g. settling a
 * diagnosis at start); fn calls the store_*_tx functions. */
typedef enum store_err (*store_tx_fn)(void *ctx, struct store_conn *c);
STORE_MUST_CHECK enum store_err store_transact(struct store_conn *c,
                                               store_tx_fn fn, void *ctx);

/* One durable commit for many state changes (the Slurm executor's
 * settling of a poll cycle): between store_batch_begin and
 * store_batch_end every write function called on c still runs its own
 * transaction, but as a SAVEPOINT inside one BEGIN IMMEDIATE that only
 * store_batch_end commits (one fsync instead of one per change). A write
 * that fails rolls back only its own change; once SQLite has rolled the
 * whole batch back (a full disk), every later write on c fails with
 * STORE_EIO until store_batch_end, which then returns that error too.
 * The caller must hold no other transaction, keep the batch short (other
 * connections wait for its write lock) and treat every change of a batch
 * whose end failed as not made. Not for pooled connections. */
STORE_MUST_CHECK enum store_err store_batch_begin(struct store_conn *c);
STORE_MUST_CHECK enum store_err store_batch_end(struct store_conn *c);

/* Borrow a pooled connection; blocks while all are in use. A thread
 * holds at most one at a time (a second borrow is logged as
 * store_nested_acquire: it can deadlock the pool). */
struct store_conn *store_acquire(struct store *st);
void store_release(struct store *st, struct store_conn *c);

/* A dedicated connection (for a worker thread). */
STORE_MUST_CHECK enum store_err store_conn_open(struct store *st,
                                                struct store_conn **out);
void store_conn_close(struct store_conn *c); /* NULL-safe */

/*
 * Startup integrity: if the last run did not end cleanly,
 * run PRAGMA quick_check. Returns STORE_EIO with the check's first line in
 * detail when the file is damaged (the daemon must not serve it). Either
 * way marks the run as in progress (clean_shutdown = 0). *was_clean says
 * what the last run did.
 */
STORE_MUST_CHECK enum store_err store_startup_check(struct store_conn *c,
                                                    int *was_clean,
                                                    char *detail, size_t n);
/* At a clean exit: clean_shutdown = 1. */
STORE_MUST_CHECK enum store_err store_mark_clean(struct store_conn *c);

/* PRAGMA user_version of the open database. */
int store_schema_version(struct store_conn *c);

/*
 * Disk state. store_disk_full() is 0 while the database's disk has room;
 * after a write failed with STORE_EDISKFULL it is the time (ms since the
 * epoch) of the first such failure, until the file system has 1 MiB free
 * again (checked by this call and by every commit; a commit alone proves
 * nothing, as a small one can reuse the pages of a checkpointed -wal
 * file on a full disk). store_disk_free() is the space left to
 * unprivileged users on the file system of the database, in bytes (-1 if
 * unknown). Any thread.
 */
int64_t store_disk_full(struct store *st);
long long store_disk_free(const struct store *st);
/* SQLITE_FULL errors met since the start (for /metrics). */
uint64_t store_disk_full_count(const struct store *st);

/* One row of jobs (+ its result when done). Strings are malloc'd. */
struct store_job {
    int64_t id;
    enum store_state state;
    char mill[32];
    double progress;
    int attempts;
    int max_attempts; /* claims before it fails (--max-attempts then) */
    int64_t cost;     /* estimated particle-steps; -1: not recorded
                         (a row of a daemon before migration 0006) */
    int cancel_requested;
    int64_t created_at, started_at, finished_at; /* ms; 0 = not yet */
    char executor[8]; /* the executor that claimed it, "" = never claimed */
    char run_id[48];  /* the id its executor gave the current attempt
                         (view job_run_ids: a Slurm task "<array job>_<task>"),
                         "" = none (yet) */
    char *spec;       /* resolved spec JSON */
    char *error;      /* why it failed; for a queued or running job, why its
                         last attempt was requeued (NULL: none) */
    char *result;     /* result JSON, NULL unless done (and asked for) */
    int64_t queue_position; /* 1 = claimed next; 0 unless queued */
    int warnings;           /* entries of the result's warnings */
    /* its collision log (job_collision_logs), if has_coll_log */
    int has_coll_log;
    int64_t coll_events, coll_kept;
    int coll_complete;
    int64_t outputs_removed_at; /* ms its frames and collision log were
                                   deleted by retention; 0: kept */
};
void store_job_cleanup(struct store_job *job); /* frees the strings */

/* Read job id; with_result also loads results.body. */
STORE_MUST_CHECK enum store_err store_job_get(struct store_conn *c, int64_t id,
                                              int with_result,
                                              struct store_job *out);

/* The spectrum JSON of a done job (malloc'd). ENOTFOUND when there is no
 * such job; ECONFLICT when it is not done; *out_state gets its state. */
STORE_MUST_CHECK enum store_err store_job_spectrum(struct store_conn *c,
                                                   int64_t id,
                                                   enum store_state *out_state,
                                                   char **out_spectrum);

/* A live (queued, running or done) job with this spec hash, without
 * taking the write lock; *out_client (may be NULL) says whether a client
 * asked for it (store_submit.client). ENOTFOUND when none. */
STORE_MUST_CHECK enum store_err store_job_find_live(struct store_conn *c,
                                                    const char *spec_hash,
                                                    int64_t *out_id,
                                                    int *out_client);

/* The storage quotas on jobs' outputs (--max-frames-storage,
 * --max-client-frames-storage, --max-collisions-storage,
 * --max-client-collisions-storage): bytes charged to all jobs, and to the
 * jobs of one owner (store_outputs.h). */
struct store_out_quota {
    long long max_frames, max_client_frames;
    long long max_collisions, max_client_collisions;
};

/* Which quota a refused job would have passed. */
enum store_out_over {
    STORE_OUT_OVER_NONE = 0,
    STORE_OUT_OVER_FRAMES,
    STORE_OUT_OVER_CLIENT_FRAMES,
    STORE_OUT_OVER_COLLISIONS,
    STORE_OUT_OVER_CLIENT_COLLISIONS
};

struct store_submit {
    const char *mill;
    const char *spec_json;
    const char *spec_hash;
    const char *idem_principal; /* NULL = no Idempotency-Key */
    const char *idem_key;
    long long max_queue;
    int max_attempts;
    long long idem_ttl_s;
    int client; /* 1: a client asked for this run itself (POST /v1/jobs, a
                   transfer's confirmation), so DELETE /v1/diagnoses/{id}
                   never cancels it; recorded on the new, the existing
                   and the replayed job alike */
    /* Charging a new job: its estimated cost (particle-steps) and the
     * client it is charged to (NULL: nobody). With owner set and
     * max_owner_cost > 0, an insert that would take the owner's queued
     * cost past max_owner_cost fails with STORE_EQUOTA. An existing or
     * replayed job is charged nothing. */
    int64_t cost;
    const char *owner;
    long long max_owner_cost;
    /* The bytes its outputs are charged (frames, collision log: the
     * spec's estimate, schema/0019_outputs.sql) and the storage quotas
     * (NULL: none) a new job is checked against; STORE_ESTORAGE with
     * *out_over (not NULL with out_quota) naming the quota passed. */
    int64_t out_bytes[2];
    const struct store_out_quota *out_quota;
    enum store_out_over *out_over;
};

/* What a submission did; the HTTP layer maps it to a status code (the
 * store keeps no HTTP status: idempotency_keys.outcome holds this). */
enum store_outcome {
    STORE_NEW,     /* a queued job was inserted */
    STORE_EXISTING /* an identical live job was returned */
};

struct store_submit_out {
    int64_t id;
    enum store_outcome outcome; /* of the (first) answer when replayed */
    int replayed; /* 1: answered from the Idempotency-Key record */
};

/*
 * Submit one job in one transaction: replay an Idempotency-Key (ECONFLICT
 * if it was used with another spec; the outcome recorded with the key),
 * else return a live job with the same hash (STORE_EXISTING), else insert
 * a queued job (STORE_NEW; EFULL when max_queue jobs are queued), then
 * record the key with that outcome and, with in->client, mark the job as
 * asked for by a client.
 */
STORE_MUST_CHECK enum store_err store_job_submit(struct store_conn *c,
                                                 const struct store_submit *in,
                                                 struct store_submit_out *out);

/* Who pays for the new jobs of a request (see struct store_submit). */
struct store_charge {
    const char *owner;        /* NULL: nobody, no cap */
    long long max_owner_cost; /* 0: no cap */
    /* the storage quotas on outputs (NULL: none) and which one a refused
     * request would pass (written on STORE_ESTORAGE) */
    const struct store_out_quota *out;
    enum store_out_over *over;
};

/*
 * Create a sweep of n points in one transaction: each point reuses a live
 * job with its hash or inserts a queued one, of cost costs[i] (costs may
 * be NULL: not recorded) charged to charge (may be NULL). EFULL (nothing
 * written) when the new jobs would take the queue past max_queue, EQUOTA
 * when they would take the owner's queued cost past its cap, ESTORAGE
 * when their outputs (out_bytes[2 i] frames, [2 i + 1] collision log;
 * NULL: none) would pass a quota of charge->out. job_ids[] (n entries)
 * and *out_new (number of jobs inserted) are written on success.
 */
STORE_MUST_CHECK enum store_err store_sweep_create(
    struct store_conn *c, const char *mill, const char *grid_json, size_t n,
    const char *const *specs, const char *const *hashes,
    const char *const *mills, const int64_t *costs, const int64_t *out_bytes,
    const struct store_charge *charge, long long max_queue, int max_attempts,
    int64_t *out_sweep_id, int64_t *job_ids, size_t *out_new);

struct store_sweep {
    int64_t id;
    char mill[32];
    char *grid; /* malloc'd */
    int64_t created_at;
};
void store_sweep_cleanup(struct store_sweep *sw);

/* Called for each row; nonzero stops the walk (and is returned). */
typedef int (*store_job_fn)(void *ctx, const struct store_job *job);

/* The sweep and, through fn, its jobs (with results) in grid order. */
STORE_MUST_CHECK enum store_err store_sweep_get(struct store_conn *c,
                                                int64_t id,
                                                struct store_sweep *out,
                                                store_job_fn fn, void *ctx);

/*
 * List jobs newest first: state < 0 means any, mill NULL means any,
 * before_id 0 means from the newest; at most limit rows, with results.
 * *out_more is 1 when rows beyond the limit exist.
 */
STORE_MUST_CHECK enum store_err store_job_list(struct store_conn *c, int state,
                                               const char *mill,
                                               int64_t before_id, int limit,
                                               store_job_fn fn, void *ctx,
                                               int *out_more);

/* Which jobs a list wants: state < 0 any; mill NULL any; sweep_id 0 any
 * (else the points of that sweep); warned < 0 any, 1 only jobs whose
 * result has warnings, 0 only the others. */
struct store_job_filter {
    int state;
    const char *mill;
    int64_t sweep_id;
    int warned;
};

/* store_job_list with every filter of GET /v1/jobs. */
STORE_MUST_CHECK enum store_err
store_job_list_where(struct store_conn *c, const struct store_job_filter *f,
                     int64_t before_id, int limit, store_job_fn fn, void *ctx,
                     int *out_more);

/* One sweep of a list: its row and the states of its points. */
struct store_sweep_row {
    struct store_sweep sweep; /* grid borrowed: valid during the call */
    int points;
    int64_t counts[STORE_NSTATES];
    int warned; /* points whose result has warnings */
};
typedef int (*store_sweep_fn)(void *ctx, const struct store_sweep_row *row);

/* Sweeps newest first with ids below before_id (0: from the newest), at
 * most limit, one SQL query; *out_more as for store_job_list. */
STORE_MUST_CHECK enum store_err store_sweep_list(struct store_conn *c,
                                                 int64_t before_id, int limit,
                                                 store_sweep_fn fn, void *ctx,
                                                 int *out_more);

/*
 * Cancel: a queued job becomes cancelled at once (*out_state CANCELLED,
 * job-final hooks run); a running one gets cancel_requested = 1
 * (*out_state RUNNING) and its worker finishes it. ECONFLICT for a
 * finished job (its state in *out_state), ENOTFOUND for none.
 */
STORE_MUST_CHECK enum store_err
store_job_cancel(struct store_conn *c, int64_t id, enum store_state *out_state);

/* ------------------------------------------------------- worker side */

/* Claim the oldest queued job for the executor named executor (state ->
 * running, attempts + 1, jobs.executor = executor). ENOTFOUND when the
 * queue is empty. *out has id, spec, attempts. */
STORE_MUST_CHECK enum store_err store_job_claim(struct store_conn *c,
                                                const char *executor,
                                                struct store_job *out);

/* Record progress of a running job; *out_cancel gets cancel_requested. */
STORE_MUST_CHECK enum store_err store_job_progress(struct store_conn *c,
                                                   int64_t id, double progress,
                                                   int *out_cancel);

/* Result + state done in one transaction (only if still running;
 * ECONFLICT otherwise), with the job-final hooks. */
STORE_MUST_CHECK enum store_err
store_job_finish(struct store_conn *c, int64_t id, const char *result_json,
                 const char *spectrum_json, int64_t particle_steps);

/* queued or running -> failed with the reason, with the job-final
 * hooks (a job already final is left alone: STORE_OK). */
STORE_MUST_CHECK enum store_err store_job_fail(struct store_conn *c, int64_t id,
                                               const char *error);

/* running -> cancelled (a user asked), with the job-final hooks. */
STORE_MUST_CHECK enum store_err store_job_cancelled(struct store_conn *c,
                                                    int64_t id);

/* running -> queued with attempts - 1 (shutdown interrupted it: the claim
 * does not count against max_attempts). */
STORE_MUST_CHECK enum store_err store_job_requeue(struct store_conn *c,
                                                  int64_t id);

/*
 * Start-up recovery, before any worker runs. died lists (NULL-terminated)
 * the executors whose jobs ran inside the daemon and so died with it;
 * their running jobs, and those of no executor, are recovered: one whose
 * cancel was requested becomes cancelled, every other one goes back to
 * queued (the claim counts). The running jobs of any other executor are
 * left for executor_start (re-attached, or handed back with
 * store_job_release). Then a queued job that has been claimed
 * max_attempts times fails ("abandoned: the daemon stopped while running
 * it N times"), and expired idempotency keys are purged.
 */
STORE_MUST_CHECK enum store_err
store_recover(struct store_conn *c, const char *const *died,
              long long idem_ttl_s, int *out_requeued, int *out_failed);

/*
 * Hand back every running job of the executor named executor, in one
 * transaction: back to the queue with the claim not counted (attempts -
 * 1; the job did not stop the daemon), or cancelled with the job-final
 * hooks when its cancel had been requested. *out_requeued and
 * *out_cancelled count them; up to nids run ids of the requeued ones
 * ("(none)" for a job without one) are copied into ids, so the caller can
 * say which runs may still be going on.
 */
STORE_MUST_CHECK enum store_err
store_job_release(struct store_conn *c, const char *executor, int *out_requeued,
                  int *out_cancelled, char (*ids)[48], int nids);

/* Number of jobs per state (counts[STORE_NSTATES]). */
STORE_MUST_CHECK enum store_err store_job_counts(struct store_conn *c,
                                                 int64_t *counts);

#endif /* MS_STORE_H */
