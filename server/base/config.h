/*
 * config.h — the daemon's settings: command-line flags and an optional
 * config file of "key = value" lines whose keys are the flag names without
 * the leading dashes. Flags given on the command line win over the file.
 */
#ifndef MS_CONFIG_H
#define MS_CONFIG_H

#include <stddef.h>

#include "log.h"
#include "millsim/util/pathname.h"

/* A configured path (database, port file, token file, spool, the node's
 * millsim): a quarter of the file-name limit, so that the names the daemon
 * builds under it (spool batches, tasks, results, wholefile temporaries)
 * always fit in PATHNAME_MAX. */
#define CONFIG_PATH_MAX 1024
_Static_assert(CONFIG_PATH_MAX * 4 <= PATHNAME_MAX,
               "a configured path leaves room for the names built under it");
#define CONFIG_HOSTS_MAX 16

struct config {
    char listen_host[256]; /* IPv4 dotted quad or IPv6 literal */
    int listen_port;       /* 0 = ephemeral */
    int listen_ipv6;       /* listen_host is an IPv6 literal */
    char db_path[CONFIG_PATH_MAX];
    char port_file[CONFIG_PATH_MAX]; /* "" = none */
    char token_file[CONFIG_PATH_MAX];
    char backup_dir[CONFIG_PATH_MAX]; /* POST /v1/admin/backup writes
                                         here; "" = off */
    char cors_origin[512]; /* "" = no CORS headers; "*" or one origin */
    /* Host header names accepted besides the loopback ones (issue 19,
     * defect 3: DNS rebinding); "*" = any. --allowed-host, repeatable. */
    char allowed_hosts[CONFIG_HOSTS_MAX][256];
    int n_allowed_hosts;
    enum log_format log_format;
    enum log_level log_level;
    int workers;              /* DEM worker threads */
    int sim_threads;          /* force-loop threads per job; 0: by charge */
    int http_threads;         /* MHD thread pool size (2 x cores) */
    long long max_queue;      /* queued jobs before 429 */
    long long max_body;       /* request body cap, bytes */
    long long max_mesh_bytes; /* POST /v1/meshes body cap, bytes */
    int connection_limit;
    int per_ip_limit;
    int connection_timeout_s;
    int header_timeout_s; /* a request's header block must be complete
                             within this (conn_watch.h) */
    int max_attempts;     /* claims of a job before it is failed */
    long long idempotency_ttl_s;
    int shutdown_timeout_s;    /* wait for connections to close on SIGTERM */
    int busy_timeout_ms;       /* wait for SQLite's write lock before 503 */
    int connection_reserve;    /* connections no single address may take */
    long long max_job_cost;    /* particle-steps of one job (422 above) */
    long long max_client_cost; /* queued particle-steps per client (429) */
    int max_jobs_per_request;  /* jobs one sweep or diagnosis may make */
    /* Where jobs run (executor.h) and the Slurm executor's settings
     * (docs/cluster.md). */
    char executor[16];                   /* "local" (default) or "slurm" */
    char slurm_partition[64];            /* "" = the cluster's default */
    char slurm_account[64];              /* "" = the user's default */
    char slurm_sbatch_args[1024];        /* more sbatch arguments, split on
                                            blanks, never through a shell */
    char slurm_spool[CONFIG_PATH_MAX];   /* shared directory, absolute */
    char slurm_millsim[CONFIG_PATH_MAX]; /* millsim on the nodes, absolute */
    int slurm_max_inflight;              /* jobs submitted and not settled */
    int slurm_max_array;                 /* jobs per sbatch call (array) */
    double slurm_poll_s;                 /* squeue every S seconds */
    long long frames_quota_mb;         /* per job: output.frames bytes / 2^20 */
    long long max_collision_events;    /* per job: output.collisions rows */
    long long max_mesh_storage;        /* bytes of all meshes (507) */
    long long max_client_mesh_storage; /* bytes of one client's meshes (507) */
    /* bytes of frames / collision logs all jobs, and one client's jobs,
     * may be charged (507 output-storage-quota; store_outputs.h) */
    long long max_frames_storage, max_client_frames_storage;
    long long max_collisions_storage, max_client_collisions_storage;
    double retain_outputs_days; /* delete outputs of jobs ended longer
                                   ago (0 = keep forever) */
};

/* Fill *cfg with the defaults (listen 127.0.0.1:8080, ./millsim.db, ...). */
/* The cores online (1 when unknown). */
int config_cores(void);

/* The most force-loop threads the automatic choice (sim_threads 0) gives
 * one job: the cores each of the --workers has, at least 1. The executor
 * takes the smaller of it and the charge rule, ms_threads_auto(). */
int config_threads_cap(const struct config *cfg);

void config_defaults(struct config *cfg);

/*
 * Parse argv (and the file named by --config). Returns 0 on success,
 * 1 when --help or --version printed something (exit 0), -1 on error with
 * a message in err.
 */
int config_parse(struct config *cfg, int argc, char **argv, char *err,
                 size_t errlen);

/*
 * Apply the "key = value" lines of a config file held in memory (text,
 * len bytes, not NUL-terminated; name is used in messages): '#' starts a
 * comment line, blank lines are skipped, a line is at most 2047 bytes and
 * holds no NUL. The settings of the lines before an error stay applied.
 * 0, or -1 with "name:line: reason" in err. Pure apart from *cfg (the
 * fuzz target tests/fuzz/fuzz_config.c calls it directly).
 */
int config_load_text(struct config *cfg, const char *name, const char *text,
                     size_t len, char *err, size_t errlen);

/* The checks across settings (connection-reserve below
 * connection-limit); config_parse ends with it. 0 or -1 with err. */
int config_check(const struct config *cfg, char *err, size_t errlen);

#endif /* MS_CONFIG_H */
