/*
 * store.c — SQLite persistence of millsimd: connections, the pool,
 * migrations, transactions, the job-final hooks and the start-up checks.
 * The tables are worked by store_jobs.c (jobs, results, sweeps and
 * idempotency keys: the client's side), store_queue.c (the same rows: the
 * workers' side), store_gap.c (experiments, diagnoses) and store_models.c
 * (fits, transfers). Nothing outside store*.c sees SQLite.
 *
 * Invariants every store*.c file protects, for every table:
 *  - The jobs table is the queue. A job row is written before its 202 is
 *    sent, and a result row is written in the same transaction as the
 *    state change to done, so a daemon killed at any moment loses neither
 *    an accepted job nor a finished result.
 *  - One state change, one transaction: every function that writes opens
 *    its own BEGIN IMMEDIATE transaction and ends it before it returns;
 *    the reads that decide the write are made (or repeated) inside it. No
 *    caller holds a transaction open, with one exception: a batch
 *    (store_batch_begin/end) on a dedicated connection, inside which each
 *    state change is a SAVEPOINT of its own and one COMMIT makes them all
 *    durable at once. What must change together with a
 *    job's state (a diagnosis settled by its last job) runs inside that
 *    job's transaction through the job-final hooks (store_on_final), and a
 *    module's own read-then-write runs in store_transact(); the *_tx
 *    functions such code calls refuse to run outside a transaction.
 *  - SQL text is constant: values are always bound (sqlite3_bind_*), never
 *    formatted in. The one exception is "PRAGMA user_version = N", which
 *    cannot take a parameter; N comes from the embedded migration table.
 *  - Each connection caches its prepared statements: one slot per id of
 *    enum store_q (store_int.h), whose SQL text sits in the q_sql table of
 *    the file that runs it. A statement is reset and its bindings cleared
 *    before it goes back to the cache. Only the start-up statements
 *    (migrations, PRAGMAs, the clean-shutdown flag), which run once per
 *    process, are prepared and finalized on the spot.
 *  - Out-params are written only on success, and strings handed out are
 *    malloc'd copies, never pointers into SQLite's rows.
 *
 * Threading: a struct store_conn belongs to one thread at a time. The pool
 * (mutex + condition variable) hands connections to HTTP threads. The
 * hook table and the busy timeout are written from main's thread before
 * any other thread uses the store, and only read afterwards.
 */
#include "store.h"

#include <errno.h>
#include <pthread.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/statvfs.h>

#include "embedded.h"
#include "log.h"
#include "millsim/util/pathname.h"
#include "store_int.h"
#include "util.h"

#define STORE_APPLICATION_ID 0x4d534d44 /* "MSMD" */
#define STORE_BUSY_MS        5000
#define STORE_HEAP_LIMIT     (512LL * 1024 * 1024)
#define STORE_DISK_ROOM      (1024LL * 1024) /* free bytes: no longer full */

static const char *const state_names[STORE_NSTATES] = {
    "queued", "running", "done", "failed", "cancelled"};

const char *store_state_name(enum store_state s)
{
    return (unsigned)s < STORE_NSTATES ? state_names[s] : NULL;
}

int store_state_parse(const char *name)
{
    for (int i = 0; i < STORE_NSTATES; i++)
        if (name != NULL && strcmp(name, state_names[i]) == 0)
            return i;
    return -1;
}

const char *store_strerror(enum store_err err)
{
    switch (err) {
    case STORE_OK:
        return "ok";
    case STORE_ENOTFOUND:
        return "not found";
    case STORE_EFULL:
        return "queue full";
    case STORE_ECONFLICT:
        return "conflict";
    case STORE_EBUSY:
        return "database busy";
    case STORE_ENOMEM:
        return "out of memory";
    case STORE_EIO:
        return "database error";
    case STORE_EDISKFULL:
        return "the database's disk is full";
    case STORE_EQUOTA:
        return "the client's queued cost is at its cap";
    case STORE_ESTORAGE:
        return "the outputs would pass a storage quota";
    }
    return "unknown";
}

/* ------------------------------------------------- shared by store*.c */

/* An I/O error whose system error is ENOSPC (growing the -shm file, an
 * fsync) is the same full disk as SQLITE_FULL. */
static int store_enospc(struct store_conn *c, int rc)
{
    return c != NULL && (rc & 0xff) == SQLITE_IOERR &&
           sqlite3_system_errno(c->db) == ENOSPC;
}

/* An SQLITE_FULL on c: the disk is full from now until a write commits.
 * Logged once per episode, not once per failing request. */
static void store_disk_note(struct store_conn *c, const char *what)
{
    long long none = 0;

    if (c == NULL || c->st == NULL)
        return;
    atomic_fetch_add(&c->st->disk_full_count, 1);
    if (atomic_compare_exchange_strong(&c->st->disk_full_since, &none,
                                       (long long)util_now_ms()))
        log_msg(LOG_ERROR, "disk_full",
                "%s: the disk of the database is full (%s); writes answer "
                "503 until space is freed",
                what, sqlite3_errmsg(c->db));
}

/* Is there room again? The flag of a full disk is cleared only once the
 * file system has STORE_DISK_ROOM bytes free (or its free space cannot be
 * read): a small commit can succeed on a full disk by reusing the pages
 * of a checkpointed -wal file, so a commit alone proves nothing. */
static void store_disk_recheck(struct store *st)
{
    long long free_b;

    if (atomic_load(&st->disk_full_since) == 0)
        return;
    free_b = store_disk_free(st);
    if ((free_b < 0 || free_b >= STORE_DISK_ROOM) &&
        atomic_exchange(&st->disk_full_since, 0) != 0)
        log_msg(LOG_INFO, "disk_ok",
                "the disk of the database has room again (%lld bytes free)",
                free_b);
}

/* A write committed on c. */
static void store_disk_ok(struct store_conn *c)
{
    if (c->st != NULL)
        store_disk_recheck(c->st);
}

int64_t store_disk_full(struct store *st)
{
    store_disk_recheck(st);
    return atomic_load(&st->disk_full_since);
}

uint64_t store_disk_full_count(const struct store *st)
{
    return atomic_load(&((struct store *)st)->disk_full_count);
}

long long store_disk_free(const struct store *st)
{
    struct statvfs vfs;
    char dir[PATHNAME_MAX];

    if (pathname_dir(st->path, dir, sizeof dir) != 0 || statvfs(dir, &vfs) != 0)
        return -1;
    return (long long)vfs.f_bavail * (long long)vfs.f_frsize;
}

enum store_err store_blob_copy(sqlite3_stmt *s, int col, char **out,
                               size_t *out_len)
{
    const void *b = sqlite3_column_blob(s, col);
    size_t len = (size_t)sqlite3_column_bytes(s, col);
    char *buf = malloc(len + 1);

    if (buf == NULL)
        return STORE_ENOMEM;
    if (len)
        memcpy(buf, b, len);
    buf[len] = '\0';
    *out = buf;
    if (out_len != NULL)
        *out_len = len;
    return STORE_OK;
}

enum store_err store_map(struct store_conn *c, int rc, const char *what)
{
    switch (rc & 0xff) {
    case SQLITE_OK:
    case SQLITE_DONE:
    case SQLITE_ROW:
        return STORE_OK;
    case SQLITE_BUSY:
    case SQLITE_LOCKED:
        log_msg(LOG_WARN, "sqlite_busy", "%s: %s", what,
                c ? sqlite3_errmsg(c->db) : sqlite3_errstr(rc));
        return STORE_EBUSY;
    case SQLITE_NOMEM:
        return STORE_ENOMEM;
    case SQLITE_FULL:
        store_disk_note(c, what);
        return STORE_EDISKFULL;
    default:
        if (store_enospc(c, rc)) {
            store_disk_note(c, what);
            return STORE_EDISKFULL;
        }
        log_msg(LOG_ERROR, "sqlite_error", "%s: %s (%d)", what,
                c ? sqlite3_errmsg(c->db) : sqlite3_errstr(rc), rc);
        return STORE_EIO;
    }
}

sqlite3_stmt *store_stmt(struct store_conn *c, enum store_q q, const char *sql)
{
    if (c->stmts[q] == NULL) {
        int rc = sqlite3_prepare_v3(c->db, sql, -1, SQLITE_PREPARE_PERSISTENT,
                                    &c->stmts[q], NULL);
        if (rc != SQLITE_OK) {
            store_map(c, rc, "prepare");
            c->stmts[q] = NULL;
        }
    }
    return c->stmts[q];
}

void store_done(sqlite3_stmt *s)
{
    if (s != NULL) {
        sqlite3_reset(s);
        sqlite3_clear_bindings(s);
    }
}

enum store_err store_step_done(struct store_conn *c, sqlite3_stmt *s,
                               const char *what)
{
    enum store_err err = store_map(c, sqlite3_step(s), what);

    store_done(s);
    return err;
}

enum store_err store_exec(struct store_conn *c, const char *sql)
{
    char *msg = NULL;
    int rc = sqlite3_exec(c->db, sql, NULL, NULL, &msg);

    if (rc != SQLITE_OK) {
        if ((rc & 0xff) == SQLITE_FULL || store_enospc(c, rc)) {
            sqlite3_free(msg);
            return store_map(c, rc, sql); /* logged once per episode */
        }
        log_msg((rc & 0xff) == SQLITE_BUSY ? LOG_WARN : LOG_ERROR,
                "sqlite_error", "%.60s: %s", sql, msg ? msg : "?");
        sqlite3_free(msg);
        return store_map(NULL, rc, "exec");
    }
    return STORE_OK;
}

/* Inside a batch: the savepoint of one state change, or STORE_EIO once
 * SQLite rolled the batch back (an error that ends the transaction). */
static enum store_err store_savepoint(struct store_conn *c)
{
    if (c->batch == 1 && sqlite3_get_autocommit(c->db))
        c->batch = 2;
    if (c->batch == 2)
        return STORE_EIO;
    return store_exec(c, "SAVEPOINT store_change");
}

enum store_err store_begin(struct store_conn *c)
{
    if (c->batch)
        return store_savepoint(c);
    return store_exec(c, "BEGIN IMMEDIATE");
}

enum store_err store_begin_read(struct store_conn *c)
{
    if (c->batch)
        return store_savepoint(c);
    return store_exec(c, "BEGIN");
}

enum store_err store_commit(struct store_conn *c)
{
    enum store_err err;

    if (c->batch) {
        if (sqlite3_get_autocommit(c->db)) {
            c->batch = 2;
            return STORE_EIO;
        }
        err = store_exec(c, "RELEASE store_change");
        if (err != STORE_OK)
            store_rollback(c);
        return err;
    }
    err = store_exec(c, "COMMIT");
    if (err != STORE_OK)
        store_rollback(c);
    else
        store_disk_ok(c);
    return err;
}

void store_rollback(struct store_conn *c)
{
    if (sqlite3_get_autocommit(c->db)) {
        if (c->batch)
            c->batch = 2;
        return;
    }
    if (c->batch) {
        if (sqlite3_exec(c->db,
                         "ROLLBACK TO store_change; RELEASE store_change", NULL,
                         NULL, NULL) != SQLITE_OK)
            c->batch = 2;
        return;
    }
    sqlite3_exec(c->db, "ROLLBACK", NULL, NULL, NULL);
}

enum store_err store_batch_begin(struct store_conn *c)
{
    enum store_err err;

    if (c->batch || !sqlite3_get_autocommit(c->db)) {
        log_msg(LOG_ERROR, "store_misuse", "a batch inside a transaction");
        return STORE_EIO;
    }
    if ((err = store_exec(c, "BEGIN IMMEDIATE")) == STORE_OK)
        c->batch = 1;
    return err;
}

enum store_err store_batch_end(struct store_conn *c)
{
    int lost = c->batch != 1 || sqlite3_get_autocommit(c->db);

    c->batch = 0;
    if (lost) {
        if (!sqlite3_get_autocommit(c->db))
            sqlite3_exec(c->db, "ROLLBACK", NULL, NULL, NULL);
        return STORE_EIO;
    }
    return store_commit(c);
}

enum store_err store_in_tx(struct store_conn *c, const char *what)
{
    if (!sqlite3_get_autocommit(c->db))
        return STORE_OK;
    log_msg(LOG_ERROR, "store_misuse", "%s called outside a transaction", what);
    return STORE_EIO;
}

enum store_err store_transact(struct store_conn *c, store_tx_fn fn, void *ctx)
{
    enum store_err err = store_begin(c);

    if (err != STORE_OK)
        return err;
    err = fn(ctx, c);
    if (err != STORE_OK) {
        store_rollback(c);
        return err;
    }
    return store_commit(c);
}

int store_on_final(struct store *st, store_final_fn fn, void *ctx)
{
    if (st->nhooks == STORE_HOOKS_MAX)
        return -1;
    st->hooks[st->nhooks].fn = fn;
    st->hooks[st->nhooks].ctx = ctx;
    st->nhooks++;
    return 0;
}

enum store_err store_final(struct store_conn *c, int64_t job_id,
                           enum store_state state)
{
    enum store_err err = STORE_OK;

    for (int i = 0; c->st != NULL && i < c->st->nhooks && err == STORE_OK; i++)
        err = c->st->hooks[i].fn(c->st->hooks[i].ctx, c, job_id, state);
    return err;
}

enum store_err store_ids(struct store_conn *c, sqlite3_stmt *s,
                         int64_t **out_ids, size_t *out_n)
{
    int64_t *v = NULL;
    size_t n = 0, cap = 0;
    enum store_err err = STORE_OK;
    int rc;

    *out_ids = NULL;
    *out_n = 0;
    if (s == NULL)
        return STORE_EIO;
    while ((rc = sqlite3_step(s)) == SQLITE_ROW) {
        if (n == cap) {
            size_t ncap = cap ? 2 * cap : 16;
            int64_t *nv = realloc(v, ncap * sizeof *nv);
            if (nv == NULL) {
                err = STORE_ENOMEM;
                break;
            }
            v = nv;
            cap = ncap;
        }
        v[n++] = sqlite3_column_int64(s, 0);
    }
    if (err == STORE_OK && rc != SQLITE_DONE)
        err = store_map(c, rc, "ids");
    store_done(s);
    if (err != STORE_OK) {
        free(v);
        return err;
    }
    *out_ids = v;
    *out_n = n;
    return STORE_OK;
}

int store_dup_col(sqlite3_stmt *s, int col, char **out)
{
    const unsigned char *t = sqlite3_column_text(s, col);

    *out = NULL;
    if (t == NULL)
        return 0;
    *out = strdup((const char *)t);
    return *out == NULL ? -1 : 0;
}

void store_copy_col(sqlite3_stmt *s, int col, char *buf, size_t n)
{
    const unsigned char *t = sqlite3_column_text(s, col);

    snprintf(buf, n, "%s", t ? (const char *)t : "");
}

int64_t store_last_id(struct store_conn *c)
{
    return sqlite3_last_insert_rowid(c->db);
}

int store_changes(struct store_conn *c)
{
    return sqlite3_changes(c->db);
}

/* --------------------------------------------------------- start-up */

static void store_sqlite_log(void *ctx, int code, const char *msg)
{
    (void)ctx;
    /* Schema changes and WAL recovery notices are routine. */
    if ((code & 0xff) == SQLITE_SCHEMA || (code & 0xff) == SQLITE_NOTICE)
        return;
    log_msg((code & 0xff) == SQLITE_WARNING ? LOG_WARN : LOG_ERROR, "sqlite",
            "(%d) %s", code, msg);
}

void store_global_init(void)
{
    sqlite3_config(SQLITE_CONFIG_LOG, store_sqlite_log, NULL);
    sqlite3_hard_heap_limit64(STORE_HEAP_LIMIT);
}

static int store_pragma_int(struct store_conn *c, const char *sql)
{
    sqlite3_stmt *s = NULL;
    int v = -1;

    if (sqlite3_prepare_v2(c->db, sql, -1, &s, NULL) == SQLITE_OK &&
        sqlite3_step(s) == SQLITE_ROW)
        v = sqlite3_column_int(s, 0);
    sqlite3_finalize(s);
    return v;
}

int store_schema_version(struct store_conn *c)
{
    return store_pragma_int(c, "PRAGMA user_version");
}

enum store_err store_startup_check(struct store_conn *c, int *was_clean,
                                   char *detail, size_t n)
{
    sqlite3_stmt *s = NULL;
    enum store_err err = STORE_EIO;

    *was_clean = 1;
    detail[0] = '\0';
    if (sqlite3_prepare_v2(c->db,
                           "SELECT value FROM daemon_state "
                           "WHERE key = 'clean_shutdown'",
                           -1, &s, NULL) != SQLITE_OK)
        goto out;
    if (sqlite3_step(s) == SQLITE_ROW) {
        const unsigned char *v = sqlite3_column_text(s, 0);
        *was_clean = v != NULL && strcmp((const char *)v, "1") == 0;
    }
    sqlite3_finalize(s);
    s = NULL;
    if (!*was_clean) {
        /* quick_check: O(N) structural check, without the index
         * cross-check of integrity_check (SQLite docs, pragma.html). */
        if (sqlite3_prepare_v2(c->db, "PRAGMA quick_check(1)", -1, &s, NULL) !=
                SQLITE_OK ||
            sqlite3_step(s) != SQLITE_ROW)
            goto out;
        const unsigned char *v = sqlite3_column_text(s, 0);
        if (v == NULL || strcmp((const char *)v, "ok") != 0) {
            snprintf(detail, n, "quick_check: %s",
                     v ? (const char *)v : "(no answer)");
            goto out;
        }
        sqlite3_finalize(s);
        s = NULL;
    }
    err = store_exec(c, "UPDATE daemon_state SET value = '0' "
                        "WHERE key = 'clean_shutdown'");
out:
    sqlite3_finalize(s);
    return err;
}

enum store_err store_mark_clean(struct store_conn *c)
{
    return store_exec(c, "UPDATE daemon_state SET value = '1' "
                         "WHERE key = 'clean_shutdown'");
}

/* ------------------------------------------------------- connections */

/* Open one connection: WAL, synchronous FULL, foreign keys, defensive
 * mode, untrusted schema, bounded lengths, no ATTACH. */
static enum store_err store_conn_new(struct store *st, const char *path,
                                     struct store_conn **out)
{
    struct store_conn *c = calloc(1, sizeof *c);
    enum store_err err = STORE_EIO;
    int rc;

    if (c == NULL)
        return STORE_ENOMEM;
    c->st = st;
    rc = sqlite3_open_v2(path, &c->db,
                         SQLITE_OPEN_READWRITE | SQLITE_OPEN_CREATE |
                             SQLITE_OPEN_NOMUTEX | SQLITE_OPEN_EXRESCODE,
                         NULL);
    if (rc != SQLITE_OK) {
        log_msg(LOG_ERROR, "db_open", "%s: %s", path,
                c->db ? sqlite3_errmsg(c->db) : sqlite3_errstr(rc));
        goto out;
    }
    sqlite3_busy_timeout(c->db, st->busy_ms);
    sqlite3_db_config(c->db, SQLITE_DBCONFIG_DEFENSIVE, 1, (int *)NULL);
    sqlite3_db_config(c->db, SQLITE_DBCONFIG_TRUSTED_SCHEMA, 0, (int *)NULL);
    sqlite3_limit(c->db, SQLITE_LIMIT_LENGTH, STORE_MAX_VALUE_BYTES);
    sqlite3_limit(c->db, SQLITE_LIMIT_SQL_LENGTH, 1000000);
    sqlite3_limit(c->db, SQLITE_LIMIT_ATTACHED, 0);
    err = store_exec(c, "PRAGMA journal_mode = WAL");
    if (err == STORE_OK)
        err = store_exec(c, "PRAGMA synchronous = FULL; "
                            "PRAGMA foreign_keys = ON; "
                            "PRAGMA trusted_schema = OFF; "
                            "PRAGMA journal_size_limit = 67108864");
    if (err != STORE_OK)
        goto out;
    *out = c;
    c = NULL;
out:
    store_conn_close(c);
    return err;
}

void store_conn_close(struct store_conn *c)
{
    if (c == NULL)
        return;
    for (int i = 0; i < Q_COUNT; i++)
        sqlite3_finalize(c->stmts[i]);
    /* Cheap, and keeps the planner's statistics fresh on long-lived
     * databases (recommended before closing). */
    if (c->db != NULL)
        sqlite3_exec(c->db, "PRAGMA optimize", NULL, NULL, NULL);
    sqlite3_close_v2(c->db);
    free(c);
}

enum store_err store_conn_open(struct store *st, struct store_conn **out)
{
    return store_conn_new(st, st->path, out);
}

void store_set_busy_timeout(struct store *st, int ms)
{
    st->busy_ms = ms;
    for (int i = 0; i < st->pool_size; i++)
        sqlite3_busy_timeout(st->pool[i]->db, ms);
}

/* ------------------------------------------------------- migrations */

/* Apply the embedded migrations above user_version, one transaction each. */
static enum store_err store_migrate(struct store_conn *c, char *err,
                                    size_t errlen)
{
    int latest = 0;
    int appid = store_pragma_int(c, "PRAGMA application_id");
    int version = store_schema_version(c);

    for (unsigned i = 0; i < embed_migrations_count; i++)
        if (embed_migrations[i].version > latest)
            latest = embed_migrations[i].version;
    if (appid != 0 && appid != STORE_APPLICATION_ID) {
        snprintf(err, errlen, "not a millsim database (application_id %d)",
                 appid);
        return STORE_EIO;
    }
    if (appid == 0 && store_pragma_int(c, "SELECT count(*) FROM "
                                          "sqlite_schema") > 0) {
        snprintf(err, errlen, "not a millsim database (has foreign tables)");
        return STORE_EIO;
    }
    if (version > latest) {
        snprintf(err, errlen,
                 "database schema version %d is newer than this "
                 "millsimd (%d)",
                 version, latest);
        return STORE_EIO;
    }
    for (unsigned i = 0; i < embed_migrations_count; i++) {
        const struct embed_migration *m = &embed_migrations[i];
        char pragma[96];
        enum store_err e;

        if (m->version <= version)
            continue;
        if ((e = store_begin(c)) != STORE_OK) {
            snprintf(err, errlen, "cannot lock the database for migration");
            return e;
        }
        /* Another process may have migrated while we waited for the lock. */
        if (store_schema_version(c) >= m->version) {
            store_rollback(c);
            continue;
        }
        snprintf(pragma, sizeof pragma,
                 "PRAGMA user_version = %d; PRAGMA application_id = %d",
                 m->version, STORE_APPLICATION_ID);
        if ((e = store_exec(c, m->sql)) != STORE_OK ||
            (e = store_exec(c, pragma)) != STORE_OK ||
            (e = store_commit(c)) != STORE_OK) {
            store_rollback(c);
            snprintf(err, errlen, "migration %s failed", m->name);
            return e;
        }
        log_msg(LOG_INFO, "migration", "applied %s", m->name);
    }
    return STORE_OK;
}

/* -------------------------------------------------------------- pool */

enum store_err store_open(const char *path, int pool_size, struct store **out,
                          char *err, size_t errlen)
{
    struct store *st = calloc(1, sizeof *st);
    enum store_err e = STORE_ENOMEM;

    snprintf(err, errlen, "out of memory");
    if (st == NULL)
        return STORE_ENOMEM;
    pthread_mutex_init(&st->mu, NULL);
    pthread_cond_init(&st->freed, NULL);
    st->busy_ms = STORE_BUSY_MS;
    if (pool_size < 1)
        pool_size = 1;
    st->path = strdup(path);
    st->pool = calloc((size_t)pool_size, sizeof *st->pool);
    st->free_list = calloc((size_t)pool_size, sizeof *st->free_list);
    if (st->path == NULL || st->pool == NULL || st->free_list == NULL)
        goto out;
    for (int i = 0; i < pool_size; i++) {
        if ((e = store_conn_new(st, path, &st->pool[i])) != STORE_OK) {
            snprintf(err, errlen, "cannot open database %.200s", path);
            goto out;
        }
        st->pool_size++;
        if (i == 0 && (e = store_migrate(st->pool[0], err, errlen)) != STORE_OK)
            goto out;
        st->free_list[st->nfree++] = st->pool[i];
    }
    *out = st;
    st = NULL;
    e = STORE_OK;
out:
    store_close(st);
    return e;
}

void store_close(struct store *st)
{
    if (st == NULL)
        return;
    for (int i = 0; i < st->pool_size; i++)
        store_conn_close(st->pool[i]);
    free(st->pool);
    free(st->free_list);
    free(st->path);
    pthread_cond_destroy(&st->freed);
    pthread_mutex_destroy(&st->mu);
    free(st);
}

/* Pooled connections the calling thread holds. A second borrow while
 * holding one can deadlock the pool (every HTTP thread holding one and
 * waiting for another), so it is logged as a bug. */
static _Thread_local int store_held;

struct store_conn *store_acquire(struct store *st)
{
    struct store_conn *c;

    if (store_held++ > 0)
        log_msg(LOG_ERROR, "store_nested_acquire",
                "a thread borrowed a second pooled connection while holding "
                "one (%d held)",
                store_held - 1);
    pthread_mutex_lock(&st->mu);
    while (st->nfree == 0)
        pthread_cond_wait(&st->freed, &st->mu);
    c = st->free_list[--st->nfree];
    pthread_mutex_unlock(&st->mu);
    return c;
}

void store_release(struct store *st, struct store_conn *c)
{
    if (c == NULL)
        return;
    store_held--;
    store_rollback(c); /* a read snapshot left open by mistake ends here */
    pthread_mutex_lock(&st->mu);
    st->free_list[st->nfree++] = c;
    pthread_cond_signal(&st->freed);
    pthread_mutex_unlock(&st->mu);
}
