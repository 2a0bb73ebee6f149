/*
 * test_gap_json.c — the JSON of issue 14 (codec/gap_json.c,
 * codec/gap_json_next.c): the options max_causes and next round-trip and
 * are refused naming the field; a report of a compound cause carries
 * causes, correlations, exclusions, the noise floor and the next
 * experiments; next_experiments read back give the same measurements;
 * bad items are refused naming their path; a truth of two effects names
 * both. On the synthetic simulator (synth.h), no DEM.
 */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "check.h"
#include "gap_int.h"
#include "millsim/codec/gap_json.h"
#include "stats.h"
#include "synth.h"

static const struct ms_time short_time = {0.02, 0.1, 0.2, 0.2};

static void test_opts(void)
{
    struct gap_opts o, back;
    struct codec_error ce;
    json_t *j, *in;

    gap_opts_defaults(&o);
    o.max_causes = 2;
    o.next_budget = 7;
    o.next_new_conditions = 1;
    j = gap_json_opts_to(&o);
    CHECK(json_integer_value(json_object_get(j, "max_causes")) == 2);
    CHECK(gap_json_opts_from(j, &back, &ce) == 0);
    CHECK(back.max_causes == 2 && back.next_budget == 7 &&
          back.next_new_conditions == 1);
    json_decref(j);
    /* options without the new keys keep the defaults (stored before) */
    in = json_pack("{s:[]}", "friction_grid");
    CHECK(gap_json_opts_from(in, &back, &ce) == 0);
    CHECK(back.max_causes == 3 && back.next_budget == 4 &&
          back.next_new_conditions == 2);
    json_decref(in);
    struct {
        const char *text, *field;
    } bad[] = {
        {"{\"max_causes\": 4}", "options.max_causes"},
        {"{\"max_causes\": \"2\"}", "options.max_causes"},
        {"{\"next\": {\"budget\": 17}}", "options.next.budget"},
        {"{\"next\": {\"new_conditions\": -1}}", "options.next.new_conditions"},
        {"{\"next\": {\"size\": 1}}", "options.next.size"},
        {"{\"next\": 3}", "options.next"}};
    for (size_t k = 0; k < sizeof bad / sizeof bad[0]; k++) {
        json_error_t je;
        in = json_loads(bad[k].text, 0, &je);
        memset(&ce, 0, sizeof ce);
        CHECK(gap_json_opts_from(in, &back, &ce) == -1);
        if (strcmp(ce.field, bad[k].field) != 0)
            fprintf(stderr, "  %s: field '%s', want '%s'\n", bad[k].text,
                    ce.field, bad[k].field);
        CHECK_STREQ(ce.field, bad[k].field);
        json_decref(in);
    }
}

/* A drive + heat-loss set (power and series) diagnosed. */
static void diagnosed_k(struct gap_set *set, struct gap_report *rep, double k);

static void diagnosed(struct gap_set *set, struct gap_report *rep)
{
    diagnosed_k(set, rep, 1.0);
}

/* The same with both effects' parameters scaled by k. */
static void diagnosed_k(struct gap_set *set, struct gap_report *rep, double k)
{
    struct gap_truth t = {
        .n = 2, .effect = {GAP_EFFECT_DRIVE_LOSSES, GAP_EFFECT_HEAT_LOSS}};
    struct gap_plan plan;
    struct gap_opts o;
    struct gap_vlab_noise nz;
    char msg[256];

    gap_effect_nominal(t.effect[0], t.params[0]);
    gap_effect_nominal(t.effect[1], t.params[1]);
    for (int j = 0; j < 2; j++)
        for (int q = 0; q < gap_effect_n_params(t.effect[j]); q++)
            t.params[j][q] *= k;
    CHECK(gap_vlab_design(set,
                          (1u << GAP_OBS_POWER) | (1u << GAP_OBS_TEMPERATURE),
                          &short_time, msg, sizeof msg) == MS_OK);
    CHECK(gap_vlab_plan_truth(set, &t, 7, NULL, &plan, msg, sizeof msg) ==
          MS_OK);
    struct ms_result *res = calloc(plan.n_runs, sizeof *res);
    for (size_t r = 0; r < plan.n_runs; r++)
        synth_run(&plan.runs[r].spec, &res[r]);
    gap_vlab_noise_defaults(&nz);
    CHECK(gap_vlab_fill_truth(set, &t, &plan, res, &nz, 7, msg, sizeof msg) ==
          MS_OK);
    free(res);
    gap_plan_cleanup(&plan);
    gap_opts_defaults(&o);
    CHECK(gap_plan_make(set, &o, &plan, msg, sizeof msg) == MS_OK);
    res = calloc(plan.n_runs, sizeof *res);
    for (size_t r = 0; r < plan.n_runs; r++)
        synth_run(&plan.runs[r].spec, &res[r]);
    CHECK(gap_diagnose(set, &o, &plan, res, rep, msg, sizeof msg) == MS_OK);
    free(res);
    gap_plan_cleanup(&plan);
    /* the JSON truth of two effects names both */
    json_t *tj = gap_json_truth_multi_to(&t, 7, "x");
    CHECK_STREQ(json_string_value(json_object_get(tj, "effect")),
                "drive_losses+calorimetry_heat_loss");
    CHECK(json_array_size(json_object_get(tj, "effects")) == 2);
    json_decref(tj);
}

static void test_report(void)
{
    struct gap_set set;
    struct gap_report rep;
    struct gap_next back;
    struct codec_error ce;

    diagnosed(&set, &rep);
    json_t *j = gap_json_report_to(&rep);
    const json_t *causes = json_object_get(j, "causes");
    const json_t *h = json_object_get(j, "holdout");
    CHECK(json_array_size(causes) == 2);
    CHECK_STREQ(
        json_string_value(json_object_get(json_array_get(causes, 0), "effect")),
        json_string_value(json_object_get(j, "cause")));
    CHECK(json_array_size(json_object_get(j, "param_correlations")) ==
          (size_t)rep.n_corr);
    CHECK(json_is_array(json_object_get(j, "causes_excluded")));
    CHECK(json_is_real(json_object_get(h, "noise_floor")) &&
          json_is_real(json_object_get(h, "shrink_explainable")));
    CHECK(json_object_get(
              json_object_get(json_object_get(j, "where"), "dependence"),
              "speed_ratio") == NULL); /* not planetary */
    const json_t *items = json_object_get(j, "next_experiments");
    CHECK(json_array_size(items) == (size_t)rep.next.n && rep.next.n >= 1);
    CHECK(json_array_size(json_object_get(j, "next_questions")) ==
          (size_t)rep.next.n_questions);
    CHECK(gap_json_next_from(items, &back, &ce) == 0);
    CHECK(back.n == rep.next.n);
    for (int k = 0; k < back.n && k < rep.next.n; k++) {
        CHECK(back.item[k].observable == rep.next.item[k].observable);
        CHECK(back.item[k].chambers == rep.next.item[k].chambers);
        CHECK(gap_spec_equal(&back.item[k].spec, &rep.next.item[k].spec));
        if (back.item[k].observable == GAP_OBS_TEMPERATURE)
            CHECK(back.item[k].duration_s == rep.next.item[k].duration_s);
    }
    /* bad items name their path */
    json_t *bad = json_deep_copy(items);
    json_object_set_new(json_object_get(json_array_get(bad, 0), "conditions"),
                        "speed_rpm", json_real(-1.0));
    CHECK(gap_json_next_from(bad, &back, &ce) == -1);
    CHECK_STREQ(ce.field, "next_experiments[0].conditions.speed_rpm");
    json_decref(bad);
    bad = json_pack("[{s:s}]", "observable", "torque");
    CHECK(gap_json_next_from(bad, &back, &ce) == -1);
    CHECK_STREQ(ce.field, "next_experiments[0].observable");
    json_decref(bad);
    json_decref(j);
    gap_report_cleanup(&rep);
    gap_set_cleanup(&set);
}

/* sigma_level_rel: a virtual-lab series states its level uncertainty;
 * it round-trips through the set's JSON, and it is refused out of range
 * or on a scalar, naming the field. */
static void test_series_level(void)
{
    struct gap_set set, back;
    struct gap_report rep;
    struct codec_error ce;
    size_t ts = SIZE_MAX, pw = SIZE_MAX;

    diagnosed(&set, &rep);
    gap_report_cleanup(&rep);
    for (size_t i = 0; i < set.n; i++) {
        if (set.m[i].observable == GAP_OBS_TEMPERATURE && ts == SIZE_MAX)
            ts = i;
        if (set.m[i].observable == GAP_OBS_POWER && pw == SIZE_MAX)
            pw = i;
    }
    CHECK(ts != SIZE_MAX && pw != SIZE_MAX);
    if (ts == SIZE_MAX || pw == SIZE_MAX)
        goto out;
    /* the reality's DEM error, as its share of the heat */
    CHECK(set.m[ts].sigma_level_rel > 0.0 && set.m[ts].sigma_level_rel < 0.1);
    json_t *j = gap_json_set_to(&set);
    json_t *mj = json_array_get(json_object_get(j, "measurements"), ts);
    CHECK(json_real_value(json_object_get(mj, "sigma_level_rel")) ==
          set.m[ts].sigma_level_rel);
    CHECK(
        json_object_get(json_array_get(json_object_get(j, "measurements"), pw),
                        "sigma_level_rel") == NULL);
    CHECK(gap_json_set_from(j, &back, &ce) == 0);
    if (check_failures == 0) {
        CHECK(back.m[ts].sigma_level_rel == set.m[ts].sigma_level_rel);
        gap_set_cleanup(&back);
    }
    json_object_set_new(mj, "sigma_level_rel", json_real(1.5));
    memset(&ce, 0, sizeof ce);
    CHECK(gap_json_set_from(j, &back, &ce) == -1);
    CHECK(strstr(ce.message, "sigma_level_rel") != NULL ||
          strstr(ce.field, "sigma_level_rel") != NULL);
    json_object_del(mj, "sigma_level_rel");
    json_object_set_new(json_array_get(json_object_get(j, "measurements"), pw),
                        "sigma_level_rel", json_real(0.01));
    memset(&ce, 0, sizeof ce);
    CHECK(gap_json_set_from(j, &back, &ce) == -1);
    CHECK(strstr(ce.message, "only for a temperature_series") != NULL);
    json_decref(j);
out:
    gap_set_cleanup(&set);
}

/* The gap's p: the levels and the series' shapes tested apart, the
 * Bonferroni bound of the two (gap_diagnose.c, step 2), recomputed from
 * the report's own per-measurement levels; weak hidden effects are
 * significant through their levels where the test of all rows at once
 * (p 0.03 here) misses them. */
static void test_significance_split(void)
{
    struct gap_set set;
    struct gap_report rep;
    double c2l = 0.0;

    /* both effects at a tenth of their nominal strength: a gap of level
     * that the 30-odd shape rows of each series would dilute */
    diagnosed_k(&set, &rep, 0.1);
    for (size_t i = 0; i < rep.n; i++) {
        double z = rep.per[i].log_ratio / rep.per[i].sigma_log;
        c2l += z * z;
    }
    int dof_s = rep.dof - (int)rep.n;
    CHECK(dof_s > 0); /* the set has series */
    double pl = stats_chi2_sf(c2l, (int)rep.n);
    double ps = stats_chi2_sf(rep.chi2 - c2l, dof_s);
    double want = fmin(1.0, 2.0 * fmin(pl, ps));
    CHECK(fabs(rep.p_value - want) <= 1e-9 * fmax(want, 1e-300) ||
          rep.p_value == want);
    CHECK(rep.significant == (want < 1e-3));
    /* the effects are there: the split test sees them, one test of all
     * rows would not */
    CHECK(rep.significant);
    CHECK(stats_chi2_sf(rep.chi2, rep.dof) > 1e-3);
    gap_report_cleanup(&rep);
    gap_set_cleanup(&set);
}

/* Size observables (issue 22): a set with a powder, a psd and an x50
 * reads, writes and reads back the same; bad ones are refused naming the
 * field. */
#define SZ_COND                                                                \
    "\"conditions\": {\"mill\": \"emax\", \"speed_rpm\": 800, "                \
    "\"media_diameter_mm\": 10, \"filling_ratio\": 0.3}"
#define SZ_POWDER                                                              \
    "\"powder\": {\"mass_g\": 5, \"density_kg_m3\": 2700, "                    \
    "\"bulk_porosity\": 0.5, \"feed\": {\"sizes_um\": [100, 200, 400], "       \
    "\"passing\": [0, 0.3, 1]}, \"min_size_um\": 0.5}"
#define SZ_PSD(extra)                                                          \
    "{\"id\": \"s1\", \"observable\": \"psd\", " SZ_COND ", " extra "}"
#define SZ_OK_PSD                                                              \
    "\"t_s\": 300, \"sizes_um\": [10, 50, 100], \"passing\": [0.1, 0.4, "      \
    "0.7], \"sigma\": [0.01, 0.02, 0.02]"
#define SZ_X50                                                                 \
    "{\"id\": \"x1\", \"observable\": \"x50_um\", \"value\": 80, "             \
    "\"sigma\": 2, \"t_s\": 300, " SZ_COND "}"

static void test_size_set(void)
{
    const char *good =
        "{" SZ_POWDER ", \"measurements\": [" SZ_PSD(SZ_OK_PSD) ", " SZ_X50
                                                                "]}";
    struct {
        const char *text, *field;
    } bad[] = {
        {"{" SZ_POWDER ", \"measurements\": [" SZ_PSD(
             "\"sizes_um\": [10, 50], \"passing\": [0.1, 0.4], \"sigma\": "
             "[0.01, 0.02]") ", " SZ_X50 "]}",
         "measurements[0].t_s"},
        {"{" SZ_POWDER ", \"measurements\": [" SZ_PSD(
             "\"t_s\": 300, \"sizes_um\": [10, 50, 100], \"passing\": [0.1, "
             "0.4], \"sigma\": [0.01, 0.02, 0.02]") ", " SZ_X50 "]}",
         "measurements[0].passing"},
        {"{" SZ_POWDER ", \"measurements\": [" SZ_PSD(
             "\"t_s\": 300, \"sizes_um\": [10, 50, 100], \"passing\": [0.1, "
             "1.4, 0.7], \"sigma\": [0.01, 0.02, 0.02]") ", " SZ_X50 "]}",
         "measurements[0].passing[1]"},
        {"{" SZ_POWDER ", \"measurements\": [" SZ_PSD(
             "\"t_s\": 300, \"sizes_um\": [10, 5, 100], \"passing\": [0.1, "
             "0.4, 0.7], \"sigma\": [0.01, 0.02, 0.02]") ", " SZ_X50 "]}",
         "measurements[0].sizes_um[1]"},
        {"{\"measurements\": [" SZ_PSD(SZ_OK_PSD) ", " SZ_X50 "]}",
         "measurements[0].observable"},
        {"{" SZ_POWDER ", \"measurements\": [" SZ_PSD(
             SZ_OK_PSD) ", "
                        "{\"id\": \"x1\", \"observable\": \"x50_um\", "
                        "\"value\": 80, "
                        "\"sigma\": 2, " SZ_COND "}]}",
         "measurements[1].t_s"},
        {"{" SZ_POWDER ", \"measurements\": [" SZ_PSD(
             SZ_OK_PSD) ", "
                        "{\"id\": \"p1\", \"observable\": \"power_w\", "
                        "\"value\": 80, "
                        "\"sigma\": 2, \"sizes_um\": [1, 2], " SZ_COND "}]}",
         "measurements[1].sizes_um"},
        {"{\"powder\": {\"mass_g\": 5}, \"measurements\": [" SZ_PSD(
             SZ_OK_PSD) ", " SZ_X50 "]}",
         "powder.density_kg_m3"},
    };
    struct gap_set set, back;
    struct codec_error ce;
    json_error_t je;
    json_t *in = json_loads(good, 0, &je), *out;

    CHECK(in != NULL);
    memset(&ce, 0, sizeof ce);
    CHECK(gap_json_set_from(in, &set, &ce) == 0);
    if (ce.field[0])
        fprintf(stderr, "  good set: %s: %s\n", ce.field, ce.message);
    json_decref(in);
    CHECK(set.has_powder && set.n == 2);
    CHECK(set.m[0].observable == GAP_OBS_PSD && set.m[0].n_sizes == 3 &&
          set.m[0].t_grind_s == 300.0 && set.m[0].passing[2] == 0.7 &&
          set.m[0].sigma_passing[1] == 0.02);
    CHECK(set.m[1].observable == GAP_OBS_X50 && set.m[1].value == 80.0 &&
          set.m[1].t_grind_s == 300.0);
    CHECK(isnan(set.powder.breakage.f_mat_kg_per_j_m)); /* to be fitted */
    out = gap_json_set_to(&set);
    CHECK(gap_json_set_from(out, &back, &ce) == 0);
    json_decref(out);
    CHECK(back.has_powder && back.n == 2 && back.m[0].n_sizes == 3 &&
          back.m[0].passing[1] == 0.4 && back.m[1].t_grind_s == 300.0 &&
          back.powder.n_feed == 3 && back.powder.feed_passing[1] == 0.3);
    gap_set_cleanup(&back);
    gap_set_cleanup(&set);
    for (size_t k = 0; k < sizeof bad / sizeof bad[0]; k++) {
        in = json_loads(bad[k].text, 0, &je);
        CHECK(in != NULL);
        memset(&ce, 0, sizeof ce);
        CHECK(gap_json_set_from(in, &set, &ce) == -1);
        if (strcmp(ce.field, bad[k].field) != 0)
            fprintf(stderr, "  bad %zu: field '%s' (%s), want '%s'\n", k,
                    ce.field, ce.message, bad[k].field);
        CHECK(strcmp(ce.field, bad[k].field) == 0);
        json_decref(in);
    }
}

int main(void)
{
    RUN(test_opts);
    RUN(test_report);
    RUN(test_series_level);
    RUN(test_significance_split);
    RUN(test_size_set);
    return check_report();
}
