/*
 * store_int.h — what the files of the store (store.c, store_jobs.c,
 * store_queue.c, store_gap.c, store_models.c, store_slurm.c, store_frames.c)
 * share and nothing else sees: the connection and pool structs, the one
 * table of statement ids, the statement cache, the error mapping, column
 * copies and the transaction helpers. The rules they all obey are at the top of
 * store.c.
 *
 * SQLite's headers are included here and in store*.c only.
 */
#ifndef MS_STORE_INT_H
#define MS_STORE_INT_H

#include <pthread.h>
#include <sqlite3.h>
#include <stdatomic.h>
#include <stddef.h>
#include <stdint.h>

#include "store.h"

/*
 * Every cached statement of the store. Each file keeps the SQL text of its
 * own statements in a table indexed by these ids (designated
 * initializers), so the text sits beside the code that binds it; the
 * cache of a connection has one slot per id.
 */
enum store_q {
    /* store_jobs.c */
    Q_JOB_GET,
    Q_JOB_SPECTRUM,
    Q_FIND_LIVE,
    Q_IDEM_GET,
    Q_IDEM_DEL,
    Q_IDEM_INS,
    Q_COUNT_QUEUED,
    Q_JOB_INS,
    Q_MARK_CLIENT,
    Q_SWEEP_INS,
    Q_SWEEP_JOB_INS,
    Q_SWEEP_GET,
    Q_SWEEP_JOBS,
    Q_SWEEP_LIST,
    Q_LIST,
    Q_CANCEL_QUEUED,
    Q_CANCEL_RUNNING,
    Q_STATE,
    Q_OWNER_COST,
    /* store_queue.c */
    Q_CLAIM,
    Q_PROGRESS,
    Q_RESULT_INS,
    Q_DONE,
    Q_FAIL,
    Q_CANCELLED,
    Q_REQUEUE,
    Q_RECOVER_CANCEL,
    Q_RECOVER_RUNNING,
    Q_RECOVER_FAIL,
    Q_IDEM_PURGE,
    Q_COUNTS,
    Q_RELEASE_LIST,
    /* store_gap.c */
    Q_EXP_GET,
    Q_EXP_FIND,
    Q_EXP_INS,
    Q_EXP_DIAGS,
    Q_EXP_LIST,
    Q_DIAG_GET,
    Q_DIAG_RUNS,
    Q_DIAG_RESULTS,
    Q_DIAG_SETTLE,
    Q_DIAG_FIND,
    Q_DIAG_INS,
    Q_DIAG_JOB_INS,
    Q_DIAG_LIST,
    Q_DIAG_OF_JOB,
    Q_DIAG_PENDING,
    Q_DIAG_READY,
    Q_DIAG_CANCEL,
    Q_DIAG_CANCEL_JOBS,
    /* store_models.c */
    Q_FIT_ALL,
    Q_FIT_INS,
    Q_TRANSFER_INS,
    Q_TRANSFER_GET,
    /* store_frames.c */
    Q_FRAMES_CLEAR,
    Q_FRAME_PUT,
    Q_FRAMES_LIST,
    Q_FRAME_MEDIA,
    Q_FRAME_JAR,
    /* store_collisions.c */
    Q_COLL_CLEAR,
    Q_COLL_CLEAR_LOG,
    Q_COLL_PUT,
    Q_COLL_LOG_PUT,
    Q_COLL_LOG_GET,
    Q_COLL_CHUNK,
    /* store_meshes.c */
    Q_MESH_PUT,
    Q_MESH_SUMMARY,
    Q_MESH_DATA,
    Q_MESH_CHUNK_PUT,
    Q_MESH_LEN,
    Q_MESH_EXISTS,
    Q_MESH_BYTES_ALL,
    Q_MESH_BYTES_CLIENT,
    Q_BYTES_FRAMES,
    Q_BYTES_COLLISIONS,
    /* store_outputs.c */
    Q_OUT_SUM_ALL,
    Q_OUT_SUM_OWNER,
    Q_OUT_EXPIRE_PICK,
    Q_OUT_EXPIRE_FRAMES,
    Q_OUT_EXPIRE_COLL,
    Q_OUT_EXPIRE_LOG,
    Q_OUT_EXPIRE_MARK,
    Q_OUT_REMOVED_AT,
    /* store_grinding.c */
    Q_GRIND_INS,
    Q_GRIND_GET,
    Q_GRIND_SETTLE,
    Q_GFIT_INS,
    Q_GFIT_GET,
    Q_GFIT_SETTLE,
    Q_GRIND_OF_JOB,
    Q_GFIT_OF_JOB,
    Q_GRIND_PENDING,
    Q_GFIT_PENDING,
    Q_GRIND_LIST,
    /* store_slurm.c */
    Q_SL_INSTANCE,
    Q_SL_PICK,
    Q_SL_BATCH_INS,
    Q_SL_CLAIM,
    Q_SL_INFLIGHT,
    Q_SL_SPECS,
    Q_SL_SUBMITTED,
    Q_SL_JOBIDS,
    Q_SL_TRACK,
    Q_SL_REQUEUE,
    Q_SL_JOB_INS,
    Q_COUNT
};

#define STORE_HOOKS_MAX 4

struct store_conn {
    struct store *st;
    sqlite3 *db;
    sqlite3_stmt *stmts[Q_COUNT];
    /* store_batch_begin: 1 while a batch is open (store_begin then opens
     * a SAVEPOINT), 2 once SQLite rolled it back (writes refused). */
    int batch;
};

struct store {
    char *path;
    int busy_ms;
    pthread_mutex_t mu;
    pthread_cond_t freed;
    struct store_conn **pool;
    int pool_size;
    int nfree;
    struct store_conn **free_list;
    struct {
        store_final_fn fn;
        void *ctx;
    } hooks[STORE_HOOKS_MAX];
    int nhooks;
    /* Disk state (store_disk_full): ms of the first SQLITE_FULL since the
     * last committed write, 0 while writes succeed; and the count. */
    atomic_llong disk_full_since;
    atomic_ullong disk_full_count;
};

/* Map an SQLite result code to ours, logging what is not routine; an
 * SQLITE_FULL also marks the disk full (store_disk_full). */
enum store_err store_map(struct store_conn *c, int rc, const char *what);

/* Copy column col of the row s stands on into a malloc'd buffer (*out,
 * NUL-terminated after its len bytes; *out_len = len unless NULL): the
 * one copy of a BLOB or TEXT row out of SQLite's memory, which the next
 * step or reset frees. STORE_OK or STORE_ENOMEM (nothing written). */
enum store_err store_blob_copy(sqlite3_stmt *s, int col, char **out,
                               size_t *out_len);

/* The cached statement q with text sql, prepared on first use; NULL on
 * failure (logged). Hand it back with store_done(). */
sqlite3_stmt *store_stmt(struct store_conn *c, enum store_q q, const char *sql);
/* Reset a cached statement and clear its bindings (NULL-safe). */
void store_done(sqlite3_stmt *s);
/* Step s once (an INSERT, UPDATE or DELETE), then store_done(s). */
enum store_err store_step_done(struct store_conn *c, sqlite3_stmt *s,
                               const char *what);

/* One SQL text without parameters (BEGIN, COMMIT, PRAGMA, migrations). */
enum store_err store_exec(struct store_conn *c, const char *sql);

/* BEGIN IMMEDIATE / COMMIT (rolls back when it fails) / ROLLBACK; inside
 * a batch (store_batch_begin) SAVEPOINT / RELEASE / ROLLBACK TO. */
enum store_err store_begin(struct store_conn *c);
enum store_err store_commit(struct store_conn *c);
void store_rollback(struct store_conn *c);
/* BEGIN (deferred): one read snapshot for several statements; end it
 * with store_rollback(). */
enum store_err store_begin_read(struct store_conn *c);
/* STORE_OK inside a write transaction; STORE_EIO (logged with what)
 * outside one: for the functions that must join the caller's. */
enum store_err store_in_tx(struct store_conn *c, const char *what);

/* Run the job-final hooks (store_on_final) inside the caller's
 * transaction; the first error stops them and is returned. */
enum store_err store_final(struct store_conn *c, int64_t job_id,
                           enum store_state state);

/* The first column (an id) of every row of s, bound by the caller, into
 * a malloc'd array (NULL when none) and its count; resets s. STORE_EIO
 * when s is NULL (a statement that did not prepare: pass STMT() as is). */
enum store_err store_ids(struct store_conn *c, sqlite3_stmt *s,
                         int64_t **out_ids, size_t *out_n);
/* Column copies: a malloc'd string (NULL for NULL; -1 when out of
 * memory) and a bounded copy into buf ("" for NULL). */
int store_dup_col(sqlite3_stmt *s, int col, char **out);
void store_copy_col(sqlite3_stmt *s, int col, char *buf, size_t n);

/* The rowid of the last INSERT and the rows changed by the last
 * statement on c. */
int64_t store_last_id(struct store_conn *c);
int store_changes(struct store_conn *c);

/* Shared by store_jobs.c and store_queue.c: the JOB_COLS of the current
 * row into *out (strings malloc'd); an UPDATE of one job binding (id, ms,
 * text) with *changed the row count (may be NULL). */
enum store_err store_read_job(sqlite3_stmt *s, int with_result,
                              struct store_job *out);
enum store_err store_update_job(struct store_conn *c, enum store_q q,
                                const char *sql, int64_t id, int64_t ms,
                                const char *text, int *changed);
/* Inside the caller's transaction: cancel job id as DELETE /v1/jobs/{id}
 * does (store_job_cancel), with the job-final hooks for a queued one.
 * *out_state: CANCELLED (was queued), RUNNING (cancel requested) or the
 * final state it already had (ECONFLICT). */
enum store_err store_cancel_job_tx(struct store_conn *c, int64_t id,
                                   enum store_state *out_state);

/* The columns store_read_job() reads, from jobs j LEFT JOIN results r.
 * The queue position (column 12) counts the queued jobs up to this one:
 * the workers claim the lowest id first (store_queue.c), through the
 * (state, id) index; the executor (migration 0009) and the id it gave the
 * current attempt (the view job_run_ids, migration 0012) are columns 14
 * and 15, max_attempts and the cost estimate (migration
 * 0006) columns 16 and 17, the collision log's summary 18, when
 * retention removed the outputs (migration 0019; 0: never) 19. */
#define STORE_JOB_COLS                                                         \
    "j.id, j.state, j.mill, j.progress, j.attempts, j.cancel_requested, "      \
    "j.created_at, j.started_at, j.finished_at, j.spec, j.error, r.body, "     \
    "CASE WHEN j.state = 'queued' THEN (SELECT count(*) FROM jobs q "          \
    "WHERE q.state = 'queued' AND q.id <= j.id) END, "                         \
    "coalesce(r.warnings, 0), j.executor, "                                    \
    "(SELECT x.run_id FROM job_run_ids x WHERE x.job_id = j.id), "             \
    "j.max_attempts, "                                                         \
    "j.cost, (SELECT l.events || ' ' || l.kept || ' ' || l.complete "          \
    "FROM job_collision_logs l WHERE l.job_id = j.id), "                       \
    "coalesce(j.outputs_removed_at, 0) "

#endif /* MS_STORE_INT_H */
