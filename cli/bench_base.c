/*
 * bench_base.c — `millsim bench --baseline OTHER`: this build against
 * another millsim binary, case by case, on the same machine in one run.
 *
 * Every case `millsim bench` would run is written to a job spec file (a
 * mesh case also to an OBJ of its jar, 17 significant digits, so both
 * read the same doubles) and run as `run --job SPEC --json --no-progress
 * --threads T` by a child of this binary (/proc/self/exe) and by a child
 * of OTHER, alternately A B A B ... for --rounds rounds, so that a change
 * in the machine's load falls on both. Each child's particle-steps/s is
 * its result's own performance block, the figure `millsim bench` prints.
 * Printed per case: the median of each side, their ratio (this / other)
 * and the range of the per-round ratios.
 *
 * Invariant: both sides run the same job file; nothing here reaches a
 * shell (posix_spawn with an argument vector).
 */
#include "bench.h"

#include <errno.h>
#include <fcntl.h>
#include <spawn.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/wait.h>
#include <unistd.h>

#include "cli.h"
#include "millsim/codec/jsonout.h"

extern char **environ;

#define MAX_ROUNDS 100

/* A temporary directory and the files of one case in it. */
struct scratch {
    char dir[256], spec[300], mesh[300], out[300];
};

/* environ with MILLSIM_SIMD=simd in front (simd NULL: environ itself);
 * free the result with free() only. NULL on OOM. */
static char **child_env(const char *simd, char *slot, size_t slotlen)
{
    size_t n = 0;
    while (environ[n] != NULL)
        n++;
    char **env = malloc((n + 2) * sizeof *env);
    if (env == NULL)
        return NULL;
    size_t k = 0;
    if (simd != NULL) {
        snprintf(slot, slotlen, "MILLSIM_SIMD=%s", simd);
        env[k++] = slot;
    }
    for (size_t i = 0; i < n; i++)
        if (simd == NULL || strncmp(environ[i], "MILLSIM_SIMD=", 13) != 0)
            env[k++] = environ[i];
    env[k] = NULL;
    return env;
}

/* One `run` child of binary `bin` on the case's files; its
 * particle-steps/s, or -1 with msg. */
static double run_child(const char *bin, const struct scratch *s, int mesh,
                        int threads, char **env, char *msg, size_t msglen)
{
    char th[16];
    snprintf(th, sizeof th, "%d", threads);
    char *argv[16];
    int a = 0;
    argv[a++] = (char *)bin;
    argv[a++] = "run";
    argv[a++] = "--job";
    argv[a++] = (char *)s->spec;
    if (mesh) {
        argv[a++] = "--mesh";
        argv[a++] = (char *)s->mesh;
        argv[a++] = "--mesh-scale";
        argv[a++] = "1";
        argv[a++] = "--mesh-center";
        argv[a++] = "0,0,0";
    }
    argv[a++] = "--threads";
    argv[a++] = th;
    argv[a++] = "--json";
    argv[a++] = "--no-progress";
    argv[a] = NULL;

    posix_spawn_file_actions_t fa;
    pid_t pid;
    int rc = posix_spawn_file_actions_init(&fa);
    if (rc == 0)
        rc = posix_spawn_file_actions_addopen(
            &fa, 1, s->out, O_WRONLY | O_CREAT | O_TRUNC, 0600);
    if (rc == 0)
        rc = posix_spawn_file_actions_addopen(&fa, 2, "/dev/null", O_WRONLY, 0);
    if (rc == 0)
        rc = posix_spawn(&pid, bin, &fa, NULL, argv, env);
    posix_spawn_file_actions_destroy(&fa);
    if (rc != 0) {
        snprintf(msg, msglen, "%s: cannot start: %s", bin, strerror(rc));
        return -1.0;
    }
    int st;
    while (waitpid(pid, &st, 0) < 0)
        if (errno != EINTR) {
            snprintf(msg, msglen, "%s: waitpid: %s", bin, strerror(errno));
            return -1.0;
        }
    if (!WIFEXITED(st) || WEXITSTATUS(st) != 0) {
        snprintf(msg, msglen, "%s run failed (status %d)", bin,
                 WIFEXITED(st) ? WEXITSTATUS(st) : -1);
        return -1.0;
    }
    json_error_t je;
    json_t *r = json_load_file(s->out, 0, &je);
    double pps = -1.0;
    json_t *v = json_object_get(json_object_get(r, "performance"),
                                "particle_steps_per_s");
    if (json_is_number(v))
        pps = json_number_value(v);
    else
        snprintf(msg, msglen, "%s: no performance.particle_steps_per_s", bin);
    json_decref(r);
    return pps;
}

static int cmp_double(const void *a, const void *b)
{
    double x = *(const double *)a, y = *(const double *)b;
    return (x > y) - (x < y);
}

static double median(const double *v, int n)
{
    double s[MAX_ROUNDS];
    memcpy(s, v, (size_t)n * sizeof *s);
    qsort(s, (size_t)n, sizeof *s, cmp_double);
    return n % 2 ? s[n / 2] : 0.5 * (s[n / 2 - 1] + s[n / 2]);
}

/* One case: its files, then the rounds; 0 or -1 with msg. */
static int one_case(const struct bench_case *c, int quick, int threads,
                    const char *self, const char *other, char **env, int rounds,
                    const struct scratch *s, double *mine, double *theirs,
                    char *msg, size_t msglen)
{
    json_t *spec = bench_case_json(c, quick);
    if (spec == NULL || json_dump_file(spec, s->spec, 0) != 0) {
        json_decref(spec);
        snprintf(msg, msglen, "%s: cannot write the spec", s->spec);
        return -1;
    }
    json_decref(spec);
    if ((c->mesh_segments > 0 || c->mesh_rings > 0) &&
        bench_case_obj(c, quick, s->mesh, msg, msglen) != 0)
        return -1;
    for (int r = 0; r < rounds; r++) {
        mine[r] = run_child(self, s, c->mesh_segments > 0 || c->mesh_rings > 0,
                            threads, env, msg, msglen);
        if (mine[r] < 0.0)
            return -1;
        theirs[r] =
            run_child(other, s, c->mesh_segments > 0 || c->mesh_rings > 0,
                      threads, environ, msg, msglen);
        if (theirs[r] < 0.0)
            return -1;
    }
    return 0;
}

int bench_baseline(const char *other, int rounds, int quick, int cores,
                   const char *simd, const char *only, int want_json)
{
    char self[4096];
    ssize_t len = readlink("/proc/self/exe", self, sizeof self - 1);
    if (len <= 0)
        return cli_fail("--baseline: cannot find this binary "
                        "(/proc/self/exe)");
    self[len] = '\0';
    struct scratch s;
    const char *tmp = getenv("TMPDIR");
    snprintf(s.dir, sizeof s.dir, "%s/millsim-bench-XXXXXX",
             tmp && tmp[0] && strlen(tmp) < 200 ? tmp : "/tmp");
    if (mkdtemp(s.dir) == NULL)
        return cli_fail("--baseline: cannot make a directory in %s: %s",
                        tmp && tmp[0] ? tmp : "/tmp", strerror(errno));
    snprintf(s.spec, sizeof s.spec, "%s/spec.json", s.dir);
    snprintf(s.mesh, sizeof s.mesh, "%s/jar.obj", s.dir);
    snprintf(s.out, sizeof s.out, "%s/out.json", s.dir);
    char slot[64];
    char **env = child_env(simd, slot, sizeof slot);
    json_t *cases = json_array();
    int status = CLI_EXIT_OK;
    if (env == NULL || cases == NULL) {
        status = cli_fail("out of memory");
        goto out;
    }
    if (!want_json)
        printf("millsim bench --baseline %s: %d round%s, interleaved, "
               "this binary's path %s\n\n%-12s %7s %13s %13s %7s  %s\n",
               other, rounds, rounds == 1 ? "" : "s", simd ? simd : "auto",
               "case", "threads", "this M/s", "baseline M/s", "ratio",
               "per round");
    for (size_t i = 0; i < bench_ncases; i++) {
        const struct bench_case *c = &bench_cases[i];
        const int threads = c->all_cores ? cores : 1;
        double mine[MAX_ROUNDS], theirs[MAX_ROUNDS];
        char msg[400] = "";
        if ((quick && c->full_only) || (c->all_cores && cores == 1) ||
            (only != NULL && strcmp(c->name, only) != 0))
            continue;
        if (one_case(c, quick, threads, self, other, env, rounds, &s, mine,
                     theirs, msg, sizeof msg) != 0) {
            if (!want_json)
                printf("%-12s %7d  failed: %s\n", c->name, threads, msg);
            json_array_append_new(cases,
                                  json_pack("{s:s, s:i, s:s}", "case", c->name,
                                            "threads", threads, "error", msg));
            status = CLI_EXIT_FAIL;
            continue;
        }
        double lo = mine[0] / theirs[0], hi = lo;
        json_t *a = json_array(), *b = json_array();
        for (int r = 0; r < rounds; r++) {
            double q = mine[r] / theirs[r];
            lo = q < lo ? q : lo;
            hi = q > hi ? q : hi;
            json_array_append_new(a, json_real(mine[r]));
            json_array_append_new(b, json_real(theirs[r]));
        }
        double mm = median(mine, rounds), mt = median(theirs, rounds);
        if (!want_json)
            printf("%-12s %7d %13.2f %13.2f %7.3f  %.3f - %.3f\n", c->name,
                   threads, mm / 1e6, mt / 1e6, mm / mt, lo, hi);
        fflush(stdout);
        json_array_append_new(
            cases,
            json_pack("{s:s, s:i, s:o, s:o, s:f, s:f, s:f}", "case", c->name,
                      "threads", threads, "this_pps", a, "baseline_pps", b,
                      "ratio", mm / mt, "ratio_min", lo, "ratio_max", hi));
    }
    if (want_json) {
        json_t *o =
            json_pack("{s:s, s:i, s:s, s:O}", "baseline", other, "rounds",
                      rounds, "simd", simd ? simd : "auto", "cases", cases);
        if (o == NULL || jsonout_write(stdout, o, 2) != 0)
            status = cli_fail("cannot write the result");
        json_decref(o);
    }
out:
    json_decref(cases);
    free(env);
    unlink(s.spec);
    unlink(s.mesh);
    unlink(s.out);
    rmdir(s.dir);
    return status;
}
