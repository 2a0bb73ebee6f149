/*
 * config.c — flag and config-file parsing. Every setting has one name,
 * used both as "--name value" (or "--name=value") and as "name = value" in
 * the file, so the two can never drift apart. Values are parsed strictly:
 * a number with trailing junk or out of its range is an error, not a
 * silent default.
 */
#include "config.h"

#include <errno.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <unistd.h>

#include "millsim/dem/millsim.h"
#include "util.h"

#define CONFIG_COST_MAX 1000000000000000000LL /* 1e18 particle-steps */
#define CONFIG_LINE_MAX 2047
#define CONFIG_FILE_MAX (1024 * 1024)

static const char config_usage_text[] =
    "usage: millsimd [options]\n"
    "       millsimd backup [--db PATH] DEST   online backup of the "
    "database\n"
    "  --config FILE            read \"key = value\" lines (keys = flag "
    "names)\n"
    "  --listen HOST:PORT       default 127.0.0.1:8080; port 0 = any free "
    "port\n"
    "  --port-file FILE         write the bound port there once listening\n"
    "  --db PATH                SQLite database, default ./millsim.db\n"
    "  --workers N              DEM worker threads, default: cores\n"
    "  --sim-threads N          force-loop threads per job, default: by\n"
    "                           the charge (1 below 2000 media), at most\n"
    "                           cores / workers\n"
    "  --http-threads N         HTTP thread pool, default: 2 x cores\n"
    "  --max-queue N            queued jobs before 429, default 10000\n"
    "  --max-body BYTES         request body cap, default 1048576\n"
    "  --max-mesh-bytes BYTES   mesh file cap (POST /v1/meshes), default "
    "67108864\n"
    "  --frames-quota-mb N      frames one job may store (output.frames), "
    "default 256\n"
    "  --max-collision-events N collision events one job may store "
    "(output.collisions),\n"
    "                           default 200000\n"
    "  --max-mesh-storage BYTES bytes all stored meshes may take before "
    "507,\n"
    "                           default 4294967296 (4 GiB)\n"
    "  --max-client-mesh-storage BYTES  bytes of the meshes one client "
    "(token or\n"
    "                           address) stored may take before 507, "
    "default 1073741824\n"
    "  --max-frames-storage BYTES  bytes of frames all jobs may hold before "
    "507,\n"
    "                           default 17179869184 (16 GiB)\n"
    "  --max-client-frames-storage BYTES  bytes of frames one client's jobs "
    "may\n"
    "                           hold before 507, default 4294967296 (4 GiB)\n"
    "  --max-collisions-storage BYTES  bytes of collision logs all jobs may "
    "hold\n"
    "                           before 507, default 4294967296 (4 GiB)\n"
    "  --max-client-collisions-storage BYTES  bytes of collision logs one "
    "client's\n"
    "                           jobs may hold before 507, default "
    "1073741824\n"
    "  --retain-outputs DAYS    delete frames and collision logs of jobs "
    "ended\n"
    "                           DAYS ago (fractions allowed), default 0 = "
    "keep\n"
    "  --token-file FILE        bearer token required for writes\n"
    "  --backup-dir DIR         where POST /v1/admin/backup writes (needs "
    "the token)\n"
    "  --cors-origin ORIGIN     allowed browser origin (or *)\n"
    "  --allowed-host NAME      a Host header name accepted besides "
    "localhost,\n"
    "                           127.0.0.1 and [::1] (repeatable; * = any)\n"
    "  --log-format text|json   default text\n"
    "  --log-level debug|info|warn|error   default info\n"
    "  --connection-limit N     default 512\n"
    "  --per-ip-limit N         connections per client IP, default 64 (0 = "
    "off)\n"
    "  --connection-timeout S   idle connection timeout, default 15\n"
    "  --header-timeout S       a request's headers must arrive within S "
    "seconds\n"
    "                           (from the connection, or after the idle "
    "time), default 10\n"
    "  --max-attempts N         claims of a job before it fails, default 3\n"
    "  --idempotency-ttl S      how long Idempotency-Keys replay, default "
    "86400\n"
    "  --shutdown-timeout S     wait for open connections on SIGTERM, "
    "default 5\n"
    "  --busy-timeout MS        wait for the database's write lock before "
    "answering\n"
    "                           503 busy, default 5000\n"
    "  --connection-reserve N   connections kept for other addresses than "
    "the\n"
    "                           busiest one, default 32\n"
    "  --max-job-cost P         estimated particle-steps of one job (media "
    "x steps)\n"
    "                           before 422, default 1e12\n"
    "  --max-client-cost P      particle-steps one client (address or token) "
    "may have\n"
    "                           queued before 429, default 1e13\n"
    "  --max-jobs-per-request N jobs one sweep or diagnosis may make, default "
    "1000\n"
    "  --executor local|slurm   where jobs run, default local (worker "
    "threads)\n"
    "  --slurm-spool DIR        slurm: shared spool directory (absolute; "
    "required)\n"
    "  --slurm-millsim PATH     slurm: the millsim command on the nodes "
    "(absolute;\n"
    "                           required)\n"
    "  --slurm-partition NAME   slurm: sbatch --partition (default: the "
    "cluster's)\n"
    "  --slurm-account NAME     slurm: sbatch --account\n"
    "  --slurm-sbatch-args ARGS slurm: more sbatch arguments, split on "
    "blanks\n"
    "                           (e.g. \"--time=01:00:00 --qos=normal\")\n"
    "  --slurm-max-inflight N   slurm: jobs submitted at once, default 100\n"
    "  --slurm-max-array N      slurm: jobs per sbatch call (one job array), "
    "default\n"
    "                           1000\n"
    "  --slurm-poll S           slurm: seconds between squeue polls, default "
    "5\n"
    "  --routes                 print the route table (method, path, "
    "write|read) and\n"
    "                           exit\n"
    "  --help, --version\n"
    "environment: MILLSIM_SIMD=auto|scalar|avx2, the pair law path of every "
    "job\n"
    "                           (default auto: avx2 where the CPU has it; "
    "the same\n"
    "                           result on each)\n";

int config_cores(void)
{
    long n = sysconf(_SC_NPROCESSORS_ONLN);
    return n > 0 && n < 1024 ? (int)n : 1;
}

int config_threads_cap(const struct config *cfg)
{
    int cap = cfg->workers > 0 ? config_cores() / cfg->workers : 1;
    return cap > 1 ? cap : 1;
}

void config_defaults(struct config *cfg)
{
    memset(cfg, 0, sizeof *cfg);
    snprintf(cfg->listen_host, sizeof cfg->listen_host, "127.0.0.1");
    cfg->listen_port = 8080;
    snprintf(cfg->db_path, sizeof cfg->db_path, "./millsim.db");
    cfg->log_format = LOG_FORMAT_TEXT;
    cfg->log_level = LOG_INFO;
    cfg->workers = config_cores();
    cfg->sim_threads = 0; /* by the charge (config_threads_cap) */
    /* Twice the cores: on a loaded machine a descheduled thread stalls
     * fewer connections (measured: p99 at 64 connections halves). */
    cfg->http_threads = config_cores() * 2 > 16 ? 16 : config_cores() * 2;
    cfg->max_queue = 10000;
    cfg->max_body = 1024 * 1024;
    cfg->max_mesh_bytes = 64 * 1024 * 1024;
    cfg->frames_quota_mb = 256;
    cfg->max_collision_events = 200000;
    cfg->max_mesh_storage = 4LL << 30;
    cfg->max_client_mesh_storage = 1LL << 30;
    cfg->max_frames_storage = 16LL << 30;
    cfg->max_client_frames_storage = 4LL << 30;
    cfg->max_collisions_storage = 4LL << 30;
    cfg->max_client_collisions_storage = 1LL << 30;
    cfg->retain_outputs_days = 0;
    cfg->connection_limit = 512;
    cfg->per_ip_limit = 64;
    cfg->connection_timeout_s = 15;
    cfg->header_timeout_s = 10;
    cfg->max_attempts = 3;
    cfg->idempotency_ttl_s = 86400;
    cfg->shutdown_timeout_s = 5;
    cfg->busy_timeout_ms = 5000;
    cfg->connection_reserve = 32;
    /* Costs in particle-steps (media x steps, ms_spec_particle_steps). A
     * default Emax job of 5 mm media (338 media, 1.6 s simulated) is
     * 1.2e9, of 1 mm media (42,256) 7.3e11: the per-job cap admits every
     * default-window job of either mill down to 1 mm media, about 7 h of
     * one core at 40 M particle-steps/s; a client may queue ten of those,
     * or 8,500 default 5 mm jobs (docs/service.md#cost-limits). */
    cfg->max_job_cost = 1000000000000LL;     /* 1e12 */
    cfg->max_client_cost = 10000000000000LL; /* 1e13 */
    cfg->max_jobs_per_request = 1000;
    snprintf(cfg->executor, sizeof cfg->executor, "local");
    cfg->slurm_max_inflight = 100;
    cfg->slurm_max_array = 1000;
    cfg->slurm_poll_s = 5.0;
}

static int config_str(char *dst, size_t cap, const char *key, const char *v,
                      char *err, size_t errlen)
{
    if (strlen(v) >= cap) {
        snprintf(err, errlen, "%s: value too long (at most %zu bytes)", key,
                 cap - 1);
        return -1;
    }
    memcpy(dst, v, strlen(v) + 1);
    return 0;
}

static int config_int(int *dst, const char *key, const char *v, long long lo,
                      long long hi, char *err, size_t errlen)
{
    long long n;

    if (util_parse_long(v, lo, hi, &n) != 0) {
        snprintf(err, errlen,
                 "%s: expected an integer in %lld..%lld, got "
                 "\"%.64s\"",
                 key, lo, hi, v);
        return -1;
    }
    *dst = (int)n;
    return 0;
}

static int config_ll(long long *dst, const char *key, const char *v,
                     long long lo, long long hi, char *err, size_t errlen)
{
    if (util_parse_long(v, lo, hi, dst) != 0) {
        snprintf(err, errlen,
                 "%s: expected an integer in %lld..%lld, got "
                 "\"%.64s\"",
                 key, lo, hi, v);
        return -1;
    }
    return 0;
}

/* A count of particle-steps: an integer, also written as 1e12 or
 * 2.5e11 (it must be integral), in [lo, hi]. */
static int config_cost(long long *dst, const char *key, const char *v,
                       long long lo, long long hi, char *err, size_t errlen)
{
    char *end = NULL;
    double d;

    if (util_parse_long(v, lo, hi, dst) == 0)
        return 0;
    d = v[0] != '\0' && v[0] != ' ' && v[0] != '+' ? strtod(v, &end) : 0.0;
    if (end == NULL || end == v || *end != '\0' || !(d >= (double)lo) ||
        !(d <= (double)hi) || d != (double)(long long)d) {
        snprintf(err, errlen,
                 "%s: expected a whole number of particle-steps in "
                 "%lld..%lld (e.g. 1e12), got \"%.64s\"",
                 key, lo, hi, v);
        return -1;
    }
    *dst = (long long)d;
    return 0;
}

static int config_double(double *dst, const char *key, const char *v, double lo,
                         double hi, char *err, size_t errlen)
{
    char *end = NULL;
    double d;

    errno = 0;
    d = strtod(v, &end);
    if (end == v || *end != '\0' || errno != 0 || !(d >= lo && d <= hi)) {
        snprintf(err, errlen, "%s: expected a number in %g..%g, got \"%.64s\"",
                 key, lo, hi, v);
        return -1;
    }
    *dst = d;
    return 0;
}

/* A Slurm name (partition, account): 1-63 of [A-Za-z0-9_.:+-]. */
static int config_slurm_name(char *dst, size_t cap, const char *key,
                             const char *v, char *err, size_t errlen)
{
    size_t n = strlen(v);

    if (n == 0 || n >= cap ||
        strspn(v, "ABCDEFGHIJKLMNOPQRSTUVWXYZ"
                  "abcdefghijklmnopqrstuvwxyz"
                  "0123456789_.:+-") != n ||
        v[0] == '-') {
        snprintf(err, errlen,
                 "%s: expected 1-%zu characters of A-Z a-z 0-9 _ . : + - "
                 "(not starting with -), got \"%.64s\"",
                 key, cap - 1, v);
        return -1;
    }
    memcpy(dst, v, n + 1);
    return 0;
}

/* An absolute path of printable characters; for the spool also none of
 * the characters sbatch expands in --output (%, \\). */
static int config_abs_path(char *dst, size_t cap, const char *key,
                           const char *v, int spool, char *err, size_t errlen)
{
    for (const char *p = v; *p != '\0'; p++) {
        if ((unsigned char)*p < 0x20 || *p == 0x7f ||
            (spool && (*p == '%' || *p == '\\'))) {
            snprintf(err, errlen,
                     "%s: a control character%s in the path is not allowed",
                     key, spool ? ", % or \\" : "");
            return -1;
        }
    }
    if (v[0] != '/') {
        snprintf(err, errlen, "%s: expected an absolute path, got \"%.64s\"",
                 key, v);
        return -1;
    }
    return config_str(dst, cap, key, v, err, errlen);
}

/* The Slurm executor's settings. */
static int config_set_slurm(struct config *cfg, const char *key, const char *v,
                            char *err, size_t errlen)
{
    /* The name and the settings it needs are the executors' to check
     * (executor_check_config, after parsing): configuration sits below
     * them and names none. */
    if (strcmp(key, "executor") == 0)
        return config_str(cfg->executor, sizeof cfg->executor, key, v, err,
                          errlen);
    if (strcmp(key, "slurm-partition") == 0)
        return config_slurm_name(cfg->slurm_partition,
                                 sizeof cfg->slurm_partition, key, v, err,
                                 errlen);
    if (strcmp(key, "slurm-account") == 0)
        return config_slurm_name(cfg->slurm_account, sizeof cfg->slurm_account,
                                 key, v, err, errlen);
    if (strcmp(key, "slurm-sbatch-args") == 0) {
        for (const char *p = v; *p != '\0'; p++)
            if ((unsigned char)*p < 0x20 && *p != '\t') {
                snprintf(err, errlen, "%s: a control character is not allowed",
                         key);
                return -1;
            }
        return config_str(cfg->slurm_sbatch_args, sizeof cfg->slurm_sbatch_args,
                          key, v, err, errlen);
    }
    if (strcmp(key, "slurm-spool") == 0)
        return config_abs_path(cfg->slurm_spool, sizeof cfg->slurm_spool, key,
                               v, 1, err, errlen);
    if (strcmp(key, "slurm-millsim") == 0)
        return config_abs_path(cfg->slurm_millsim, sizeof cfg->slurm_millsim,
                               key, v, 0, err, errlen);
    if (strcmp(key, "slurm-max-inflight") == 0)
        return config_int(&cfg->slurm_max_inflight, key, v, 1, 100000, err,
                          errlen);
    if (strcmp(key, "slurm-max-array") == 0)
        return config_int(&cfg->slurm_max_array, key, v, 1, 100000, err,
                          errlen);
    if (strcmp(key, "slurm-poll") == 0)
        return config_double(&cfg->slurm_poll_s, key, v, 0.05, 3600, err,
                             errlen);
    snprintf(err, errlen, "unknown setting \"%.64s\" (see --help)", key);
    return -1;
}

/* "127.0.0.1:8080", "[::1]:8080", "localhost:80" (localhost only). */
static int config_listen(struct config *cfg, const char *v, char *err,
                         size_t errlen)
{
    const char *colon;
    size_t hostlen;
    long long port;

    if (v[0] == '[') {
        const char *close = strchr(v, ']');
        if (close == NULL || close[1] != ':')
            goto bad;
        hostlen = (size_t)(close - v - 1);
        colon = close + 1;
        if (hostlen == 0 || hostlen >= sizeof cfg->listen_host)
            goto bad;
        memcpy(cfg->listen_host, v + 1, hostlen);
        cfg->listen_ipv6 = 1;
    } else {
        colon = strrchr(v, ':');
        if (colon == NULL)
            goto bad;
        hostlen = (size_t)(colon - v);
        if (hostlen == 0 || hostlen >= sizeof cfg->listen_host)
            goto bad;
        memcpy(cfg->listen_host, v, hostlen);
        cfg->listen_ipv6 = 0;
    }
    cfg->listen_host[hostlen] = '\0';
    if (strcmp(cfg->listen_host, "localhost") == 0)
        snprintf(cfg->listen_host, sizeof cfg->listen_host, "127.0.0.1");
    if (util_parse_long(colon + 1, 0, 65535, &port) != 0)
        goto bad;
    cfg->listen_port = (int)port;
    return 0;
bad:
    snprintf(err, errlen,
             "listen: expected HOST:PORT or [V6]:PORT with a "
             "numeric address and port 0..65535, got \"%.64s\"",
             v);
    return -1;
}

/* --allowed-host NAME (repeatable): a host name or address as a Host
 * header carries it without the port ("[v6]" bracketed), or "*". */
static int config_allowed_host(struct config *cfg, const char *v, char *err,
                               size_t errlen)
{
    size_t n = strlen(v);

    if (cfg->n_allowed_hosts >= CONFIG_HOSTS_MAX) {
        snprintf(err, errlen, "allowed-host: at most %d names",
                 CONFIG_HOSTS_MAX);
        return -1;
    }
    if (n == 0 || n >= sizeof cfg->allowed_hosts[0] ||
        strspn(v, "abcdefghijklmnopqrstuvwxyzABCDEFGHIJKLMNOPQRSTUVWXYZ"
                  "0123456789.-_[]:*") != n ||
        (strchr(v, '*') != NULL && strcmp(v, "*") != 0) ||
        (strchr(v, ':') != NULL && v[0] != '[')) {
        snprintf(err, errlen,
                 "allowed-host: expected a host name, an address ([v6] "
                 "bracketed) without a port, or *, got \"%.64s\"",
                 v);
        return -1;
    }
    memcpy(cfg->allowed_hosts[cfg->n_allowed_hosts++], v, n + 1);
    return 0;
}

/* Apply one setting. Returns 0, or -1 with err. */
static int config_set(struct config *cfg, const char *key, const char *v,
                      char *err, size_t errlen)
{
    if (strcmp(key, "listen") == 0)
        return config_listen(cfg, v, err, errlen);
    if (strcmp(key, "db") == 0)
        return config_str(cfg->db_path, sizeof cfg->db_path, key, v, err,
                          errlen);
    if (strcmp(key, "port-file") == 0)
        return config_str(cfg->port_file, sizeof cfg->port_file, key, v, err,
                          errlen);
    if (strcmp(key, "token-file") == 0)
        return config_str(cfg->token_file, sizeof cfg->token_file, key, v, err,
                          errlen);
    if (strcmp(key, "backup-dir") == 0)
        return config_str(cfg->backup_dir, sizeof cfg->backup_dir, key, v, err,
                          errlen);
    if (strcmp(key, "allowed-host") == 0)
        return config_allowed_host(cfg, v, err, errlen);
    if (strcmp(key, "cors-origin") == 0)
        return config_str(cfg->cors_origin, sizeof cfg->cors_origin, key, v,
                          err, errlen);
    if (strcmp(key, "log-format") == 0) {
        if (strcmp(v, "text") == 0)
            cfg->log_format = LOG_FORMAT_TEXT;
        else if (strcmp(v, "json") == 0)
            cfg->log_format = LOG_FORMAT_JSON;
        else {
            snprintf(err, errlen, "log-format: expected text or json");
            return -1;
        }
        return 0;
    }
    if (strcmp(key, "log-level") == 0) {
        static const char *const names[] = {"debug", "info", "warn", "error"};
        for (int i = 0; i < 4; i++) {
            if (strcmp(v, names[i]) == 0) {
                cfg->log_level = (enum log_level)i;
                return 0;
            }
        }
        snprintf(err, errlen, "log-level: expected debug|info|warn|error");
        return -1;
    }
    if (strcmp(key, "workers") == 0)
        return config_int(&cfg->workers, key, v, 1, 256, err, errlen);
    if (strcmp(key, "sim-threads") == 0)
        return config_int(&cfg->sim_threads, key, v, 1, 256, err, errlen);
    if (strcmp(key, "http-threads") == 0)
        return config_int(&cfg->http_threads, key, v, 1, 256, err, errlen);
    if (strcmp(key, "frames-quota-mb") == 0)
        return config_ll(&cfg->frames_quota_mb, key, v, 1, 1048576, err,
                         errlen);
    if (strcmp(key, "max-collision-events") == 0)
        return config_ll(&cfg->max_collision_events, key, v, 1,
                         MS_MAX_COLLISION_EVENTS, err, errlen);
    if (strcmp(key, "max-mesh-storage") == 0)
        return config_ll(&cfg->max_mesh_storage, key, v, 0, 1LL << 50, err,
                         errlen);
    if (strcmp(key, "max-client-mesh-storage") == 0)
        return config_ll(&cfg->max_client_mesh_storage, key, v, 0, 1LL << 50,
                         err, errlen);
    if (strcmp(key, "max-frames-storage") == 0)
        return config_ll(&cfg->max_frames_storage, key, v, 0, 1LL << 50, err,
                         errlen);
    if (strcmp(key, "max-client-frames-storage") == 0)
        return config_ll(&cfg->max_client_frames_storage, key, v, 0, 1LL << 50,
                         err, errlen);
    if (strcmp(key, "max-collisions-storage") == 0)
        return config_ll(&cfg->max_collisions_storage, key, v, 0, 1LL << 50,
                         err, errlen);
    if (strcmp(key, "max-client-collisions-storage") == 0)
        return config_ll(&cfg->max_client_collisions_storage, key, v, 0,
                         1LL << 50, err, errlen);
    if (strcmp(key, "retain-outputs") == 0)
        return config_double(&cfg->retain_outputs_days, key, v, 0, 36500, err,
                             errlen);
    if (strcmp(key, "max-queue") == 0)
        return config_ll(&cfg->max_queue, key, v, 1, 100000000, err, errlen);
    /* at most the 64 MiB the mesh reader and the store take
     * (MS_MESH_MAX_BYTES, STORE_MESH_MAX_BYTES) */
    if (strcmp(key, "max-mesh-bytes") == 0)
        return config_ll(&cfg->max_mesh_bytes, key, v, 1024, 64 * 1024 * 1024,
                         err, errlen);
    if (strcmp(key, "max-body") == 0)
        return config_ll(&cfg->max_body, key, v, 1024, 64 * 1024 * 1024, err,
                         errlen);
    if (strcmp(key, "connection-limit") == 0)
        return config_int(&cfg->connection_limit, key, v, 1, 65536, err,
                          errlen);
    if (strcmp(key, "per-ip-limit") == 0)
        return config_int(&cfg->per_ip_limit, key, v, 0, 65536, err, errlen);
    if (strcmp(key, "connection-timeout") == 0)
        return config_int(&cfg->connection_timeout_s, key, v, 1, 3600, err,
                          errlen);
    if (strcmp(key, "header-timeout") == 0)
        return config_int(&cfg->header_timeout_s, key, v, 1, 3600, err, errlen);
    if (strcmp(key, "max-attempts") == 0)
        return config_int(&cfg->max_attempts, key, v, 1, 100, err, errlen);
    if (strcmp(key, "idempotency-ttl") == 0)
        return config_ll(&cfg->idempotency_ttl_s, key, v, 1, 365LL * 86400, err,
                         errlen);
    if (strcmp(key, "shutdown-timeout") == 0)
        return config_int(&cfg->shutdown_timeout_s, key, v, 0, 3600, err,
                          errlen);
    if (strcmp(key, "busy-timeout") == 0)
        return config_int(&cfg->busy_timeout_ms, key, v, 1, 600000, err,
                          errlen);
    if (strcmp(key, "connection-reserve") == 0)
        return config_int(&cfg->connection_reserve, key, v, 0, 65535, err,
                          errlen);
    if (strcmp(key, "max-job-cost") == 0)
        return config_cost(&cfg->max_job_cost, key, v, 1, CONFIG_COST_MAX, err,
                           errlen);
    if (strcmp(key, "max-client-cost") == 0)
        return config_cost(&cfg->max_client_cost, key, v, 1, CONFIG_COST_MAX,
                           err, errlen);
    if (strcmp(key, "max-jobs-per-request") == 0)
        return config_int(&cfg->max_jobs_per_request, key, v, 1, 100000, err,
                          errlen);
    return config_set_slurm(cfg, key, v, err, errlen);
}

static char *config_trim(char *s)
{
    char *e;

    while (*s == ' ' || *s == '\t')
        s++;
    e = s + strlen(s);
    while (e > s &&
           (e[-1] == ' ' || e[-1] == '\t' || e[-1] == '\n' || e[-1] == '\r'))
        *--e = '\0';
    return s;
}

/* One "key = value" line (s, NUL-terminated, trimmed of nothing yet). */
static int config_line(struct config *cfg, const char *name, int lineno,
                       char *s, char *err, size_t errlen)
{
    char *eq, *key, *val;
    char sub[512];

    s = config_trim(s);
    if (*s == '\0' || *s == '#')
        return 0;
    eq = strchr(s, '=');
    if (eq == NULL) {
        snprintf(err, errlen, "%.200s:%d: expected key = value", name, lineno);
        return -1;
    }
    *eq = '\0';
    key = config_trim(s);
    val = config_trim(eq + 1);
    if (strcmp(key, "config") == 0) {
        snprintf(err, errlen, "%.200s:%d: config cannot nest", name, lineno);
        return -1;
    }
    if (config_set(cfg, key, val, sub, sizeof sub) != 0) {
        snprintf(err, errlen, "%.200s:%d: %s", name, lineno, sub);
        return -1;
    }
    return 0;
}

int config_check(const struct config *cfg, char *err, size_t errlen)
{
    if (cfg->connection_reserve >= cfg->connection_limit) {
        snprintf(err, errlen,
                 "connection-reserve: %d must be below connection-limit (%d)",
                 cfg->connection_reserve, cfg->connection_limit);
        return -1;
    }
    return 0;
}

int config_load_text(struct config *cfg, const char *name, const char *text,
                     size_t len, char *err, size_t errlen)
{
    char line[CONFIG_LINE_MAX + 1];
    size_t pos = 0;
    int lineno = 0;

    while (pos < len) {
        const char *nl = memchr(text + pos, '\n', len - pos);
        size_t n = nl ? (size_t)(nl - (text + pos)) : len - pos;

        lineno++;
        if (n > CONFIG_LINE_MAX) {
            snprintf(err, errlen, "%.200s:%d: line longer than %d bytes", name,
                     lineno, CONFIG_LINE_MAX);
            return -1;
        }
        if (memchr(text + pos, '\0', n) != NULL) {
            snprintf(err, errlen, "%.200s:%d: NUL byte in the line", name,
                     lineno);
            return -1;
        }
        memcpy(line, text + pos, n);
        line[n] = '\0';
        if (config_line(cfg, name, lineno, line, err, errlen) != 0)
            return -1;
        pos += n + (nl != NULL);
    }
    return 0;
}

static int config_load_file(struct config *cfg, const char *path, char *err,
                            size_t errlen)
{
    FILE *f = fopen(path, "r");
    char *text = NULL;
    size_t len = 0;
    int rc = -1;

    if (f == NULL) {
        snprintf(err, errlen, "config: cannot open %.200s", path);
        return -1;
    }
    text = malloc(CONFIG_FILE_MAX + 1);
    if (text == NULL) {
        snprintf(err, errlen, "config: out of memory");
        goto out;
    }
    len = fread(text, 1, CONFIG_FILE_MAX + 1, f);
    if (ferror(f)) {
        snprintf(err, errlen, "config: cannot read %.200s", path);
        goto out;
    }
    if (len > CONFIG_FILE_MAX) {
        snprintf(err, errlen, "config: %.200s is larger than %d bytes", path,
                 CONFIG_FILE_MAX);
        goto out;
    }
    rc = config_load_text(cfg, path, text, len, err, errlen);
out:
    free(text);
    fclose(f);
    return rc;
}

int config_parse(struct config *cfg, int argc, char **argv, char *err,
                 size_t errlen)
{
    /* First pass: --help, --version and --config, so the file is applied
     * before the flags that override it. */
    for (int i = 1; i < argc; i++) {
        const char *a = argv[i];
        if (strcmp(a, "--help") == 0 || strcmp(a, "-h") == 0) {
            fputs(config_usage_text, stdout);
            return 1;
        }
        if (strcmp(a, "--version") == 0) {
            printf("millsimd %s\n", MS_VERSION);
            return 1;
        }
        if (strcmp(a, "--config") == 0 && i + 1 < argc) {
            if (config_load_file(cfg, argv[i + 1], err, errlen) != 0)
                return -1;
            i++;
        } else if (strncmp(a, "--config=", 9) == 0) {
            if (config_load_file(cfg, a + 9, err, errlen) != 0)
                return -1;
        }
    }
    for (int i = 1; i < argc; i++) {
        const char *a = argv[i];
        char key[64];
        const char *val;
        const char *eq;

        if (strncmp(a, "--", 2) != 0) {
            snprintf(err, errlen, "unexpected argument \"%.64s\"", a);
            return -1;
        }
        eq = strchr(a, '=');
        if (eq != NULL) {
            size_t n = (size_t)(eq - a - 2);
            if (n >= sizeof key)
                n = sizeof key - 1;
            memcpy(key, a + 2, n);
            key[n] = '\0';
            val = eq + 1;
        } else {
            snprintf(key, sizeof key, "%s", a + 2);
            if (i + 1 >= argc) {
                snprintf(err, errlen, "--%s needs a value", key);
                return -1;
            }
            val = argv[++i];
        }
        if (strcmp(key, "config") == 0)
            continue;
        if (config_set(cfg, key, val, err, errlen) != 0)
            return -1;
    }
    return config_check(cfg, err, errlen);
}
