/*
 * cmd_bench.c — `millsim bench`: DEM throughput in particle-steps/s.
 *
 * Cases (all Emax kinematics at 800 rpm, 5 or 10 mm zirconia media):
 *   emax-5mm, emax-10mm   the 125 mL oval jar at 0.3 filling (Eq. 3: about
 *                         338 and 42 media), 1 thread and all cores;
 *   cyl-300, cyl-3000,    5 mm media in cylinders of 52 mm diameter whose
 *   cyl-10000             length grows with the media count (52, 520 and
 *                         1733 mm: the same 0.3 filling), so every charge
 *                         is in the same physical state per unit length and
 *                         any change of the cost per particle-step is the
 *                         algorithm's, not the physics' (a wider jar would
 *                         still be falling when the timing ends).
 *   cyl-300-m64           cyl-300's charge with the jar written as a
 *                         64-segment triangle mesh (docs/meshes.md#speed):
 *                         the table ends with its cost per particle-step
 *                         relative to the analytic cylinder (goal <= 1.3);
 *   cyl-300-m16           the same jar as a coarse 16-segment mesh.
 *   mesh-cyl-1024,        cyl-300 in a 1024- and a 4096-segment mesh of
 *   mesh-cyl-4096         its jar;
 *   emax-10mm-1000,       10 mm media at 0.3 filling in the Emax jar at
 *   mesh-stadium-64,      1000 rpm, analytic and as a 64-, 1024- and
 *   mesh-stadium-1024,    4096-segment mesh: with cyl-300-m64 the six
 *   mesh-stadium-4096     cost goals of issue 18 (5 and 10 mm media at 64,
 *                         1024 and 4096 segments, <= 1.3);
 *   mesh-200k             cyl-300 in a jar of 197,136 triangles of one size
 *                         (cli/bench_mesh.c). Each mesh case prints its
 *                         cost per particle-step against its analytic
 *                         twin's (bench.h: twin, goal; docs/meshes.md#speed).
 *                         The meshes are made in memory: no file is read.
 *   Each mesh row's P_drive, CF and mean SE_normal (Eq. 5) are printed
 *   against cyl-300's (docs/meshes.md#regression): how far a faceted jar
 *   moves the physics is a figure to watch, not a test (the asserted
 *   comparison is the 256-segment jar of tests/core/test_mesh_dem.c).
 *   busy-5mm, busy-10mm   emax-5mm and emax-10mm beside a busy loop (a
 *                         child process spinning on one core, started
 *                         before the case and killed by its PID after):
 *                         the table ends with the time of the all-cores
 *                         row relative to the one-thread row (goal <= 1.10,
 *                         issue 23: threads never slow a job down).
 *   --jobs                not a case: jobs per minute of a 12-point sweep
 *                         through a millsimd the bench starts (one worker
 *                         per core; cli/bench_jobs.c).
 *   cyl-3000 also runs on all cores: with cyl-10000, where a second thread
 *   starts to pay (MS_THREADS_MIN_MEDIA, docs/validation.md#threads).
 * Every case runs the same windows: settle 0.05 s, warm-up 0.05 s, measure
 * 0.1 s (--quick: 0.02 / 0.02 / 0.03 s, and no 10,000-media rows). The
 * figures come from the core's own performance block (the stepping: settle,
 * warm-up and window); "setup s" is the rest of the job's ms_run_spec (the
 * mesh grid, its smooth surface and patches, placement, the engine), and
 * each mesh row also prints its whole job's cost per particle-step against
 * its twin's (a --quick window weighs the setup more than a real job).
 */
#include "cmds.h"

#include <math.h>
#include <signal.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/prctl.h>
#include <sys/wait.h>
#include <unistd.h>

#include "bench.h"
#include "cli.h"
#include "bench_mesh.h"
#include "mesh_load.h"
#include "millsim/dem/mesh.h"
#include "millsim/dem/surface.h"
#include "millsim/codec/codec.h"
#include "millsim/codec/jsonout.h"
#include "millsim/dem/millsim.h"
#include "millsim/util/sha256.h"

struct bench_row {
    const char *name;
    int media, threads;
    unsigned long long steps;
    double wall_s, pps, ns_per;
    double setup_s; /* the job's time outside the stepping: ms_prepare (the
                       mesh grid, smooth surface, placement) and the engine */
    double pdrive_w, cf_hz, se_normal_j; /* the physics, for mesh vs analytic */
    int mesh_segments, triangles;
    const struct bench_case *c;
    int simd; /* the pair law path it ran: MS_SIMD_SCALAR or MS_SIMD_AVX2 */
    int ok;
    char error[400];
};

static void bench_usage(FILE *f)
{
    fprintf(f, "usage: millsim bench [--quick] [--threads N] [--json] "
               "[--simd scalar|avx2]\n"
               "                     [--case NAME]"
               "\n"
               "                     [--baseline OTHER_MILLSIM [--rounds N]]\n"
               "                     [--jobs [--millsimd PATH]]\n\n"
               "Particle-steps per second of the DEM core: Emax 5 mm and 10 mm "
               "charges at 0.3\nfilling on 1 thread and all cores (also beside "
               "a busy loop: busy-5mm,\nbusy-10mm), and 300 to "
               "10,000 media of 5 mm in cylinders\nat the same filling (cost "
               "per particle-step should be flat).\n\n"
               "  --quick       shorter windows, largest charge 3,000 media\n"
               "  --threads N   thread count of the all-cores rows (default: "
               "online cores)\n"
               "  --json        machine-readable output on stdout\n"
               "  --simd PATH   only this path of the pair law (default: "
               "one-thread rows\n"
               "                on both, scalar and avx2 where the CPU has "
               "it)\n"
               "  --baseline B  run every case as `run` children of this "
               "binary and of\n"
               "                the millsim binary B, interleaved, and print "
               "the ratios\n"
               "  --rounds N    --baseline: runs of each side per case "
               "(default 3)\n"
               "  --jobs        jobs per minute of a 12-point sweep through a "
               "millsimd\n"
               "                started on 127.0.0.1 port 0 (one worker per "
               "core: --threads)\n"
               "  --millsimd P  --jobs: the daemon (default: MILLSIMD, else "
               "beside millsim)\n");
}

/* The resolved analytic chamber of *spec as a mesh of `segments` pieces
 * per turn (core/dem/surface.c's triangulation, which scripts/mesh_gen.py
 * writes), named by the SHA-256 of its triangles, and *spec switched to
 * it. 0, or -1 with msg. */
static int case_mesh(struct ms_spec *spec, const struct bench_case *bc,
                     struct ms_mesh *m, char *msg, size_t msglen)
{
    double *soup = NULL;
    int nt = 0, rc = -1;
    if (bc->mesh_rings > 0) {
        if (bench_mesh_cylinder(1e-3 * bc->cylinder_mm, 1e-3 * bc->length_mm,
                                bc->mesh_rings, &soup, &nt) != 0) {
            snprintf(msg, msglen, "out of memory");
            return -1;
        }
    } else {
        struct ms_surface sf;
        if (ms_chamber_surface(spec, bc->mesh_segments, &sf, msg, msglen) !=
            MS_OK)
            return -1;
        soup = malloc(9 * (size_t)sf.nt * sizeof *soup);
        nt = sf.nt;
        for (int t = 0; soup && t < sf.nt; t++)
            for (int k = 0; k < 3; k++)
                memcpy(&soup[9 * t + 3 * k], &sf.xyz[3 * sf.tri[3 * t + k]],
                       3 * sizeof(double));
        ms_surface_free(&sf);
        if (!soup)
            snprintf(msg, msglen, "out of memory");
    }
    if (soup && ms_mesh_build(soup, nt, m, msg, msglen) == MS_OK &&
        sha256_hex(soup, 9 * (size_t)nt * sizeof *soup, m->sha256) == 0)
        rc = 0;
    free(soup);
    if (rc != 0)
        return -1;
    struct ms_chamber *c = &spec->chamber;
    c->shape = MS_SHAPE_MESH;
    c->diameter_mm = c->length_mm = c->volume_ml = NAN;
    c->width_mm = c->depth_mm = NAN;
    snprintf(c->mesh_sha256, sizeof c->mesh_sha256, "%s", m->sha256);
    c->mesh_scale = 1.0; /* the surface is in metres */
    for (int k = 0; k < 3; k++)
        c->mesh_center[k] = 0.0;
    c->mesh = m;
    spec->filling_ratio = NAN; /* the same charge: media_count */
    return 0;
}

/* A child process that spins until killed (and dies with the bench);
 * its PID, or -1. */
static pid_t bench_busy_start(void)
{
    pid_t pid = fork();

    if (pid == 0) {
        volatile unsigned long k = 0;
        prctl(PR_SET_PDEATHSIG, SIGKILL);
        for (;;)
            k++;
    }
    return pid;
}

static void bench_busy_stop(pid_t pid)
{
    if (pid <= 0)
        return;
    kill(pid, SIGKILL);
    waitpid(pid, NULL, 0);
}

static void run_case(const struct bench_case *c, int quick, int threads,
                     int simd, struct bench_row *row)
{
    struct ms_spec spec;
    struct ms_result res;
    struct codec_error cerr;
    char msg[256] = "";

    memset(row, 0, sizeof *row);
    row->name = c->name;
    row->threads = threads;
    if (bench_case_spec(c, quick, &spec, &cerr) != 0) {
        snprintf(row->error, sizeof row->error, "%s%s%s", cerr.field,
                 cerr.field[0] ? ": " : "", cerr.message);
        return;
    }
    struct ms_mesh mesh = {0};
    if (ms_spec_resolve(&spec, msg, sizeof msg) != MS_OK ||
        ((c->mesh_segments > 0 || c->mesh_rings > 0) &&
         (case_mesh(&spec, c, &mesh, msg, sizeof msg) != 0 ||
          ms_spec_resolve(&spec, msg, sizeof msg) != MS_OK))) {
        snprintf(row->error, sizeof row->error, "%s", msg);
        ms_mesh_free(&mesh);
        return;
    }
    row->media = spec.media_count;
    row->c = c;
    row->triangles = mesh.nt;
    struct ms_run_opts opts = {.threads = threads, .simd = simd};
    pid_t busy = c->busy ? bench_busy_start() : 0;
    if (busy < 0) {
        snprintf(row->error, sizeof row->error, "cannot start the busy loop");
        return;
    }
    const double job_t0 = ms_mono_s();
    ms_err rc = ms_run_spec(&spec, &opts, &res, msg, sizeof msg);
    const double job_s = ms_mono_s() - job_t0;
    bench_busy_stop(busy);
    ms_mesh_free(&mesh);
    if (rc != MS_OK) {
        snprintf(row->error, sizeof row->error, "%s%s%s", ms_strerror(rc),
                 msg[0] ? ": " : "", msg);
        return;
    }
    row->media = res.media_count;
    row->simd = res.performance.simd;
    row->steps = (unsigned long long)res.performance.steps;
    row->wall_s = res.performance.wall_s;
    row->setup_s = job_s > row->wall_s ? job_s - row->wall_s : 0.0;
    row->pps = res.performance.particle_steps_per_s;
    if (!(row->pps > 0.0) && row->wall_s > 0.0)
        row->pps = (double)row->steps * row->media / row->wall_s;
    row->ns_per = row->pps > 0.0 ? 1e9 / row->pps : NAN;
    row->pdrive_w = res.power_drive_w;
    row->cf_hz = res.collision_frequency_hz;
    /* mean normal energy per collision, E_n = P_n / CF (Eq. 5) */
    row->se_normal_j = res.collision_frequency_hz > 0.0
                           ? res.power_normal_w / res.collision_frequency_hz
                           : NAN;
    row->mesh_segments = c->mesh_segments;
    row->ok = 1;
}

static const char *path_name(int simd)
{
    return simd == MS_SIMD_AVX2 ? "avx2" : "scalar";
}

/* The one-thread row of case r's analytic twin on r's pair-law path, or
 * NULL. */
static const struct bench_row *twin_of(const struct bench_row *rows, size_t n,
                                       const struct bench_row *r)
{
    if (!r->ok || r->c == NULL || r->c->twin == NULL || r->threads != 1)
        return NULL;
    for (size_t i = 0; i < n; i++)
        if (rows[i].ok && rows[i].threads == 1 && rows[i].simd == r->simd &&
            strcmp(rows[i].name, r->c->twin) == 0)
            return &rows[i];
    return NULL;
}

static json_t *num_or_null(double d)
{
    return isfinite(d) ? json_real(d) : json_null();
}

/* The whole job's cost per particle-step of mesh row m against its twin
 * t: the stepping and the setup (wall_s + setup_s) over the steps. A
 * short --quick window weighs the setup more than a real job's would. */
static double job_ratio(const struct bench_row *m, const struct bench_row *t)
{
    double cm = (m->wall_s + m->setup_s) / ((double)m->steps * m->media);
    double ct = (t->wall_s + t->setup_s) / ((double)t->steps * t->media);
    return cm / ct;
}

static int print_json(const struct bench_row *rows, size_t n, int cores)
{
    json_t *arr = json_array();
    json_t *o = json_pack("{s:s, s:i, s:o}", "version", MS_VERSION, "cores",
                          cores, "cases", arr);
    int rc = -1;

    if (o == NULL)
        return -1;
    for (size_t i = 0; i < n; i++) {
        const struct bench_row *r = &rows[i];
        json_t *e = json_pack(
            "{s:s, s:i, s:i, s:s, s:I, s:o, s:o, s:o, s:o, s:o, s:o, s:o, "
            "s:o}",
            "case", r->name, "media", r->media, "threads", r->threads, "simd",
            path_name(r->simd), "steps", (json_int_t)r->steps, "wall_s",
            num_or_null(r->wall_s), "setup_s", num_or_null(r->setup_s),
            "particle_steps_per_s", num_or_null(r->ok ? r->pps : NAN),
            "ns_per_particle_step", num_or_null(r->ok ? r->ns_per : NAN),
            "power_drive_w", num_or_null(r->ok ? r->pdrive_w : NAN),
            "collision_frequency_hz", num_or_null(r->ok ? r->cf_hz : NAN),
            "mean_se_normal_j", num_or_null(r->ok ? r->se_normal_j : NAN),
            "error", r->ok ? json_null() : json_string(r->error));
        if (e == NULL || json_array_append_new(arr, e) != 0)
            goto out;
        const struct bench_row *t = twin_of(rows, n, r);
        if (r->triangles > 0)
            json_object_set_new(e, "triangles", json_integer(r->triangles));
        if (t != NULL) {
            json_object_set_new(e, "twin", json_string(t->name));
            json_object_set_new(e, "cost_vs_twin",
                                num_or_null(r->ns_per / t->ns_per));
            json_object_set_new(e, "cost_goal", json_real(r->c->goal));
            json_object_set_new(e, "job_cost_vs_twin",
                                num_or_null(job_ratio(r, t)));
        }
    }
    if (jsonout_write(stdout, o, 2) != 0)
        goto out;
    rc = 0;
out:
    json_decref(o);
    return rc;
}

static void print_table(const struct bench_row *rows, size_t n, int cores)
{
    printf("millsim %s bench: %d core%s\n\n", MS_VERSION, cores,
           cores == 1 ? "" : "s");
    printf("%-18s %7s %7s %-6s %10s %9s %8s %16s %10s\n", "case", "media",
           "threads", "path", "steps", "wall s", "setup s", "particle-steps/s",
           "ns/p-step");
    for (size_t i = 0; i < n; i++) {
        const struct bench_row *r = &rows[i];
        if (!r->ok) {
            printf("%-18s %7d %7d %-6s  failed: %s\n", r->name, r->media,
                   r->threads, path_name(r->simd), r->error);
            continue;
        }
        printf("%-18s %7d %7d %-6s %10llu %9.3f %8.3f %16.4g %10.1f\n", r->name,
               r->media, r->threads, path_name(r->simd), r->steps, r->wall_s,
               r->setup_s, r->pps, r->ns_per);
    }
    /* The two paths of the pair law, side by side (one thread). */
    for (size_t i = 0; i + 1 < n; i++) {
        const struct bench_row *a = &rows[i], *b = &rows[i + 1];
        if (strcmp(a->name, b->name) == 0 && a->ok && b->ok &&
            a->threads == 1 && b->threads == 1 && a->simd != b->simd)
            printf("\n%s: avx2 path %.2fx the scalar path", a->name,
                   b->pps / a->pps);
    }
    /* The two ratios docs/validation.md#throughput reports. */
    for (size_t i = 0; i + 1 < n; i++) {
        const struct bench_row *a = &rows[i], *b = &rows[i + 1];
        if (strcmp(a->name, b->name) == 0 && a->ok && b->ok &&
            a->threads == 1 && b->threads > 1)
            printf("\n%s: speed-up %.2fx on %d threads%s", a->name,
                   b->pps / a->pps, b->threads,
                   strncmp(a->name, "busy-", 5) == 0
                       ? " beside a busy loop (goal: >= 0.91, 2 threads "
                         "within 10 % of 1)"
                       : "");
    }
    const struct bench_row *small = NULL, *big = NULL;
    for (size_t i = 0; i < n; i++) {
        if (rows[i].ok && rows[i].threads == 1 &&
            strcmp(rows[i].name, "cyl-300") == 0)
            small = &rows[i];
        if (rows[i].ok && rows[i].threads == 1 &&
            strncmp(rows[i].name, "cyl-", 4) == 0 && rows[i].media > 300)
            big = &rows[i]; /* the largest single-thread charge */
    }
    if (small != NULL && big != NULL)
        printf("\ncost per particle-step, %d vs %d media: %.2fx", big->media,
               small->media, big->ns_per / small->ns_per);
    /* Mesh cases against their analytic twins: the cost (docs/meshes.md#speed)
     * and how far the faceted jar moves the physics (#regression). */
    for (size_t i = 0; i < n; i++) {
        const struct bench_row *m = &rows[i], *t = twin_of(rows, n, m);
        if (t == NULL)
            continue;
        printf("\ncost per particle-step, %s (%d triangles) vs %s: %.2fx "
               "(goal <= %.1f); the whole job with its setup %.2fx",
               m->name, m->triangles, t->name, m->ns_per / t->ns_per,
               m->c->goal, job_ratio(m, t));
        printf("\n%s vs %s: P_drive %+.2f %%, CF %+.2f %%, mean SE_normal "
               "%+.2f %%",
               m->name, t->name, 100.0 * (m->pdrive_w / t->pdrive_w - 1.0),
               100.0 * (m->cf_hz / t->cf_hz - 1.0),
               100.0 * (m->se_normal_j / t->se_normal_j - 1.0));
    }
    printf("\n");
}

/* Is c the analytic twin (one thread) of the case named name? */
static int is_twin_of(const struct bench_case *c, const char *name)
{
    for (size_t k = 0; k < bench_ncases; k++)
        if (strcmp(bench_cases[k].name, name) == 0 &&
            bench_cases[k].twin != NULL && !c->all_cores &&
            strcmp(bench_cases[k].twin, c->name) == 0)
            return 1;
    return 0;
}

/* The command's options (bench_usage). */
struct bench_opts {
    int quick, want_json, rounds, simd, jobs, cores;
    const char *baseline, *simd_name, *only, *daemon;
};

/* The command line into *o: CLI_EXIT_OK, or the exit code of a usage error
 * (already reported) or of --help (-1: printed, exit 0). */
static int bench_parse(int argc, char **argv, struct bench_opts *o)
{
    struct cli_args a;

    *o = (struct bench_opts){
        .rounds = 3, .simd = MS_SIMD_AUTO, .cores = cli_nprocs()};
    cli_args_init(&a, argc, argv);
    while (cli_args_next(&a)) {
        if (strcmp(a.arg, "--help") == 0 || strcmp(a.arg, "-h") == 0) {
            bench_usage(stdout);
            return -1;
        } else if (strcmp(a.arg, "--quick") == 0 ||
                   strcmp(a.arg, "--json") == 0) {
            if (a.inline_value != NULL)
                return cli_args_no_value(&a);
            if (a.arg[2] == 'q')
                o->quick = 1;
            else
                o->want_json = 1;
        } else if (strcmp(a.arg, "--jobs") == 0) {
            if (a.inline_value != NULL)
                return cli_args_no_value(&a);
            o->jobs = 1;
        } else if (strcmp(a.arg, "--millsimd") == 0) {
            if ((o->daemon = cli_args_value(&a)) == NULL)
                return CLI_EXIT_USAGE;
            if (o->daemon[0] == '\0' || access(o->daemon, X_OK) != 0)
                return cli_usage("--millsimd: expected an executable millsimd, "
                                 "got '%s'",
                                 o->daemon);
        } else if (strcmp(a.arg, "--threads") == 0) {
            const char *v = cli_args_value(&a);
            long long t;
            if (v == NULL)
                return CLI_EXIT_USAGE;
            if (cli_parse_ll(v, &t) != 0 || t < 1 || t > 1024)
                return cli_usage("--threads: expected an integer in [1, "
                                 "1024], got '%s'",
                                 v);
            o->cores = (int)t;
        } else if (strcmp(a.arg, "--baseline") == 0) {
            if ((o->baseline = cli_args_value(&a)) == NULL)
                return CLI_EXIT_USAGE;
            if (o->baseline[0] == '\0' || access(o->baseline, X_OK) != 0)
                return cli_usage("--baseline: expected an executable millsim "
                                 "binary, got '%s'",
                                 o->baseline);
        } else if (strcmp(a.arg, "--case") == 0) {
            if ((o->only = cli_args_value(&a)) == NULL)
                return CLI_EXIT_USAGE;
            size_t k = 0;
            while (k < bench_ncases &&
                   strcmp(bench_cases[k].name, o->only) != 0)
                k++;
            if (k == bench_ncases)
                return cli_usage("--case: expected a case name (emax-5mm, "
                                 "emax-10mm, cyl-300, ...), got '%s'",
                                 o->only);
        } else if (strcmp(a.arg, "--rounds") == 0) {
            const char *v = cli_args_value(&a);
            long long t;
            if (v == NULL)
                return CLI_EXIT_USAGE;
            if (cli_parse_ll(v, &t) != 0 || t < 1 || t > 100)
                return cli_usage("--rounds: expected an integer in [1, 100], "
                                 "got '%s'",
                                 v);
            o->rounds = (int)t;
        } else if (strcmp(a.arg, "--simd") == 0) {
            if ((o->simd_name = cli_args_value(&a)) == NULL)
                return CLI_EXIT_USAGE;
            if (strcmp(o->simd_name, "scalar") == 0)
                o->simd = MS_SIMD_SCALAR;
            else if (strcmp(o->simd_name, "avx2") == 0)
                o->simd = MS_SIMD_AVX2;
            else
                return cli_usage("--simd: expected scalar or avx2, got '%s'",
                                 o->simd_name);
        } else if (cli_args_is_flag(&a)) {
            return cli_usage("%s: unknown option for bench (see millsim "
                             "bench --help)",
                             a.arg);
        } else {
            return cli_usage("bench: unexpected argument '%s'", a.arg);
        }
    }
    return CLI_EXIT_OK;
}

int cli_cmd_bench(int argc, char **argv)
{
    struct bench_row rows[2 * BENCH_MAX_CASES];
    struct bench_opts o;
    size_t n = 0;
    int rc = bench_parse(argc, argv, &o);

    if (rc != CLI_EXIT_OK)
        return rc < 0 ? CLI_EXIT_OK : rc;
    if (o.jobs)
        return bench_jobs(o.daemon, o.quick, o.cores, o.want_json);
    if (o.baseline != NULL)
        return bench_baseline(o.baseline, o.rounds, o.quick, o.cores,
                              o.simd_name, o.only, o.want_json);
    /* One-thread rows on both paths of the pair law (scalar, then AVX2
     * where the CPU has it) unless --simd names one. */
    int have_avx2 = ms_simd_available(MS_SIMD_AVX2);
    int tty = isatty(STDERR_FILENO);
    for (size_t i = 0; i < bench_ncases; i++) {
        const struct bench_case *c = &bench_cases[i];
        int threads = c->all_cores ? o.cores : 1;
        if ((o.quick && c->full_only) || (c->all_cores && o.cores == 1) ||
            (o.only != NULL && strcmp(c->name, o.only) != 0 &&
             !is_twin_of(c, o.only)))
            continue;
        if (tty) {
            fprintf(stderr, "\rbench: %-18s %2d thread%s ...   ", c->name,
                    threads, threads == 1 ? " " : "s");
            fflush(stderr);
        }
        if (threads == 1 && o.simd == MS_SIMD_AUTO && have_avx2) {
            run_case(c, o.quick, threads, MS_SIMD_SCALAR, &rows[n++]);
            run_case(c, o.quick, threads, MS_SIMD_AVX2, &rows[n++]);
        } else {
            run_case(c, o.quick, threads, o.simd, &rows[n++]);
        }
    }
    if (tty)
        fprintf(stderr, "\r%60s\r", "");

    if (o.want_json) {
        if (print_json(rows, n, o.cores) != 0)
            return cli_fail("cannot write the result");
    } else {
        print_table(rows, n, o.cores);
    }
    for (size_t i = 0; i < n; i++)
        if (!rows[i].ok)
            return CLI_EXIT_FAIL;
    return CLI_EXIT_OK;
}
