/*
 * cmd_grind.c — `millsim grind` and `millsim grind-fit`: the grinding model
 * of core/grind on a DEM job's stressing conditions (docs/grinding.md).
 *
 *   millsim grind --job SPEC.json --powder POWDER.json --times 60,300,1800
 *                 [--target-x50 5] [--json] [--result RESULT.json]
 *                 [--cache DIR | --no-cache]
 *   millsim grind-fit SET.json [--json] [--jobs N] [--cache DIR | --no-cache]
 *
 * The DEM job runs through the run cache (runcache.h), one thread, so the
 * result is the canonical one the daemon's workers give; --result takes a
 * finished job instead ({spec, result} as GET /v1/jobs/{id} returns it, or
 * a bare result of `millsim run --json` beside --job). The kinetics are
 * grind_json_report(), the object POST /v1/grinding stores.
 *
 * Invariant: the numbers printed come only from grind_run() /
 * grind_fit_run() on the decoded inputs; this file parses and prints.
 */
#include "cmds.h"

#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include <jansson.h>

#include "cli.h"
#include "millsim/codec/codec.h"
#include "millsim/codec/grind_json.h"
#include "millsim/codec/jsonout.h"
#include "millsim/dem/millsim.h"
#include "millsim/grind/grind.h"
#include "millsim/grind/grind_fit.h"
#include "runcache.h"
#include "runpool.h"

/* How the DEM runs go: --jobs, --cache, --no-cache. */
struct grind_exec {
    int jobs, no_cache;
    const char *cache;
    char dir[4096];
};

/* 1 when the current flag was one of the run flags (0 status in *rc). */
static int exec_flag(struct cli_args *a, struct grind_exec *x, int *rc)
{
    *rc = 0;
    if (strcmp(a->arg, "--no-cache") == 0) {
        if (a->inline_value)
            *rc = cli_args_no_value(a);
        x->no_cache = 1;
        return 1;
    }
    if (strcmp(a->arg, "--cache") == 0) {
        if ((x->cache = cli_args_value(a)) == NULL)
            *rc = CLI_EXIT_USAGE;
        return 1;
    }
    if (strcmp(a->arg, "--jobs") == 0) {
        const char *v = cli_args_value(a);
        long long n;
        if (v == NULL)
            *rc = CLI_EXIT_USAGE;
        else if (cli_parse_ll(v, &n) != 0 || n < 1 || n > 256)
            *rc = cli_usage("--jobs: expected an integer in [1, 256]");
        else
            x->jobs = (int)n;
        return 1;
    }
    return 0;
}

static void exec_prepare(struct grind_exec *x)
{
    char msg[256];

    x->dir[0] = '\0';
    if (x->no_cache)
        return;
    if (x->cache)
        snprintf(x->dir, sizeof x->dir, "%s", x->cache);
    else if (runcache_default_dir(x->dir, sizeof x->dir) != 0) {
        x->dir[0] = '\0';
        return;
    }
    if (runcache_open(x->dir, msg, sizeof msg) != 0) {
        fprintf(stderr, "millsim: note: no cache: %s\n", msg);
        x->dir[0] = '\0';
    }
}

static int run_specs(const struct ms_spec *const *specs, size_t n,
                     struct ms_result *res, const struct grind_exec *x)
{
    struct runpool_opts o = {.jobs = x->jobs,
                             .threads = 1,
                             .cache_dir = x->dir[0] ? x->dir : NULL,
                             .what = "grind"};
    struct runpool_stats st;
    int rc = runpool_run(specs, n, res, &o, &st);

    if (rc == 0)
        fprintf(stderr, "millsim: grind: %zu DEM runs, %zu from the cache\n", n,
                st.cached);
    return rc == 0 ? 0 : rc < 0 ? CLI_EXIT_FAIL : rc;
}

static json_t *load(const char *path)
{
    json_error_t je;
    json_t *j = json_load_file(path, JSON_REJECT_DUPLICATES, &je);

    if (j == NULL)
        cli_fail("%s:%d:%d: %s", path, je.line, je.column, je.text);
    return j;
}

static int bad_field(const char *what, const struct codec_error *ce)
{
    return cli_usage("%s: %s%s%s", what, ce->field, ce->field[0] ? ": " : "",
                     ce->message);
}

/* "60,300,1800" into times. */
static int parse_times(const char *s, double *times, int *n)
{
    char buf[2048], *save = NULL;

    if (strlen(s) >= sizeof buf)
        return cli_usage("--times: too long");
    snprintf(buf, sizeof buf, "%s", s);
    *n = 0;
    for (char *tok = strtok_r(buf, ",", &save); tok != NULL;
         tok = strtok_r(NULL, ",", &save)) {
        double t;
        if (*n >= GRIND_MAX_TIMES)
            return cli_usage("--times: at most %d times", GRIND_MAX_TIMES);
        if (cli_parse_double(tok, &t) != 0 || t < 0.0 || t > 1e9)
            return cli_usage("--times: %s: expected seconds in [0, 1e9]", tok);
        times[(*n)++] = t;
    }
    if (*n == 0)
        return cli_usage("--times: expected a list like 60,300,1800");
    return 0;
}

/* ---------------------------------------------------------------- grind */

static void grind_usage(FILE *f)
{
    fprintf(f,
            "usage: millsim grind --job SPEC.json --powder POWDER.json "
            "--times T1,T2,...\n"
            "                     [--target-x50 UM] [--json] [--result "
            "RESULT.json]\n"
            "                     [--cache DIR | --no-cache]\n\n"
            "Breakage kinetics of a powder under a DEM job's stressing "
            "conditions\n(docs/grinding.md): size distribution, x10/x50/x90, "
            "specific energy and\nstressing number at each time, S_i and m_A, "
            "and the time to a target x50.\n\n"
            "  --job SPEC.json      the job spec (run through the run cache)\n"
            "  --result FILE        a finished job instead: {spec, result}, "
            "or a bare\n"
            "                       result of `millsim run --json` beside "
            "--job\n"
            "  --powder FILE        the powder, feed and breakage model\n"
            "  --times LIST         grinding times in seconds\n"
            "  --target-x50 UM      find the time to reach this x50\n"
            "  --json               print the kinetics object (as GET "
            "/v1/grinding/{id})\n");
}

static void print_report(const struct grind_report *r)
{
    printf("layer L = %.4g um, bulk density %.4g kg/m3 (SI from SE_normal)\n",
           r->layer_thickness_m * 1e6, r->bulk_density_kg_m3);
    for (int c = 0; c < GRIND_NCONTACT; c++)
        printf("%-12s m_A = %.4g kg  R* = %.4g mm  events %.4g /s  captured "
               "%.4g /s\n",
               c == GRIND_MEDIA_MEDIA ? "media-media" : "media-wall",
               r->contact[c].active_mass_kg,
               r->contact[c].effective_radius_m * 1e3,
               r->contact[c].events_per_s, r->contact[c].captured_per_s);
    printf("\n%10s %10s %10s %10s %12s %12s %10s\n", "t_s", "x10_um", "x50_um",
           "x90_um", "E_m_J/kg", "E_m,n_J/kg", "SN");
    for (int t = 0; t < r->ntimes; t++) {
        const struct grind_psd *p = &r->psd[t];
        printf("%10.4g %10.4g %10.4g %10.4g %12.4g %12.4g %10.4g\n", p->t_s,
               p->x10_um, p->x50_um, p->x90_um, p->specific_energy_j_per_kg,
               p->specific_energy_normal_j_per_kg, p->stressing_number);
    }
    printf("\n%10s %10s %12s %12s\n", "upper_um", "lower_um", "feed",
           "S_per_s");
    for (int i = 0; i < r->nsieve; i++)
        printf("%10.4g %10.4g %12.4g %12.4g\n", r->sieve_um[i],
               i + 1 < r->nsieve ? r->sieve_um[i + 1] : 0.0,
               r->feed_fraction[i], r->selection_per_s[i]);
    if (!isnan(r->target_x50_um))
        printf("\nx50 = %g um after %.6g s (E_m %.4g J/kg total, %.4g J/kg "
               "normal)\n",
               r->target_x50_um, r->time_to_target_s,
               r->energy_to_target_j_per_kg,
               r->energy_to_target_normal_j_per_kg);
}

/* The spec and result of --job/--result into *spec, *res. */
static int job_inputs(const char *job, const char *result, struct ms_spec *spec,
                      struct ms_result *res, const struct grind_exec *x)
{
    struct codec_error ce;
    json_t *js = NULL, *jr = NULL, *spec_j, *res_j = NULL;
    int rc = CLI_EXIT_FAIL;

    memset(&ce, 0, sizeof ce);
    if (job != NULL && (js = load(job)) == NULL)
        goto out;
    if (result != NULL && (jr = load(result)) == NULL)
        goto out;
    spec_j = js;
    if (jr != NULL) {
        res_j = json_object_get(jr, "result");
        if (res_j != NULL) {
            if (spec_j == NULL)
                spec_j = json_object_get(jr, "spec");
        } else {
            res_j = jr;
        }
    }
    if (spec_j == NULL) {
        rc = cli_usage("--job: a job spec is needed (or --result with a "
                       "spec member)");
        goto out;
    }
    if (codec_spec_from_json(spec_j, spec, &ce) != 0) {
        rc = bad_field(job ? job : result, &ce);
        goto out;
    }
    if (res_j != NULL) {
        if (codec_result_from_json(res_j, res) != 0) {
            rc = cli_usage("%s: result: not a result object", result);
            goto out;
        }
    } else {
        const struct ms_spec *one = spec;
        if ((rc = run_specs(&one, 1, res, x)) != 0)
            goto out;
    }
    rc = 0;
out:
    json_decref(js);
    json_decref(jr);
    return rc;
}

int cli_cmd_grind(int argc, char **argv)
{
    static struct ms_spec spec;
    static struct ms_result res;
    static struct grind_report rep;
    struct grind_exec x = {.jobs = 1};
    struct grind_powder powder;
    struct grind_mill mill;
    struct codec_error ce;
    struct cli_args a;
    const char *job = NULL, *result = NULL, *powder_path = NULL;
    double times[GRIND_MAX_TIMES], target = NAN;
    int ntimes = -1, want_json = 0, rc;
    char msg[512];
    json_t *pj;

    cli_args_init(&a, argc, argv);
    while (cli_args_next(&a)) {
        const char *v;
        if (strcmp(a.arg, "--help") == 0 || strcmp(a.arg, "-h") == 0) {
            grind_usage(stdout);
            return CLI_EXIT_OK;
        }
        if (exec_flag(&a, &x, &rc)) {
            if (rc != 0)
                return rc;
        } else if (strcmp(a.arg, "--json") == 0) {
            if (a.inline_value)
                return cli_args_no_value(&a);
            want_json = 1;
        } else if (strcmp(a.arg, "--job") == 0) {
            if ((job = cli_args_value(&a)) == NULL)
                return CLI_EXIT_USAGE;
        } else if (strcmp(a.arg, "--result") == 0) {
            if ((result = cli_args_value(&a)) == NULL)
                return CLI_EXIT_USAGE;
        } else if (strcmp(a.arg, "--powder") == 0) {
            if ((powder_path = cli_args_value(&a)) == NULL)
                return CLI_EXIT_USAGE;
        } else if (strcmp(a.arg, "--times") == 0) {
            if ((v = cli_args_value(&a)) == NULL)
                return CLI_EXIT_USAGE;
            if ((rc = parse_times(v, times, &ntimes)) != 0)
                return rc;
        } else if (strcmp(a.arg, "--target-x50") == 0) {
            if ((v = cli_args_value(&a)) == NULL)
                return CLI_EXIT_USAGE;
            if (cli_parse_double(v, &target) != 0 || !(target > 0.0))
                return cli_usage("--target-x50: expected a size in um > 0");
        } else {
            return cli_usage("%s: unknown option (try millsim grind --help)",
                             a.arg);
        }
    }
    if (powder_path == NULL)
        return cli_usage("--powder: required (try millsim grind --help)");
    if (ntimes < 0)
        return cli_usage("--times: required, e.g. --times 60,300,1800");
    if (job == NULL && result == NULL)
        return cli_usage("--job: required (or --result)");
    if ((pj = load(powder_path)) == NULL)
        return CLI_EXIT_FAIL;
    rc = grind_json_powder(pj, "", 1, &powder, &ce);
    json_decref(pj);
    if (rc != 0)
        return bad_field(powder_path, &ce);
    exec_prepare(&x);
    if ((rc = job_inputs(job, result, &spec, &res, &x)) != 0)
        return rc;
    if (grind_mill_from_dem(&spec, &res, &mill, msg, sizeof msg) != 0)
        return cli_usage("%s", msg);
    if (grind_run(&powder, &mill, times, ntimes, target, &rep, msg,
                  sizeof msg) != 0)
        return cli_usage("%s: %s", powder_path, msg);
    if (want_json) {
        json_t *o = grind_json_report(&rep);
        rc = o == NULL || jsonout_write(stdout, o, 0) != 0;
        json_decref(o);
        if (rc)
            return cli_fail("cannot write the kinetics");
    } else {
        print_report(&rep);
    }
    for (int w = 0; w < rep.n_warnings; w++)
        fprintf(stderr, "millsim: warning: %s: %s\n", rep.warnings[w].code,
                rep.warnings[w].detail);
    return fflush(stdout) == 0 ? CLI_EXIT_OK : cli_fail("cannot write");
}

/* ------------------------------------------------------------ grind-fit */

static void fit_usage(FILE *f)
{
    fprintf(
        f, "usage: millsim grind-fit SET.json [--json] [--jobs N] "
           "[--cache DIR | --no-cache]\n\n"
           "Fit the Vogel-Peukert f_mat and x_wmin of a material to "
           "measured size\ndistributions (docs/grinding.md#the-fit). SET.json: "
           "{\"measurements\": [{conditions,\npowder, t_s, sizes_um, passing, "
           "sigma}, ...],\n\"fit\": [\"phi\", \"gamma\", \"beta\"] "
           "(optional: also fit any of Austin's breakage\nfunction)}; "
           "conditions is a job spec (run through the run cache) or a\n"
           "finished job {spec, result}.\n");
}

struct fit_inputs {
    int nmeas, ncond;
    struct grind_fit_params params;
    struct grind_fit_meas meas[GRIND_FIT_MAX_MEAS];
    char *canon[GRIND_FIT_MAX_CONDITIONS];
    struct ms_spec spec[GRIND_FIT_MAX_CONDITIONS];
    struct ms_result res[GRIND_FIT_MAX_CONDITIONS];
    int have_result[GRIND_FIT_MAX_CONDITIONS];
    struct grind_mill mill[GRIND_FIT_MAX_CONDITIONS];
};

/* The condition index of a conditions member (new ones appended). */
static int condition_of(struct fit_inputs *in, const json_t *c,
                        const char *path, int *idx)
{
    struct codec_error ce;
    struct ms_spec s;
    struct ms_result r;
    const json_t *spec_j = json_object_get(c, "spec");
    const json_t *res_j = json_object_get(c, "result");
    int have = 0;

    memset(&ce, 0, sizeof ce);
    if (!json_is_object(c))
        return cli_usage("%s.conditions: a job id needs the service (POST "
                         "/v1/grinding/fits); give the spec or {spec, result}",
                         path);
    if (spec_j == NULL)
        spec_j = c;
    if (codec_spec_from_json(spec_j, &s, &ce) != 0)
        return cli_usage("%s.conditions: %s: %s", path, ce.field, ce.message);
    if (res_j != NULL && !json_is_null(res_j)) {
        if (codec_result_from_json(res_j, &r) != 0)
            return cli_usage("%s.conditions.result: not a result object", path);
        have = 1;
    }
    char *canon = codec_spec_canonical(&s);
    if (canon == NULL)
        return cli_fail("out of memory");
    for (int k = 0; k < in->ncond; k++)
        if (strcmp(in->canon[k], canon) == 0) {
            free(canon);
            *idx = k;
            if (have && !in->have_result[k]) {
                in->res[k] = r;
                in->have_result[k] = 1;
            }
            return 0;
        }
    if (in->ncond >= GRIND_FIT_MAX_CONDITIONS) {
        free(canon);
        return cli_usage("%s.conditions: at most %d distinct conditions", path,
                         GRIND_FIT_MAX_CONDITIONS);
    }
    *idx = in->ncond;
    in->canon[in->ncond] = canon;
    in->spec[in->ncond] = s;
    in->have_result[in->ncond] = have;
    if (have)
        in->res[in->ncond] = r;
    in->ncond++;
    return 0;
}

static int read_fit_set(const char *path, struct fit_inputs *in)
{
    json_t *root = load(path), *list;
    struct codec_error ce;
    size_t i;
    json_t *e;
    int rc = 0;

    if (root == NULL)
        return CLI_EXIT_FAIL;
    list = json_is_array(root) ? root : json_object_get(root, "measurements");
    if (!json_is_array(list) || json_array_size(list) == 0 ||
        json_array_size(list) > GRIND_FIT_MAX_MEAS) {
        json_decref(root);
        return cli_usage("%s: measurements: expected an array of 1 to %d "
                         "measurements",
                         path, GRIND_FIT_MAX_MEAS);
    }
    memset(&ce, 0, sizeof ce);
    if (grind_json_fit_params(
            json_is_object(root) ? json_object_get(root, "fit") : NULL, "fit",
            &in->params, &ce) != 0) {
        json_decref(root);
        return bad_field(path, &ce);
    }
    json_array_foreach(list, i, e)
    {
        char sub[64];
        const json_t *cond;
        snprintf(sub, sizeof sub, "measurements[%zu]", i);
        memset(&ce, 0, sizeof ce);
        if (grind_json_measurement(e, sub, &in->meas[i], &cond, &ce) != 0) {
            rc = bad_field(path, &ce);
            break;
        }
        if ((rc = condition_of(in, cond, sub, &in->meas[i].condition)) != 0)
            break;
        in->nmeas++;
    }
    json_decref(root);
    return rc;
}

static void print_fit(const struct grind_fit_result *f)
{
    printf("Vogel-Peukert fit over %d points (%d dof), chi2 = %.4g\n",
           f->npoints, f->dof, f->chi2);
    printf("  f_mat = %.6g +- %.3g kg/(J m)\n", f->f_mat_kg_per_j_m,
           f->f_mat_stderr);
    printf("  x_wmin = %.6g +- %.3g J m/kg\n", f->x_wmin_j_m_per_kg,
           f->x_wmin_stderr);
    printf("  correlation(ln f_mat, ln x_wmin) = %.4f\n", f->correlation);
    for (int a = GRIND_FIT_PHI; a < GRIND_FIT_NPARAM; a++) {
        const char *name = grind_fit_param_name((enum grind_fit_param)a);
        if (f->fitted[a])
            printf("  %s = %.6g +- %.3g\n", name, f->value[a], f->stderr_[a]);
        else
            printf("  %s = %.6g (held)\n", name, f->value[a]);
    }
    if (!f->identifiable)
        printf("  not identifiable: %s\n", f->why_not);
    for (int k = 0; k < f->nheldout; k++)
        printf("  held out condition %d: rms passing %.4g, |x50 error| %.3g\n",
               f->heldout[k].condition, f->heldout[k].rms_passing,
               f->heldout[k].x50_rel_error);
}

int cli_cmd_grind_fit(int argc, char **argv)
{
    static struct fit_inputs in;
    struct grind_exec x = {.jobs = cli_nprocs()};
    struct grind_fit_result fit;
    struct cli_args a;
    const char *set = NULL;
    const struct ms_spec *todo[GRIND_FIT_MAX_CONDITIONS];
    struct ms_result got[GRIND_FIT_MAX_CONDITIONS];
    int idx[GRIND_FIT_MAX_CONDITIONS], ntodo = 0, want_json = 0, rc;
    char msg[512];

    cli_args_init(&a, argc, argv);
    while (cli_args_next(&a)) {
        if (strcmp(a.arg, "--help") == 0 || strcmp(a.arg, "-h") == 0) {
            fit_usage(stdout);
            return CLI_EXIT_OK;
        }
        if (exec_flag(&a, &x, &rc)) {
            if (rc != 0)
                return rc;
        } else if (strcmp(a.arg, "--json") == 0) {
            want_json = 1;
        } else if (!cli_args_is_flag(&a) && set == NULL) {
            set = a.arg;
        } else {
            return cli_usage("%s: unknown option (try millsim grind-fit "
                             "--help)",
                             a.arg);
        }
    }
    if (set == NULL)
        return cli_usage("SET.json: required (try millsim grind-fit --help)");
    memset(&in, 0, sizeof in);
    if ((rc = read_fit_set(set, &in)) != 0)
        goto out;
    exec_prepare(&x);
    for (int k = 0; k < in.ncond; k++)
        if (!in.have_result[k]) {
            idx[ntodo] = k;
            todo[ntodo++] = &in.spec[k];
        }
    if (ntodo > 0 && (rc = run_specs(todo, (size_t)ntodo, got, &x)) != 0)
        goto out;
    for (int k = 0; k < ntodo; k++)
        in.res[idx[k]] = got[k];
    for (int k = 0; k < in.ncond; k++)
        if (grind_mill_from_dem(&in.spec[k], &in.res[k], &in.mill[k], msg,
                                sizeof msg) != 0) {
            rc = cli_usage("%s: condition %d: %s", set, k, msg);
            goto out;
        }
    struct grind_fit_problem pr = {.nconditions = in.ncond,
                                   .mills = in.mill,
                                   .nmeas = in.nmeas,
                                   .meas = in.meas,
                                   .params = in.params};
    if (grind_fit_run(&pr, &fit, msg, sizeof msg) != 0) {
        rc = cli_usage("%s: %s", set, msg);
        goto out;
    }
    if (want_json) {
        struct grind_fit_curves *cv = malloc(sizeof *cv);
        json_t *o = NULL;
        if (cv == NULL || grind_fit_curves(&pr, &fit, cv, msg, sizeof msg) != 0)
            rc = cli_fail("%s", cv ? msg : "out of memory");
        else if ((o = grind_json_fit(&fit, &pr, cv)) == NULL ||
                 jsonout_write(stdout, o, 0) != 0)
            rc = CLI_EXIT_FAIL;
        else
            rc = 0;
        json_decref(o);
        free(cv);
    } else {
        print_fit(&fit);
        rc = 0;
    }
out:
    for (int k = 0; k < in.ncond; k++)
        free(in.canon[k]);
    return rc;
}
