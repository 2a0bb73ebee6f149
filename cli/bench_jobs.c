/*
 * bench_jobs.c — `millsim bench --jobs`: the throughput of many jobs
 * through the daemon, in jobs per minute (issue 23, part 3).
 *
 * The bench starts millsimd (--millsimd PATH, else the environment's
 * MILLSIMD, else the millsimd beside this binary or in ../server/ of the
 * build tree) on 127.0.0.1 port 0 with a temporary SQLite file in a
 * fresh mkdtemp directory and --workers = the cores asked for, waits for
 * its --port-file, POSTs one 12-point Emax sweep (600, 800, 1000 rpm ×
 * 5, 10 mm × 0.2, 0.3 filling; the bench's windows), polls
 * GET /v1/sweeps/{id}?view=summary until the sweep is no longer queued
 * or running, reads the daemon's CPU time from /proc/PID/stat and stops
 * it by its PID (SIGTERM, then SIGKILL after 10 s). The figure is
 * 12 jobs over the wall time from the POST to the last job's end; the
 * CPU seconds (user + system of the daemon) are the load-independent
 * figure beside it. Invariant: the daemon is a child of this process
 * that dies with it (PR_SET_PDEATHSIG) and is always reaped; the
 * temporary directory is removed. The HTTP client is the least one
 * needs against our own daemon: one request per connection
 * (Connection: close), the reply read to EOF, a Content-Length body.
 */
#include <arpa/inet.h>
#include <errno.h>
#include <fcntl.h>
#include <jansson.h>
#include <limits.h>
#include <netinet/in.h>
#include <signal.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/prctl.h>
#include <sys/socket.h>
#include <sys/stat.h>
#include <sys/wait.h>
#include <time.h>
#include <unistd.h>

#include "bench.h"
#include "cli.h"
#include "millsim/codec/jsonout.h"
#include "millsim/dem/millsim.h"

#define BJ_POINTS     12
#define BJ_START_S    60.0   /* the port file must appear within */
#define BJ_DEADLINE_S 1800.0 /* the sweep must end within */
#define BJ_REPLY_MAX  (8 << 20)

static double bj_now(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (double)ts.tv_sec + 1e-9 * (double)ts.tv_nsec;
}

static void bj_sleep(double s)
{
    struct timespec ts = {(time_t)s, (long)((s - (double)(time_t)s) * 1e9)};
    while (nanosleep(&ts, &ts) != 0 && errno == EINTR)
        ;
}

/* The millsimd to start into out: 0, or -1 when none is found. */
static int bj_find_daemon(const char *given, char *out, size_t n)
{
    char self[PATH_MAX], *slash;
    ssize_t len;
    const char *env = getenv("MILLSIMD");

    if (given != NULL || (env != NULL && env[0] != '\0')) {
        snprintf(out, n, "%s", given ? given : env);
        return access(out, X_OK) == 0 ? 0 : -1;
    }
    len = readlink("/proc/self/exe", self, sizeof self - 1);
    if (len <= 0)
        return -1;
    self[len] = '\0';
    if ((slash = strrchr(self, '/')) == NULL)
        return -1;
    *slash = '\0';
    if ((size_t)snprintf(out, n, "%.*s/millsimd", PATH_MAX - 32, self) < n &&
        access(out, X_OK) == 0)
        return 0;
    if ((size_t)snprintf(out, n, "%.*s/../server/millsimd", PATH_MAX - 32,
                         self) >= n)
        return -1;
    return access(out, X_OK) == 0 ? 0 : -1;
}

/* One HTTP request to 127.0.0.1:port; the status (or -1) and the body
 * into *body (malloc'd, NUL-terminated). */
static int bj_http(int port, const char *method, const char *path,
                   const char *json, char **body)
{
    struct sockaddr_in a = {.sin_family = AF_INET, .sin_port = htons(port)};
    char head[512], *buf = NULL, *p;
    size_t len = 0, cap = 0, blen = json ? strlen(json) : 0;
    int fd = socket(AF_INET, SOCK_STREAM, 0), status = -1, hn;

    *body = NULL;
    a.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
    if (fd < 0 || connect(fd, (struct sockaddr *)&a, sizeof a) != 0)
        goto out;
    hn =
        snprintf(head, sizeof head,
                 "%s %s HTTP/1.1\r\nHost: 127.0.0.1\r\nConnection: close\r\n"
                 "%s%s%zu\r\n\r\n",
                 method, path, json ? "Content-Type: application/json\r\n" : "",
                 "Content-Length: ", blen);
    if (write(fd, head, (size_t)hn) != hn ||
        (blen > 0 && write(fd, json, blen) != (ssize_t)blen))
        goto out;
    for (;;) {
        ssize_t r;
        if (len + 4096 + 1 > cap) {
            if (cap >= BJ_REPLY_MAX)
                goto out;
            cap = cap ? 2 * cap : 16384;
            if ((p = realloc(buf, cap)) == NULL)
                goto out;
            buf = p;
        }
        r = read(fd, buf + len, cap - len - 1);
        if (r < 0 && errno == EINTR)
            continue;
        if (r < 0)
            goto out;
        if (r == 0)
            break;
        len += (size_t)r;
    }
    if (buf == NULL)
        goto out;
    buf[len] = '\0';
    if (sscanf(buf, "HTTP/1.%*d %d", &status) != 1 ||
        (p = strstr(buf, "\r\n\r\n")) == NULL) {
        status = -1;
        goto out;
    }
    *body = strdup(p + 4);
    if (*body == NULL)
        status = -1;
out:
    if (fd >= 0)
        close(fd);
    free(buf);
    return status;
}

/* Start daemon with its database and port file in dir; its PID or -1. */
static pid_t bj_start(const char *daemon, const char *dir, int workers)
{
    char db[PATH_MAX], pf[PATH_MAX], w[16];
    pid_t pid;

    snprintf(db, sizeof db, "%s/bench.db", dir);
    snprintf(pf, sizeof pf, "%s/port", dir);
    snprintf(w, sizeof w, "%d", workers);
    pid = fork();
    if (pid == 0) {
        int devnull = open("/dev/null", O_RDWR);
        prctl(PR_SET_PDEATHSIG, SIGKILL);
        if (devnull >= 0) {
            dup2(devnull, STDIN_FILENO);
            dup2(devnull, STDOUT_FILENO);
        }
        execl(daemon, daemon, "--listen", "127.0.0.1:0", "--db", db,
              "--port-file", pf, "--workers", w, "--log-level", "warn",
              (char *)NULL);
        _exit(127);
    }
    return pid;
}

/* The port the daemon wrote into dir/port, waiting up to BJ_START_S;
 * -1 when it did not (or the daemon died). */
static int bj_port(const char *dir, pid_t pid)
{
    char pf[PATH_MAX];
    double t0 = bj_now();

    snprintf(pf, sizeof pf, "%s/port", dir);
    while (bj_now() - t0 < BJ_START_S) {
        FILE *f = fopen(pf, "r");
        int port = -1;
        if (f != NULL) {
            if (fscanf(f, "%d", &port) != 1)
                port = -1;
            fclose(f);
            if (port > 0 && port < 65536)
                return port;
        }
        if (waitpid(pid, NULL, WNOHANG) == pid)
            return -1;
        bj_sleep(0.05);
    }
    return -1;
}

/* The daemon's user + system CPU seconds so far (/proc/PID/stat fields
 * 14 and 15), or -1. */
static double bj_cpu_s(pid_t pid)
{
    char path[64], text[2048], *p;
    unsigned long ut, st;
    FILE *f;
    size_t n;

    snprintf(path, sizeof path, "/proc/%d/stat", (int)pid);
    if ((f = fopen(path, "r")) == NULL)
        return -1.0;
    n = fread(text, 1, sizeof text - 1, f);
    fclose(f);
    text[n] = '\0';
    if ((p = strrchr(text, ')')) == NULL ||
        sscanf(p + 2, "%*c %*d %*d %*d %*d %*d %*u %*u %*u %*u %*u %lu %lu",
               &ut, &st) != 2)
        return -1.0;
    return (double)(ut + st) / (double)sysconf(_SC_CLK_TCK);
}

static void bj_stop(pid_t pid)
{
    double t0 = bj_now();

    kill(pid, SIGTERM);
    while (waitpid(pid, NULL, WNOHANG) != pid) {
        if (bj_now() - t0 > 10.0) {
            kill(pid, SIGKILL);
            waitpid(pid, NULL, 0);
            return;
        }
        bj_sleep(0.05);
    }
}

/* The sweep's body: 12 points, the bench's windows. */
static char *bj_sweep_json(int quick)
{
    json_t *o = json_pack(
        "{s:s, s:[i,i,i], s:[i,i], s:[f,f], s:{s:f, s:f, s:f}}", "mill", "emax",
        "speeds_rpm", 600, 800, 1000, "media_diameters_mm", 5, 10,
        "filling_ratios", 0.2, 0.3, "time", "settle_s", quick ? 0.02 : 0.05,
        "warmup_s", quick ? 0.02 : 0.05, "measure_s", quick ? 0.03 : 0.1);
    char *s = o ? json_dumps(o, JSON_COMPACT) : NULL;

    json_decref(o);
    return s;
}

/* Run the sweep against the daemon on port; fills wall, state, done. */
static int bj_sweep(int port, int quick, double *wall, char *state, size_t sn,
                    int *done, char *msg, size_t msglen)
{
    char *req = bj_sweep_json(quick), *body = NULL, path[96];
    json_t *o = NULL;
    json_int_t id = 0;
    double t0 = bj_now();
    int status, rc = -1;

    if (req == NULL) {
        snprintf(msg, msglen, "out of memory");
        return -1;
    }
    status = bj_http(port, "POST", "/v1/sweeps", req, &body);
    free(req);
    if (status != 202 || (o = json_loads(body, 0, NULL)) == NULL ||
        json_unpack(o, "{s:I}", "id", &id) != 0) {
        snprintf(msg, msglen, "POST /v1/sweeps answered %d: %.200s", status,
                 body ? body : "");
        goto out;
    }
    snprintf(path, sizeof path, "/v1/sweeps/%lld?view=summary", (long long)id);
    for (;;) {
        const char *st = NULL;
        json_t *counts = NULL;
        json_decref(o);
        o = NULL;
        free(body);
        body = NULL;
        status = bj_http(port, "GET", path, NULL, &body);
        if (status != 200 || (o = json_loads(body, 0, NULL)) == NULL ||
            json_unpack(o, "{s:s, s:o}", "state", &st, "counts", &counts) !=
                0) {
            snprintf(msg, msglen, "GET %s answered %d: %.200s", path, status,
                     body ? body : "");
            goto out;
        }
        if (strcmp(st, "queued") != 0 && strcmp(st, "running") != 0) {
            *wall = bj_now() - t0;
            snprintf(state, sn, "%s", st);
            *done = (int)json_integer_value(json_object_get(counts, "done"));
            rc = 0;
            goto out;
        }
        if (bj_now() - t0 > BJ_DEADLINE_S) {
            snprintf(msg, msglen, "the sweep did not end within %.0f s",
                     BJ_DEADLINE_S);
            goto out;
        }
        bj_sleep(0.05);
    }
out:
    json_decref(o);
    free(body);
    return rc;
}

static void bj_cleanup(const char *dir)
{
    static const char *const names[] = {"bench.db", "bench.db-wal",
                                        "bench.db-shm", "port"};
    char p[PATH_MAX];

    for (size_t k = 0; k < sizeof names / sizeof names[0]; k++) {
        snprintf(p, sizeof p, "%s/%s", dir, names[k]);
        unlink(p);
    }
    rmdir(dir);
}

int bench_jobs(const char *daemon_path, int quick, int cores, int want_json)
{
    char daemon[PATH_MAX], dir[] = "/tmp/millsim-bench-XXXXXX", state[32] = "",
                           msg[400] = "";
    double wall = 0.0, cpu = -1.0;
    int port, done = 0, rc;
    pid_t pid;

    if (bj_find_daemon(daemon_path, daemon, sizeof daemon) != 0)
        return cli_fail("bench --jobs: no millsimd found (give --millsimd "
                        "PATH or MILLSIMD)");
    if (mkdtemp(dir) == NULL)
        return cli_fail("bench --jobs: cannot make a temporary directory: %s",
                        strerror(errno));
    if ((pid = bj_start(daemon, dir, cores)) < 0) {
        bj_cleanup(dir);
        return cli_fail("bench --jobs: cannot start %s", daemon);
    }
    if ((port = bj_port(dir, pid)) < 0) {
        bj_stop(pid);
        bj_cleanup(dir);
        return cli_fail("bench --jobs: %s did not start within %.0f s", daemon,
                        BJ_START_S);
    }
    rc = bj_sweep(port, quick, &wall, state, sizeof state, &done, msg,
                  sizeof msg);
    cpu = bj_cpu_s(pid);
    bj_stop(pid);
    bj_cleanup(dir);
    if (rc != 0)
        return cli_fail("bench --jobs: %s", msg);
    if (want_json) {
        json_t *o =
            json_pack("{s:s, s:s, s:i, s:i, s:i, s:s, s:f, s:f, s:f, s:f}",
                      "version", MS_VERSION, "case", "jobs-sweep-12", "workers",
                      cores, "points", BJ_POINTS, "done", done, "state", state,
                      "wall_s", wall, "jobs_per_min", 60.0 * BJ_POINTS / wall,
                      "daemon_cpu_s", cpu, "cpu_s_per_job", cpu / BJ_POINTS);
        int bad = o == NULL || jsonout_write(stdout, o, 2) != 0;
        json_decref(o);
        if (bad)
            return cli_fail("cannot write the result");
    } else {
        printf("millsim %s bench --jobs: %d-point sweep through millsimd, "
               "%d workers\n\n",
               MS_VERSION, BJ_POINTS, cores);
        printf("sweep %s: %d of %d done in %.2f s: %.1f jobs/min; daemon CPU "
               "%.2f s (%.3f s a job)\n",
               state, done, BJ_POINTS, wall, 60.0 * BJ_POINTS / wall, cpu,
               cpu / BJ_POINTS);
    }
    return done == BJ_POINTS ? CLI_EXIT_OK : CLI_EXIT_FAIL;
}
