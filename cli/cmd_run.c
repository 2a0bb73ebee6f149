/*
 * cmd_run.c — `millsim run`: one simulation, result on stdout.
 *
 * The spec is built exactly as the daemon builds it: the flags and the
 * --job file are merged into one JSON object (flags win), and that object
 * goes through codec_spec_from_json(), so a job is validated with the same
 * rules and messages through either door. Only --threads, --simd, --json
 * and the progress bar are CLI matters; everything else is a spec field.
 *
 * Output: --json prints exactly codec_result_to_json()
 * (docs/job-spec.md#the-result-object); otherwise a readable table. The
 * result's warnings end the table, and with --json go to stderr as
 * "millsim: warning: CODE: detail" lines (the exit status stays 0: a
 * warned result is a result). --out FILE writes that JSON to FILE instead,
 * atomically (util's wholefile_write): how a batch job hands its result to the
 * daemon through a shared spool (docs/cluster.md). A run that fails
 * because of its spec or its simulation then writes {"error": "...",
 * "exit_status": N} there, so the daemon can tell such a failure (final)
 * from a run that was lost (requeued). The progress bar goes to stderr,
 * and only when stderr is a terminal. SIGINT cancels the run through the
 * progress callback (exit status 130).
 *
 * --frames DIR writes the run's motion for ParaView (docs/frames.md)
 * through millsim_io; the frame count and size are checked against the
 * caps before the run starts, and a write error stops the run naming the
 * file (exit status 1).
 *
 * --collisions FILE writes the collision log of the measurement window as
 * CSV (docs/collisions.md) through millsim_io: complete or absent (a
 * temporary renamed at the end); the spec's output.collisions.max_events,
 * if given, keeps the first N events and says on stderr how many were
 * left out.
 */
#include "cmds.h"

#include <errno.h>
#include <math.h>
#include <signal.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>
#include <unistd.h>

#include "cli.h"
#include "run_table.h"
#include "mesh_load.h"
#include "millsim/codec/codec.h"
#include "millsim/io/collisions.h"
#include "millsim/io/frames.h"
#include "millsim/codec/jsonout.h"
#include "millsim/codec/out_json.h"
#include "millsim/dem/millsim.h"
#include "millsim/job/job_run.h"
#include "millsim/util/wholefile.h"

enum flag_type { FLAG_STR, FLAG_NUM, FLAG_INT };

/* A flag that sets one spec field (path "time.warmup_s" = nested). */
struct spec_flag {
    const char *flag;
    const char *path;
    enum flag_type type;
    const char *meta;
    const char *help;
};

static const struct spec_flag spec_flags[] = {
    {"--mill", "mill", FLAG_STR, "NAME", "mill: emax | planetary"},
    {"--speed", "speed_rpm", FLAG_NUM, "RPM", "speed (emax: (0, 2000])"},
    {"--media", "media_diameter_mm", FLAG_NUM, "MM", "media diameter"},
    {"--filling", "filling_ratio", FLAG_NUM, "PHI",
     "filling ratio (0, 1), Eq. 3"},
    {"--media-count", "media_count", FLAG_INT, "N",
     "number of media (instead of --filling)"},
    {"--speed-ratio", "speed_ratio", FLAG_NUM, "K",
     "planetary: jar speed relative to the disc"},
    {"--sun-radius", "sun_radius_mm", FLAG_NUM, "MM",
     "planetary sun radius / emax circle radius"},
    {"--settle", "time.settle_s", FLAG_NUM, "S", "settling time"},
    {"--warmup", "time.warmup_s", FLAG_NUM, "S", "warm-up time"},
    {"--measure", "time.measure_s", FLAG_NUM, "S", "measurement window"},
    {"--seed", "seed", FLAG_INT, "N", "random seed, [0, 2^53]"},
    {"--mesh-scale", "chamber.scale", FLAG_NUM, "S",
     "with --mesh: metres per file unit (default 0.001)"},
    {"--mesh-axis", "chamber.axis", FLAG_STR, "x|y|z",
     "with --mesh: the file's axis that is the jar axis (default z)"},
    {"--mesh-contacts", "chamber.contacts", FLAG_STR, "MODE",
     "with --mesh: merged (default) | per_triangle"},
};

#define NFLAGS (sizeof spec_flags / sizeof spec_flags[0])

static volatile sig_atomic_t interrupted;

static void on_sigint(int sig)
{
    (void)sig;
    interrupted = 1;
}

static void run_usage(FILE *f)
{
    fprintf(f, "usage: millsim run [options]\n"
               "       millsim run --mill emax --speed 800 --media 10 "
               "--filling 0.3 [--json]\n\n"
               "Run one DEM simulation and print its result.\n\n"
               "spec fields (override the --job file):\n");
    for (size_t i = 0; i < NFLAGS; i++) {
        char lhs[40];
        snprintf(lhs, sizeof lhs, "%s %s", spec_flags[i].flag,
                 spec_flags[i].meta);
        fprintf(f, "  %-20s %s [%s]\n", lhs, spec_flags[i].help,
                spec_flags[i].path);
    }
    fprintf(f, "\nother options:\n"
               "  --mesh FILE          the jar is this STL or OBJ mesh "
               "(docs/meshes.md)\n"
               "  --mesh-center X,Y,Z  with --mesh: the jar centre in file "
               "units (default: box centre)\n"
               "  --job FILE           job spec JSON (docs/job-spec.md), "
               "'-' = stdin\n"
               "  --threads N          worker threads, 0 = all cores "
               "(default: from the charge,\n"
               "                       1 below 2,000 media; the same N "
               "gives the same result)\n"
               "  --simd PATH          pair law path: auto (default: "
               "$MILLSIM_SIMD, else\n"
               "                       avx2 where the CPU has it), scalar "
               "or avx2; the same\n"
               "                       result on each\n"
               "  --json               print the result object as JSON\n"
               "  --out FILE           write that JSON to FILE atomically "
               "(fsync, rename);\n"
               "                       a failed run writes {\"error\": ...} "
               "there\n"
               "  --frames DIR         write the motion for ParaView into DIR "
               "(docs/frames.md)\n"
               "  --frame-every S      simulated seconds between frames "
               "(default: the spec's\n"
               "                       output.frames.every_s, else 0.005)\n"
               "  --collisions FILE    write the window's collision events "
               "as CSV\n"
               "                       (docs/collisions.md)\n"
               "  --no-progress        no progress bar even on a terminal\n"
               "  --help               this text\n\n"
               "Required: mill, speed, media diameter, and filling or media "
               "count.\nExit status: 0 ok, 1 simulation failed, 2 invalid "
               "command line or spec,\n130 interrupted.\n");
}

/* ------------------------------------------------------- building spec */

/* Set path ("a" or "a.b") in obj to v (stolen). */
static int set_path(json_t *obj, const char *path, json_t *v)
{
    const char *dot = strchr(path, '.');
    char head[32];

    if (v == NULL)
        return -1;
    if (dot == NULL)
        return json_object_set_new(obj, path, v);
    snprintf(head, sizeof head, "%.*s", (int)(dot - path), path);
    json_t *sub = json_object_get(obj, head);
    if (sub == NULL || json_is_null(sub)) {
        sub = json_object();
        if (sub == NULL || json_object_set_new(obj, head, sub) != 0) {
            json_decref(v);
            return -1;
        }
    } else if (!json_is_object(sub)) {
        /* Leave the file's wrong type for the codec to report. */
        json_decref(v);
        return 0;
    }
    return json_object_set_new(sub, dot + 1, v);
}

/* Convert one flag value to JSON; on a type error print and return NULL. */
static json_t *flag_json(const struct spec_flag *f, const char *text,
                         int *usage_err)
{
    double d;
    long long n;

    *usage_err = 0;
    switch (f->type) {
    case FLAG_STR:
        return json_string(text);
    case FLAG_NUM:
        if (cli_parse_double(text, &d) != 0) {
            *usage_err = cli_usage("%s: %s: expected a finite number, got "
                                   "'%s'",
                                   f->path, f->flag, text);
            return NULL;
        }
        return json_real(d);
    case FLAG_INT:
        if (cli_parse_ll(text, &n) != 0) {
            *usage_err = cli_usage("%s: %s: expected an integer, got '%s'",
                                   f->path, f->flag, text);
            return NULL;
        }
        return json_integer((json_int_t)n);
    }
    return NULL;
}

static json_t *load_job(const char *path, int *status)
{
    json_error_t jerr;
    json_t *job;

    if (strcmp(path, "-") == 0)
        job = json_loadf(stdin, JSON_REJECT_DUPLICATES, &jerr);
    else
        job = json_load_file(path, JSON_REJECT_DUPLICATES, &jerr);
    if (job == NULL) {
        /* jansson's open error already names the file. */
        if (jerr.line <= 0)
            *status = cli_usage("--job: %s", jerr.text);
        else
            *status = cli_usage("--job %s: line %d column %d: %s", path,
                                jerr.line, jerr.column, jerr.text);
        return NULL;
    }
    if (!json_is_object(job)) {
        json_decref(job);
        *status = cli_usage("--job %s: expected a JSON object", path);
        return NULL;
    }
    return job;
}

/* ------------------------------------------------------------ progress */

struct progress {
    int draw;
    double t0;
    int last_permille;
    int drawn;
};

static int on_progress(void *ctx, double fraction)
{
    struct progress *p = ctx;

    if (interrupted)
        return 1;
    if (!p->draw)
        return 0;
    if (!(fraction >= 0.0))
        fraction = 0.0;
    if (fraction > 1.0)
        fraction = 1.0;
    int permille = (int)(fraction * 1000.0);
    if (permille == p->last_permille)
        return 0;
    p->last_permille = permille;

    char bar[31];
    int full = (int)(fraction * 30.0);
    for (int i = 0; i < 30; i++)
        bar[i] = i < full ? '#' : '.';
    bar[30] = '\0';

    char eta[32] = "--:--";
    double el = ms_mono_s() - p->t0;
    if (fraction > 0.005) {
        double left = el * (1.0 - fraction) / fraction;
        long s = (long)(left + 0.5);
        snprintf(eta, sizeof eta, "%ld:%02ld", s / 60, s % 60);
    }
    fprintf(stderr, "\r[%s] %5.1f%%  ETA %s ", bar, 100.0 * fraction, eta);
    fflush(stderr);
    p->drawn = 1;
    return 0;
}

static void progress_clear(struct progress *p)
{
    if (p->drawn) {
        fprintf(stderr, "\r%60s\r", "");
        fflush(stderr);
    }
}

/* -------------------------------------------------------------- frames */

/*
 * An output of the command (--frames DIR, --collisions FILE) as a job
 * output (millsim/job/job_run.h): opened when the run begins (a failure
 * there is the caller's: exit status 2), written as the run goes, finished
 * at its end. The first failure's exit status and message stay here.
 */
struct cli_out {
    const char *flag; /* "--frames" or "--collisions" */
    const char *path;
    struct frames *fw;
    struct collisions_file *cf;
    int status;     /* the exit status of its failure; 0: none */
    char msg[4300]; /* its failure, "" if none */
};

static void out_failed(struct cli_out *o, int status, const char *msg)
{
    if (o->status == 0) {
        o->status = status;
        snprintf(o->msg, sizeof o->msg, "%s", msg);
    }
}

static const char *out_error(const void *ctx)
{
    return ((const struct cli_out *)ctx)->msg;
}

/* The frame interval of --frames: the spec's own request, if any, else
 * 0.005 s, or --frame-every; checked against the caps before the run.
 * 0, or the exit status of a usage error. */
static int frames_every(const char *every_text, const struct ms_spec *spec,
                        double *every)
{
    char msg[4300];
    *every = spec->output.frames ? spec->output.frames_every_s : 0.005;
    if (every_text != NULL && cli_parse_double(every_text, every) != 0)
        return cli_usage("--frame-every: expected a finite number of "
                         "seconds, got '%s'",
                         every_text);
    if (frames_check(spec, *every, FRAMES_MAX_COUNT, FRAMES_MAX_BYTES, msg,
                     sizeof msg) != 0)
        return cli_usage("--frame-every: %s", msg);
    return 0;
}

static int frames_begin(void *ctx, const struct ms_spec *spec)
{
    struct cli_out *o = ctx;
    char msg[4300];
    o->fw = frames_open(o->path, spec, msg, sizeof msg);
    if (o->fw == NULL)
        out_failed(o, CLI_EXIT_USAGE, msg);
    return o->fw == NULL;
}

static int frames_frame(void *ctx, const struct ms_frame *fr)
{
    struct cli_out *o = ctx;
    if (frames_on_frame(o->fw, fr) == 0)
        return 0;
    out_failed(o, CLI_EXIT_FAIL, frames_error(o->fw));
    return 1;
}

/* After the run: write run.pvd (also after an interrupt or a write error,
 * so the complete frames so far can be opened). */
static void frames_end(void *ctx, ms_err rc)
{
    struct cli_out *o = ctx;
    (void)rc;
    if (o->fw == NULL)
        return;
    if (o->status != 0) {
        /* keep the first error; list the complete frames written so far */
        if (frames_count(o->fw) > 0 && frames_finish(o->fw) != 0)
            fprintf(stderr, "millsim: --frames: %s\n", frames_error(o->fw));
        return;
    }
    if (frames_finish(o->fw) != 0)
        out_failed(o, CLI_EXIT_FAIL, frames_error(o->fw));
}

static int coll_begin(void *ctx, const struct ms_spec *spec)
{
    struct cli_out *o = ctx;
    char msg[4300];
    o->cf = collisions_open(o->path, spec->output.collisions_max_events, msg,
                            sizeof msg);
    if (o->cf == NULL)
        out_failed(o, CLI_EXIT_USAGE, msg);
    return o->cf == NULL;
}

static int coll_events(void *ctx, const struct ms_collision *ev, size_t n)
{
    struct cli_out *o = ctx;
    if (collisions_on_events(o->cf, ev, n) == 0)
        return 0;
    out_failed(o, CLI_EXIT_FAIL, collisions_error(o->cf));
    return 1;
}

/* After the run: put the log in place if the run succeeded (else the
 * temporary goes, with collisions_free). */
static void coll_end(void *ctx, ms_err rc)
{
    struct cli_out *o = ctx;
    if (o->cf == NULL || o->status != 0 || rc != MS_OK)
        return;
    if (collisions_finish(o->cf) != 0) {
        out_failed(o, CLI_EXIT_FAIL, collisions_error(o->cf));
        return;
    }
    if (collisions_dropped(o->cf) > 0)
        fprintf(stderr,
                "millsim: warning: --collisions: the window had %ld events; "
                "the log keeps the first %ld (output.collisions.max_events)\n",
                collisions_seen(o->cf),
                collisions_seen(o->cf) - collisions_dropped(o->cf));
}

/* ----------------------------------------------------------------- run */

/* A failure of the spec or of the simulation (status 1 or 2): the line on
 * stderr and, with --out, the same message as an {"error"} document. */
static int run_failed(const char *out_path, int status, const char *fmt, ...)
    __attribute__((format(printf, 3, 4)));

static int run_failed(const char *out_path, int status, const char *fmt, ...)
{
    char msg[512];
    va_list ap;
    char *text;

    va_start(ap, fmt);
    vsnprintf(msg, sizeof msg, fmt, ap);
    va_end(ap);
    if (status == CLI_EXIT_USAGE)
        cli_usage("%s", msg);
    else
        cli_fail("%s", msg);
    if (out_path == NULL)
        return status;
    text = out_json_encode(NULL, msg, status, NULL);
    if (text == NULL ||
        wholefile_write(out_path, text, strlen(text), 0600, NULL, 0) != 0) {
        free(text);
        return cli_fail("--out %s: cannot write the failure", out_path);
    }
    free(text);
    return status;
}

/* Write the result's --out document (out_json_encode) to --out. */
static int run_write_out(const char *out_path, const struct ms_result *res)
{
    size_t len = 0;
    char *text = out_json_encode(res, NULL, 0, &len);
    int rc = text ? wholefile_write(out_path, text, len, 0600, NULL, 0) : -1;
    free(text);
    return rc;
}

/* What the command line of run said, before the spec is decoded. */
struct run_args {
    const char *values[NFLAGS]; /* the spec flags' texts (NULL: not given) */
    const char *job_path, *out_path, *frames_dir, *every_text;
    const char *collisions_path;
    const char *mesh_path, *center_text; /* --mesh, --mesh-center */
    int threads;
    int simd; /* enum ms_simd */
    int want_json, no_progress;
};

/* Parse argv into *ra. -1 to go on, else the exit status (--help: 0). */
static int run_parse_args(int argc, char **argv, struct run_args *ra)
{
    struct cli_args a;
    const char *threads_text = NULL, *simd_text = NULL;

    *ra = (struct run_args){.threads = MS_THREADS_AUTO};
    cli_args_init(&a, argc, argv);
    while (cli_args_next(&a)) {
        size_t k;
        if (strcmp(a.arg, "--help") == 0 || strcmp(a.arg, "-h") == 0) {
            run_usage(stdout);
            return CLI_EXIT_OK;
        }
        if (strcmp(a.arg, "--json") == 0 ||
            strcmp(a.arg, "--no-progress") == 0) {
            if (a.inline_value != NULL)
                return cli_args_no_value(&a);
            if (a.arg[2] == 'j')
                ra->want_json = 1;
            else
                ra->no_progress = 1;
            continue;
        }
        if (strcmp(a.arg, "--frames") == 0 ||
            strcmp(a.arg, "--frame-every") == 0 ||
            strcmp(a.arg, "--collisions") == 0) {
            const char *v = cli_args_value(&a);
            if (v == NULL)
                return CLI_EXIT_USAGE;
            if (strcmp(a.arg, "--frames") == 0)
                ra->frames_dir = v;
            else if (strcmp(a.arg, "--collisions") == 0)
                ra->collisions_path = v;
            else
                ra->every_text = v;
            continue;
        }
        if (strcmp(a.arg, "--mesh") == 0 ||
            strcmp(a.arg, "--mesh-center") == 0) {
            const char *v = cli_args_value(&a);
            if (v == NULL)
                return CLI_EXIT_USAGE;
            if (strcmp(a.arg, "--mesh") == 0)
                ra->mesh_path = v;
            else
                ra->center_text = v;
            continue;
        }
        if (strcmp(a.arg, "--job") == 0 || strcmp(a.arg, "--threads") == 0 ||
            strcmp(a.arg, "--out") == 0 || strcmp(a.arg, "--simd") == 0) {
            const char *v = cli_args_value(&a);
            if (v == NULL)
                return CLI_EXIT_USAGE;
            if (a.arg[2] == 'j')
                ra->job_path = v;
            else if (a.arg[2] == 'o')
                ra->out_path = v;
            else if (a.arg[2] == 's')
                simd_text = v;
            else
                threads_text = v;
            continue;
        }
        for (k = 0; k < NFLAGS; k++)
            if (strcmp(a.arg, spec_flags[k].flag) == 0)
                break;
        if (k < NFLAGS) {
            ra->values[k] = cli_args_value(&a);
            if (ra->values[k] == NULL)
                return CLI_EXIT_USAGE;
            continue;
        }
        if (cli_args_is_flag(&a))
            return cli_usage("%s: unknown option for run (see millsim run "
                             "--help)",
                             a.arg);
        return cli_usage("run: unexpected argument '%s'", a.arg);
    }

    if (ra->every_text != NULL && ra->frames_dir == NULL)
        return cli_usage("--frame-every: needs --frames DIR");
    if (ra->frames_dir != NULL && ra->frames_dir[0] == '\0')
        return cli_usage("--frames: expected a directory, got ''");
    if (ra->collisions_path != NULL && ra->collisions_path[0] == '\0')
        return cli_usage("--collisions: expected a file name, got ''");
    if (threads_text != NULL) {
        long long n;
        if (cli_parse_ll(threads_text, &n) != 0 || n < 0 || n > 1024)
            return cli_usage("--threads: expected an integer in [0, 1024] "
                             "(0 = all cores), got '%s'",
                             threads_text);
        ra->threads = n == 0 ? cli_nprocs() : (int)n;
    }
    if (simd_text != NULL && (ra->simd = ms_simd_from_name(simd_text)) < 0)
        return cli_usage("--simd: expected auto, scalar or avx2, got '%s'",
                         simd_text);
    if (ra->out_path != NULL)
        ra->want_json = 1;
    if (ra->mesh_path != NULL && ra->mesh_path[0] == '\0')
        return cli_usage("--mesh: expected a file, got ''");
    return -1;
}

/* --mesh-center "X,Y,Z" as a JSON array; NULL with *status set. */
static json_t *center_json(const char *text, int *status)
{
    double c[3];
    char buf[256];
    snprintf(buf, sizeof buf, "%s", text);
    char *p = buf;
    for (int k = 0; k < 3; k++) {
        char *comma = strchr(p, ',');
        if ((k < 2) != (comma != NULL))
            break;
        if (comma)
            *comma = '\0';
        if (cli_parse_double(p, &c[k]) != 0)
            break;
        if (k == 2) {
            json_t *a = json_pack("[f, f, f]", c[0], c[1], c[2]);
            if (!a)
                *status = cli_fail("out of memory");
            return a;
        }
        p = comma + 1;
    }
    *status = cli_usage("chamber.center: --mesh-center: expected three "
                        "numbers X,Y,Z, got '%s'",
                        text);
    return NULL;
}

/* --mesh FILE (and --mesh-center): the chamber is that mesh, named by its
 * SHA-256. 0, or -1 with *status set. */
static int run_mesh_job(const struct run_args *ra, json_t *job,
                        const struct ms_mesh *mesh, int *status)
{
    if (ra->center_text != NULL) {
        json_t *c = center_json(ra->center_text, status);
        if (c == NULL || set_path(job, "chamber.center", c) != 0)
            return -1;
    }
    if (ra->mesh_path == NULL)
        return 0;
    json_t *ch = json_object_get(job, "chamber");
    const char *named = json_string_value(json_object_get(ch, "mesh"));
    if (named != NULL && strcmp(named, mesh->sha256) != 0) {
        /* a --job naming one mesh run on another file would store its
         * result under the other id: the Slurm node's spool copy must be
         * the very file its spec names */
        *status = cli_usage("chamber.mesh: the spec names mesh %.64s, but "
                            "--mesh %s is %s",
                            named, ra->mesh_path, mesh->sha256);
        return -1;
    }
    if (ch != NULL && json_is_object(ch)) {
        /* the analytic shape's sizes of a --job file do not apply */
        static const char *const sizes[] = {
            "diameter_mm", "length_mm", "width_mm", "depth_mm", "volume_ml"};
        for (size_t k = 0; k < sizeof sizes / sizeof sizes[0]; k++)
            json_object_del(ch, sizes[k]);
    }
    if (set_path(job, "chamber.shape", json_string("mesh")) != 0 ||
        set_path(job, "chamber.mesh", json_string(mesh->sha256)) != 0) {
        *status = cli_fail("out of memory");
        return -1;
    }
    return 0;
}

/* One JSON object from the --job file and the spec flags (the daemon's
 * decoder then reads it). NULL with *status set on failure. */
static json_t *run_build_job(const struct run_args *ra, int *status)
{
    json_t *job;
    int count_flag = -1, filling_flag = -1;

    if (ra->job_path != NULL) {
        job = load_job(ra->job_path, status);
        if (job == NULL)
            return NULL;
    } else if ((job = json_object()) == NULL) {
        *status = cli_fail("out of memory");
        return NULL;
    }
    for (size_t k = 0; k < NFLAGS; k++) {
        int uerr;
        if (ra->values[k] == NULL)
            continue;
        if (strcmp(spec_flags[k].path, "media_count") == 0)
            count_flag = (int)k;
        if (strcmp(spec_flags[k].path, "filling_ratio") == 0)
            filling_flag = (int)k;
        json_t *v = flag_json(&spec_flags[k], ra->values[k], &uerr);
        if (v == NULL) {
            *status = uerr ? uerr : cli_fail("out of memory");
            json_decref(job);
            return NULL;
        }
        if (set_path(job, spec_flags[k].path, v) != 0) {
            *status = cli_fail("out of memory");
            json_decref(job);
            return NULL;
        }
    }
    /* One of filling/count on the command line replaces the file's other. */
    if (count_flag >= 0 && filling_flag < 0)
        json_object_del(job, "filling_ratio");
    if (filling_flag >= 0 && count_flag < 0)
        json_object_del(job, "media_count");
    return job;
}

/* The frame output for --frames DIR (added to outs, *n counts them). A
 * spec asking for frames without --frames only gets a note, except in a
 * batch run (--out, the Slurm executor's), where they would be lost
 * without a word: that run fails saying why. 0, or -1 with *status set. */
static int run_frames(const struct run_args *ra, const struct ms_spec *spec,
                      struct cli_out *o, struct job_output *outs, size_t *n,
                      double *every, int *status)
{
    if (ra->frames_dir != NULL) {
        if ((*status = frames_every(ra->every_text, spec, every)) != 0)
            return -1;
        *o = (struct cli_out){.flag = "--frames", .path = ra->frames_dir};
        outs[(*n)++] = (struct job_output){.sink = {.begin = frames_begin,
                                                    .frame = frames_frame,
                                                    .end = frames_end,
                                                    .ctx = o},
                                           .error = out_error};
        return 0;
    }
    if (spec->output.frames && ra->out_path != NULL) {
        *status = run_failed(ra->out_path, CLI_EXIT_USAGE,
                             "output.frames: --out writes no frames (the "
                             "Slurm executor does not capture them, "
                             "docs/cluster.md); add --frames DIR or drop "
                             "output.frames");
        return -1;
    }
    if (spec->output.frames)
        fprintf(stderr, "millsim: note: output.frames: the command writes "
                        "frames only with --frames DIR\n");
    return 0;
}

/* The collision log for --collisions FILE; a spec asking for one without
 * the flag: as run_frames. 0, or -1 with *status set. */
static int run_collisions(const struct run_args *ra, const struct ms_spec *spec,
                          struct cli_out *o, struct job_output *outs, size_t *n,
                          int *status)
{
    if (ra->collisions_path != NULL) {
        *o = (struct cli_out){.flag = "--collisions",
                              .path = ra->collisions_path};
        outs[(*n)++] = (struct job_output){.sink = {.begin = coll_begin,
                                                    .events = coll_events,
                                                    .end = coll_end,
                                                    .ctx = o},
                                           .error = out_error};
        return 0;
    }
    if (spec->output.collisions && ra->out_path != NULL) {
        *status = run_failed(ra->out_path, CLI_EXIT_USAGE,
                             "output.collisions: --out writes no collision "
                             "log (the Slurm executor does not capture it, "
                             "docs/collisions.md); add --collisions FILE or "
                             "drop output.collisions");
        return -1;
    }
    if (spec->output.collisions)
        fprintf(stderr, "millsim: note: output.collisions: the command writes "
                        "the log only with --collisions FILE\n");
    return 0;
}

/* What a finished job says: the exit status of its outcome, and the
 * result (JSON on stdout or in --out, else the table) when it is done. */
static int run_report(const struct job_outcome *oc, const struct ms_spec *spec,
                      const struct job_output *outs, const struct run_args *ra)
{
    const struct ms_result *res = &oc->result;
    json_t *out = NULL;
    int status;

    if (oc->cls == JOB_OUTPUT) {
        const struct cli_out *o = outs[oc->output].sink.ctx;
        return o->status == CLI_EXIT_USAGE
                   ? cli_usage("%s: %s", o->flag, o->msg)
                   : cli_fail("%s: %s", o->flag, o->msg);
    }
    if (oc->cls == JOB_CANCELLED) {
        fprintf(stderr, "millsim: interrupted\n");
        return CLI_EXIT_INTERRUPTED;
    }
    if (oc->cls == JOB_INVALID) {
        /* The spec passed resolve but the core still refused it (e.g. the
         * media would not fit): the caller's input, so status 2. */
        return run_failed(ra->out_path, CLI_EXIT_USAGE, "%s", oc->error);
    }
    if (oc->cls != JOB_DONE)
        return run_failed(ra->out_path, CLI_EXIT_FAIL,
                          "simulation failed: %s%s%s", ms_strerror(oc->rc),
                          oc->error[0] ? ": " : "", oc->error);

    if (ra->want_json) {
        /* The daemon's printer: the same bytes as the job's "result". */
        if (ra->out_path != NULL) {
            if (run_write_out(ra->out_path, res) != 0) {
                status = cli_fail("--out %s: cannot write the result: %s",
                                  ra->out_path, strerror(errno));
                goto done;
            }
        } else if ((out = codec_result_to_json(res)) == NULL ||
                   jsonout_write(stdout, out, 0) != 0) {
            status = cli_fail("cannot write the result");
            goto done;
        }
        /* stdout is the bare result; the warnings also reach a person. */
        for (int i = 0; i < res->n_warnings; i++)
            fprintf(stderr, "millsim: warning: %s: %s\n", res->warnings[i].code,
                    res->warnings[i].detail);
    } else {
        run_table_print(spec, res, res->performance.threads);
    }
    if (fflush(stdout) != 0) {
        status = cli_fail("cannot write the result");
        goto done;
    }
    status = CLI_EXIT_OK;
done:
    json_decref(out);
    return status;
}

int cli_cmd_run(int argc, char **argv)
{
    struct run_args ra;
    struct cli_out fo = {0}, co = {0};
    struct job_output outs[2];
    size_t nout = 0;
    double every = 0.0;
    int status = CLI_EXIT_USAGE;
    json_t *job = NULL;
    struct ms_spec spec;
    struct job_outcome oc = {0};
    struct ms_mesh mesh = {0};

    if ((status = run_parse_args(argc, argv, &ra)) >= 0)
        return status;
    status = CLI_EXIT_USAGE;
    const char *out_path = ra.out_path;
    if (ra.mesh_path != NULL &&
        (status = cli_mesh_load("--mesh", ra.mesh_path, &mesh)) != 0)
        goto out;
    status = CLI_EXIT_USAGE;
    if ((job = run_build_job(&ra, &status)) == NULL)
        goto out;
    if (run_mesh_job(&ra, job, &mesh, &status) != 0)
        goto out;
    if (job_decode(job, ra.mesh_path ? &mesh : NULL, &spec, &oc) != 0) {
        if (oc.field[0] != '\0')
            status = run_failed(out_path, CLI_EXIT_USAGE, "%s: %s", oc.field,
                                oc.error);
        else
            status = run_failed(out_path, CLI_EXIT_USAGE, "%s", oc.error);
        goto out;
    }

    if (run_frames(&ra, &spec, &fo, outs, &nout, &every, &status) != 0 ||
        run_collisions(&ra, &spec, &co, outs, &nout, &status) != 0)
        goto out;

    struct progress prog = {
        .draw = !ra.no_progress && isatty(STDERR_FILENO),
        .t0 = ms_mono_s(),
        .last_permille = -1,
        .drawn = 0,
    };
    struct sigaction sa, old_sa;
    memset(&sa, 0, sizeof sa);
    sa.sa_handler = on_sigint;
    sigemptyset(&sa.sa_mask);
    sigaction(SIGINT, &sa, &old_sa);

    const struct job_opts opts = {
        .threads = ra.threads,
        .simd = ra.simd,
        .progress = on_progress,
        .progress_ctx = &prog,
        .progress_interval_s = 0.1,
        .frame_every_s = every,
    };
    job_run(&spec, &opts, outs, nout, &oc);
    progress_clear(&prog);
    sigaction(SIGINT, &old_sa, NULL);
    status = run_report(&oc, &spec, outs, &ra);
out:
    frames_free(fo.fw);
    collisions_free(co.cf);
    job_outcome_free(&oc);
    json_decref(job);
    ms_mesh_free(&mesh);
    return status;
}
