/*
 * cmd_gap.c — `millsim diagnose` and `millsim virtual-lab`
 * (docs/gap.md).
 *
 *   millsim diagnose set.json [--json] [--jobs N] [--cache DIR | --no-cache]
 *                    [--settle S --warmup S --measure S] [--floors W,M,R]
 *                    [--replicates B,F,R] [--max-causes N] [--next B[,NEW]]
 *   millsim virtual-lab --effect NAME[,NAME...] [--params k=v,...] --seed N
 *                    --out set.json --truth truth.json [--mill M]
 *                    [--observables a,b] [--conditions N] [--next
 *                    report.json [--append set.json]] [size options:
 *                    --powder F --times --sizes --passing-noise
 *                    --x50-noise --material given|fitted, vlab_size.c]
 *                    [window, --jobs and --cache flags]
 *
 * Both follow the daemon's path: the set is parsed by gap_json.c, the DEM
 * runs come from gap_plan_make() / gap_vlab_plan_truth(), exactly the jobs
 * the daemon would queue, and run one per core at once through the run
 * cache (runpool.c, runcache.c: the daemon's spec hash as the key; one
 * thread per run, so the results are those of a serial run bit for bit).
 * The window flags set the DEM windows of every planned run (short windows
 * are the usual choice for a search; the set's own windows otherwise).
 */
#include "cmds.h"

#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "cli.h"
#include "gap_print.h"
#include "millsim/codec/gap_json.h"
#include "millsim/codec/jsonout.h"
#include "millsim/codec/warn_json.h"
#include "millsim/dem/millsim.h"
#include "runcache.h"
#include "runpool.h"
#include "vlab_size.h"
#include "millsim/util/pathname.h"

struct windows {
    double settle_s, warmup_s, measure_s;
    int floors;                                      /* --floors given */
    double warmup_rev, measure_media_s, measure_rev; /* gap_opts floors */
};

static int window_flag(struct cli_args *a, struct windows *w, int *handled)
{
    double *dst = NULL;
    const char *v;

    *handled = 0;
    if (strcmp(a->arg, "--floors") == 0) {
        /* --floors WARMUP_REV,MEDIA_S,MEASURE_REV (gap.h; 0 = none) */
        double f[3];
        char tail;
        *handled = 1;
        v = cli_args_value(a);
        if (v == NULL)
            return CLI_EXIT_USAGE;
        if (sscanf(v, "%lf,%lf,%lf%c", &f[0], &f[1], &f[2], &tail) != 3 ||
            !(f[0] >= 0.0 && f[0] <= 1e4) || !(f[1] >= 0.0 && f[1] <= 1e4) ||
            !(f[2] >= 0.0 && f[2] <= 1e4))
            return cli_usage("--floors: expected WARMUP_REV,MEDIA_S,"
                             "MEASURE_REV, three numbers in [0, 1e4], got "
                             "'%s'",
                             v);
        w->floors = 1;
        w->warmup_rev = f[0];
        w->measure_media_s = f[1];
        w->measure_rev = f[2];
        return 0;
    }
    if (strcmp(a->arg, "--settle") == 0)
        dst = &w->settle_s;
    else if (strcmp(a->arg, "--warmup") == 0)
        dst = &w->warmup_s;
    else if (strcmp(a->arg, "--measure") == 0)
        dst = &w->measure_s;
    if (dst == NULL)
        return 0;
    *handled = 1;
    v = cli_args_value(a);
    if (v == NULL)
        return CLI_EXIT_USAGE;
    if (cli_parse_double(v, dst) != 0 || !(*dst >= 0.0))
        return cli_usage("%s: expected a number of seconds >= 0, got '%s'",
                         a->arg, v);
    return 0;
}

/* The --floors values, when given, into *o. */
static void windows_floors(const struct windows *w, struct gap_opts *o)
{
    if (!w->floors)
        return;
    o->warmup_rev = w->warmup_rev;
    o->measure_media_s = w->measure_media_s;
    o->measure_rev = w->measure_rev;
}

/* ------------------------------------------------ running the DEM */

/* How the DEM runs are run: --jobs, --threads, --cache, --no-cache. */
struct exec {
    int jobs, threads, no_cache;
    const char *cache;      /* --cache DIR, NULL: the default */
    char dir[PATHNAME_MAX]; /* the directory used ("" = no cache) */
};

static void exec_init(struct exec *x)
{
    *x = (struct exec){.jobs = cli_nprocs(), .threads = 1};
}

static int exec_flag(struct cli_args *a, struct exec *x, int *handled)
{
    *handled = 1;
    if (strcmp(a->arg, "--no-cache") == 0) {
        if (a->inline_value)
            return cli_args_no_value(a);
        x->no_cache = 1;
        return 0;
    }
    if (strcmp(a->arg, "--cache") == 0) {
        if ((x->cache = cli_args_value(a)) == NULL)
            return CLI_EXIT_USAGE;
        return 0;
    }
    if (strcmp(a->arg, "--jobs") == 0 || strcmp(a->arg, "--threads") == 0) {
        const char *v = cli_args_value(a);
        long long n;
        if (v == NULL)
            return CLI_EXIT_USAGE;
        if (cli_parse_ll(v, &n) != 0 || n < 1 || n > 256)
            return cli_usage("%s: expected an integer in [1, 256]", a->arg);
        *(a->arg[2] == 'j' ? &x->jobs : &x->threads) = (int)n;
        return 0;
    }
    *handled = 0;
    return 0;
}

/* The cache directory, created; without one (no HOME, not writable) the
 * runs go uncached with a note. */
static void exec_prepare(struct exec *x)
{
    char msg[256];

    x->dir[0] = '\0';
    if (x->no_cache)
        return;
    if (x->cache) {
        if (pathname_fmt(x->dir, sizeof x->dir, "%s", x->cache) != 0) {
            fprintf(stderr,
                    "millsim: note: no cache: --cache: the name is "
                    "empty or longer than %d bytes\n",
                    PATHNAME_MAX - 1);
            return;
        }
    } else if (runcache_default_dir(x->dir, sizeof x->dir) != 0) {
        fprintf(stderr, "millsim: note: no cache (neither XDG_CACHE_HOME "
                        "nor HOME is set)\n");
        x->dir[0] = '\0';
        return;
    }
    if (runcache_open(x->dir, msg, sizeof msg) != 0) {
        fprintf(stderr, "millsim: note: no cache: %s\n", msg);
        x->dir[0] = '\0';
    }
}

/* Run every planned spec into res; 0, or the exit status. */
static int run_plan(const struct gap_plan *p, struct ms_result *res,
                    const struct exec *x, const char *what)
{
    const struct ms_spec **specs = calloc(p->n_runs + 1, sizeof *specs);
    struct runpool_opts o = {.jobs = x->jobs,
                             .threads = x->threads,
                             .cache_dir = x->dir[0] ? x->dir : NULL,
                             .what = what};
    struct runpool_stats st;
    int rc;

    if (specs == NULL)
        return cli_fail("out of memory");
    for (size_t r = 0; r < p->n_runs; r++)
        specs[r] = &p->runs[r].spec;
    rc = runpool_run(specs, p->n_runs, res, &o, &st);
    free(specs);
    if (rc == 0)
        fprintf(stderr,
                "millsim: %s: %zu DEM runs, %zu from the cache, %zu run in "
                "%.1f s (%d at once)\n",
                what, p->n_runs, st.cached, st.ran, st.wall_s, x->jobs);
    return rc == 0 ? 0 : rc < 0 ? CLI_EXIT_FAIL : rc;
}

/* --------------------------------------------------------- files */

static int read_json_file(const char *path, json_t **out)
{
    json_error_t je;
    *out = json_load_file(path, JSON_REJECT_DUPLICATES, &je);
    if (*out == NULL)
        return cli_fail("%s:%d:%d: %s", path, je.line, je.column, je.text);
    return 0;
}

static int read_set(const char *path, struct gap_set *set)
{
    json_t *root;
    struct codec_error ce;
    int rc = 0;

    if (read_json_file(path, &root) != 0)
        return CLI_EXIT_FAIL;
    if (gap_json_set_from(root, set, &ce) != 0)
        rc = cli_usage("%s: %s%s%s", path, ce.field, ce.field[0] ? ": " : "",
                       ce.message);
    json_decref(root);
    return rc;
}

static int write_json(const char *path, json_t *j)
{
    FILE *f = fopen(path, "w");
    int rc = f && j ? jsonout_write(f, j, 2) : -1;

    if (f != NULL && fclose(f) != 0)
        rc = -1;
    if (rc != 0)
        return cli_fail("%s: cannot write", path);
    return 0;
}

/* ------------------------------------------------------ diagnose */

/* --replicates B[,F[,R]]: seeds per baseline, friction and restitution
 * point. */
static int replicates_flag(const char *v, struct gap_opts *o)
{
    int *dst[3] = {&o->replicates, &o->friction_replicates,
                   &o->restitution_replicates};
    char buf[64];
    char *save = NULL, *tok;
    int k = 0;

    if (strlen(v) >= sizeof buf)
        return -1;
    memcpy(buf, v, strlen(v) + 1);
    for (tok = strtok_r(buf, ",", &save); tok && k < 3;
         tok = strtok_r(NULL, ",", &save), k++) {
        long long n;
        if (cli_parse_ll(tok, &n) != 0 || n < 1 || n > GAP_REPLICATES_MAX)
            return -1;
        *dst[k] = (int)n;
    }
    return tok == NULL && k > 0 ? 0 : -1;
}

/* --max-causes N and --next BUDGET[,NEW]. */
static int method_flag(struct cli_args *a, struct gap_opts *o, int *handled)
{
    const char *v;
    long long n, m = -1;
    char tail;

    *handled =
        strcmp(a->arg, "--max-causes") == 0 || strcmp(a->arg, "--next") == 0;
    if (!*handled)
        return 0;
    if ((v = cli_args_value(a)) == NULL)
        return CLI_EXIT_USAGE;
    if (a->arg[2] == 'm') {
        if (cli_parse_ll(v, &n) != 0 || n < 1 || n > GAP_COMBO_MAX)
            return cli_usage("--max-causes: expected an integer in [1, %d]",
                             GAP_COMBO_MAX);
        o->max_causes = (int)n;
        return 0;
    }
    int got = sscanf(v, "%lld,%lld%c", &n, &m, &tail);
    if ((got != 1 && got != 2) || n < 0 || n > GAP_NEXT_MAX ||
        (got == 2 && (m < 0 || m > GAP_NEXT_MAX)))
        return cli_usage("--next: expected BUDGET[,NEW_CONDITIONS], integers "
                         "in [0, %d], got '%s'",
                         GAP_NEXT_MAX, v);
    o->next_budget = (int)n;
    if (got == 2)
        o->next_new_conditions = (int)m;
    return 0;
}

struct diag_args {
    struct windows w;
    struct exec x;
    struct gap_opts o;
    const char *path;
    int as_json;
};

static int diagnose_help(void)
{
    printf("usage: millsim diagnose SET.json [--json] [--jobs N] [--threads "
           "N]\n"
           "         [--cache DIR | --no-cache] [--settle S] [--warmup S] "
           "[--measure S]\n"
           "         [--floors W,M,R] [--replicates B[,F[,R]]] "
           "[--max-causes N]\n"
           "         [--next BUDGET[,NEW]]\n\n"
           "Sim-to-real gap of an experiment set (docs/gap.md): where it "
           "lies, which\nunmodelled effects cause it, how far it shrinks on "
           "held-out data, and what\nto measure next. Runs the DEM jobs the "
           "diagnosis needs (the window flags\nset their windows; every run "
           "warms up >= 5 revolutions and measures >= 20\nrevolutions at "
           "filling 0.1, fewer for fuller jars, and >= 48 media-seconds).\n"
           "--floors: those three floors, warm-up revolutions, "
           "media-seconds, measuring\nrevolutions (0 = none; default "
           "5,48,20).\n--replicates: seeds per baseline, friction and "
           "restitution point, 1-%d\n(default 3,1,2).\n--jobs: DEM runs at "
           "once, one thread each (default: the online cores).\n--threads: "
           "OpenMP threads per run (default 1; only one-thread runs are\n"
           "cached, being the canonical results).\n--cache: the run cache "
           "(default $XDG_CACHE_HOME/millsim or ~/.cache/millsim),\nkeyed "
           "by the daemon's spec hash; --no-cache runs everything.\n"
           "--max-causes: effects in the compound cause, 1-%d (default "
           "3).\n--next: next experiments to list, 0-%d, of which at most NEW "
           "at conditions\nwithout DEM runs (default 4,2).\n",
           GAP_REPLICATES_MAX, GAP_COMBO_MAX, GAP_NEXT_MAX);
    return CLI_EXIT_OK;
}

static int diagnose_args(int argc, char **argv, struct diag_args *d)
{
    struct cli_args a;
    const char *reps = NULL;

    d->w = (struct windows){NAN, NAN, NAN, 0, 0.0, 0.0, 0.0};
    exec_init(&d->x);
    gap_opts_defaults(&d->o);
    cli_args_init(&a, argc, argv);
    while (cli_args_next(&a)) {
        int handled, r;
        if (!cli_args_is_flag(&a)) {
            if (d->path)
                return cli_usage("diagnose: one set file only");
            d->path = a.arg;
            continue;
        }
        if (strcmp(a.arg, "--help") == 0 || strcmp(a.arg, "-h") == 0)
            return diagnose_help(), -1;
        if ((r = window_flag(&a, &d->w, &handled)) != 0 || handled)
            goto next;
        if ((r = exec_flag(&a, &d->x, &handled)) != 0 || handled)
            goto next;
        if ((r = method_flag(&a, &d->o, &handled)) != 0 || handled)
            goto next;
        if (strcmp(a.arg, "--json") == 0) {
            if (a.inline_value)
                return cli_args_no_value(&a);
            d->as_json = 1;
        } else if (strcmp(a.arg, "--replicates") == 0) {
            if ((reps = cli_args_value(&a)) == NULL)
                return CLI_EXIT_USAGE;
        } else {
            return cli_usage("%s: unknown option (try millsim diagnose "
                             "--help)",
                             a.arg);
        }
        continue;
    next:
        if (r != 0)
            return r;
    }
    if (d->path == NULL)
        return cli_usage("diagnose: missing SET.json");
    if (reps && replicates_flag(reps, &d->o) != 0)
        return cli_usage("--replicates: expected 1 to 3 comma-separated "
                         "integers in [1, %d]",
                         GAP_REPLICATES_MAX);
    windows_floors(&d->w, &d->o);
    d->o.settle_s = d->w.settle_s;
    d->o.warmup_s = d->w.warmup_s;
    d->o.measure_s = d->w.measure_s;
    return 0;
}

/* The report's warnings under it, one line per code with its runs. */
static void print_warnings(FILE *f, const json_t *warned)
{
    const json_t *e, *r;
    size_t i, j;

    json_array_foreach(warned, i, e)
    {
        fprintf(f, "warning %s: %s (runs",
                json_string_value(json_object_get(e, "code")),
                json_string_value(json_object_get(e, "detail")));
        json_array_foreach(json_object_get(e, "runs"), j, r) fprintf(
            f, "%s%lld", j ? ", " : " ", (long long)json_integer_value(r));
        fprintf(f, "): the conclusion above rests on them\n");
    }
}

int cli_cmd_diagnose(int argc, char **argv)
{
    struct diag_args d = {0};
    int rc = diagnose_args(argc, argv, &d);
    struct gap_set set = {0};
    struct gap_plan plan = {0};
    struct gap_report rep = {0};
    struct ms_result *res = NULL;
    json_t *warned = NULL;
    char msg[256];

    if (rc != 0)
        return rc < 0 ? CLI_EXIT_OK : rc; /* -1: --help */
    if ((rc = read_set(d.path, &set)) != 0)
        return rc;
    rc = CLI_EXIT_FAIL;
    if (gap_plan_make(&set, &d.o, &plan, msg, sizeof msg) != MS_OK) {
        rc = cli_usage("%s: %s", d.path, msg);
        goto out;
    }
    exec_prepare(&d.x);
    res = calloc(plan.n_runs, sizeof *res);
    if (res == NULL || (rc = run_plan(&plan, res, &d.x, "diagnose")) != 0) {
        rc = rc ? rc : CLI_EXIT_FAIL;
        goto out;
    }
    rc = CLI_EXIT_FAIL;
    if (gap_diagnose(&set, &d.o, &plan, res, &rep, msg, sizeof msg) != MS_OK) {
        cli_fail("diagnose: %s", msg);
        goto out;
    }
    /* The runs' warnings travel into the report, tagged by run index (the
     * daemon adds the job ids): the same entries through both doors. */
    warned = warn_json_results(res, plan.n_runs, "runs", "runs");
    if (warned == NULL) {
        cli_fail("diagnose: out of memory");
        goto out;
    }
    if (d.as_json) {
        json_t *j = gap_json_report_to(&rep);
        if (j == NULL || json_object_set(j, "warnings", warned) != 0 ||
            jsonout_write(stdout, j, 0) != 0)
            cli_fail("diagnose: cannot write the report");
        json_decref(j);
    } else {
        gap_print_report(stdout, &set, &rep);
        print_warnings(stdout, warned);
    }
    rc = CLI_EXIT_OK;
out:
    gap_report_cleanup(&rep);
    gap_plan_cleanup(&plan);
    gap_set_cleanup(&set);
    free(res);
    json_decref(warned);
    return rc;
}

/* --------------------------------------------------- virtual lab */

/* "a,b" onto the truth's effects, each at its nominal strength. */
static int parse_effects(const char *s, struct gap_truth *t)
{
    char buf[256], *save = NULL;

    t->n = 0;
    snprintf(buf, sizeof buf, "%s", s);
    for (char *tok = strtok_r(buf, ",", &save); tok;
         tok = strtok_r(NULL, ",", &save)) {
        int e = gap_effect_from_name(tok);
        if (e < 0 || t->n == GAP_COMBO_MAX)
            return -1;
        t->effect[t->n] = (enum gap_effect)e;
        gap_effect_nominal((enum gap_effect)e, t->params[t->n]);
        t->n++;
    }
    return t->n > 0 ? 0 : -1;
}

/* "k=v,effect.k=v" onto the truth's parameters (a name belongs to the one
 * effect of the truth that has it). */
static int parse_params(struct gap_truth *t, const char *s)
{
    char buf[256], *save = NULL;

    if (strlen(s) >= sizeof buf)
        return cli_usage("--params: too long");
    memcpy(buf, s, strlen(s) + 1);
    for (char *tok = strtok_r(buf, ",", &save); tok;
         tok = strtok_r(NULL, ",", &save)) {
        char *eq = strchr(tok, '='), *key = tok, *dot;
        int j = -1, idx = -1;
        if (eq == NULL)
            return cli_usage("--params: expected k=v, got '%s'", tok);
        *eq = '\0';
        if ((dot = strchr(tok, '.')) != NULL) {
            *dot = '\0';
            key = dot + 1;
        }
        for (int m = 0; m < t->n && idx < 0; m++) {
            if (dot && strcmp(tok, gap_effect_name(t->effect[m])) != 0)
                continue;
            idx = gap_effect_param_index(t->effect[m], key);
            j = m;
        }
        if (idx < 0) {
            char names[192] = "";
            for (int m = 0; m < t->n; m++)
                for (int q = 0; q < gap_effect_n_params(t->effect[m]); q++) {
                    strncat(names, names[0] ? ", " : "",
                            sizeof names - strlen(names) - 1);
                    strncat(names, gap_effect_param_name(t->effect[m], q),
                            sizeof names - strlen(names) - 1);
                }
            return cli_usage("--params: no effect given has a parameter "
                             "'%s' (%s)",
                             key, names);
        }
        if (cli_parse_double(eq + 1, &t->params[j][idx]) != 0)
            return cli_usage("--params: %s: expected a number, got '%s'", key,
                             eq + 1);
    }
    return 0;
}

struct vlab_args {
    struct windows w;
    struct exec x;
    const char *effects, *params, *out, *truth, *observables, *mill, *next,
        *append;
    long long seed;
    struct gap_truth t;
    unsigned mask;
    struct vlab_size size;
};

static int vlab_help(void)
{
    printf("usage: millsim virtual-lab --effect NAME[,NAME...] [--params "
           "k=v,...] --seed N\n"
           "         --out SET.json --truth TRUTH.json [--mill emax|planetary]"
           "\n         [--observables a,b] [--conditions N] [--next "
           "REPORT.json [--append SET.json]]\n"
           "         [--powder POWDER.json] [--times T,...] [--sizes X,...] "
           "[--material given|fitted]\n"
           "         [--passing-noise REL[,ABS]] [--x50-noise REL]\n"
           "         [--settle S] [--warmup S] [--measure S] [--floors "
           "W,M,R]\n"
           "         [--jobs N] [--threads N] [--cache DIR | --no-cache]\n\n"
           "An experiment set from the DEM plus hidden effects (one or "
           "several at once)\nplus noise over 12 Emax or 8 planetary "
           "conditions; the effects go to\nTRUTH.json only. --params names "
           "the parameters of any of them (k=v or\neffect.k=v). --next "
           "measures the next_experiments of a diagnosis report\ninstead "
           "(the same reality, another noise stream) and --append puts "
           "them\nafter the measurements of an earlier set.\n"
           "Size data: psd and/or x50_um in --observables (the default of a "
           "size effect)\nwith the reality's POWDER.json (any breakage form),"
           " at --times (s, default\n60,300,1200) and --sizes (um, default "
           "2,5,...,300), noise 0.02,0.002 in passing\nand 0.02 on an x50; "
           "--material fitted leaves the material out of the set.\n"
           "effects: drive_losses, calorimetry_heat_loss, coolant_pump_heat,"
           "\n  friction_mismatch, powder_damping, scale_factor, "
           "grinding_limit,\n  sizing_offset, capture_mismatch, "
           "layer_cushioning\n");
    return CLI_EXIT_OK;
}

static int vlab_flag(struct cli_args *a, struct vlab_args *v)
{
    const char **dst = NULL;
    const char *names[] = {"--effect",      "--params", "--out",  "--truth",
                           "--observables", "--mill",   "--next", "--append"};
    const char **dsts[] = {&v->effects,     &v->params, &v->out,  &v->truth,
                           &v->observables, &v->mill,   &v->next, &v->append};

    for (size_t k = 0; k < sizeof names / sizeof names[0]; k++)
        if (strcmp(a->arg, names[k]) == 0)
            dst = dsts[k];
    if (dst) {
        if ((*dst = cli_args_value(a)) == NULL)
            return CLI_EXIT_USAGE;
        return 0;
    }
    if (strcmp(a->arg, "--seed") == 0) {
        const char *s = cli_args_value(a);
        long long n;
        if (s == NULL)
            return CLI_EXIT_USAGE;
        if (cli_parse_ll(s, &n) != 0 || n < 0 || n > 9007199254740992LL)
            return cli_usage("--seed: expected a non-negative integer");
        v->seed = n;
        return 0;
    }
    return cli_usage("%s: unknown option (try millsim virtual-lab --help)",
                     a->arg);
}

static int observables_mask(const char *s, unsigned *mask)
{
    char buf[256], *save = NULL;
    snprintf(buf, sizeof buf, "%s", s);
    *mask = 0;
    for (char *t = strtok_r(buf, ",", &save); t;
         t = strtok_r(NULL, ",", &save)) {
        int ob = gap_observable_from_name(t);
        if (ob < 0)
            return cli_usage("--observables: unknown '%s' (power_w, "
                             "power_heat_w, temperature_series, "
                             "collision_frequency_hz, x50_um, psd)",
                             t);
        *mask |= 1u << ob;
    }
    return 0;
}

static int vlab_args(int argc, char **argv, struct vlab_args *v)
{
    struct cli_args a;
    char msg[256];

    v->w = (struct windows){0.02, 0.1, 0.4, 0, 0.0, 0.0, 0.0};
    exec_init(&v->x);
    v->seed = -1;
    cli_args_init(&a, argc, argv);
    while (cli_args_next(&a)) {
        int handled, r;
        if (strcmp(a.arg, "--help") == 0 || strcmp(a.arg, "-h") == 0)
            return vlab_help(), -1;
        if ((r = window_flag(&a, &v->w, &handled)) != 0)
            return r;
        if (!handled && (r = exec_flag(&a, &v->x, &handled)) != 0)
            return r;
        if (!handled && (r = vlab_size_flag(&a, &v->size, &handled)) != 0)
            return r;
        if (!handled && (r = vlab_flag(&a, v)) != 0)
            return r;
    }
    if (v->effects == NULL || parse_effects(v->effects, &v->t) != 0)
        return cli_usage("--effect: required, one to %d of drive_losses, "
                         "calorimetry_heat_loss, coolant_pump_heat, "
                         "friction_mismatch, powder_damping, scale_factor, "
                         "grinding_limit, sizing_offset, capture_mismatch, "
                         "layer_cushioning",
                         GAP_COMBO_MAX);
    if (v->seed < 0 || v->out == NULL || v->truth == NULL)
        return cli_usage("virtual-lab: --seed, --out and --truth are required");
    if (v->append && !v->next)
        return cli_usage("--append: only with --next");
    if (v->params && parse_params(&v->t, v->params) != 0)
        return CLI_EXIT_USAGE;
    if (gap_truth_check(&v->t, msg, sizeof msg) != MS_OK)
        return cli_usage("--effect/--params: %s", msg);
    if (v->observables && observables_mask(v->observables, &v->mask) != 0)
        return CLI_EXIT_USAGE;
    for (int j = 0; !v->observables && j < v->t.n; j++)
        v->mask |= gap_vlab_default_observables(v->t.effect[j]);
    /* With --next the report's items are the observables. */
    return vlab_size_check(&v->size, v->next ? 0u : v->mask, v->next != NULL);
}

/* The design: the mill's grid, or a report's next_experiments. */
static int vlab_design(const struct vlab_args *v, struct gap_set *set)
{
    struct ms_time t = {v->w.settle_s, v->w.warmup_s, v->w.measure_s, 0.2};
    struct codec_error ce;
    struct gap_next nx;
    json_t *root;
    char msg[256];
    int rc;

    if (v->next == NULL)
        return vlab_size_design(&v->size, v->mill ? v->mill : "emax", v->mask,
                                &t, set);
    if (v->mill || v->observables)
        return cli_usage("--next: the report gives the conditions and "
                         "observables (no --mill, --observables)");
    if (read_json_file(v->next, &root) != 0)
        return CLI_EXIT_FAIL;
    const json_t *items = json_object_get(root, "next_experiments");
    rc = gap_json_next_from(items, &nx, &ce);
    json_decref(root);
    if (rc != 0)
        return cli_usage("%s: %s: %s", v->next, ce.field, ce.message);
    if (gap_vlab_design_next(&nx, set, msg, sizeof msg) != MS_OK)
        return cli_usage("%s: %s", v->next, msg);
    return 0;
}

/* The set to write: the --append set and then the new measurements. */
static int vlab_output(const struct vlab_args *v, struct gap_set *set)
{
    struct gap_set old, both;
    char msg[256];
    int rc;

    if (v->append == NULL)
        return 0;
    if ((rc = read_set(v->append, &old)) != 0)
        return rc;
    if (gap_set_concat(&old, set, &both, msg, sizeof msg) != MS_OK) {
        gap_set_cleanup(&old);
        return cli_usage("--append: %s", msg);
    }
    gap_set_cleanup(&old);
    gap_set_cleanup(set);
    *set = both;
    return 0;
}

int cli_cmd_virtual_lab(int argc, char **argv)
{
    struct vlab_args v = {0};
    int rc = vlab_args(argc, argv, &v);
    struct gap_set set = {0};
    struct gap_plan plan = {0};
    struct gap_vlab_noise nz;
    struct gap_opts fl;
    struct ms_result *res = NULL;
    char msg[256];

    if (rc != 0)
        return rc < 0 ? CLI_EXIT_OK : rc; /* -1: --help */
    if ((rc = vlab_design(&v, &set)) != 0)
        return rc;
    gap_opts_defaults(&fl);
    windows_floors(&v.w, &fl);
    rc = CLI_EXIT_FAIL;
    if (gap_vlab_plan_truth(&set, &v.t, (uint64_t)v.seed, &fl, &plan, msg,
                            sizeof msg) != MS_OK) {
        rc = cli_usage("virtual-lab: %s", msg);
        goto out;
    }
    exec_prepare(&v.x);
    res = calloc(plan.n_runs, sizeof *res);
    if (res == NULL || (rc = run_plan(&plan, res, &v.x, "virtual-lab")) != 0) {
        rc = rc ? rc : CLI_EXIT_FAIL;
        goto out;
    }
    rc = CLI_EXIT_FAIL;
    gap_vlab_noise_defaults(&nz);
    vlab_size_noise(&v.size, &nz);
    /* --next: another noise stream than the set's own (seed) */
    uint64_t noise_seed = (uint64_t)v.seed + (v.next ? 7919u : 0u);
    if (gap_vlab_fill_truth(&set, &v.t, &plan, res, &nz, noise_seed, msg,
                            sizeof msg) != MS_OK) {
        cli_fail("virtual-lab: %s", msg);
        goto out;
    }
    vlab_size_finish(&v.size, &set);
    snprintf(set.name, sizeof set.name, "virtual lab, seed %lld", v.seed);
    if ((rc = vlab_output(&v, &set)) != 0)
        goto out;
    json_t *js = gap_json_set_to(&set);
    json_t *jt = gap_json_truth_multi_to(&v.t, (uint64_t)v.seed, set.name);
    json_t *jm = vlab_size_truth(&v.size, v.next ? 0u : v.mask);
    if (jm != NULL)
        json_object_set_new(jt, "material", jm);
    int w1 = write_json(v.out, js), w2 = write_json(v.truth, jt);
    json_decref(js);
    json_decref(jt);
    rc = w1 == 0 && w2 == 0 ? CLI_EXIT_OK : CLI_EXIT_FAIL;
out:
    gap_plan_cleanup(&plan);
    gap_set_cleanup(&set);
    free(res);
    return rc;
}
