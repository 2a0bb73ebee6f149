/*
 * vlab_size.c — the size options of `millsim virtual-lab`
 * (docs/gap.md#virtual-lab): which times, which sizes, the noise in
 * passing and on an x50, the reality's powder and whether the set states
 * its material.
 *
 *   --observables psd[,x50_um][,power_w...]  size data (with or without
 *                                           the other observables)
 *   --powder FILE       the reality's powder, feed and breakage (any form
 *                       of core/grind, and its breakage_function)
 *   --times T1,T2,...   grinding times, s (default 60,300,1200)
 *   --sizes X1,X2,...   sieve sizes of a psd, µm, increasing (default
 *                       2,5,10,20,40,70,100,150,200,300)
 *   --passing-noise R[,A]  relative sigma of a passing, floor (0.02,0.002)
 *   --x50-noise R       relative sigma of an x50 (0.02)
 *   --material given|fitted  whether the set states the material
 *   --conditions N      the first N conditions of the mill's design
 *
 * Invariant: the reality's material goes to truth.json; with --material
 * fitted the set carries none (gap_vlab_material_fitted), so a breakage
 * form other than the diagnosis' one is the robustness case.
 */
#include "vlab_size.h"

#include <stdio.h>
#include <string.h>

#include "millsim/codec/gap_json.h"
#include "millsim/codec/grind_json.h"

#define SIZE_MASK ((1u << GAP_OBS_PSD) | (1u << GAP_OBS_X50))

static const double default_times[] = {60.0, 300.0, 1200.0};
static const double default_sizes[] = {2,  5,   10,  20,  40,
                                       70, 100, 150, 200, 300};

int vlab_size_flag(struct cli_args *a, struct vlab_size *s, int *handled)
{
    const char *names[] = {"--powder",    "--times",         "--sizes",
                           "--material",  "--passing-noise", "--x50-noise",
                           "--conditions"};
    const char **dsts[] = {&s->powder_path,   &s->times_arg,   &s->sizes_arg,
                           &s->material_arg,  &s->passing_arg, &s->x50_arg,
                           &s->conditions_arg};

    *handled = 0;
    for (size_t k = 0; k < sizeof names / sizeof names[0]; k++)
        if (strcmp(a->arg, names[k]) == 0) {
            *handled = 1;
            if ((*dsts[k] = cli_args_value(a)) == NULL)
                return CLI_EXIT_USAGE;
        }
    return 0;
}

/* "a,b,c" into v[0..max), each in [lo, hi]; the count, or -1. */
static int parse_list(const char *s, double *v, int max, double lo, double hi)
{
    char buf[1024], *save = NULL;
    int n = 0;

    if (strlen(s) >= sizeof buf)
        return -1;
    snprintf(buf, sizeof buf, "%s", s);
    for (char *tok = strtok_r(buf, ",", &save); tok != NULL;
         tok = strtok_r(NULL, ",", &save)) {
        if (n == max || cli_parse_double(tok, &v[n]) != 0 || v[n] < lo ||
            v[n] > hi)
            return -1;
        n++;
    }
    return n;
}

static int read_powder(struct vlab_size *s)
{
    struct codec_error ce;
    json_error_t je;
    json_t *root = json_load_file(s->powder_path, JSON_REJECT_DUPLICATES, &je);
    int rc;

    if (root == NULL)
        return cli_usage("--powder: %s:%d:%d: %s", s->powder_path, je.line,
                         je.column, je.text);
    rc = grind_json_powder(root, "", 1, &s->powder, &ce);
    json_decref(root);
    if (rc != 0)
        return cli_usage("--powder: %s: %s%s%s", s->powder_path, ce.field,
                         ce.field[0] ? ": " : "", ce.message);
    return 0;
}

static int check_lists(struct vlab_size *s)
{
    double v[2];
    int n;

    s->ntimes = 3;
    memcpy(s->times, default_times, sizeof default_times);
    s->nsizes = (int)(sizeof default_sizes / sizeof default_sizes[0]);
    memcpy(s->sizes, default_sizes, sizeof default_sizes);
    if (s->times_arg &&
        (s->ntimes = parse_list(s->times_arg, s->times, 16, 0.0, 1e7)) < 1)
        return cli_usage("--times: 1 to 16 grinding times in seconds "
                         "(0 to 1e7), e.g. 60,300,1200");
    if (s->sizes_arg) {
        s->nsizes = parse_list(s->sizes_arg, s->sizes, GAP_PSD_MAX, 1e-3, 1e5);
        if (s->nsizes < 2)
            return cli_usage("--sizes: 2 to %d sieve sizes in µm (1e-3 to "
                             "1e5), e.g. 5,10,20,40,80",
                             GAP_PSD_MAX);
        for (int k = 1; k < s->nsizes; k++)
            if (!(s->sizes[k] > s->sizes[k - 1]))
                return cli_usage("--sizes: increasing sizes (%g after %g)",
                                 s->sizes[k], s->sizes[k - 1]);
    }
    if (s->passing_arg) {
        n = parse_list(s->passing_arg, v, 2, 0.0, 0.5);
        if (n < 1 || !(v[0] > 0.0 || (n == 2 && v[1] > 0.0)))
            return cli_usage("--passing-noise: REL[,ABS], each in [0, 0.5] "
                             "and not both 0, e.g. 0.02,0.002");
        s->passing_rel = v[0];
        if (n == 2)
            s->passing_abs = v[1];
    }
    if (s->x50_arg) {
        if (parse_list(s->x50_arg, v, 1, 0.0, 0.5) != 1 || !(v[0] > 0.0))
            return cli_usage("--x50-noise: REL in (0, 0.5], e.g. 0.02");
        s->x50_rel = v[0];
    }
    return 0;
}

int vlab_size_check(struct vlab_size *s, unsigned mask, int with_next)
{
    int any = s->powder_path || s->times_arg || s->sizes_arg ||
              s->material_arg || s->passing_arg || s->x50_arg;
    long long n;
    int rc;

    s->passing_rel = 0.02;
    s->passing_abs = 0.002;
    s->x50_rel = 0.02;
    if (s->conditions_arg) {
        if (with_next)
            return cli_usage("--conditions: the report gives the conditions "
                             "(not with --next)");
        if (cli_parse_ll(s->conditions_arg, &n) != 0 || n < 1 || n > 64)
            return cli_usage("--conditions: expected 1 to 64 (the first N "
                             "conditions of the mill's design)");
        s->conditions = (int)n;
    }
    if (with_next && any)
        return cli_usage("--next: the report proposes no size measurements "
                         "(no --powder, --times, --sizes, --material, "
                         "--passing-noise, --x50-noise)");
    if (!(mask & SIZE_MASK)) {
        if (any)
            return cli_usage("--powder, --times, --sizes, --material, "
                             "--passing-noise, --x50-noise: only with psd "
                             "or x50_um in --observables (or a size effect)");
        return 0;
    }
    if (s->powder_path == NULL)
        return cli_usage("--powder: required for size measurements (psd, "
                         "x50_um): the powder, its feed and breakage");
    if ((rc = read_powder(s)) != 0)
        return rc;
    if (s->material_arg) {
        if (strcmp(s->material_arg, "fitted") == 0)
            s->fitted = 1;
        else if (strcmp(s->material_arg, "given") != 0)
            return cli_usage("--material: expected given or fitted, got '%s'",
                             s->material_arg);
    }
    return check_lists(s);
}

/* The first n conditions of a design made for mask (gap_vlab_design_mill
 * lays out each condition's observables together, in grid order). */
static void cut_conditions(struct gap_set *set, unsigned mask, int n)
{
    size_t per = 0;

    for (int o = 0; o < GAP_OBS_COUNT; o++)
        per += (mask >> o) & 1u;
    if ((size_t)n * per < set->n)
        set->n = (size_t)n * per;
}

int vlab_size_design(const struct vlab_size *s, const char *mill, unsigned mask,
                     const struct ms_time *time, struct gap_set *set)
{
    unsigned rest = mask & ~SIZE_MASK;
    int keep = rest != 0;
    char msg[256];

    if (!keep)
        rest = 1u << GAP_OBS_POWER;
    if (gap_vlab_design_mill(set, mill, rest, time, msg, sizeof msg) != MS_OK)
        return cli_usage("virtual-lab: %s", msg);
    if (s->conditions > 0)
        cut_conditions(set, rest, s->conditions);
    for (int o = GAP_OBS_X50; o <= GAP_OBS_PSD; o++) {
        if (!((mask >> o) & 1u) || !gap_observable_is_size(o))
            continue;
        if (gap_vlab_add_size(set, &s->powder, (enum gap_observable)o, s->times,
                              s->ntimes, s->sizes, s->nsizes, keep, msg,
                              sizeof msg) != MS_OK) {
            gap_set_cleanup(set);
            return cli_usage("virtual-lab: %s", msg);
        }
        keep = 1;
    }
    return 0;
}

void vlab_size_noise(const struct vlab_size *s, struct gap_vlab_noise *nz)
{
    nz->passing_rel = s->passing_rel;
    nz->passing_abs = s->passing_abs;
    nz->x50_rel = s->x50_rel;
}

void vlab_size_finish(const struct vlab_size *s, struct gap_set *set)
{
    if (s->fitted && set->has_powder)
        gap_vlab_material_fitted(set);
}

json_t *vlab_size_truth(const struct vlab_size *s, unsigned mask)
{
    if (!(mask & SIZE_MASK))
        return NULL;
    return json_pack("{s:s,s:o}", "source", s->fitted ? "fitted" : "given",
                     "powder", gap_json_powder_to(&s->powder));
}
