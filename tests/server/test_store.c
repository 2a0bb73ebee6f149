/*
 * test_store.c — unit test of server/store/store.c: migrations, submit/dedup,
 * idempotency, claim order, finish, cancel, crash recovery, sweeps, and
 * a batch (store_batch_begin/end: the Slurm executor's one commit per
 * poll cycle): its changes are invisible to another connection until its
 * end, one change that fails is undone alone, a batch inside a batch is
 * refused.
 */
#include <sqlite3.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <unistd.h>

#include "check.h"
#include "embedded.h"
#include "log.h"
#include "store.h"

static char db_path[256];

static struct store *open_store(void)
{
    struct store *st = NULL;
    char err[256];

    CHECK(store_open(db_path, 2, &st, err, sizeof err) == STORE_OK);
    return st;
}

static struct store_submit sub(const char *hash, long long max_queue)
{
    struct store_submit in = {
        .mill = "emax",
        .spec_json = "{\"mill\":\"emax\"}",
        .spec_hash = hash,
        .max_queue = max_queue,
        .max_attempts = 2,
        .idem_ttl_s = 3600,
    };
    return in;
}

static void test_migrations(void)
{
    struct store *st = open_store();
    struct store_conn *c;
    int latest = 0;

    for (unsigned i = 0; i < embed_migrations_count; i++)
        if (embed_migrations[i].version > latest)
            latest = embed_migrations[i].version;
    c = store_acquire(st);
    CHECK(store_schema_version(c) == latest);
    store_release(st, c);
    store_close(st);
    /* Re-opening applies nothing and keeps the version. */
    st = open_store();
    c = store_acquire(st);
    CHECK(store_schema_version(c) == latest);
    store_release(st, c);
    store_close(st);
}

static void test_submit_claim_finish(void)
{
    struct store *st = open_store();
    struct store_conn *c = store_acquire(st);
    struct store_submit in = sub("h1", 10);
    struct store_submit_out out, out2;
    struct store_job job;
    int64_t id2 = 0;
    int cancel = -1;

    CHECK(store_job_submit(c, &in, &out) == STORE_OK);
    CHECK(out.outcome == STORE_NEW && out.id > 0);
    CHECK(store_job_submit(c, &in, &out2) == STORE_OK);
    CHECK(out2.outcome == STORE_EXISTING && out2.id == out.id);
    in = sub("h2", 10);
    CHECK(store_job_submit(c, &in, &out2) == STORE_OK);
    id2 = out2.id;
    /* Oldest first. */
    CHECK(store_job_claim(c, "local", &job) == STORE_OK);
    CHECK(job.id == out.id && job.attempts == 1);
    CHECK(strcmp(job.spec, "{\"mill\":\"emax\"}") == 0);
    store_job_cleanup(&job);
    CHECK(store_job_progress(c, out.id, 0.5, &cancel) == STORE_OK);
    CHECK(cancel == 0);
    CHECK(store_job_finish(c, out.id, "{\"r\":1}", "{\"s\":2}", 42) ==
          STORE_OK);
    CHECK(store_job_get(c, out.id, 1, &job) == STORE_OK);
    CHECK(job.state == STORE_DONE && job.progress == 1.0);
    CHECK(job.result != NULL && strcmp(job.result, "{\"r\":1}") == 0);
    CHECK(job.finished_at >= job.started_at && job.started_at > 0);
    store_job_cleanup(&job);
    {
        enum store_state s;
        char *sp = NULL;
        CHECK(store_job_spectrum(c, out.id, &s, &sp) == STORE_OK);
        CHECK(sp != NULL && strcmp(sp, "{\"s\":2}") == 0);
        free(sp);
        CHECK(store_job_spectrum(c, id2, &s, &sp) == STORE_ECONFLICT);
        CHECK(s == STORE_QUEUED);
        /* Cancel: queued at once, done refused. */
        CHECK(store_job_cancel(c, id2, &s) == STORE_OK);
        CHECK(s == STORE_CANCELLED);
        CHECK(store_job_cancel(c, out.id, &s) == STORE_ECONFLICT);
        CHECK(s == STORE_DONE);
        CHECK(store_job_cancel(c, 999999, &s) == STORE_ENOTFOUND);
    }
    /* A cancelled spec can be submitted again: a new job. */
    in = sub("h2", 10);
    CHECK(store_job_submit(c, &in, &out2) == STORE_OK);
    CHECK(out2.outcome == STORE_NEW && out2.id != id2);
    CHECK(store_job_claim(c, "local", &job) == STORE_OK);
    CHECK(job.id == out2.id);
    store_job_cleanup(&job);
    CHECK(store_job_claim(c, "local", &job) == STORE_ENOTFOUND);
    /* Fail records the reason. */
    CHECK(store_job_fail(c, out2.id, "boom: why") == STORE_OK);
    CHECK(store_job_get(c, out2.id, 0, &job) == STORE_OK);
    CHECK(job.state == STORE_FAILED && strcmp(job.error, "boom: why") == 0);
    store_job_cleanup(&job);
    store_release(st, c);
    store_close(st);
}

static void test_idempotency_and_queue_cap(void)
{
    struct store *st = open_store();
    struct store_conn *c = store_acquire(st);
    struct store_submit in = sub("i1", 1000);
    struct store_submit_out a, b;
    int64_t counts[STORE_NSTATES];
    long long queued;

    in.idem_principal = "p";
    in.idem_key = "k1";
    CHECK(store_job_submit(c, &in, &a) == STORE_OK && a.outcome == STORE_NEW);
    CHECK(store_job_submit(c, &in, &b) == STORE_OK);
    CHECK(b.replayed && b.id == a.id && b.outcome == STORE_NEW);
    in.spec_hash = "i2";
    CHECK(store_job_submit(c, &in, &b) == STORE_ECONFLICT);
    /* Another principal may use the same key. */
    in.idem_principal = "q";
    CHECK(store_job_submit(c, &in, &b) == STORE_OK && b.id != a.id);
    /* Queue cap. */
    CHECK(store_job_counts(c, counts) == STORE_OK);
    queued = counts[STORE_QUEUED];
    in = sub("i3", queued);
    CHECK(store_job_submit(c, &in, &b) == STORE_EFULL);
    /* A sweep that would overflow writes nothing. */
    {
        const char *specs[2] = {"{}", "{}"}, *hashes[2] = {"s1", "s2"};
        const char *mills[2] = {"emax", "emax"};
        int64_t ids[2], sid = 0;
        size_t fresh = 0;
        int64_t before[STORE_NSTATES], after[STORE_NSTATES];

        CHECK(store_job_counts(c, before) == STORE_OK);
        CHECK(store_sweep_create(c, "emax", "{}", 2, specs, hashes, mills, NULL,
                                 NULL, NULL, queued + 1, 3, &sid, ids,
                                 &fresh) == STORE_EFULL);
        CHECK(store_job_counts(c, after) == STORE_OK);
        CHECK(memcmp(before, after, sizeof before) == 0);
        CHECK(store_sweep_create(c, "emax", "{}", 2, specs, hashes, mills, NULL,
                                 NULL, NULL, queued + 2, 3, &sid, ids,
                                 &fresh) == STORE_OK);
        CHECK(fresh == 2 && sid > 0 && ids[0] != ids[1]);
    }
    store_release(st, c);
    store_close(st);
}

static void test_recovery(void)
{
    /* the executors whose jobs die with the daemon (executor_died_names) */
    static const char *const died[] = {"local", NULL};
    struct store *st;
    struct store_conn *c;
    struct store_submit in;
    struct store_submit_out a;
    struct store_job job;
    int requeued = -1, failed = -1;

    unlink(db_path);
    st = open_store();
    c = store_acquire(st);
    in = sub("r1", 10); /* max_attempts 2 */
    CHECK(store_job_submit(c, &in, &a) == STORE_OK);
    CHECK(store_job_claim(c, "local", &job) == STORE_OK);
    store_job_cleanup(&job);
    /* "Crash": close with the job running. */
    store_release(st, c);
    store_close(st);

    st = open_store();
    c = store_acquire(st);
    CHECK(store_recover(c, died, 3600, &requeued, &failed) == STORE_OK);
    CHECK(requeued == 1 && failed == 0);
    CHECK(store_job_get(c, a.id, 0, &job) == STORE_OK);
    CHECK(job.state == STORE_QUEUED && job.attempts == 1 &&
          job.started_at == 0);
    store_job_cleanup(&job);
    /* A clean-shutdown requeue does not count as an attempt. */
    CHECK(store_job_claim(c, "local", &job) == STORE_OK && job.attempts == 2);
    store_job_cleanup(&job);
    CHECK(store_job_requeue(c, a.id) == STORE_OK);
    CHECK(store_job_get(c, a.id, 0, &job) == STORE_OK);
    CHECK(job.state == STORE_QUEUED && job.attempts == 1);
    store_job_cleanup(&job);
    /* Crash twice: max_attempts (2) reached, the job fails. */
    CHECK(store_job_claim(c, "local", &job) == STORE_OK);
    store_job_cleanup(&job);
    CHECK(store_recover(c, died, 3600, &requeued, &failed) == STORE_OK);
    CHECK(requeued == 1 && failed == 1);
    CHECK(store_job_get(c, a.id, 0, &job) == STORE_OK);
    CHECK(job.state == STORE_FAILED && job.error != NULL &&
          strstr(job.error, "2 times") != NULL);
    store_job_cleanup(&job);
    /* A cancel accepted while running, then a crash: cancelled, not rerun. */
    in = sub("r2", 10);
    CHECK(store_job_submit(c, &in, &a) == STORE_OK);
    CHECK(store_job_claim(c, "local", &job) == STORE_OK && job.id == a.id);
    store_job_cleanup(&job);
    {
        enum store_state s;
        CHECK(store_job_cancel(c, a.id, &s) == STORE_OK);
        CHECK(s == STORE_RUNNING);
    }
    CHECK(store_recover(c, died, 3600, &requeued, &failed) == STORE_OK);
    CHECK(requeued == 0);
    CHECK(store_job_get(c, a.id, 0, &job) == STORE_OK);
    CHECK(job.state == STORE_CANCELLED);
    store_job_cleanup(&job);
    store_release(st, c);
    store_close(st);
}

static void test_foreign_database(void)
{
    char other[300], err[256];
    struct store *st = NULL;
    sqlite3 *db = NULL;

    snprintf(other, sizeof other, "%s.other", db_path);
    unlink(other);
    CHECK(sqlite3_open(other, &db) == SQLITE_OK);
    CHECK(sqlite3_exec(db, "CREATE TABLE t(x)", NULL, NULL, NULL) == SQLITE_OK);
    sqlite3_close(db);
    CHECK(store_open(other, 1, &st, err, sizeof err) != STORE_OK);
    CHECK(st == NULL && strstr(err, "not a millsim database") != NULL);
    unlink(other);
}

/* The state of job id as another connection sees it. */
static enum store_state state_seen(struct store *st, int64_t id)
{
    struct store_conn *o = store_acquire(st);
    struct store_job job;
    enum store_state s = STORE_NSTATES;

    if (store_job_get(o, id, 0, &job) == STORE_OK) {
        s = job.state;
        store_job_cleanup(&job);
    }
    store_release(st, o);
    return s;
}

static void test_batch(void)
{
    struct store *st = open_store();
    struct store_conn *c = NULL;
    struct store_submit a = sub("batch-a", 10), b = sub("batch-b", 10);
    struct store_submit_out ao, bo;
    struct store_job job;

    CHECK(store_conn_open(st, &c) == STORE_OK);
    CHECK(store_job_submit(c, &a, &ao) == STORE_OK);
    CHECK(store_job_submit(c, &b, &bo) == STORE_OK);
    for (int k = 0; k < 2; k++) {
        CHECK(store_job_claim(c, "slurm", &job) == STORE_OK);
        store_job_cleanup(&job);
    }
    CHECK(store_batch_begin(c) == STORE_OK);
    CHECK(store_batch_begin(c) == STORE_EIO); /* no batch in a batch */
    CHECK(store_job_finish(c, ao.id, "{\"r\":1}", "{}", 7) == STORE_OK);
    /* a change that fails (already final) is undone alone */
    CHECK(store_job_finish(c, ao.id, "{\"r\":2}", "{}", 7) == STORE_ECONFLICT);
    /* one whose statement fails (its result row refused: no spectrum) is
     * rolled back to its savepoint, and the batch goes on */
    CHECK(store_job_finish(c, bo.id, "{}", NULL, 7) != STORE_OK);
    CHECK(store_job_fail(c, bo.id, "lost") == STORE_OK);
    CHECK(state_seen(st, ao.id) == STORE_RUNNING); /* not yet committed */
    CHECK(state_seen(st, bo.id) == STORE_RUNNING);
    CHECK(store_batch_end(c) == STORE_OK);
    CHECK(state_seen(st, ao.id) == STORE_DONE);
    CHECK(state_seen(st, bo.id) == STORE_FAILED);
    CHECK(store_job_get(c, ao.id, 1, &job) == STORE_OK);
    CHECK(job.result != NULL && strcmp(job.result, "{\"r\":1}") == 0);
    store_job_cleanup(&job);
    /* after the batch, each change commits on its own again */
    CHECK(store_job_submit(c, &a, &ao) == STORE_OK);
    CHECK(store_batch_end(c) == STORE_EIO); /* no batch open */
    store_conn_close(c);
    store_close(st);
}

int main(void)
{
    const char *tmp = getenv("TMPDIR");

    log_init(LOG_FORMAT_TEXT, LOG_ERROR);
    snprintf(db_path, sizeof db_path, "%s/ms_test_store_%d.db",
             tmp ? tmp : "/tmp", (int)getpid());
    unlink(db_path);
    RUN(test_migrations);
    RUN(test_submit_claim_finish);
    RUN(test_idempotency_and_queue_cap);
    RUN(test_recovery);
    RUN(test_foreign_database);
    RUN(test_batch);
    for (int i = 0; i < 3; i++) {
        char p[300];
        static const char *const sfx[] = {"", "-wal", "-shm"};
        snprintf(p, sizeof p, "%s%s", db_path, sfx[i]);
        unlink(p);
    }
    return check_report();
}
