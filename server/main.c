/*
 * main.c — millsimd: start-up and shutdown.
 *
 * Order matters:
 *   1. block SIGTERM/SIGINT/SIGHUP before any thread exists, so every
 *      thread inherits the mask and only main's sigwait() sees them;
 *   2. config, log, json_object_seed(0) (before threads, as jansson asks);
 *   3. the lock of the database (dblock.h: a second daemon on the same
 *      file refuses to start and names the first's PID) and the listening
 *      socket (sock.h: a port in use stops the start), both before the
 *      database is opened, so a refused start changes nothing;
 *   4. store: migrations, then recovery (running -> queued) before any
 *      worker can claim; then the API modules' start hooks (the fits
 *      table into memory; the job-final hook that settles diagnoses, and
 *      the diagnoses recovery left settleable), so the first request and
 *      the first finished job find them in place;
 *   5. the executor (executor.h: the local workers, or the Slurm
 *      dispatcher, which re-attaches to the Slurm jobs of the last run
 *      before it submits anything new), then HTTP on the socket bound in
 *      3; the bound port is printed and written to --port-file only once
 *      requests can be served;
 *   6. on SIGTERM/SIGINT: draining (writes 503), stop accepting, wait for
 *      open connections up to --shutdown-timeout, stop MHD, stop the
 *      executor (local jobs go back to queued; Slurm jobs keep running
 *      on the cluster and are re-attached at the next start), close the
 *      store, exit 0.
 *      A second signal exits at once.
 */
#include <errno.h>
#include <jansson.h>
#include <pthread.h>
#include <signal.h>
#include <stdatomic.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <time.h>
#include <unistd.h>

#include "app.h"
#include "config.h"
#include "dblock.h"
#include "http.h"
#include "job_view.h"
#include "log.h"
#include "mesh_cache.h"
#include "metrics.h"
#include "millsim/dem/millsim.h"
#include "api.h"
#include "router.h"
#include "sock.h"
#include "store.h"
#include "store_backup.h"
#include "executor.h"
#include "millsim/util/sha256.h"
#include "millsim/util/wholefile.h"

/* Read the token file: its text trimmed of blanks and line ends on both
 * sides, which must be one word of at least 16 characters. Stores its
 * SHA-256 only. Refuses a file its group or others can access. */
static int main_load_token(struct app *app, const char *path, char *err,
                           size_t errlen)
{
    char line[1024], *start;
    struct stat sb;
    FILE *f = fopen(path, "r");
    size_t n;

    memset(&sb, 0, sizeof sb);
    if (f == NULL) {
        snprintf(err, errlen, "token-file: cannot open %.200s", path);
        return -1;
    }
    /* As ssh does with a private key: a secret others may read (or
     * replace) is refused, not merely warned about. */
    if (fstat(fileno(f), &sb) != 0 || (sb.st_mode & 0077) != 0) {
        snprintf(err, errlen,
                 "token-file: %.200s is accessible by its group or others "
                 "(mode %04o); chmod 600 it",
                 path, (unsigned)(sb.st_mode & 07777));
        fclose(f);
        return -1;
    }
    n = fread(line, 1, sizeof line - 1, f);
    fclose(f);
    line[n] = '\0';
    /* Trimmed of blanks and line ends on both sides (issue 19, defect 9:
     * a leading blank made a token no client could send); what is left
     * must be one word, as a bearer token is (RFC 6750, b64token). */
    start = line + strspn(line, " \t\r\n");
    n = strlen(start);
    while (n > 0 && strchr(" \t\r\n", start[n - 1]) != NULL)
        start[--n] = '\0';
    for (size_t i = 0; i < n; i++)
        if ((unsigned char)start[i] <= ' ' || start[i] == 0x7f) {
            snprintf(err, errlen,
                     "token-file: the token must be one line with no blanks "
                     "or control characters inside (byte %zu)",
                     (size_t)(start - line) + i + 1);
            memset(line, 0, sizeof line);
            return -1;
        }
    if (n < 16) {
        snprintf(err, errlen,
                 "token-file: the token must have at least 16 "
                 "characters");
        memset(line, 0, sizeof line);
        return -1;
    }
    if (sha256_bytes(start, n, app->token_sha256) != 0) {
        snprintf(err, errlen, "token-file: hashing failed");
        memset(line, 0, sizeof line);
        return -1;
    }
    memset(line, 0, sizeof line);
    app->has_token = 1;
    return 0;
}

/* The port file: whole or absent (a waiting script never reads half a
 * number). */
static int main_write_port(const char *path, int port)
{
    char line[16];
    int n = snprintf(line, sizeof line, "%d\n", port);

    return wholefile_write(path, line, (size_t)n, 0666, NULL, 0);
}

/* After the first signal: a second one means "exit now". */
static void *main_second_signal(void *arg)
{
    sigset_t *set = arg;
    int sig = 0;

    if (sigwait(set, &sig) == 0) {
        static const char msg[] = "second signal: exiting now\n";
        if (write(2, msg, sizeof msg - 1) < 0) {
            /* nothing left to do */
        }
        _exit(1);
    }
    return NULL;
}

/* Open the store, check it and recover the jobs of the last run (before
 * any worker can claim). 0, or the exit status after logging why. */
static int main_open_store(const struct config *cfg, struct store **out)
{
    struct store *store = NULL;
    struct store_conn *c;
    char err[512], detail[256];
    int was_clean, requeued = 0, failed = 0;

    if (store_open(cfg->db_path, cfg->http_threads + 2, &store, err,
                   sizeof err) != STORE_OK) {
        log_msg(LOG_ERROR, "startup", "database %s: %s", cfg->db_path, err);
        return 1;
    }
    store_set_busy_timeout(store, cfg->busy_timeout_ms);
    c = store_acquire(store);
    if (store_startup_check(c, &was_clean, detail, sizeof detail) != STORE_OK) {
        store_release(store, c);
        log_msg(LOG_ERROR, "startup",
                "database %s is damaged (%s); not serving it — restore "
                "a backup or recover it with the sqlite3 shell's .recover",
                cfg->db_path, detail[0] ? detail : "cannot check it");
        store_close(store);
        return 1;
    }
    if (!was_clean)
        log_msg(LOG_WARN, "startup",
                "the last run did not shut down cleanly; quick_check ok");
    if (store_recover(c, executor_died_names(), cfg->idempotency_ttl_s,
                      &requeued, &failed) != STORE_OK) {
        store_release(store, c);
        log_msg(LOG_ERROR, "startup", "recovery failed");
        store_close(store);
        return 1;
    }
    log_msg(LOG_INFO, "recovery",
            "schema v%d, %d running job(s) requeued, "
            "%d abandoned",
            store_schema_version(c), requeued, failed);
    store_release(store, c);
    metrics_jobs_recovered(requeued);
    *out = store;
    return 0;
}

/* Start the modules, the executor and HTTP on the bound socket; announce
 * the port. 0, or the exit status after logging why (everything started
 * is stopped; the socket is closed). */
static int main_serve(struct app *app, int listen_fd, int port,
                      struct http **out_http)
{
    const struct config *cfg = app->cfg;
    char err[512];

    if (router_start(app, err, sizeof err) != 0) {
        log_msg(LOG_ERROR, "startup", "%s", err);
        close(listen_fd);
        return 1;
    }
    if (executor_start(app, cfg->executor, &app->exec, err, sizeof err) != 0) {
        log_msg(LOG_ERROR, "startup", "%s", err);
        router_stop();
        close(listen_fd);
        return 1;
    }
    if (http_start(app, listen_fd, out_http, err, sizeof err) != 0) {
        log_msg(LOG_ERROR, "startup", "%s", err);
        executor_stop(app->exec);
        router_stop();
        close(listen_fd);
        return 1;
    }
    log_msg(LOG_INFO, "listening",
            "http://%s%s%s:%d (executor %s, workers %d, http "
            "threads %d, db %s)",
            cfg->listen_ipv6 ? "[" : "", cfg->listen_host,
            cfg->listen_ipv6 ? "]" : "", port, cfg->executor, cfg->workers,
            cfg->http_threads, cfg->db_path);
    if (cfg->listen_port == 0) {
        printf("%d\n", port);
        fflush(stdout);
    }
    if (cfg->port_file[0] != '\0' && main_write_port(cfg->port_file, port) != 0)
        log_msg(LOG_WARN, "port_file", "cannot write %s", cfg->port_file);
    executor_ring(app->exec); /* recovered jobs */
    return 0;
}

/* Step 6 of the file comment, after the first SIGTERM/SIGINT. */
static void main_shutdown(struct app *app, struct http *http, sigset_t *set)
{
    struct store_conn *c;
    pthread_t watcher;
    double deadline = ms_mono_s() + app->cfg->shutdown_timeout_s;

    pthread_create(&watcher, NULL, main_second_signal, set);
    pthread_detach(watcher);
    atomic_store(&app->draining, 1);
    http_quiesce(http);
    while (http_connections(http) > 0 && ms_mono_s() < deadline)
        nanosleep(&(struct timespec){0, 20000000}, NULL);
    http_stop(http);
    executor_stop(app->exec);
    router_stop();
    c = store_acquire(app->store);
    if (store_mark_clean(c) != STORE_OK)
        log_msg(LOG_WARN, "shutdown", "cannot record the clean shutdown");
    store_release(app->store, c);
    store_close(app->store);
    job_view_cache_clear();
    mesh_cache_clear();
}

/* millsimd backup [--db PATH] DEST: an online backup of the database
 * (store_backup.h), safe while a daemon runs on it. Exit 0, 1 when the
 * backup fails, 2 on a usage error. */
static int main_backup(int argc, char **argv)
{
    const char *db = "./millsim.db", *dest = NULL;
    char err[512];
    long long bytes = 0;

    for (int i = 1; i < argc; i++) {
        if (strcmp(argv[i], "--db") == 0 && i + 1 < argc) {
            db = argv[++i];
        } else if (strncmp(argv[i], "--db=", 5) == 0) {
            db = argv[i] + 5;
        } else if (argv[i][0] != '-' && dest == NULL) {
            dest = argv[i];
        } else {
            dest = NULL; /* an unknown option or a second DEST: usage */
            break;
        }
    }
    if (dest == NULL) {
        fprintf(stderr, "usage: millsimd backup [--db PATH] DEST (DEST must "
                        "not exist)\n");
        return 2;
    }
    store_global_init();
    if (store_backup_file(db, dest, &bytes, err, sizeof err) != 0) {
        fprintf(stderr, "millsimd backup: %s\n", err);
        return 1;
    }
    printf("backed up %s to %s (%lld bytes)\n", db, dest, bytes);
    return 0;
}

/* millsimd --routes: the route table, one "METHOD PATTERN write|read" line
 * per route in the order they are tried, as the router builds it from
 * api_modules; read by the docs test (tests/server/test_docs.py), which
 * holds docs/service.md and schema/openapi.json to it. 0. */
static int main_print_routes(void)
{
    for (size_t m = 0; m < api_module_count; m++)
        for (size_t i = 0; i < api_modules[m]->count; i++) {
            const struct route *r = &api_modules[m]->routes[i];
            printf("%s %s %s\n", r->method, r->pattern,
                   (r->flags & ROUTE_WRITE) ? "write" : "read");
        }
    return fflush(stdout) == 0 ? 0 : 1;
}

/* The environment the core reads for every job, checked once at start:
 * an unknown MILLSIM_SIMD would fail each job with MS_EINVAL, so the
 * daemon refuses to start instead. 0, or -1 with err naming it. */
static int main_check_env(char *err, size_t errlen)
{
    const char *simd = getenv("MILLSIM_SIMD");

    if (simd == NULL || simd[0] == '\0' || ms_simd_from_name(simd) >= 0)
        return 0;
    snprintf(err, errlen,
             "MILLSIM_SIMD: unknown path '%.40s' (expected auto, scalar or "
             "avx2); every job would fail",
             simd);
    return -1;
}

int main(int argc, char **argv)
{
    static struct config cfg;
    static struct app app;
    struct http *http = NULL;
    struct dblock *lock = NULL;
    sigset_t set;
    char err[512];
    int sig = 0, rc, listen_fd = -1, port = 0;

    if (argc >= 2 && strcmp(argv[1], "backup") == 0)
        return main_backup(argc - 1, argv + 1);
    sigemptyset(&set);
    sigaddset(&set, SIGTERM);
    sigaddset(&set, SIGINT);
    sigaddset(&set, SIGHUP);
    pthread_sigmask(SIG_BLOCK, &set, NULL);
    signal(SIGPIPE, SIG_IGN);

    if (argc == 2 && strcmp(argv[1], "--routes") == 0)
        return main_print_routes();
    config_defaults(&cfg);
    rc = config_parse(&cfg, argc, argv, err, sizeof err);
    if (rc != 0) {
        if (rc < 0)
            fprintf(stderr, "millsimd: %s\n", err);
        return rc < 0 ? 2 : 0;
    }
    if (executor_check_config(&cfg, err, sizeof err) != 0 ||
        main_check_env(err, sizeof err) != 0) {
        fprintf(stderr, "millsimd: %s\n", err);
        return 2;
    }
    log_init(cfg.log_format, cfg.log_level);
    json_object_seed(0);
    store_global_init();
    app.cfg = &cfg;
    atomic_store(&app.draining, 0);
    if (cfg.token_file[0] != '\0' &&
        main_load_token(&app, cfg.token_file, err, sizeof err) != 0) {
        log_msg(LOG_ERROR, "startup", "%s", err);
        return 2;
    }
    if (router_init(api_modules, api_module_count) != 0) {
        log_msg(LOG_ERROR, "startup", "too many routes");
        return 1;
    }
    metrics_set_routes(router_templates(), router_count());
    /* One daemon per database, and the port, before the database is
     * touched: a second daemon changes nothing (dblock.h, sock.h). */
    if (dblock_acquire(cfg.db_path, &lock, err, sizeof err) != 0) {
        log_msg(LOG_ERROR, "startup", "%s", err);
        return 1;
    }
    if (sock_bind(&cfg, &listen_fd, &port, err, sizeof err) != 0) {
        log_msg(LOG_ERROR, "startup", "%s", err);
        dblock_release(lock);
        return 1;
    }
    if ((rc = main_open_store(&cfg, &app.store)) != 0) {
        close(listen_fd);
        dblock_release(lock);
        return rc;
    }
    if ((rc = main_serve(&app, listen_fd, port, &http)) != 0) {
        store_close(app.store);
        dblock_release(lock);
        return rc;
    }
    for (;;) {
        if (sigwait(&set, &sig) != 0)
            continue;
        if (sig == SIGHUP) {
            log_msg(LOG_INFO, "signal", "SIGHUP ignored (restart to reload)");
            continue;
        }
        break;
    }
    log_msg(LOG_INFO, "shutdown", "signal %d: draining", sig);
    main_shutdown(&app, http, &set);
    dblock_release(lock);
    log_msg(LOG_INFO, "shutdown", "clean exit");
    return 0;
}
