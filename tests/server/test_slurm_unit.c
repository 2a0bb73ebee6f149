/*
 * test_slurm_unit.c — unit test of the Slurm executor's parts that need
 * no cluster: running commands without a shell (server/exec/slurm_cmd.c), the
 * parsers of sbatch/squeue/sacct output on recorded text (Slurm 22.05's
 * own words), the spool (server/exec/slurm_spool.c), the batch table
 * (server/store/store_slurm.c) with start-up recovery, and the settings
 * (server/base/config.c).
 */
#define _XOPEN_SOURCE 700
#include <ftw.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <unistd.h>

#include "check.h"
#include "config.h"
#include "executor.h"
#include "log.h"
#include "slurm_cmd.h"
#include "slurm_spool.h"
#include "store.h"
#include "store_slurm.h"

static char tmpdir[256];

static void test_run_no_shell(void)
{
    const char *argv[] = {
        "/usr/bin/printf", "[%s]", "a b", "$(id)", ";", "'", NULL};
    const char *sh[] = {"/bin/sh", "-c", "echo out; echo err >&2; exit 3",
                        NULL};
    const char *slow[] = {"/bin/sleep", "5", NULL};
    struct slurm_out o;
    atomic_int stop = 0;

    /* Every argument reaches the program verbatim: no shell expands. */
    CHECK(slurm_cmd_run(argv, 5, NULL, &o) == 0);
    CHECK(o.status == 0 && strcmp(o.out, "[a b][$(id)][;][']") == 0);
    slurm_out_cleanup(&o);
    CHECK(slurm_cmd_run(sh, 5, NULL, &o) == 0);
    CHECK(o.status == 3 && strcmp(o.out, "out\n") == 0 &&
          strcmp(o.err, "err\n") == 0 && !o.timed_out);
    slurm_out_cleanup(&o);
    /* Past its timeout a command is killed. */
    CHECK(slurm_cmd_run(slow, 0.3, NULL, &o) == 0);
    CHECK(o.timed_out && o.status == 128 + 9 && o.seconds < 2);
    CHECK(slurm_cmd_unreachable(&o)); /* a timeout decides nothing */
    slurm_out_cleanup(&o);
    atomic_store(&stop, 1);
    CHECK(slurm_cmd_run(slow, 10, &stop, &o) == 0 && o.timed_out);
    slurm_out_cleanup(&o);
    {
        char p[1024];
        CHECK(slurm_cmd_find("sh", p, sizeof p) == 0 && p[0] == '/');
        CHECK(slurm_cmd_find("no-such-command-ms13", p, sizeof p) == -1);
    }
}

static void test_parsers(void)
{
    struct slurm_row rows[8];
    char id[32], line[64];
    struct slurm_out o = {0};
    size_t n;

    CHECK(slurm_parse_sbatch("123\n", id, sizeof id) == 0 &&
          strcmp(id, "123") == 0);
    CHECK(slurm_parse_sbatch("4567;millsimtest\n", id, sizeof id) == 0 &&
          strcmp(id, "4567") == 0);
    CHECK(slurm_parse_sbatch("Submitted batch job 5\n", id, sizeof id) == -1);
    CHECK(slurm_parse_sbatch("", id, sizeof id) == -1);
    CHECK(slurm_parse_sbatch("12a\n", id, sizeof id) == -1);

    /* squeue -h -r -t all -o %i|%T|%r, and sacct -n -X -P. */
    n = slurm_parse_rows("30_0|COMPLETED|None\n"
                         "30_1|PENDING|Resources\n"
                         "\n"
                         "garbage line\n"
                         "29|NODE_FAIL|NodeDown\n",
                         rows, 8);
    CHECK(n == 3);
    CHECK(strcmp(rows[0].id, "30_0") == 0 &&
          strcmp(rows[0].state, "COMPLETED") == 0);
    CHECK(strcmp(rows[1].reason, "Resources") == 0);
    CHECK(strcmp(rows[2].state, "NODE_FAIL") == 0);
    n = slurm_parse_rows("12_3|CANCELLED by 1000|0:15\n12_4|FAILED|1:0", rows,
                         8);
    CHECK(n == 2 && strcmp(rows[0].state, "CANCELLED") == 0 &&
          strcmp(rows[0].reason, "0:15") == 0 &&
          strcmp(rows[1].reason, "1:0") == 0);
    CHECK(slurm_parse_rows("1_0|RUNNING|None\n1_1|RUNNING|None\n", rows, 1) ==
          1);

    CHECK(slurm_phase_of("PENDING") == SLURM_LIVE);
    CHECK(slurm_phase_of("RUNNING") == SLURM_LIVE);
    CHECK(slurm_phase_of("COMPLETING") == SLURM_LIVE);
    CHECK(slurm_phase_of("REQUEUED") == SLURM_LIVE);
    CHECK(slurm_phase_of("COMPLETED") == SLURM_ENDED);
    CHECK(slurm_phase_of("CANCELLED") == SLURM_CANCELED);
    CHECK(slurm_phase_of("NODE_FAIL") == SLURM_LOST);
    CHECK(slurm_phase_of("PREEMPTED") == SLURM_LOST);
    CHECK(slurm_phase_of("OUT_OF_MEMORY") == SLURM_LOST);
    CHECK(slurm_phase_of("TIMEOUT") == SLURM_LOST);

    /* What Slurm 22.05 prints: unreachable, or a refusal. */
    o.out = "";
    o.err = "slurm_load_jobs error: Unable to contact slurm controller "
            "(connect failure)\n";
    CHECK(slurm_cmd_unreachable(&o));
    o.err = "sbatch: error: Batch job submission failed: Unable to contact "
            "slurm controller (connect failure)\n";
    CHECK(slurm_cmd_unreachable(&o));
    o.err = "sbatch: error: Batch job submission failed: Invalid account or "
            "account/partition combination specified\n";
    CHECK(!slurm_cmd_unreachable(&o));
    o.err = "slurm_load_jobs error: Invalid job id specified\n";
    CHECK(!slurm_cmd_unreachable(&o));
    slurm_cmd_last_line("a\n  b  \n\n", line, sizeof line);
    CHECK(strcmp(line, "b") == 0);
    slurm_cmd_last_line("", line, sizeof line);
    CHECK(line[0] == '\0');
}

static void test_spool(void)
{
    struct slurm_spool sp;
    char err[256], root[300], p[1200], out[64], *text = NULL;
    struct stat sb;
    FILE *f;

    snprintf(root, sizeof root, "%s/spool", tmpdir);
    CHECK(mkdir(root, 0700) == 0);
    CHECK(slurm_spool_open(&sp, root, "abc123", err, sizeof err) == 0);
    CHECK(stat(sp.script, &sb) == 0 && (sb.st_mode & 0777) == 0700);
    /* The script is fixed text: it takes everything as arguments. */
    CHECK(strstr(slurm_spool_script,
                 "exec \"$1\" run --job \"$d/spec.json\"") != NULL);
    CHECK(slurm_spool_path(&sp, 7, 3, "spec.json", p, sizeof p) == 0);
    CHECK(strstr(p, "/spool/abc123/b7/t3/spec.json") != NULL);
    CHECK(slurm_spool_path(&sp, 7, 3, NULL, p, sizeof p) == 0);
    CHECK(strstr(p, "/spool/abc123/b7/t3.log") != NULL);
    CHECK(slurm_spool_write_spec(&sp, 7, 3, "{\"mill\":\"emax\"}") == 0);
    CHECK(slurm_spool_read_result(&sp, 7, 3, &text) == 0);
    CHECK(slurm_spool_claim(&sp, 7, 3, out, sizeof out) == 0);
    CHECK(slurm_spool_path(&sp, 7, 3, "claim", p, sizeof p) == 0);
    CHECK(symlink("41_3", p) == 0);
    CHECK(slurm_spool_claim(&sp, 7, 3, out, sizeof out) == 1 &&
          strcmp(out, "41_3") == 0);
    CHECK(slurm_spool_path(&sp, 7, 3, "result.json", p, sizeof p) == 0);
    f = fopen(p, "w");
    CHECK(f != NULL);
    if (f != NULL) {
        fputs("{\"x\":1}\n", f);
        fclose(f);
    }
    CHECK(slurm_spool_read_result(&sp, 7, 3, &text) == 1 &&
          strcmp(text, "{\"x\":1}\n") == 0);
    free(text);
    slurm_spool_remove_task(&sp, 7, 3);
    CHECK(slurm_spool_path(&sp, 7, 3, "", p, sizeof p) == 0);
    p[strlen(p) - 1] = '\0';
    CHECK(stat(p, &sb) != 0);
    /* Removing a batch never follows a link out of the spool. */
    {
        char outside[400], victim[500], link[1200];
        snprintf(outside, sizeof outside, "%s/outside", tmpdir);
        snprintf(victim, sizeof victim, "%s/keep", outside);
        CHECK(mkdir(outside, 0700) == 0);
        f = fopen(victim, "w");
        CHECK(f != NULL);
        if (f != NULL)
            fclose(f);
        CHECK(slurm_spool_write_spec(&sp, 8, 0, "{}") == 0);
        CHECK(slurm_spool_path(&sp, 8, 0, "evil", link, sizeof link) == 0);
        CHECK(symlink(outside, link) == 0);
        slurm_spool_remove_batch(&sp, 8);
        CHECK(stat(victim, &sb) == 0);
        CHECK(slurm_spool_batch_dir(&sp, 8, link, sizeof link) == 0 &&
              stat(link, &sb) != 0);
        unlink(victim);
        rmdir(outside);
    }
}

static int keep_nine(void *ctx, int64_t b)
{
    (void)ctx;
    return b == 9;
}

static void test_spool_sweep(void)
{
    struct slurm_spool sp;
    char err[256], root[300], p[1200];
    struct stat sb;

    snprintf(root, sizeof root, "%s/spool", tmpdir);
    CHECK(slurm_spool_open(&sp, root, "abc123", err, sizeof err) == 0);
    CHECK(slurm_spool_write_spec(&sp, 9, 0, "{}") == 0);
    CHECK(slurm_spool_write_spec(&sp, 10, 0, "{}") == 0);
    /* b7 (emptied by test_spool) and b10 go, b9 stays */
    CHECK(slurm_spool_sweep(&sp, keep_nine, NULL) == 2);
    CHECK(slurm_spool_batch_dir(&sp, 9, p, sizeof p) == 0 && stat(p, &sb) == 0);
    CHECK(slurm_spool_batch_dir(&sp, 10, p, sizeof p) == 0 &&
          stat(p, &sb) != 0);
    slurm_spool_remove_batch(&sp, 9);
}

struct seen {
    struct store_slurm_job j[8];
    int n;
};

static int collect(void *ctx, const struct store_slurm_job *j)
{
    struct seen *s = ctx;
    if (s->n < 8)
        s->j[s->n++] = *j;
    return 0;
}

static void submit(struct store_conn *c, const char *hash, int64_t *id)
{
    struct store_submit in = {.mill = "emax",
                              .spec_json = "{\"mill\":\"emax\"}",
                              .spec_hash = hash,
                              .max_queue = 100,
                              .max_attempts = 3,
                              .idem_ttl_s = 3600};
    struct store_submit_out out;
    CHECK(store_job_submit(c, &in, &out) == STORE_OK);
    *id = out.id;
}

static void test_store_batches(void)
{
    char db[320], err[256], inst[16];
    struct store *st = NULL;
    struct store_conn *c;
    struct store_job job;
    struct seen s = {0};
    int64_t a, b, d, batch = 0;
    int n = 0, requeued = 0, failed = 0, cancelled = 0;
    char ids[4][48];

    snprintf(db, sizeof db, "%s/t.db", tmpdir);
    CHECK(store_open(db, 2, &st, err, sizeof err) == STORE_OK);
    if (st == NULL)
        return;
    c = store_acquire(st);
    CHECK(store_slurm_instance(c, inst, sizeof inst) == STORE_OK &&
          strlen(inst) == 12);
    submit(c, "ha", &a);
    submit(c, "hb", &b);
    submit(c, "hd", &d);
    /* Two into one batch, tasks in id order. */
    CHECK(store_slurm_claim(c, 2, &batch, &n) == STORE_OK && n == 2);
    CHECK(store_slurm_inflight(c, collect, &s) == STORE_OK && s.n == 2);
    CHECK(s.j[0].id == a && s.j[0].task == 0 && s.j[1].id == b &&
          s.j[1].task == 1 && s.j[0].batch == batch && s.j[0].attempts == 1 &&
          s.j[0].slurm_job_id[0] == '\0');
    CHECK(store_slurm_submitted(c, batch, "77") == STORE_OK);
    s.n = 0;
    CHECK(store_slurm_inflight(c, collect, &s) == STORE_OK && s.n == 2);
    CHECK(strcmp(s.j[0].slurm_job_id, "77_0") == 0 &&
          strcmp(s.j[1].slurm_job_id, "77_1") == 0 &&
          strcmp(s.j[1].array_job_id, "77") == 0);
    CHECK(store_job_get(c, a, 0, &job) == STORE_OK &&
          strcmp(job.executor, "slurm") == 0 &&
          strcmp(job.run_id, "77_0") == 0);
    store_job_cleanup(&job);
    CHECK(store_slurm_track(c, b, "78_1") == STORE_OK);
    /* A lost attempt: queued again, attempts kept, the reason kept. */
    CHECK(store_slurm_requeue(c, a, "attempt 1 of 3: NODE_FAIL") == STORE_OK);
    CHECK(store_slurm_requeue(c, a, "again") == STORE_ECONFLICT);
    CHECK(store_job_get(c, a, 0, &job) == STORE_OK);
    CHECK(job.state == STORE_QUEUED && job.attempts == 1 &&
          strcmp(job.error, "attempt 1 of 3: NODE_FAIL") == 0 &&
          job.run_id[0] == '\0');
    store_job_cleanup(&job);
    /* Start-up recovery leaves the Slurm executor's jobs running. */
    CHECK(store_recover(c, executor_died_names(), 3600, &requeued, &failed) ==
          STORE_OK);
    CHECK(requeued == 0);
    CHECK(store_job_get(c, b, 0, &job) == STORE_OK &&
          job.state == STORE_RUNNING && strcmp(job.run_id, "78_1") == 0);
    store_job_cleanup(&job);
    /* Another executor's start hands them back: requeued (claim not
     * counted, the Slurm rows gone), or cancelled when a DELETE came in. */
    CHECK(store_slurm_claim(c, 5, &batch, &n) == STORE_OK && n == 2);
    {
        enum store_state stt;
        CHECK(store_job_cancel(c, d, &stt) == STORE_OK && stt == STORE_RUNNING);
    }
    CHECK(store_job_release(c, "slurm", &requeued, &cancelled, ids, 4) ==
          STORE_OK);
    CHECK(requeued == 2 && cancelled == 1);
    CHECK(strcmp(ids[0], "(none)") == 0 && strcmp(ids[1], "78_1") == 0);
    CHECK(store_job_get(c, a, 0, &job) == STORE_OK &&
          job.state == STORE_QUEUED && job.attempts == 1);
    store_job_cleanup(&job);
    CHECK(store_job_get(c, b, 0, &job) == STORE_OK &&
          job.state == STORE_QUEUED && job.run_id[0] == '\0');
    store_job_cleanup(&job);
    s.n = 0;
    CHECK(store_slurm_inflight(c, collect, &s) == STORE_OK && s.n == 0);
    CHECK(store_job_get(c, d, 0, &job) == STORE_OK &&
          job.state == STORE_CANCELLED);
    store_job_cleanup(&job);
    /* The generic claim marks the executor it was given. */
    CHECK(store_job_claim(c, "local", &job) == STORE_OK && job.id == a);
    store_job_cleanup(&job);
    CHECK(store_job_get(c, a, 0, &job) == STORE_OK &&
          strcmp(job.executor, "local") == 0);
    store_job_cleanup(&job);
    store_release(st, c);
    store_close(st);
}

/* What each executor declares it can do, as the handlers ask it. */
static void test_executor_can(void)
{
    const char *const *died = executor_died_names();
    unsigned out = EXECUTOR_CAN_FRAMES | EXECUTOR_CAN_COLLISIONS;

    /* local: in the daemon, every output sink and mesh chambers */
    CHECK(executor_named_can("local", EXECUTOR_CAN_FRAMES));
    CHECK(executor_named_can("local", EXECUTOR_CAN_COLLISIONS));
    CHECK(executor_named_can("local", EXECUTOR_CAN_MESH));
    CHECK(executor_named_can("local", out | EXECUTOR_CAN_MESH));
    CHECK(!executor_named_can("local", EXECUTOR_CAN_REATTACH));
    /* slurm: its jobs outlive the daemon; no sinks (422s); a stored mesh
     * goes into the spool beside the spec */
    CHECK(executor_named_can("slurm", EXECUTOR_CAN_REATTACH));
    CHECK(!executor_named_can("slurm", EXECUTOR_CAN_FRAMES));
    CHECK(!executor_named_can("slurm", EXECUTOR_CAN_COLLISIONS));
    CHECK(executor_named_can("slurm", EXECUTOR_CAN_MESH));
    /* a mask needs all of it */
    CHECK(!executor_named_can("slurm", EXECUTOR_CAN_REATTACH | out));
    /* unknown names and no executor can nothing */
    CHECK(!executor_named_can("pbs", EXECUTOR_CAN_FRAMES));
    CHECK(!executor_named_can(NULL, EXECUTOR_CAN_FRAMES));
    CHECK(!executor_can(NULL, EXECUTOR_CAN_FRAMES));
    /* start-up recovery requeues the jobs of exactly the executors that
     * die with the daemon */
    CHECK(died[0] != NULL && strcmp(died[0], "local") == 0 && died[1] == NULL);
}

static int parse(const char *const *args, char *err, size_t n)
{
    struct config cfg;
    char *argv[16];
    int argc = 0;

    argv[argc++] = "millsimd";
    for (int i = 0; args[i] != NULL && argc < 15; i++)
        argv[argc++] = (char *)args[i];
    argv[argc] = NULL;
    config_defaults(&cfg);
    /* as millsimd starts: the settings, then the executor's own check */
    if (config_parse(&cfg, argc, argv, err, n) != 0)
        return -1;
    return executor_check_config(&cfg, err, n);
}

static void test_config(void)
{
    char err[512];
    const char *ok[] = {"--executor",
                        "slurm",
                        "--slurm-spool",
                        "/srv/spool",
                        "--slurm-millsim",
                        "/opt/millsim/bin/millsim",
                        "--slurm-partition",
                        "debug",
                        "--slurm-poll",
                        "0.5",
                        NULL};
    const char *no_spool[] = {"--executor", "slurm", "--slurm-millsim",
                              "/x/millsim", NULL};
    const char *rel[] = {"--slurm-spool", "spool", NULL};
    const char *pct[] = {"--slurm-spool", "/srv/%u", NULL};
    const char *part[] = {"--slurm-partition", "a b", NULL};
    const char *dash[] = {"--slurm-account", "--wrap=id", NULL};
    const char *poll[] = {"--slurm-poll", "0.01", NULL};
    const char *ex[] = {"--executor", "pbs", NULL};

    CHECK(parse(ok, err, sizeof err) == 0);
    CHECK(parse(no_spool, err, sizeof err) == -1 &&
          strstr(err, "slurm-spool") != NULL);
    CHECK(parse(rel, err, sizeof err) == -1 && strstr(err, "absolute"));
    CHECK(parse(pct, err, sizeof err) == -1 && strstr(err, "slurm-spool"));
    CHECK(parse(part, err, sizeof err) == -1 && strstr(err, "slurm-partition"));
    CHECK(parse(dash, err, sizeof err) == -1 && strstr(err, "slurm-account"));
    CHECK(parse(poll, err, sizeof err) == -1 && strstr(err, "slurm-poll"));
    CHECK(parse(ex, err, sizeof err) == -1 && strstr(err, "local, slurm"));
}

static int rm_one(const char *path, const struct stat *sb, int type,
                  struct FTW *ftw)
{
    (void)sb;
    (void)ftw;
    return type == FTW_DP ? rmdir(path) : unlink(path);
}

int main(void)
{
    const char *tmp = getenv("TMPDIR");

    log_init(LOG_FORMAT_TEXT, LOG_ERROR);
    store_global_init();
    snprintf(tmpdir, sizeof tmpdir, "%s/ms_test_slurm_%d", tmp ? tmp : "/tmp",
             (int)getpid());
    CHECK(mkdir(tmpdir, 0700) == 0);
    RUN(test_run_no_shell);
    RUN(test_parsers);
    RUN(test_spool);
    RUN(test_spool_sweep);
    RUN(test_store_batches);
    RUN(test_config);
    RUN(test_executor_can);
    if (nftw(tmpdir, rm_one, 8, FTW_DEPTH | FTW_PHYS) != 0)
        fprintf(stderr, "could not remove %s\n", tmpdir);
    return check_report();
}
