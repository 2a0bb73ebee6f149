/*
 * bench.h — what `millsim bench` (cli/cmd_bench.c) shares with its
 * --baseline comparison (cli/bench_base.c): the cases and their job specs
 * (cli/bench_cases.c), and the comparison itself.
 */
#ifndef MILLSIM_CLI_BENCH_H
#define MILLSIM_CLI_BENCH_H

#include <jansson.h>
#include <stddef.h>

struct ms_spec;
struct codec_error;

struct bench_case {
    const char *name;
    double media_mm;
    int media_count;    /* 0: filling 0.3 of the mill's own jar */
    double cylinder_mm; /* > 0: cylinder of this diameter */
    double length_mm;   /* and this length */
    int all_cores;      /* run with every core (else one thread) */
    int full_only;      /* skipped with --quick */
    int mesh_segments;  /* > 0: the jar as a mesh of this many */
    int mesh_rings;     /* > 0: the cylinder as bench_mesh_cylinder's */
    double speed_rpm;   /* 0: 800 */
    const char *twin;   /* the analytic case its cost is compared with */
    double goal;        /* the ratio to twin it should stay within */
    int busy;           /* beside a busy loop (cmd_bench.c; not --baseline) */
};

#define BENCH_MAX_CASES 24 /* bench_ncases never exceeds it */

extern const struct bench_case bench_cases[];
extern const size_t bench_ncases;

/* The job spec JSON of case c (--quick: the short windows); for a mesh
 * case without its chamber, which the mesh file gives. NULL on OOM. */
json_t *bench_case_json(const struct bench_case *c, int quick);

/* Case c's spec through the codec, like any job (a mesh case: its
 * analytic cylinder, which the bench then triangulates). 0, or -1 with
 * *err. */
int bench_case_spec(const struct bench_case *c, int quick, struct ms_spec *out,
                    struct codec_error *err);

/* A mesh case's jar, as bench runs it in-process, written to path as an
 * OBJ in metres (17 significant digits: the same doubles read back).
 * 0, or -1 with msg. */
int bench_case_obj(const struct bench_case *c, int quick, const char *path,
                   char *msg, size_t msglen);

/*
 * --baseline: every case that `millsim bench` would run (quick, cores as
 * there) as `run` children of this binary and of `other`, alternately,
 * `rounds` times; prints the medians and their ratio per case (JSON with
 * want_json). simd: MILLSIM_SIMD for this binary's children, or NULL;
 * only: the one case to run (its rows), or NULL. Returns the exit status.
 */
int bench_baseline(const char *other, int rounds, int quick, int cores,
                   const char *simd, const char *only, int want_json);

/*
 * --jobs (cli/bench_jobs.c): a 12-point sweep through a millsimd started
 * for it (daemon: its path, or NULL to look beside this binary) with
 * `cores` workers; prints jobs per minute and the daemon's CPU seconds
 * (JSON with want_json). Returns the exit status.
 */
int bench_jobs(const char *daemon, int quick, int cores, int want_json);

#endif /* MILLSIM_CLI_BENCH_H */
