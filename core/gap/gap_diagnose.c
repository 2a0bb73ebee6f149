/*
 * gap_diagnose.c — the sim-to-real gap diagnosis (gap.h: gap_diagnose,
 * gap_report_cleanup; issue 5). The residuals and fits it uses are in
 * gap_model.c, the effects in gap_effects.c, the plan in gap_plan.c.
 *
 * DESIGN
 *
 * 1. Counterparts and residuals (gap_model.c): every measurement is
 *    compared with the DEM of its condition in log space, a series by the
 *    level and shape of its rise; chi^2 is the sum of the squared
 *    standardised residuals.
 *
 * 2. The gap: chi^2 of the raw DEM, `significant` = p < GAP_ALPHA. The
 *    chi^2 splits into the levels (one row per measurement: the gap at
 *    its condition) and the shapes of the series (the readings about
 *    their level); each part is tested by its chi^2 survival
 *    (stats_chi2_sf) and p = min(1, 2 min(p_level, p_shape)), the
 *    Bonferroni bound for the union of the two tests (Lehmann and Romano,
 *    Testing Statistical Hypotheses, 3rd ed., §9.1: the level stays at
 *    most GAP_ALPHA). A single test of all rows loses power as a long
 *    series adds dozens of shape rows that carry no gap of level (the
 *    noncentral chi^2 at a fixed noncentrality flattens with its degrees
 *    of freedom). Without a series, p is the levels' alone. rms_log the
 *    RMS of the measurements' error_log, bias_log the weighted mean of
 *    their levels.
 *
 * 3. Where: weighted least squares of the levels on [1, ln n, ln d, phi,
 *    ln chambers] and, for the planetary mill, the speed ratio and ln sun
 *    radius (slopes with standard errors scaled by the reduced
 *    chi^2 when > 1), and the slope in time within the temperature series
 *    (series_time_slope). The location is that of the cause:
 *    outside_chamber (drive losses), measurement (calorimetry),
 *    inside_chamber (friction, damping), none.
 *
 * 4. Candidates: each effect of the registry (gap_effects.c) is fitted
 *    (gap_fit_effect) on the training measurements of each fold and scored
 *    on the fold's held-out ones. Folds: the set's holdout flags, else
 *    leave-one-group-out over speed and over media size (every
 *    measurement is held out once per variable), else leave one out.
 *    score = held-out RMS x (1 + GAP_PENALTY x parameters).
 *
 * 5. Identifiability: the effect at its nominal strength is turned into
 *    pseudo-data with the set's own uncertainties, and the null model is
 *    fitted to them; its chi^2 (lambda, less the expected contribution of
 *    the DEM noise in a re-run signature) is how well the observables could
 *    tell the effect from a plain factor. lambda < GAP_LAMBDA_MIN ->
 *    identifiable: false, a note naming the observable that would show it,
 *    and never the cause.
 *
 * 6. Cause: none unless the gap is significant; otherwise the best
 *    identifiable candidate, provided it beats the null model's held-out
 *    chi^2 by GAP_CAUSE_DCHI2 (else the null model, if it beats the raw
 *    DEM).
 *
 * 7. Compound cause (gap_select.c): stepwise selection of identifiable
 *    effects, each kept only if the held-out chi^2 of the joint fit,
 *    scaled by the dispersion the fit leaves, falls by the chi^2 quantile
 *    of its parameters and the penalised held-out score falls too.
 *
 * 8. Shrink = 1 - after / before, the held-out RMS of the compound cause
 *    over that of the raw DEM; the noise floor is the held-out RMS the
 *    stated uncertainties alone would leave (gap_mres.floor2), and the
 *    explainable shrink 1 - (after^2 - floor^2) / (before^2 - floor^2).
 *
 * 9. Next experiments (gap_next.c): the measurements that would settle
 *    the open questions.
 *
 * gap_diagnose runs these as named steps over one working record (struct
 * gap_work, gap_int.h), each step reading what the ones before it wrote.
 *
 * Invariants: nothing here knows which effect a set was made with (the
 * virtual lab's truth never enters this file); the only effect named is
 * the null model, GAP_EFFECT_SCALE_FACTOR; the report is written to *out
 * only on success, and every number in it repeats bit for bit for the
 * same set, plan and results.
 */
#include "gap_int.h"

#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "stats.h"

#define GAP_ALPHA 1e-3 /* significance of the gap */

/* ------------------------------------------------------------ folds */

/* Build the folds: the set's flags (*given = 1, one fold), else
 * leave-one-group-out over speed and over media size, else (one speed,
 * one size) leave one measurement out; at most max_folds. Returns the
 * number of folds (0 on no memory). */
static int make_folds(const struct gap_set *set, struct gap_fold *folds,
                      int max_folds, int *given)
{
    size_t n = set->n;
    int nf = 0, any = 0;

    for (size_t i = 0; i < n; i++)
        any |= set->m[i].holdout == 1;
    *given = any;
    if (any) {
        folds[0].train = calloc(n, 1);
        folds[0].test = calloc(n, 1);
        if (!folds[0].train || !folds[0].test)
            return 0;
        for (size_t i = 0; i < n; i++) {
            folds[0].test[i] = set->m[i].holdout == 1;
            folds[0].train[i] = set->m[i].holdout != 1;
        }
        return 1;
    }
    for (int var = 0; var < 2; var++) {
        double vals[GAP_MEAS_MAX];
        int nv = 0;
        for (size_t i = 0; i < n; i++) {
            double v = var == 0 ? set->m[i].spec.speed_rpm
                                : set->m[i].spec.media_diameter_mm;
            int k = 0;
            while (k < nv && fabs(vals[k] - v) > 1e-9)
                k++;
            if (k == nv)
                vals[nv++] = v;
        }
        if (nv < 2)
            continue;
        for (int k = 0; k < nv && nf < max_folds; k++) {
            folds[nf].train = calloc(n, 1);
            folds[nf].test = calloc(n, 1);
            if (!folds[nf].train || !folds[nf].test)
                return 0;
            for (size_t i = 0; i < n; i++) {
                double v = var == 0 ? set->m[i].spec.speed_rpm
                                    : set->m[i].spec.media_diameter_mm;
                folds[nf].test[i] = fabs(v - vals[k]) <= 1e-9;
                folds[nf].train[i] = !folds[nf].test[i];
            }
            nf++;
        }
    }
    if (nf == 0) { /* one speed, one size: leave one measurement out */
        for (size_t j = 0; j < n && nf < max_folds; j++) {
            folds[nf].train = calloc(n, 1);
            folds[nf].test = calloc(n, 1);
            if (!folds[nf].train || !folds[nf].test)
                return 0;
            for (size_t i = 0; i < n; i++) {
                folds[nf].test[i] = i == j;
                folds[nf].train[i] = i != j;
            }
            nf++;
        }
    }
    return nf;
}

/* ----------------------------------------------------------- report */

static void write_summary(struct gap_report *rep)
{
    const char *dirs[GAP_DEP_N] = {"speed",         "media size",  "filling",
                                   "chamber count", "speed ratio", "sun radius",
                                   "time"};
    char deps[256] = "";
    size_t used = 0;
    double pct = 100.0 * (exp(rep->bias_log) - 1.0);

    for (int k = 0; k < GAP_DEP_N; k++) {
        const struct gap_slope *s = &rep->dep[k];
        if (!isfinite(s->slope) || !isfinite(s->stderr_) ||
            fabs(s->slope) < 3.0 * s->stderr_)
            continue;
        int w = snprintf(deps + used, sizeof deps - used, "%s%s with %s",
                         used ? ", " : "", s->slope > 0 ? "grows" : "falls",
                         dirs[k]);
        if (w > 0 && (size_t)w < sizeof deps - used)
            used += (size_t)w;
    }
    if (!rep->significant) {
        snprintf(rep->summary, sizeof rep->summary,
                 "No significant gap: the measurements agree with the "
                 "simulation within their combined uncertainty (chi2 %.1f "
                 "for %d degrees of freedom).",
                 rep->chi2, rep->dof);
        return;
    }
    const char *where = "";
    switch (rep->location) {
    case GAP_LOC_OUTSIDE:
        where = "it lies outside the chamber, in a loss that depends on "
                "speed only";
        break;
    case GAP_LOC_MEASUREMENT:
        where = "it lies in the measurement (the heat balance or the "
                "sizing instrument), not in the mill";
        break;
    case GAP_LOC_INSIDE:
        where = "it lies inside the chamber, in the contact behaviour of "
                "the media";
        break;
    case GAP_LOC_MATERIAL:
        where = "it lies in the material, in how the powder breaks";
        break;
    case GAP_LOC_NONE:
        where = rep->cause == GAP_EFFECT_SCALE_FACTOR
                    ? "a uniform factor explains it and no effect of the "
                      "library can be singled out"
                    : "no candidate effect explains it";
        break;
    }
    snprintf(
        rep->summary, sizeof rep->summary,
        "The measurements are %.0f %% %s the simulation on average%s%s; "
        "%s%s%s.",
        fabs(pct), pct >= 0 ? "above" : "below", used ? " and the gap " : "",
        deps, where, rep->cause >= 0 ? " (" : "",
        rep->cause >= 0 ? gap_effect_name((enum gap_effect)rep->cause) : "");
    if (rep->cause >= 0) {
        size_t l = strlen(rep->summary);
        if (l >= 1 && l + 1 < sizeof rep->summary) {
            rep->summary[l - 1] = ')';
            rep->summary[l] = '.';
            rep->summary[l + 1] = '\0';
        }
    }
}

static int cmp_score(const void *a, const void *b)
{
    const struct gap_candidate *x = a, *y = b;
    if (x->identifiable != y->identifiable)
        return y->identifiable - x->identifiable;
    if (x->score < y->score)
        return -1;
    if (x->score > y->score)
        return 1;
    return (int)x->effect - (int)y->effect;
}

/* ------------------------------------------------------------ where */

/*
 * Time dependence of the gap within the temperature series: weighted least
 * squares of every used reading's log ratio r_j = ln(rise_j / rise_sim,j)
 * on t_j - t_bar (t_bar the series' weighted mean time), each series with
 * its own intercept, weights 1 / sigma_j^2 (meas_resid): the pooled
 * within-group slope of an analysis of covariance, slope = S_tr / S_tt
 * over the within-series sums, stderr = sqrt(1 / S_tt) (Montgomery, Design
 * and Analysis of Experiments, 8th ed., §15.3). A calorimeter
 * losing heat gives a negative slope (the measured rise falls behind);
 * a power error alone gives none. stderr is scaled by the reduced chi^2
 * when > 1. NAN without two series points.
 */
static void series_time_slope(const struct gap_ctx *c,
                              const struct gap_state *s, struct gap_slope *out)
{
    double sxx = 0.0, sxy = 0.0, syy = 0.0;
    size_t npts = 0, nser = 0;
    struct gap_mres r;

    out->slope = out->stderr_ = NAN;
    for (size_t i = 0; i < c->set->n; i++) {
        const struct gap_measurement *m = &c->set->m[i];
        double sw = 0.0, st = 0.0, sr = 0.0, stt = 0.0, str = 0.0, srr = 0.0;
        size_t k = 1, np = 0;
        if (m->observable != GAP_OBS_TEMPERATURE)
            continue;
        gap_meas_resid(c, i, s, c->z, &r);
        /* meas_resid leaves z[1..] standardised about the level: (r_j -
         * level) / sigma_j, in the order of the used readings. */
        for (size_t j = 0; j < m->n_points; j++) {
            if (!gap_series_point_used(m, j))
                continue;
            double rise = m->temperature_c[j] - m->temperature_c[0];
            double sg = sqrt(2.0) * m->sigma_c / rise;
            double w = 1.0 / (sg * sg), t = m->t_s[j];
            double rj = c->z[k++] * sg; /* r_j - level */
            sw += w;
            st += w * t;
            sr += w * rj;
            stt += w * t * t;
            str += w * t * rj;
            srr += w * rj * rj;
            np++;
        }
        if (np < 2)
            continue;
        /* sums about the series' own weighted means */
        sxx += stt - st * st / sw;
        sxy += str - st * sr / sw;
        syy += srr - sr * sr / sw;
        npts += np;
        nser++;
    }
    if (nser == 0 || !(sxx > 0.0))
        return;
    out->slope = sxy / sxx;
    double chi = syy - sxy * sxy / sxx;
    size_t dof = npts > nser + 1 ? npts - nser - 1 : 0;
    double sc = dof > 0 ? fmax(1.0, chi / (double)dof) : 1.0;
    out->stderr_ = sqrt(sc / sxx);
}

/* -------------------------------------------------------- diagnose */

/* Allocate the record's arrays for set and plan (zeroed, `all` set).
 * MS_ENOMEM leaves what was allocated for diag_free. */
static ms_err diag_init(struct gap_work *d, const struct gap_set *set,
                        const struct gap_opts *o, const struct gap_plan *plan)
{
    size_t n = set->n;

    memset(d, 0, sizeof *d);
    d->set = set;
    d->opts = o;
    d->plan = plan;
    d->n = n;
    d->conds = calloc(plan->n_conditions, sizeof *d->conds);
    d->all = malloc(n);
    d->c.pred = calloc(GAP_SERIES_MAX, sizeof *d->c.pred);
    d->c.z = calloc(2 * GAP_SERIES_MAX + 2, sizeof *d->c.z);
    d->raw_err = calloc(n, sizeof *d->raw_err);
    d->hb = calloc(n, sizeof *d->hb);
    d->hcount = calloc(n, sizeof *d->hcount);
    d->cand_after = calloc((size_t)GAP_EFFECT_COUNT * n, sizeof(double));
    d->cause_after = calloc(n, sizeof *d->cause_after);
    d->rep.per = calloc(n, sizeof *d->rep.per);
    if (!d->conds || !d->all || !d->c.pred || !d->c.z || !d->raw_err ||
        !d->hb || !d->hcount || !d->cand_after || !d->cause_after ||
        !d->rep.per)
        return MS_ENOMEM;
    memset(d->all, 1, n);
    d->c.set = set;
    d->c.conds = d->conds;
    d->c.mc = plan->meas_condition;
    gap_state_neutral(&d->neutral);
    return MS_OK;
}

/* NULL-safe for every array; frees what diag_init allocated. */
static void diag_free(struct gap_work *d)
{
    for (int f = 0; f < GAP_FOLDS_MAX; f++) {
        free(d->folds[f].train);
        free(d->folds[f].test);
    }
    free(d->rep.per);
    if (d->conds)
        gap_size_cache_free(d->conds, d->plan->n_conditions);
    free(d->conds);
    free(d->all);
    free(d->c.pred);
    free(d->c.z);
    free(d->raw_err);
    free(d->hb);
    free(d->hcount);
    free(d->cand_after);
    free(d->cause_after);
    gap_next_cleanup(&d->rep.next);
}

/* Step 0: the conditions from the plan's results (gap_conds_load), their
 * re-run signatures smoothed; rep.sim_se_scale and rep.smoothed. */
static ms_err load_conditions(struct gap_work *d, const struct gap_opts *o,
                              const struct ms_result *results, char *msg,
                              size_t msglen)
{
    size_t nc = d->plan->n_conditions;
    ms_err err = gap_conds_load(d->plan, results, o, d->conds,
                                d->rep.sim_se_scale, msg, msglen);

    if (err != MS_OK)
        return err;
    gap_smooth_axis(d->conds, nc, 0);
    gap_smooth_axis(d->conds, nc, 1);
    for (size_t i = 0; i < nc; i++) {
        const struct gap_cond *cd = &d->conds[i];
        d->rep.smoothed[0] |= cd->fric.lev[0] < 1.0 || cd->fric.lev[1] < 1.0;
        d->rep.smoothed[1] |= cd->rest.lev[0] < 1.0 || cd->rest.lev[1] < 1.0;
    }
    return MS_OK;
}

/* Step 0b: the size observables' spectra and material (gap_size.c);
 * nothing for a set without size measurements. */
static ms_err size_material(struct gap_work *d, struct gap_set *own,
                            const struct ms_result *results, char *msg,
                            size_t msglen)
{
    unsigned char *train;
    ms_err err;

    d->rep.material = 0;
    d->rep.f_mat_kg_per_j_m = d->rep.x_wmin_j_m_per_kg = NAN;
    d->rep.f_mat_stderr = d->rep.x_wmin_stderr = NAN;
    d->rep.material_correlation = NAN;
    if (!gap_set_has_size(own))
        return MS_OK;
    err = gap_size_conds(own, d->plan, results, d->conds, msg, msglen);
    if (err != MS_OK)
        return err;
    train = malloc(d->n);
    if (train == NULL)
        return MS_ENOMEM;
    for (size_t i = 0; i < d->n; i++)
        train[i] = own->m[i].holdout != 1;
    err = gap_size_material(own, d->conds, d->plan->meas_condition, train,
                            &d->rep, msg, msglen);
    free(train);
    return err;
}

/* Step 1 (DESIGN 2): the raw gap. rep.per[] (holdout fields NAN), chi2,
 * dof, rms_log, bias_log, p_value, significant; raw_err[]. */
static void raw_gap(struct gap_work *d)
{
    struct gap_report *rep = &d->rep;
    double *z = d->c.z;
    double sum_e2 = 0.0, sum_wl = 0.0, sum_w = 0.0, chi2_level = 0.0;

    rep->n = d->n;
    for (size_t i = 0; i < d->n; i++) {
        struct gap_mres r;
        size_t nz = gap_meas_resid(&d->c, i, &d->neutral, z, &r);
        struct gap_meas_report *pm = &rep->per[i];
        memcpy(pm->id, d->set->m[i].id, GAP_ID_MAX);
        pm->observable = d->set->m[i].observable;
        pm->measured = r.measured;
        pm->simulated = r.simulated;
        pm->log_ratio = r.level;
        pm->sigma_log = r.sigma_log;
        pm->error_log = r.error_log;
        pm->holdout_before = NAN;
        pm->holdout_after = NAN;
        d->raw_err[i] = r.error_log;
        for (size_t j = 0; j < nz; j++)
            rep->chi2 += z[j] * z[j];
        rep->dof += (int)nz;
        chi2_level += z[0] * z[0]; /* the level row (file top, 2) */
        sum_e2 += r.error_log * r.error_log;
        sum_wl += r.level / (r.sigma_log * r.sigma_log);
        sum_w += 1.0 / (r.sigma_log * r.sigma_log);
    }
    rep->rms_log = sqrt(sum_e2 / (double)d->n);
    rep->bias_log = sum_wl / sum_w;
    int dof_shape = rep->dof - (int)d->n;
    double p_level = stats_chi2_sf(chi2_level, (int)d->n);
    if (dof_shape > 0) {
        double p_shape = stats_chi2_sf(rep->chi2 - chi2_level, dof_shape);
        rep->p_value = fmin(1.0, 2.0 * fmin(p_level, p_shape));
    } else {
        rep->p_value = p_level;
    }
    rep->significant = rep->p_value < GAP_ALPHA;
}

/* Step 2 (DESIGN 3): where. rep.dep[]: the levels' joint dependence on
 * ln n, ln d, phi, ln chambers and, on the planetary mill, the speed ratio
 * and ln sun radius (NAN where a variable does not vary, is not finite for
 * every measurement or the fit is singular), and the slope in time of the
 * series; rep.planetary. Needs
 * rep.per[] (raw_gap). MS_ENOMEM or MS_OK. */
static ms_err where_dependence(struct gap_work *d)
{
    enum { NV = GAP_DEP_TIME };
    struct gap_report *rep = &d->rep;
    size_t n = d->n, k = 1;
    double x[GAP_MEAS_MAX * (NV + 1)], y[GAP_MEAS_MAX], w[GAP_MEAS_MAX];
    double beta[NV + 1], cov[(NV + 1) * (NV + 1)];
    double mean[NV] = {0.0}, *vals = malloc(n * NV * sizeof *vals);
    int use[NV];

    if (vals == NULL)
        return MS_ENOMEM;
    for (size_t i = 0; i < n; i++) {
        const struct gap_cond *cd = &d->conds[d->plan->meas_condition[i]];
        double *v = &vals[i * NV];
        v[GAP_DEP_SPEED] = log(cd->n_rpm);
        v[GAP_DEP_MEDIA] = log(cd->d_mm);
        v[GAP_DEP_FILLING] = cd->phi;
        v[GAP_DEP_CHAMBERS] = log((double)d->set->m[i].chambers);
        /* planetary: NAN on a mill without a jar spin (never used then) */
        v[GAP_DEP_SPEED_RATIO] = d->set->m[i].spec.speed_ratio;
        v[GAP_DEP_SUN_RADIUS] = log(d->set->m[i].spec.sun_radius_mm);
        rep->planetary |= isfinite(v[GAP_DEP_SPEED_RATIO]);
        for (int q = 0; q < NV; q++)
            mean[q] += v[q] / (double)n;
    }
    for (int q = 0; q < GAP_DEP_N; q++) {
        rep->dep[q].slope = NAN;
        rep->dep[q].stderr_ = NAN;
    }
    for (int q = 0; q < NV; q++) {
        double lo = INFINITY, hi = -INFINITY;
        int finite = 1;
        for (size_t i = 0; i < n; i++) {
            lo = fmin(lo, vals[i * NV + q]);
            hi = fmax(hi, vals[i * NV + q]);
            finite &= isfinite(vals[i * NV + q]);
        }
        use[q] = finite && hi - lo > 1e-9;
        k += (size_t)use[q];
    }
    for (size_t i = 0; i < n; i++) {
        size_t col = 0;
        x[i * k + col++] = 1.0;
        for (int q = 0; q < NV; q++)
            if (use[q])
                x[i * k + col++] = vals[i * NV + q] - mean[q];
        y[i] = rep->per[i].log_ratio;
        w[i] = 1.0 / (rep->per[i].sigma_log * rep->per[i].sigma_log);
    }
    free(vals);
    if (n > k && stats_wls(n, k, x, y, w, beta, cov) == 0) {
        double chi = 0.0;
        for (size_t i = 0; i < n; i++) {
            double f = 0.0;
            for (size_t j = 0; j < k; j++)
                f += x[i * k + j] * beta[j];
            chi += w[i] * (y[i] - f) * (y[i] - f);
        }
        double sc = fmax(1.0, chi / (double)(n - k));
        size_t col = 1;
        for (int q = 0; q < NV; q++)
            if (use[q]) {
                rep->dep[q].slope = beta[col];
                rep->dep[q].stderr_ = sqrt(sc * cov[col * k + col]);
                col++;
            }
    }
    series_time_slope(&d->c, &d->neutral, &rep->dep[GAP_DEP_TIME]);
    return MS_OK;
}

/* Step 3 (DESIGN 4): the folds and the raw DEM on them: rep.holdout_given,
 * n_folds, rms_before; hb[], hcount[], raw_hchi2. MS_ENOMEM, or
 * MS_EINVAL when no measurement is held out. */
static ms_err holdout_raw(struct gap_work *d, char *msg, size_t msglen)
{
    double *z = d->c.z, raw_h2 = 0.0, floor2 = 0.0;
    size_t raw_hn = 0;

    d->nf = make_folds(d->set, d->folds, GAP_FOLDS_MAX, &d->given);
    if (d->nf == 0)
        return MS_ENOMEM;
    d->rep.holdout_given = d->given;
    d->rep.n_folds = d->nf;
    for (int f = 0; f < d->nf; f++)
        for (size_t i = 0; i < d->n; i++)
            if (d->folds[f].test[i]) {
                struct gap_mres r;
                struct gap_ctx cx = d->c;
                cx.wmask = d->folds[f].test; /* its own rows (gap_white.c) */
                size_t nz = gap_meas_resid(&cx, i, &d->neutral, z, &r);
                for (size_t j = 0; j < nz; j++)
                    d->raw_hchi2 += z[j] * z[j];
                floor2 += r.floor2;
                raw_h2 += d->raw_err[i] * d->raw_err[i];
                raw_hn++;
                d->hb[i] += d->raw_err[i] * d->raw_err[i];
                d->hcount[i]++;
            }
    if (raw_hn == 0) {
        snprintf(msg, msglen, "holdout: no measurement is held out");
        return MS_EINVAL;
    }
    d->rep.rms_before = sqrt(raw_h2 / (double)raw_hn);
    d->rep.noise_floor = sqrt(floor2 / (double)raw_hn);
    return MS_OK;
}

/* The error_log RMS of state s over the measurements with mask[i] set
 * (NAN when none). */
static double rms_on(struct gap_work *d, const struct gap_state *s,
                     const unsigned char *mask)
{
    double s2 = 0.0;
    size_t cnt = 0;

    for (size_t i = 0; i < d->n; i++)
        if (mask[i]) {
            struct gap_mres r;
            gap_meas_resid(&d->c, i, s, d->c.z, &r);
            s2 += r.error_log * r.error_log;
            cnt++;
        }
    return cnt ? sqrt(s2 / (double)cnt) : NAN;
}

/* Step 4 (DESIGN 4): candidate e fitted and scored on the folds into *cd
 * (parameters from all training data; train, held-out RMS and chi^2,
 * score); its held-out errors into cand_after. Returns 0, or -1 when the
 * effect has an empty search box (not evaluated; *cd says so). */
static int candidate_fit(struct gap_work *d, enum gap_effect e,
                         struct gap_candidate *cd)
{
    struct gap_bounds b;
    struct gap_fit fall;
    struct gap_state s;
    unsigned char *train_all = d->given ? d->folds[0].train : d->all;
    double h2 = 0.0, hchi2 = 0.0, *z = d->c.z;
    size_t hn = 0;

    gap_effect_bounds(d->set, d->conds, d->plan->n_conditions, e, &b);
    *cd = (struct gap_candidate){.effect = e, .n_params = b.n};
    for (int k = 0; k < GAP_PARAM_MAX; k++) {
        cd->params[k] = NAN;
        cd->param_stderr[k] = NAN;
    }
    if (gap_bounds_empty(&b)) {
        /* No re-runs to interpolate in: nothing to fit. */
        cd->train_rms_log = NAN;
        cd->holdout_rms_log = NAN;
        cd->holdout_chi2 = NAN;
        cd->score = INFINITY;
        cd->lambda = 0.0;
        cd->identifiable = 0;
        snprintf(cd->note, sizeof cd->note,
                 "Not evaluated: the plan has no DEM re-runs for it.");
        return -1;
    }
    gap_fit_effect(&d->c, e, &b, train_all, &fall);
    for (int k = 0; k < b.n; k++) {
        cd->params[k] = fall.p[k];
        cd->param_stderr[k] = fall.se[k];
    }
    gap_effect_state(e, fall.p, &s);
    cd->train_rms_log = rms_on(d, &s, train_all);
    for (int f = 0; f < d->nf; f++) {
        struct gap_fit ff;
        if (d->given)
            ff = fall;
        else
            gap_fit_effect(&d->c, e, &b, d->folds[f].train, &ff);
        gap_effect_state(e, ff.p, &s);
        struct gap_ctx cx = d->c;
        cx.wmask = d->folds[f].test; /* its own rows (gap_white.c) */
        for (size_t i = 0; i < d->n; i++) {
            if (!d->folds[f].test[i])
                continue;
            struct gap_mres r;
            size_t nz = gap_meas_resid(&cx, i, &s, z, &r);
            for (size_t j = 0; j < nz; j++)
                hchi2 += z[j] * z[j];
            h2 += r.error_log * r.error_log;
            hn++;
            d->cand_after[(size_t)e * d->n + i] += r.error_log * r.error_log;
        }
    }
    cd->holdout_rms_log = sqrt(h2 / (double)hn);
    cd->holdout_chi2 = hchi2;
    cd->score = cd->holdout_rms_log * (1.0 + GAP_PENALTY * b.n);
    return 0;
}

/* Step 5 (DESIGN 5): lambda, identifiable and the note of a fitted
 * candidate; the null model is identifiable by definition. */
static void candidate_identify(struct gap_work *d, struct gap_candidate *cd)
{
    enum gap_effect e = cd->effect;

    if (e == GAP_EFFECT_SCALE_FACTOR) {
        cd->lambda = NAN;
        cd->identifiable = 1;
        snprintf(cd->note, sizeof cd->note,
                 "The null model: one constant on every observable.");
        return;
    }
    struct gap_combo a = {.n = 1, .e = {e}};
    struct gap_combo null = {.n = 1, .e = {GAP_EFFECT_SCALE_FACTOR}};
    struct gap_bounds b;
    double p[GAP_PARAM_MAX] = {0.0, 0.0};
    /* The nominal strength, clamped into the search box. */
    gap_effect_bounds(d->set, d->conds, d->plan->n_conditions, e, &b);
    gap_effect_nominal(e, p);
    for (int k = 0; k < b.n; k++)
        p[k] = fmin(b.hi[k], fmax(b.lo[k], p[k]));
    cd->lambda = gap_separation(&d->c, d->conds, d->plan->n_conditions, &a, p,
                                &null, NULL);
    cd->identifiable = cd->lambda >= GAP_LAMBDA_MIN;
    if (d->rep.material == 2 && gap_effect_get(e)->needs != 0) {
        /* The material was fitted: an effect it can absorb is no more
         * identifiable than the material is known (docs/gap.md). */
        struct gap_state s;
        gap_effect_state(e, p, &s);
        double lam = gap_size_material_absorbs(&d->c, &s);
        if (!(lam >= GAP_LAMBDA_MIN)) {
            cd->lambda = fmin(cd->lambda, isfinite(lam) ? lam : 0.0);
            cd->identifiable = 0;
            snprintf(cd->note, sizeof cd->note,
                     "Not identifiable from size data with the material "
                     "fitted: a refit of f_mat and x W_min absorbs it "
                     "(chi2 %.1f < %.0f); %s.",
                     lam, GAP_LAMBDA_MIN, gap_effect_get(e)->hint);
            return;
        }
    }
    if (cd->identifiable)
        snprintf(cd->note, sizeof cd->note,
                 "Distinguishable from a plain factor (lambda %.0f).",
                 cd->lambda);
    else
        snprintf(cd->note, sizeof cd->note,
                 "Not identifiable with these observables: within "
                 "their noise it looks like a plain factor (lambda "
                 "%.1f < %.0f); %s.",
                 cd->lambda, GAP_LAMBDA_MIN, gap_effect_get(e)->hint);
}

/* Step 6 (DESIGN 6): rep.cause (-1: none) and rep.location from the
 * candidates, still in effect order (rep.cand[e] is effect e). */
static void choose_cause(struct gap_work *d)
{
    struct gap_report *rep = &d->rep;
    const struct gap_candidate *null = &rep->cand[GAP_EFFECT_SCALE_FACTOR];
    int best = -1;

    rep->cause = -1;
    if (rep->significant) {
        for (int e = 0; e < rep->n_candidates; e++) {
            const struct gap_candidate *cd = &rep->cand[e];
            if (!cd->identifiable || !isfinite(cd->score))
                continue;
            if (best < 0 || cd->score < rep->cand[best].score)
                best = e;
        }
        if (best >= 0 && best != GAP_EFFECT_SCALE_FACTOR &&
            null->holdout_chi2 - rep->cand[best].holdout_chi2 < GAP_CAUSE_DCHI2)
            best = GAP_EFFECT_SCALE_FACTOR;
        if (best == GAP_EFFECT_SCALE_FACTOR &&
            !(d->raw_hchi2 - null->holdout_chi2 >= GAP_CAUSE_DCHI2))
            best = -1;
        rep->cause = best;
    }
    rep->location = rep->cause >= 0
                        ? gap_effect_location((enum gap_effect)rep->cause)
                        : GAP_LOC_NONE;
}

/* Step 8 (DESIGN 6): shrink, the explainable shrink and every held-out
 * measurement's before/after errors, for the compound cause (rms_after
 * and cause_after from gap_select_causes; the raw DEM when none). */
static void holdout_shrink(struct gap_work *d)
{
    struct gap_report *rep = &d->rep;
    double f2 = rep->noise_floor * rep->noise_floor;
    double b2 = rep->rms_before * rep->rms_before;

    if (rep->cause < 0)
        rep->rms_after = rep->rms_before;
    rep->shrink =
        rep->rms_before > 0.0 ? 1.0 - rep->rms_after / rep->rms_before : 0.0;
    rep->shrink_explainable = NAN;
    if (b2 > f2) {
        double x = 1.0 - (rep->rms_after * rep->rms_after - f2) / (b2 - f2);
        rep->shrink_explainable = fmin(1.0, fmax(0.0, x));
    }
    for (size_t i = 0; i < d->n; i++) {
        if (d->hcount[i] == 0)
            continue;
        rep->per[i].holdout = 1;
        rep->per[i].holdout_before = sqrt(d->hb[i] / d->hcount[i]);
        double a2 = rep->cause >= 0 ? d->cause_after[i] : d->hb[i];
        rep->per[i].holdout_after = sqrt(a2 / d->hcount[i]);
    }
}

ms_err gap_diagnose(const struct gap_set *set, const struct gap_opts *o,
                    const struct gap_plan *plan,
                    const struct ms_result *results, struct gap_report *out,
                    char *msg, size_t msglen)
{
    return gap_diagnose_until(set, o, plan, results, NULL, NULL, out, msg,
                              msglen);
}

/* MS_ECANCELLED once the caller asked to stop, else err. */
static ms_err diag_step(struct gap_work *d, ms_err err)
{
    if (err == MS_OK || err == MS_ENOMEM)
        return gap_work_stopped(d) ? MS_ECANCELLED : err;
    return err;
}

ms_err gap_diagnose_until(const struct gap_set *set, const struct gap_opts *o,
                          const struct gap_plan *plan,
                          const struct ms_result *results, gap_stop_fn stop,
                          void *stop_ctx, struct gap_report *out, char *msg,
                          size_t msglen)
{
    struct gap_work d;
    struct gap_set own = *set; /* its powder gets the fitted material */
    int n_apply = 0;
    ms_err err;

    if (plan->n_meas != set->n) {
        snprintf(msg, msglen, "plan: made for %zu measurements, set has %zu",
                 plan->n_meas, set->n);
        return MS_EINVAL;
    }
    err = diag_init(&d, &own, o, plan);
    d.stop = stop;
    d.stop_ctx = stop_ctx;
    if (err != MS_OK)
        goto out;
    err = diag_step(&d, load_conditions(&d, o, results, msg, msglen));
    if (err != MS_OK)
        goto out;
    err = diag_step(&d, size_material(&d, &own, results, msg, msglen));
    if (err != MS_OK)
        goto out;
    raw_gap(&d);
    err = diag_step(&d, where_dependence(&d));
    if (err != MS_OK)
        goto out;
    err = diag_step(&d, holdout_raw(&d, msg, msglen));
    if (err != MS_OK)
        goto out;
    for (int e = 0; e < GAP_EFFECT_COUNT; e++) {
        struct gap_candidate *cd = &d.rep.cand[e];
        if ((err = diag_step(&d, MS_OK)) != MS_OK)
            goto out;
        if (candidate_fit(&d, (enum gap_effect)e, cd) == 0)
            candidate_identify(&d, cd);
        n_apply += gap_effect_applies(&own, (enum gap_effect)e);
    }
    d.rep.n_candidates = GAP_EFFECT_COUNT;
    choose_cause(&d);
    err = diag_step(&d, gap_select_causes(&d));
    if (err != MS_OK)
        goto out;
    holdout_shrink(&d);
    gap_size_curves(&d);
    err = diag_step(&d, gap_next_search(&d, msg, msglen));
    if (err != MS_OK)
        goto out;
    write_summary(&d.rep);
    qsort(d.rep.cand, (size_t)d.rep.n_candidates, sizeof d.rep.cand[0],
          cmp_score);
    /* Effects that do not apply to the set (no observable they need) are
     * never evaluated, score infinity and come last (the highest enum
     * values): the report leaves them out. */
    d.rep.n_candidates = n_apply;
    *out = d.rep;
    d.rep.per = NULL;
    memset(&d.rep.next.runs, 0, sizeof d.rep.next.runs);
out:
    if (err == MS_ENOMEM)
        snprintf(msg, msglen, "out of memory");
    else if (err == MS_ECANCELLED)
        snprintf(msg, msglen, "stopped");
    diag_free(&d);
    return err;
}

void gap_report_cleanup(struct gap_report *rep)
{
    if (rep == NULL)
        return;
    free(rep->per);
    rep->per = NULL;
    rep->n = 0;
    gap_next_cleanup(&rep->next);
}

ms_err gap_next_plan(const struct gap_set *set, const struct gap_opts *o,
                     const struct gap_plan *plan,
                     const struct ms_result *results, struct gap_next *out,
                     char *msg, size_t msglen)
{
    struct gap_report rep;
    ms_err err = gap_diagnose(set, o, plan, results, &rep, msg, msglen);

    if (err != MS_OK)
        return err;
    *out = rep.next;
    memset(&rep.next, 0, sizeof rep.next);
    gap_report_cleanup(&rep);
    return MS_OK;
}
