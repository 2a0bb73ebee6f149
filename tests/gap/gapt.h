/*
 * gapt.h — what the synthetic gap tests share (test_gap_method.c,
 * test_gap_compound.c): virtual-lab sets from the synthetic simulator
 * (synth.h), one or several hidden effects, their diagnosis and the
 * printing of a report. Static functions: each test includes it once.
 */
#ifndef MILLSIM_TEST_GAPT_H
#define MILLSIM_TEST_GAPT_H

#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "check.h"
#include "gap_int.h"
#include "millsim/gap/gap.h"
#include "synth.h"

static const struct ms_time short_time = {0.02, 0.1, 0.2, 0.2};

/* Virtual-lab set of effect e (params NULL = nominal). */
static void make_set(enum gap_effect e, const double *params, unsigned mask,
                     uint64_t seed, struct gap_set *set)
{
    char msg[256] = "";
    double p[GAP_PARAM_MAX];
    struct gap_plan plan;
    struct gap_vlab_noise nz;

    gap_effect_nominal(e, p);
    if (params)
        memcpy(p, params, sizeof p);
    if (mask == 0)
        mask = gap_vlab_default_observables(e);
    CHECK(gap_vlab_design(set, mask, &short_time, msg, sizeof msg) == MS_OK);
    CHECK(gap_vlab_plan(set, e, p, seed, NULL, &plan, msg, sizeof msg) ==
          MS_OK);
    struct ms_result *res = calloc(plan.n_runs, sizeof *res);
    for (size_t r = 0; r < plan.n_runs; r++)
        synth_run(&plan.runs[r].spec, &res[r]);
    gap_vlab_noise_defaults(&nz);
    CHECK(gap_vlab_fill(set, e, p, &plan, res, &nz, seed, msg, sizeof msg) ==
          MS_OK);
    if (msg[0])
        fprintf(stderr, "vlab: %s\n", msg);
    free(res);
    gap_plan_cleanup(&plan);
}

static int diagnose_opts(const struct gap_set *set, const struct gap_opts *oo,
                         struct gap_report *rep, size_t *n_runs)
{
    char msg[256] = "";
    struct gap_opts o = *oo;
    struct gap_plan plan;
    int rc;

    if (gap_set_validate(set, msg, sizeof msg) != MS_OK) {
        fprintf(stderr, "validate: %s\n", msg);
        return -1;
    }
    if (gap_plan_make(set, &o, &plan, msg, sizeof msg) != MS_OK) {
        fprintf(stderr, "plan: %s\n", msg);
        return -1;
    }
    struct ms_result *res = calloc(plan.n_runs, sizeof *res);
    for (size_t r = 0; r < plan.n_runs; r++)
        synth_run(&plan.runs[r].spec, &res[r]);
    rc = gap_diagnose(set, &o, &plan, res, rep, msg, sizeof msg) == MS_OK ? 0
                                                                          : -1;
    if (rc)
        fprintf(stderr, "diagnose: %s\n", msg);
    if (n_runs)
        *n_runs = plan.n_runs;
    free(res);
    gap_plan_cleanup(&plan);
    return rc;
}

static int diagnose(const struct gap_set *set, struct gap_report *rep,
                    size_t *n_runs)
{
    struct gap_opts o;
    gap_opts_defaults(&o);
    return diagnose_opts(set, &o, rep, n_runs);
}

static const struct gap_candidate *cand(const struct gap_report *r,
                                        enum gap_effect e)
{
    for (int i = 0; i < r->n_candidates; i++)
        if (r->cand[i].effect == e)
            return &r->cand[i];
    return NULL;
}

static void print_next(const struct gap_next *nx)
{
    for (int q = 0; q < nx->n_questions; q++) {
        const struct gap_question *g = &nx->q[q];
        fprintf(stderr, "    question %d (%s): %s", q,
                g->kind == GAP_Q_IDENTIFY ? "identify" : "leading",
                gap_effect_name(g->a.e[0]));
        for (int j = 1; j < g->a.n; j++)
            fprintf(stderr, "+%s", gap_effect_name(g->a.e[j]));
        fprintf(stderr,
                " vs %s: now %.1f after %.1f (settled at %.0f) weight %.3f\n",
                gap_effect_name(g->b.e[0]), g->now, g->after, g->threshold,
                g->weight);
    }
    for (int k = 0; k < nx->n; k++) {
        const struct gap_next_item *it = &nx->item[k];
        fprintf(stderr,
                "    next %d: %s at n %.0f d %.0f phi %.2f x%d dur %.0f "
                "sigma %.3g%s q%d alone %.1f cum %.1f cond %d%s\n",
                k + 1, gap_observable_name(it->observable), it->spec.speed_rpm,
                it->spec.media_diameter_mm, it->spec.filling_ratio,
                it->chambers, it->duration_s, it->sigma,
                it->sigma_assumed ? " (assumed)" : "", it->question,
                it->chi2_alone, it->chi2_cumulative, it->condition,
                it->dem_interpolated ? " (interpolated)" : "");
    }
    if (nx->runs.n_runs)
        fprintf(stderr, "    new DEM runs: %zu for %zu conditions\n",
                nx->runs.n_runs, nx->runs.n_conditions);
}

static void print_causes(const struct gap_report *r)
{
    for (int j = 0; j < r->n_causes; j++) {
        const struct gap_cause *c = &r->causes[j];
        fprintf(stderr, "    cause %d: %s", j, gap_effect_name(c->effect));
        for (int q = 0; q < c->n_params; q++)
            fprintf(stderr, " %s=%.4g+-%.2g",
                    gap_effect_param_name(c->effect, q), c->params[q],
                    c->param_stderr[q]);
        fprintf(stderr, " shrink+%.3f gain %.1f margin %.1f\n", c->shrink_added,
                c->holdout_gain, c->margin);
    }
    for (int j = 0; j < r->n_corr; j++)
        fprintf(stderr, "    corr %s.%s / %s.%s = %+.3f\n",
                gap_effect_name(r->corr[j].effect_a),
                gap_effect_param_name(r->corr[j].effect_a, r->corr[j].param_a),
                gap_effect_name(r->corr[j].effect_b),
                gap_effect_param_name(r->corr[j].effect_b, r->corr[j].param_b),
                r->corr[j].r);
    for (int j = 0; j < r->n_excluded; j++)
        fprintf(stderr, "    excluded %s: %s\n",
                gap_effect_name(r->excluded[j].effect), r->excluded[j].reason);
    fprintf(stderr, "    noise floor %.4f, shrink %.3f, explainable %.3f\n",
            r->noise_floor, r->shrink, r->shrink_explainable);
    print_next(&r->next);
}

static void print_report(const char *what, const struct gap_report *r)
{
    fprintf(stderr,
            "  %s: rms %.3f bias %.3f chi2 %.1f/%d sig %d cause %s loc %s "
            "shrink %.2f (%.3f -> %.3f)\n",
            what, r->rms_log, r->bias_log, r->chi2, r->dof, r->significant,
            r->cause >= 0 ? gap_effect_name((enum gap_effect)r->cause) : "none",
            gap_location_name(r->location), r->shrink, r->rms_before,
            r->rms_after);
    for (int i = 0; i < r->n_candidates; i++) {
        const struct gap_candidate *c = &r->cand[i];
        fprintf(stderr,
                "    %-22s p=(%.4g, %.4g) train %.4f hold %.4f chi2h %.1f "
                "score %.4f lambda %.1f id %d\n",
                gap_effect_name(c->effect), c->params[0], c->params[1],
                c->train_rms_log, c->holdout_rms_log, c->holdout_chi2, c->score,
                c->lambda, c->identifiable);
    }
    fprintf(stderr, "    %s\n", r->summary);
    print_causes(r);
}

#endif /* MILLSIM_TEST_GAPT_H */
