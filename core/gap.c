/*
 * gap.c — the sim-to-real gap diagnosis (DESIGN.md §6, issue 5).
 *
 * DESIGN
 *
 * 1. Counterparts. Each condition of the set is one baseline DEM run (one
 *    chamber). power_w and power_heat_w are compared with chambers x
 *    P_drive, collision_frequency_hz with the run's CF, a temperature
 *    series with the coolant curve that power would give, T(t) = T_0 +
 *    chambers P_drive (t - t_0) / (m_f c_p) (Eqs. 10-11 read backwards).
 *
 * 2. The gap lives in log space. Scalar observable: r = ln(y / y_sim),
 *    sigma_log^2 = (sigma / y)^2 + (share x se / P)^2 (measurement and the
 *    simulation's batch-means standard error, with a relative floor). A
 *    series gives one log ratio per reading that stands out of its noise,
 *    r_i = ln(rise_i / rise_sim_i), sigma_i = sqrt(2) sigma_c / rise_i; its
 *    level is their weighted mean (with the simulation's error added) and
 *    its shape the deviations from that level. chi^2 = sum of squared
 *    standardised levels and shapes; `significant` = chi^2 survival
 *    p < GAP_ALPHA. error_log of a measurement is |r|, or the weighted RMS
 *    of r_i for a series, so a curve that is right on average but bent the
 *    wrong way still counts.
 *
 * 3. Where: weighted least squares of the levels on [1, ln n, ln d, phi,
 *    ln chambers] (slopes with standard errors scaled by the reduced
 *    chi^2 when > 1), and the slope in time within the temperature series
 *    (series_time_slope).
 *    The location is that of the cause: outside_chamber (drive losses),
 *    measurement (calorimetry), inside_chamber (friction, damping), none.
 *
 * 4. Candidates: each effect of gap_effects.c is fitted (bounded pattern
 *    search on chi^2, parameter covariance from the Jacobian) on the
 *    training measurements of each fold and scored on the fold's held-out
 *    ones. Folds: the set's holdout flags, else leave-one-group-out over
 *    speed and over media size (every measurement is held out once per
 *    variable). score = held-out RMS x (1 + GAP_PENALTY x parameters).
 *    DEM effects interpolate ln P and ln CF piecewise linearly between the
 *    baseline and the re-runs of their condition (plan grid).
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
 *    DEM). Shrink = 1 - after / before, the held-out RMS of the cause over
 *    that of the raw DEM.
 *
 * Nothing here knows which effect a set was made with: the virtual lab's
 * truth never enters this file.
 */
#include "gap_int.h"

#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#define GAP_ALPHA       1e-3 /* significance of the gap */
#define GAP_LAMBDA_MIN  16.0 /* a 4-sigma difference from the null model */
#define GAP_CAUSE_DCHI2 9.0  /* held-out chi^2 an effect must gain */
#define GAP_PENALTY     0.05 /* score penalty per parameter */
#define GAP_GRID1       41   /* coarse grid of a 1-parameter fit */
#define GAP_GRID2       15   /* per axis, 2 parameters */

/* --------------------------------------------------------------- set */

ms_err gap_set_init(struct gap_set *set, size_t n)
{
    memset(set, 0, sizeof *set);
    if (n == 0 || n > GAP_MEAS_MAX)
        return MS_EINVAL;
    set->m = calloc(n, sizeof *set->m);
    if (set->m == NULL)
        return MS_ENOMEM;
    set->n = n;
    for (size_t i = 0; i < n; i++) {
        struct gap_measurement *m = &set->m[i];
        m->chambers = 1;
        m->holdout = GAP_HOLDOUT_UNSET;
        m->value = NAN;
        m->sigma = NAN;
        m->sigma_c = NAN;
        /* Emax paper §2.3: 3 L of water, c_p = 4182 J/(kg K), 20 min. */
        m->coolant_mass_kg = 3.0;
        m->coolant_cp_j_kg_k = 4182.0;
        m->ambient_c = NAN;
        m->start_c = NAN;
        m->window_s = 1200.0;
    }
    return MS_OK;
}

void gap_set_cleanup(struct gap_set *set)
{
    if (set == NULL)
        return;
    free(set->m);
    set->m = NULL;
    set->n = 0;
}

#define BAD(...)                                                               \
    do {                                                                       \
        int k_ = snprintf(msg, msglen, "measurements[%zu] (%s): ", i, m->id);  \
        if (k_ > 0 && (size_t)k_ < msglen)                                     \
            snprintf(msg + k_, msglen - (size_t)k_, __VA_ARGS__);              \
        return MS_EINVAL;                                                      \
    } while (0)

ms_err gap_set_validate(const struct gap_set *set, char *msg, size_t msglen)
{
    char sub[256];

    if (set->n < 2) {
        snprintf(msg, msglen, "measurements: need at least 2 (got %zu)",
                 set->n);
        return MS_EINVAL;
    }
    for (size_t i = 0; i < set->n; i++) {
        const struct gap_measurement *m = &set->m[i];
        struct ms_spec tmp = m->spec;

        if (m->id[0] == '\0')
            BAD("id: must be a non-empty string");
        for (size_t j = 0; j < i; j++)
            if (strcmp(set->m[j].id, m->id) == 0)
                BAD("id: duplicate of measurements[%zu]", j);
        if (ms_spec_resolve(&tmp, sub, sizeof sub) != MS_OK)
            BAD("conditions.%s", sub);
        if (m->chambers < 1 || m->chambers > 16)
            BAD("conditions.chambers: must be an integer in [1, 16]");
        if ((unsigned)m->observable >= GAP_OBS_COUNT)
            BAD("observable: unknown");
        if (m->observable == GAP_OBS_TEMPERATURE) {
            if (m->n_points < 3 || m->n_points > GAP_SERIES_MAX)
                BAD("series: needs 3 to %d points (got %zu)", GAP_SERIES_MAX,
                    m->n_points);
            for (size_t k = 0; k < m->n_points; k++) {
                if (!isfinite(m->t_s[k]) || !isfinite(m->temperature_c[k]))
                    BAD("series: point %zu is not a finite number", k);
                if (k > 0 && !(m->t_s[k] > m->t_s[k - 1]))
                    BAD("series.t_s: times must increase (point %zu)", k);
            }
            if (!(m->sigma_c > 0.0) || !isfinite(m->sigma_c))
                BAD("sigma_c: must be a number > 0 (K)");
            size_t used = 0;
            for (size_t k = 0; k < m->n_points; k++)
                used += (size_t)gap_series_point_used(m, k);
            if (used < 2)
                BAD("series: fewer than 2 readings rise %.0f sigma_c above "
                    "the first; the curve carries no power",
                    GAP_RISE_MIN_SIGMA * sqrt(2.0));
        } else {
            if (!(m->value > 0.0) || !isfinite(m->value))
                BAD("value: must be a number > 0");
            if (!(m->sigma > 0.0) || !isfinite(m->sigma))
                BAD("sigma: must be a number > 0");
        }
        if (m->observable == GAP_OBS_TEMPERATURE ||
            m->observable == GAP_OBS_POWER_HEAT) {
            if (!(m->coolant_mass_kg > 0.0) || !isfinite(m->coolant_mass_kg))
                BAD("coolant.mass_kg: must be a number > 0");
            if (!(m->coolant_cp_j_kg_k > 0.0) ||
                !isfinite(m->coolant_cp_j_kg_k))
                BAD("coolant.cp_j_kg_k: must be a number > 0");
            if (!(m->window_s > 0.0) || !isfinite(m->window_s))
                BAD("window_s: must be a number > 0");
        }
    }
    return MS_OK;
}

#undef BAD

/* -------------------------------------------------------------- plan */

void gap_opts_defaults(struct gap_opts *o)
{
    memset(o, 0, sizeof *o);
    o->friction_grid[0] = 0.25;
    o->friction_grid[1] = 0.40;
    o->n_friction = 2;
    o->restitution_grid[0] = 0.20;
    o->restitution_grid[1] = 0.33;
    o->n_restitution = 2;
    o->settle_s = NAN;
    o->warmup_s = NAN;
    o->measure_s = NAN;
    /* Measured on the Emax DEM (README.md, gap diagnosis, "Windows"): at
     * filling 0.1 and 600 rpm a window that starts one revolution after
     * start-up sees a collision frequency 40 % below the steady value, which
     * the window reaches after 5 revolutions of warm-up; at fillings of 0.2 to
     * 0.3 the start-up transient is over within 1-3 revolutions, and no drift
     * follows (14 media at 800 rpm: the same mean CF after 0.4 or 4 s of
     * warm-up, within 2 %). The scatter from seed to seed is what is left:
     * 14 media over 1.7 s (23 revolutions) still scatter 4-5 % in collision
     * frequency, 41 media over 6 revolutions up to 10 %, 56-123 media over
     * 0.4 s 1-2 %: a sparse charge's collisions come in long-lived
     * clusters. Hence 48 media-seconds and 20 revolutions at filling 0.1
     * (20 x 0.1 / filling above). */
    o->warmup_rev = 5.0;
    o->measure_media_s = 48.0;
    o->measure_rev = 20.0;
    o->sim_rel_floor = 0.01;
    /* Seeds per point (README.md, gap diagnosis, "Replicates"): three for
     * every baseline, since the baseline enters every candidate and the
     * calibration of the errors; two for the restitution re-runs, whose
     * signature (10-30 % in collision frequency, 1-5 % in power) is of the
     * order of one run's scatter; one for friction's (up to a factor 2.6). */
    o->replicates = 3;
    o->friction_replicates = 1;
    o->restitution_replicates = 2;
}

void gap_plan_cleanup(struct gap_plan *p)
{
    if (p == NULL)
        return;
    free(p->runs);
    free(p->meas_condition);
    memset(p, 0, sizeof *p);
}

/* The spec of a measurement's condition as the plan runs it. */
static ms_err condition_spec(const struct gap_measurement *m,
                             const struct gap_opts *o, struct ms_spec *out,
                             char *msg, size_t msglen)
{
    *out = m->spec;
    if (isfinite(o->settle_s))
        out->time.settle_s = o->settle_s;
    if (isfinite(o->warmup_s))
        out->time.warmup_s = o->warmup_s;
    if (isfinite(o->measure_s))
        out->time.measure_s = o->measure_s;
    ms_err err = ms_spec_resolve(out, msg, msglen); /* media_count */
    if (err != MS_OK)
        return err;
    if (o->warmup_rev > 0.0 && out->speed_rpm > 0.0) {
        double rev = o->warmup_rev;
        if (isfinite(out->filling_ratio) && out->filling_ratio > 0.1)
            rev *= 0.1 / out->filling_ratio;
        out->time.warmup_s =
            fmax(out->time.warmup_s, rev * 60.0 / out->speed_rpm);
    }
    if (o->measure_media_s > 0.0 && out->media_count > 0)
        out->time.measure_s =
            fmax(out->time.measure_s, o->measure_media_s / out->media_count);
    if (o->measure_rev > 0.0 && out->speed_rpm > 0.0) {
        double rev = o->measure_rev;
        if (isfinite(out->filling_ratio) && out->filling_ratio > 0.1)
            rev *= 0.1 / out->filling_ratio;
        out->time.measure_s =
            fmax(out->time.measure_s, rev * 60.0 / out->speed_rpm);
    }
    return ms_spec_resolve(out, msg, msglen);
}

/* Append the n replicates of one planned point to p (capacity reserved
 * by the caller): replicate k runs seed + k (seed - k where that would
 * leave the spec's range [0, 2^53], spec.c). */
static void plan_add(struct gap_plan *p, const struct ms_spec *s, size_t cond,
                     enum gap_run_kind kind, double value, int n)
{
    for (int k = 0; k < n; k++) {
        struct gap_run *r = &p->runs[p->n_runs++];
        uint64_t dk = (uint64_t)k;
        *r = (struct gap_run){*s, cond, kind, value, k};
        r->spec.seed =
            s->seed + dk <= (UINT64_C(1) << 53) ? s->seed + dk : s->seed - dk;
    }
}

ms_err gap_plan_make(const struct gap_set *set, const struct gap_opts *o,
                     struct gap_plan *out, char *msg, size_t msglen)
{
    struct gap_plan p;
    size_t cap =
        set->n *
        (size_t)(o->replicates + o->n_friction * o->friction_replicates +
                 o->n_restitution * o->restitution_replicates);
    ms_err err = MS_ENOMEM;

    memset(&p, 0, sizeof p);
    if (o->n_friction < 0 || o->n_friction > GAP_GRID_MAX ||
        o->n_restitution < 0 || o->n_restitution > GAP_GRID_MAX) {
        snprintf(msg, msglen, "opts: at most %d grid values", GAP_GRID_MAX);
        return MS_EINVAL;
    }
    if (o->replicates < 1 || o->replicates > GAP_REPLICATES_MAX ||
        o->friction_replicates < 1 ||
        o->friction_replicates > GAP_REPLICATES_MAX ||
        o->restitution_replicates < 1 ||
        o->restitution_replicates > GAP_REPLICATES_MAX) {
        snprintf(msg, msglen, "opts: replicates must be 1 to %d",
                 GAP_REPLICATES_MAX);
        return MS_EINVAL;
    }
    p.runs = calloc(cap, sizeof *p.runs);
    p.meas_condition = calloc(set->n, sizeof *p.meas_condition);
    if (p.runs == NULL || p.meas_condition == NULL)
        goto out;
    p.n_meas = set->n;
    for (size_t i = 0; i < set->n; i++) {
        struct ms_spec s;
        size_t c;

        err = condition_spec(&set->m[i], o, &s, msg, msglen);
        if (err != MS_OK)
            goto out;
        for (c = 0; c < p.n_runs; c++)
            if (p.runs[c].kind == GAP_RUN_BASE && p.runs[c].replicate == 0 &&
                gap_spec_equal(&p.runs[c].spec, &s))
                break;
        if (c < p.n_runs) {
            p.meas_condition[i] = p.runs[c].condition;
            continue;
        }
        size_t cond = p.n_conditions++;
        p.meas_condition[i] = cond;
        plan_add(&p, &s, cond, GAP_RUN_BASE, s.contact.static_friction,
                 o->replicates);
        for (int axis = 0; axis < 2; axis++) {
            const double *grid = axis ? o->restitution_grid : o->friction_grid;
            int ng = axis ? o->n_restitution : o->n_friction;
            for (int k = 0; k < ng; k++) {
                struct ms_spec v = s;
                double *param =
                    axis ? &v.contact.restitution : &v.contact.static_friction;
                if (fabs(grid[k] - *param) < 1e-9)
                    continue; /* the baseline's own value */
                *param = grid[k];
                err = ms_spec_resolve(&v, msg, msglen);
                if (err != MS_OK)
                    goto out;
                plan_add(&p, &v, cond,
                         axis ? GAP_RUN_RESTITUTION : GAP_RUN_FRICTION, grid[k],
                         axis ? o->restitution_replicates
                              : o->friction_replicates);
            }
        }
    }
    *out = p;
    return MS_OK;
out:
    if (err == MS_ENOMEM)
        snprintf(msg, msglen, "out of memory");
    gap_plan_cleanup(&p);
    return err;
}

/* ------------------------------------------------------ DEM lookups */

#define AXIS_MAX (GAP_GRID_MAX + 1)

/* One DEM parameter axis of a condition: values sorted, ln P, ln CF. */
struct axis {
    int n;
    double x[AXIS_MAX], lp[AXIS_MAX], lcf[AXIS_MAX];
    double sp[AXIS_MAX], scf[AXIS_MAX]; /* relative standard errors */
    double lev[2]; /* smoothing leverage p / conditions (power, CF), or 1 */
};

/* The replicates of one planned point (baseline or re-run value). */
struct pt {
    enum gap_run_kind kind;
    double value;
    int n;                 /* replicates */
    double sum_l[2];       /* sum of ln P, ln CF */
    double sum_s2[2];      /* sum of squared relative batch-means errors */
    double mean[2], se[2]; /* log mean, calibrated relative error */
};

#define PTS_MAX (1 + 2 * GAP_GRID_MAX)

struct cond {
    double n_rpm, d_mm, phi;
    struct gap_dem base;
    double p_se_rel, cf_se_rel; /* of the baseline mean, calibrated */
    int n_pts;
    struct pt pts[PTS_MAX];
    double base_mu, base_e; /* the baseline's friction, restitution */
    struct axis fric, rest;
};

static void axis_add(struct axis *a, double x, double p, double cf, double sp,
                     double scf)
{
    int i = a->n++;
    while (i > 0 && a->x[i - 1] > x) {
        a->x[i] = a->x[i - 1];
        a->lp[i] = a->lp[i - 1];
        a->lcf[i] = a->lcf[i - 1];
        a->sp[i] = a->sp[i - 1];
        a->scf[i] = a->scf[i - 1];
        i--;
    }
    a->x[i] = x;
    a->lp[i] = log(p);
    a->lcf[i] = log(cf);
    a->sp[i] = sp;
    a->scf[i] = scf;
    a->lev[0] = a->lev[1] = 1.0;
}

/* Piecewise-linear interpolation, linear extrapolation at the ends. */
static double axis_eval(const struct axis *a, const double *y, double x)
{
    int i = 0;

    if (a->n == 1)
        return y[0];
    while (i < a->n - 2 && x > a->x[i + 1])
        i++;
    return y[i] + (y[i + 1] - y[i]) * (x - a->x[i]) / (a->x[i + 1] - a->x[i]);
}

static void cond_dem(const struct cond *c, const struct gap_state *s,
                     struct gap_dem *d)
{
    const struct axis *a = NULL;
    double x = NAN;

    *d = c->base;
    if (isfinite(s->friction)) {
        a = &c->fric;
        x = s->friction;
    } else if (isfinite(s->restitution)) {
        a = &c->rest;
        x = s->restitution;
    }
    if (a == NULL || a->n < 2)
        return;
    d->p_drive = exp(axis_eval(a, a->lp, x));
    d->cf = exp(axis_eval(a, a->lcf, x));
    d->p_drive_se = c->p_se_rel * d->p_drive;
    d->cf_se = c->cf_se_rel * d->cf;
}

/* ------------------------------------------------------- residuals */

struct ctx {
    const struct gap_set *set;
    const struct cond *conds;
    const size_t *mc;
    double *pred; /* series scratch, GAP_SERIES_MAX */
    double *z;    /* residual scratch, 2 GAP_SERIES_MAX + 2 */
};

struct mres {
    double level, sigma_log, error_log, simulated, measured;
    size_t nz;
};

/*
 * Standardised residuals of measurement i under state s into z (level
 * first, then the shape of a series). Returns the number written.
 */
static size_t meas_resid(const struct ctx *c, size_t i,
                         const struct gap_state *s, double *z, struct mres *r)
{
    const struct gap_measurement *m = &c->set->m[i];
    const struct cond *cd = &c->conds[c->mc[i]];
    struct gap_dem d;
    double v, share;

    cond_dem(cd, s, &d);
    gap_predict(m, &d, s, &v, c->pred, &share);
    double se_rel =
        m->observable == GAP_OBS_COLLISION_FREQ ? cd->cf_se_rel : cd->p_se_rel;
    double sim_log = share * se_rel;

    if (m->observable != GAP_OBS_TEMPERATURE) {
        double lr = log(m->value / fmax(v, 1e-300));
        double sl = hypot(m->sigma / m->value, sim_log);
        r->level = lr;
        r->sigma_log = sl;
        r->error_log = fabs(lr);
        r->simulated = v;
        r->measured = m->value;
        z[0] = lr / sl;
        r->nz = 1;
        return 1;
    }
    /* Series: point log ratios of the rise above the first reading. */
    double sw = 0.0, swr = 0.0, swr2 = 0.0;
    size_t k = 1;
    for (size_t j = 0; j < m->n_points; j++) {
        if (!gap_series_point_used(m, j))
            continue;
        double rise = m->temperature_c[j] - m->temperature_c[0];
        double rise_sim = fmax(c->pred[j] - m->temperature_c[0], 1e-12);
        double lr = log(rise / rise_sim);
        double sg = sqrt(2.0) * m->sigma_c / rise;
        double w = 1.0 / (sg * sg);
        sw += w;
        swr += w * lr;
        swr2 += w * lr * lr;
        z[k++] = lr; /* standardised below, once the level is known */
        z[k++] = sg;
    }
    double level = swr / sw;
    size_t npts = (k - 1) / 2, nz = 1;
    for (size_t j = 0; j < npts; j++) {
        double lr = z[1 + 2 * j], sg = z[2 + 2 * j];
        z[nz++] = (lr - level) / sg;
    }
    r->level = level;
    r->sigma_log = sqrt(1.0 / sw + sim_log * sim_log);
    r->error_log = sqrt(fmax(swr2 / sw, 0.0));
    r->simulated = v;
    r->measured = v * exp(level);
    z[0] = level / r->sigma_log;
    r->nz = nz;
    return nz;
}

/* chi^2 of the measurements with mask[i] set. */
static double chi2_of(const struct ctx *c, const struct gap_state *s,
                      const unsigned char *mask)
{
    double chi2 = 0.0;
    struct mres r;

    for (size_t i = 0; i < c->set->n; i++) {
        if (!mask[i])
            continue;
        size_t nz = meas_resid(c, i, s, c->z, &r);
        for (size_t j = 0; j < nz; j++)
            chi2 += c->z[j] * c->z[j];
    }
    return chi2;
}

/* ------------------------------------------------------------- fits */

struct bounds {
    int n;
    double lo[GAP_PARAM_MAX], hi[GAP_PARAM_MAX];
    int logscale[GAP_PARAM_MAX];
};

static double from_unit(const struct bounds *b, int k, double u)
{
    if (b->logscale[k])
        return exp(log(b->lo[k]) + u * (log(b->hi[k]) - log(b->lo[k])));
    return b->lo[k] + u * (b->hi[k] - b->lo[k]);
}

static double objective(const struct ctx *c, enum gap_effect e,
                        const struct bounds *b, const double *u,
                        const unsigned char *mask)
{
    double p[GAP_PARAM_MAX] = {0.0, 0.0};
    struct gap_state s;

    for (int k = 0; k < b->n; k++)
        p[k] = from_unit(b, k, u[k]);
    gap_effect_state(e, p, &s);
    return chi2_of(c, &s, mask);
}

struct fit {
    double p[GAP_PARAM_MAX], se[GAP_PARAM_MAX];
    double chi2;
};

/*
 * Minimise chi^2 over the box: coarse grid, then a compass (pattern)
 * search that halves its step until 1e-7 of the range. Deterministic and
 * robust against the kinks of the piecewise-linear DEM interpolation.
 */
static void fit_effect(const struct ctx *c, enum gap_effect e,
                       const struct bounds *b, const unsigned char *mask,
                       struct fit *out)
{
    double u[GAP_PARAM_MAX] = {0.5, 0.5}, best = INFINITY;

    if (b->n == 1) {
        for (int g = 0; g < GAP_GRID1; g++) {
            double t[1] = {(double)g / (GAP_GRID1 - 1)};
            double f = objective(c, e, b, t, mask);
            if (f < best) {
                best = f;
                u[0] = t[0];
            }
        }
    } else {
        for (int g = 0; g < GAP_GRID2; g++)
            for (int h = 0; h < GAP_GRID2; h++) {
                double t[2] = {(double)g / (GAP_GRID2 - 1),
                               (double)h / (GAP_GRID2 - 1)};
                double f = objective(c, e, b, t, mask);
                if (f < best) {
                    best = f;
                    u[0] = t[0];
                    u[1] = t[1];
                }
            }
    }
    for (double step = 1.0 / (b->n == 1 ? GAP_GRID1 : GAP_GRID2);
         step > 1e-7;) {
        int moved = 0;
        for (int k = 0; k < b->n; k++)
            for (int sgn = -1; sgn <= 1; sgn += 2) {
                double t[GAP_PARAM_MAX] = {u[0], u[1]};
                t[k] = fmin(1.0, fmax(0.0, u[k] + sgn * step));
                if (t[k] == u[k])
                    continue;
                double f = objective(c, e, b, t, mask);
                if (f < best) {
                    best = f;
                    u[k] = t[k];
                    moved = 1;
                }
            }
        if (!moved)
            step *= 0.5;
    }
    out->chi2 = best;
    for (int k = 0; k < b->n; k++)
        out->p[k] = from_unit(b, k, u[k]);

    /* Covariance (J^T J)^-1 of the standardised residuals, scaled by the
     * reduced chi^2 when the fit is worse than the noise. */
    size_t nz = 0;
    {
        struct gap_state s;
        struct mres r;
        gap_effect_state(e, out->p, &s);
        for (size_t i = 0; i < c->set->n; i++)
            if (mask[i])
                nz += meas_resid(c, i, &s, c->z, &r);
    }
    double *jac = calloc(nz * (size_t)b->n + 1, sizeof *jac);
    double *z0 = calloc(nz + 1, sizeof *z0);
    for (int k = 0; k < GAP_PARAM_MAX; k++)
        out->se[k] = NAN;
    if (jac == NULL || z0 == NULL)
        goto done;
    for (int k = 0; k < b->n; k++) {
        double range = b->hi[k] - b->lo[k];
        double h = 1e-4 * (range > 0 ? range : 1.0);
        double pp[GAP_PARAM_MAX] = {out->p[0], out->p[1]};
        double pm[GAP_PARAM_MAX] = {out->p[0], out->p[1]};
        pp[k] = fmin(b->hi[k], out->p[k] + h);
        pm[k] = fmax(b->lo[k], out->p[k] - h);
        for (int side = 0; side < 2; side++) {
            struct gap_state s;
            struct mres r;
            size_t at = 0;
            gap_effect_state(e, side ? pm : pp, &s);
            for (size_t i = 0; i < c->set->n; i++) {
                if (!mask[i])
                    continue;
                size_t m = meas_resid(c, i, &s, c->z, &r);
                for (size_t j = 0; j < m && at < nz; j++, at++)
                    jac[at * (size_t)b->n + (size_t)k] +=
                        (side ? -1.0 : 1.0) * c->z[j] / (pp[k] - pm[k]);
            }
        }
    }
    double a[2][2] = {{0, 0}, {0, 0}};
    for (size_t j = 0; j < nz; j++)
        for (int k = 0; k < b->n; k++)
            for (int l = 0; l < b->n; l++)
                a[k][l] += jac[j * (size_t)b->n + (size_t)k] *
                           jac[j * (size_t)b->n + (size_t)l];
    double scale =
        nz > (size_t)b->n ? fmax(1.0, best / (double)(nz - (size_t)b->n)) : 1.0;
    if (b->n == 1) {
        if (a[0][0] > 0.0)
            out->se[0] = sqrt(scale / a[0][0]);
    } else {
        double det = a[0][0] * a[1][1] - a[0][1] * a[1][0];
        if (det > 0.0 && a[0][0] > 0.0 && a[1][1] > 0.0) {
            out->se[0] = sqrt(scale * a[1][1] / det);
            out->se[1] = sqrt(scale * a[0][0] / det);
        }
    }
done:
    free(jac);
    free(z0);
}

/* ------------------------------------------------------- statistics */

/* Regularised upper incomplete gamma Q(a, x) (Numerical Recipes §6.2:
 * series below a + 1, Lentz continued fraction above). */
static double gamma_q(double a, double x)
{
    if (x <= 0.0)
        return 1.0;
    double gln = lgamma(a);
    if (x < a + 1.0) {
        double ap = a, sum = 1.0 / a, del = sum;
        for (int n = 0; n < 500; n++) {
            ap += 1.0;
            del *= x / ap;
            sum += del;
            if (fabs(del) < fabs(sum) * 1e-15)
                break;
        }
        return 1.0 - sum * exp(-x + a * log(x) - gln);
    }
    double b = x + 1.0 - a, cc = 1.0 / 1e-300, d = 1.0 / b, h = d;
    for (int i = 1; i < 500; i++) {
        double an = -i * (i - a);
        b += 2.0;
        d = an * d + b;
        if (fabs(d) < 1e-300)
            d = 1e-300;
        cc = b + an / cc;
        if (fabs(cc) < 1e-300)
            cc = 1e-300;
        d = 1.0 / d;
        double del = d * cc;
        h *= del;
        if (fabs(del - 1.0) < 1e-15)
            break;
    }
    return exp(-x + a * log(x) - gln) * h;
}

/* Survival function of chi^2 with dof degrees of freedom. */
static double chi2_sf(double chi2, int dof)
{
    return dof > 0 ? gamma_q(0.5 * dof, 0.5 * chi2) : 1.0;
}

#define WLS_COLS_MAX 8

/*
 * Weighted least squares y ~ X beta for at most WLS_COLS_MAX columns
 * (normal equations, Gauss-Jordan with partial pivoting; the columns are
 * centred and few). cov gets (X^T W X)^-1. Returns 0, or -1 when singular.
 */
static int wls(size_t n, size_t k, const double *x, const double *y,
               const double *w, double *beta, double *cov)
{
    double a[WLS_COLS_MAX][2 * WLS_COLS_MAX];

    if (k > WLS_COLS_MAX)
        return -1;

    for (size_t r = 0; r < k; r++) {
        for (size_t s = 0; s < k; s++) {
            double acc = 0.0;
            for (size_t i = 0; i < n; i++)
                acc += w[i] * x[i * k + r] * x[i * k + s];
            a[r][s] = acc;
            a[r][k + s] = r == s ? 1.0 : 0.0;
        }
    }
    for (size_t col = 0; col < k; col++) {
        size_t piv = col;
        for (size_t r = col + 1; r < k; r++)
            if (fabs(a[r][col]) > fabs(a[piv][col]))
                piv = r;
        if (fabs(a[piv][col]) < 1e-12)
            return -1;
        for (size_t s = 0; s < 2 * k; s++) {
            double t = a[col][s];
            a[col][s] = a[piv][s];
            a[piv][s] = t;
        }
        double dv = a[col][col];
        for (size_t s = 0; s < 2 * k; s++)
            a[col][s] /= dv;
        for (size_t r = 0; r < k; r++) {
            if (r == col)
                continue;
            double f = a[r][col];
            for (size_t s = 0; s < 2 * k; s++)
                a[r][s] -= f * a[col][s];
        }
    }
    for (size_t r = 0; r < k; r++) {
        double acc = 0.0;
        for (size_t s = 0; s < k; s++) {
            cov[r * k + s] = a[r][k + s];
            double xy = 0.0;
            for (size_t i = 0; i < n; i++)
                xy += w[i] * x[i * k + s] * y[i];
            acc += a[r][k + s] * xy;
        }
        beta[r] = acc;
    }
    return 0;
}

/* -------------------------------------------------------- diagnose */

void gap_report_cleanup(struct gap_report *rep)
{
    if (rep == NULL)
        return;
    free(rep->per);
    rep->per = NULL;
    rep->n = 0;
}

/* A heating or mechanical power of the measurement, W (bounds only). */
static double power_scale(const struct gap_measurement *m)
{
    if (m->observable == GAP_OBS_POWER || m->observable == GAP_OBS_POWER_HEAT)
        return m->value;
    if (m->observable == GAP_OBS_TEMPERATURE) {
        size_t l = m->n_points - 1;
        return gap_coolant_heat_capacity(m) *
               (m->temperature_c[l] - m->temperature_c[0]) /
               (m->t_s[l] - m->t_s[0]);
    }
    return 0.0;
}

/* Data-driven search box of an effect's parameters (never the truth). */
static void effect_bounds(const struct gap_set *set, const struct cond *conds,
                          size_t nc, enum gap_effect e, struct bounds *b)
{
    double p_ref = 0.0, c_over_t = 0.0;

    for (size_t i = 0; i < set->n; i++) {
        const struct gap_measurement *m = &set->m[i];
        p_ref = fmax(p_ref, power_scale(m));
        if (m->observable == GAP_OBS_TEMPERATURE)
            c_over_t =
                fmax(c_over_t, gap_coolant_heat_capacity(m) /
                                   (m->t_s[m->n_points - 1] - m->t_s[0]));
        if (m->observable == GAP_OBS_POWER_HEAT)
            c_over_t =
                fmax(c_over_t, gap_coolant_heat_capacity(m) / m->window_s);
    }
    if (!(p_ref > 0.0))
        p_ref = 100.0;
    if (!(c_over_t > 0.0))
        c_over_t = 1.0;
    memset(b, 0, sizeof *b);
    b->n = gap_effect_n_params(e);
    switch (e) {
    case GAP_EFFECT_DRIVE_LOSSES:
        b->hi[0] = 3.0 * p_ref / GAP_N_REF_RPM;
        b->hi[1] =
            3.0 * p_ref / (GAP_N_REF_RPM * GAP_N_REF_RPM * GAP_N_REF_RPM);
        break;
    case GAP_EFFECT_HEAT_LOSS:
        b->hi[0] = 20.0 * c_over_t; /* time constant >= 1/20 of the span */
        break;
    case GAP_EFFECT_PUMP_HEAT:
        b->hi[0] = 3.0 * p_ref;
        break;
    case GAP_EFFECT_FRICTION:
    case GAP_EFFECT_DAMPING: {
        /* The range every condition's re-runs cover. */
        double lo = -INFINITY, hi = INFINITY;
        for (size_t c = 0; c < nc; c++) {
            const struct axis *a =
                e == GAP_EFFECT_FRICTION ? &conds[c].fric : &conds[c].rest;
            lo = fmax(lo, a->x[0]);
            hi = fmin(hi, a->x[a->n - 1]);
        }
        b->lo[0] = lo;
        b->hi[0] = hi > lo ? hi : lo;
        break;
    }
    case GAP_EFFECT_SCALE_FACTOR:
        b->lo[0] = 0.02;
        b->hi[0] = 50.0;
        b->logscale[0] = 1;
        break;
    case GAP_EFFECT_COUNT:
        break;
    }
}

static int bounds_empty(const struct bounds *b)
{
    for (int k = 0; k < b->n; k++)
        if (!(b->hi[k] > b->lo[k]))
            return 1;
    return 0;
}

struct fold {
    unsigned char *train, *test;
};

/* Build the folds: the set's flags, else leave-one-group-out over speed
 * and over media size. Returns the number of folds (0 on no memory). */
static int make_folds(const struct gap_set *set, struct fold *folds,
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

static void write_summary(struct gap_report *rep)
{
    const char *dirs[GAP_DEP_N] = {"speed", "media size", "filling",
                                   "chamber count", "time"};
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
        where = "it lies in the heat measurement, not in the mill";
        break;
    case GAP_LOC_INSIDE:
        where = "it lies inside the chamber, in the contact behaviour of "
                "the media";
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

/* Relative batch-means standard error of a result, with the floor. */
static double rel_se(double se, double v, double floor)
{
    return fmax(floor, (isfinite(se) ? se : 0.0) / v);
}

/* The point of run's kind and value in its condition, added if new. */
static struct pt *cond_pt(struct cond *c, const struct gap_run *run)
{
    for (int i = 0; i < c->n_pts; i++)
        if (c->pts[i].kind == run->kind &&
            (run->kind == GAP_RUN_BASE || c->pts[i].value == run->value))
            return &c->pts[i];
    if (c->n_pts == PTS_MAX)
        return NULL;
    struct pt *p = &c->pts[c->n_pts++];
    memset(p, 0, sizeof *p);
    p->kind = run->kind;
    p->value = run->value;
    return p;
}

/*
 * Fill conds[] from the plan's results. Each planned point (the baseline,
 * every re-run value) is the mean of its replicates in log space (the
 * geometric mean). Their spread calibrates the batch-means errors: with
 * l_k the log result of replicate k of a point, m its mean and s_k its
 * relative batch-means error,
 *     F = sum_points sum_k (l_k - m)^2 / sum_points (R - 1) mean_k s_k^2
 * (pooled over all points with R >= 2: the seed-to-seed variance over what
 * the batch means claim; the numerator is the within-group sum of squares
 * of a one-way analysis of variance, Montgomery, Design and Analysis of
 * Experiments, 8th ed., §3.3), and every error is scaled by kappa =
 * sqrt(max(1, F)); a point's error is kappa sqrt(mean_k s_k^2 / R), the
 * standard error of a mean of R independent runs. Batch means over a
 * few revolutions miss the slow wandering of a small charge between flow
 * patterns, which only another seed shows.
 */
static ms_err load_conds(const struct gap_plan *plan,
                         const struct ms_result *res, const struct gap_opts *o,
                         struct cond *conds, double *kappa, char *msg,
                         size_t msglen)
{
    size_t nc = plan->n_conditions;
    double num[2] = {0.0, 0.0}, expect[2] = {0.0, 0.0};

    for (size_t r = 0; r < plan->n_runs; r++) {
        const struct gap_run *run = &plan->runs[r];
        const struct ms_result *x = &res[r];
        struct cond *c = &conds[run->condition];

        if (!(x->power_drive_w > 0.0) || !(x->collision_frequency_hz > 0.0) ||
            !isfinite(x->power_drive_w) ||
            !isfinite(x->collision_frequency_hz)) {
            snprintf(msg, msglen,
                     "run %zu: DEM result has no positive drive power or "
                     "collision frequency (%g W, %g 1/s)",
                     r, x->power_drive_w, x->collision_frequency_hz);
            return MS_EINVAL;
        }
        struct pt *p = cond_pt(c, run);
        if (p == NULL) {
            snprintf(msg, msglen,
                     "plan: too many re-run values at one "
                     "condition");
            return MS_EINVAL;
        }
        double s[2] = {
            rel_se(x->stderr_.power_drive, x->power_drive_w, o->sim_rel_floor),
            rel_se(x->stderr_.collision_frequency_hz, x->collision_frequency_hz,
                   o->sim_rel_floor)};
        p->sum_l[0] += log(x->power_drive_w);
        p->sum_l[1] += log(x->collision_frequency_hz);
        for (int q = 0; q < 2; q++)
            p->sum_s2[q] += s[q] * s[q];
        p->n++;
        if (run->kind == GAP_RUN_BASE && p->n == 1) {
            c->n_rpm = run->spec.speed_rpm;
            c->d_mm = run->spec.media_diameter_mm;
            c->phi = isfinite(run->spec.filling_ratio) ? run->spec.filling_ratio
                                                       : NAN;
            c->base_mu = run->spec.contact.static_friction;
            c->base_e = run->spec.contact.restitution;
        }
    }
    for (size_t r = 0; r < plan->n_runs; r++) {
        const struct gap_run *run = &plan->runs[r];
        const struct pt *p = cond_pt(&conds[run->condition], run);
        if (p->n < 2)
            continue;
        double d[2] = {log(res[r].power_drive_w) - p->sum_l[0] / p->n,
                       log(res[r].collision_frequency_hz) - p->sum_l[1] / p->n};
        for (int q = 0; q < 2; q++)
            num[q] += d[q] * d[q];
    }
    for (size_t i = 0; i < nc; i++)
        for (int j = 0; j < conds[i].n_pts; j++) {
            const struct pt *p = &conds[i].pts[j];
            for (int q = 0; q < 2 && p->n >= 2; q++)
                expect[q] += (p->n - 1) * p->sum_s2[q] / p->n;
        }
    for (int q = 0; q < 2; q++)
        kappa[q] = expect[q] > 0.0 ? sqrt(fmax(1.0, num[q] / expect[q])) : 1.0;
    for (size_t i = 0; i < nc; i++) {
        struct cond *c = &conds[i];
        const struct pt *b = NULL;
        for (int j = 0; j < c->n_pts; j++) {
            struct pt *p = &c->pts[j];
            for (int q = 0; q < 2; q++) {
                p->mean[q] = p->sum_l[q] / p->n;
                p->se[q] = kappa[q] * sqrt(p->sum_s2[q] / p->n / p->n);
            }
            if (p->kind == GAP_RUN_BASE)
                b = p;
        }
        if (b == NULL) {
            snprintf(msg, msglen, "plan: condition %zu has no baseline run", i);
            return MS_EINVAL;
        }
        c->base.p_drive = exp(b->mean[0]);
        c->base.cf = exp(b->mean[1]);
        c->p_se_rel = b->se[0];
        c->cf_se_rel = b->se[1];
        c->base.p_drive_se = c->p_se_rel * c->base.p_drive;
        c->base.cf_se = c->cf_se_rel * c->base.cf;
        axis_add(&c->fric, c->base_mu, c->base.p_drive, c->base.cf, c->p_se_rel,
                 c->cf_se_rel);
        axis_add(&c->rest, c->base_e, c->base.p_drive, c->base.cf, c->p_se_rel,
                 c->cf_se_rel);
        for (int j = 0; j < c->n_pts; j++) {
            const struct pt *p = &c->pts[j];
            if (p->kind == GAP_RUN_FRICTION || p->kind == GAP_RUN_RESTITUTION)
                axis_add(p->kind == GAP_RUN_FRICTION ? &c->fric : &c->rest,
                         p->value, exp(p->mean[0]), exp(p->mean[1]), p->se[0],
                         p->se[1]);
        }
    }
    return MS_OK;
}

/*
 * Trend bases for smoothing a re-run signature across conditions, simplest
 * first. Every basis has a constant and ln n, ln d when they vary; then
 *   TREND_QUADRATIC  phi and phi^2 (phi^2 with >= 3 fillings),
 *   TREND_LEVELS     one level per filling (>= 3 fillings; a filling run
 *                    at one condition only is not smoothed there): the
 *                    flow regime, and with it how a
 *                    contact parameter acts, changes with the filling in
 *                    steps that no low polynomial follows (restitution's
 *                    collision-frequency signature on the Emax: -25 % at
 *                    0.1, about 0 at 0.2, -5 % at 0.3, README.md).
 * Fills x (nc rows of *k columns); returns 0, or -1 when the basis does
 * not apply to these conditions.
 */
enum trend { TREND_QUADRATIC = 0, TREND_LEVELS, TREND_COUNT };

#define FILL_LEVELS_MAX (WLS_COLS_MAX - 3)

static int trend_basis(const struct cond *conds, size_t nc, enum trend t,
                       double *x, size_t *k)
{
    double lo[3], hi[3], lev[FILL_LEVELS_MAX];
    int use[3], nlev = 0;

    for (int v = 0; v < 3; v++) {
        lo[v] = INFINITY;
        hi[v] = -INFINITY;
        for (size_t c = 0; c < nc; c++) {
            double val = v == 0   ? log(conds[c].n_rpm)
                         : v == 1 ? log(conds[c].d_mm)
                                  : conds[c].phi;
            lo[v] = fmin(lo[v], val);
            hi[v] = fmax(hi[v], val);
        }
        use[v] = isfinite(lo[v]) && isfinite(hi[v]) && hi[v] - lo[v] > 1e-9;
    }
    for (size_t c = 0; c < nc && use[2]; c++) {
        int j = 0;
        while (j < nlev && fabs(lev[j] - conds[c].phi) > 1e-9)
            j++;
        if (j == nlev) {
            if (nlev == FILL_LEVELS_MAX) {
                if (t == TREND_LEVELS)
                    return -1;
                continue;
            }
            lev[nlev++] = conds[c].phi;
        }
    }
    if (t == TREND_LEVELS && nlev < 3)
        return -1;
    *k = 1 + (size_t)use[0] + (size_t)use[1];
    if (t == TREND_QUADRATIC)
        *k += (size_t)use[2] + (size_t)(use[2] && nlev >= 3);
    else
        *k += (size_t)nlev - 1;
    if (*k > WLS_COLS_MAX || nc < 2 * *k)
        return -1;
    for (size_t c = 0; c < nc; c++) {
        double *row = &x[c * *k];
        double dphi = conds[c].phi - 0.25;
        size_t col = 0;
        row[col++] = 1.0;
        if (use[0])
            row[col++] = log(conds[c].n_rpm / GAP_N_REF_RPM);
        if (use[1])
            row[col++] = log(conds[c].d_mm / 10.0);
        if (t == TREND_QUADRATIC) {
            if (use[2])
                row[col++] = dphi;
            if (use[2] && nlev >= 3)
                row[col++] = dphi * dphi;
        } else {
            for (int j = 1; j < nlev; j++)
                row[col++] = fabs(conds[c].phi - lev[j]) < 1e-9 ? 1.0 : 0.0;
        }
    }
    return 0;
}

/*
 * Smooth the re-run signatures of one axis across conditions: for every
 * re-run value, the log change against the condition's own baseline is
 * replaced by its least-squares fit on the simplest trend basis
 * (trend_basis) that describes it within the runs' own errors (reduced
 * chi^2 <= 2). Independent DEM noise in every re-run would otherwise let a
 * one-parameter candidate pick, condition by condition, whichever
 * realisation lies closest to the data (a look-elsewhere effect), and
 * would carry a single run's scatter into every prediction. A signature
 * no basis describes (friction's, which changes sign with filling and
 * media) keeps its raw values. Skipped unless every condition has the
 * same axis. Returns 1 when some signature was smoothed.
 */
static int smooth_axis(struct cond *conds, size_t nc, int which)
{
    double x[TREND_COUNT][GAP_MEAS_MAX * WLS_COLS_MAX];
    double y[GAP_MEAS_MAX], w[GAP_MEAS_MAX];
    double beta[WLS_COLS_MAX], cov[WLS_COLS_MAX * WLS_COLS_MAX];
    size_t kt[TREND_COUNT];
    int ok[TREND_COUNT], any = 0;

    if (nc < 2 || nc > GAP_MEAS_MAX)
        return 0;
    struct axis *a0 = which ? &conds[0].rest : &conds[0].fric;
    if (a0->n < 2)
        return 0;
    for (size_t c = 1; c < nc; c++) {
        struct axis *a = which ? &conds[c].rest : &conds[c].fric;
        if (a->n != a0->n)
            return 0;
        for (int j = 0; j < a->n; j++)
            if (a->x[j] != a0->x[j])
                return 0;
    }
    for (int t = 0; t < TREND_COUNT; t++)
        ok[t] = trend_basis(conds, nc, (enum trend)t, x[t], &kt[t]) == 0;
    for (size_t c = 0; c < nc; c++)
        w[c] = 1.0;
    double bval = which ? conds[0].base_e : conds[0].base_mu;
    int base = -1;
    for (int i = 0; i < a0->n; i++)
        if (a0->x[i] == bval)
            base = i;
    for (size_t c = 1; c < nc; c++)
        if ((which ? conds[c].base_e : conds[c].base_mu) != bval)
            return 0;
    if (base < 0)
        return 0;
    for (int j = 0; j < a0->n; j++) {
        if (j == base)
            continue;
        for (int q = 0; q < 2; q++) {
            for (size_t c = 0; c < nc; c++) {
                struct axis *a = which ? &conds[c].rest : &conds[c].fric;
                double *ly = q ? a->lcf : a->lp;
                y[c] = ly[j] - ly[base];
            }
            for (int t = 0; t < TREND_COUNT; t++) {
                size_t k = kt[t];
                const double *xt = x[t];
                if (!ok[t] || wls(nc, k, xt, y, w, beta, cov) != 0)
                    continue;
                double chi = 0.0;
                for (size_t c = 0; c < nc; c++) {
                    struct axis *a = which ? &conds[c].rest : &conds[c].fric;
                    const double *se = q ? a->scf : a->sp;
                    double f = 0.0;
                    for (size_t i = 0; i < k; i++)
                        f += xt[c * k + i] * beta[i];
                    chi += (y[c] - f) * (y[c] - f) /
                           (se[j] * se[j] + se[base] * se[base]);
                }
                if (chi > 2.0 * (double)(nc - k))
                    continue;
                for (size_t c = 0; c < nc; c++) {
                    struct axis *a = which ? &conds[c].rest : &conds[c].fric;
                    double *ly = q ? a->lcf : a->lp;
                    double f = 0.0;
                    for (size_t i = 0; i < k; i++)
                        f += xt[c * k + i] * beta[i];
                    ly[j] = ly[base] + f;
                    a->lev[q] = (double)k / (double)nc;
                }
                any = 1;
                break;
            }
        }
    }
    return any;
}

/*
 * lambda of effect e: chi^2 of the null model fitted to pseudo-data made
 * by the effect at its nominal strength (clamped into the search box),
 * with the set's own uncertainties, less the DEM noise a re-run signature
 * carries by itself.
 */
static double effect_lambda(const struct ctx *c, const struct cond *conds,
                            size_t nc, enum gap_effect e,
                            const unsigned char *all, double *pred_buf)
{
    const struct gap_set *set = c->set;
    struct gap_set pseudo;
    double p[GAP_PARAM_MAX] = {0.0, 0.0}, lambda = 0.0, noise = 0.0;
    struct bounds b;
    struct gap_state s;

    effect_bounds(set, conds, nc, e, &b);
    gap_effect_nominal(e, p);
    for (int k = 0; k < b.n; k++)
        p[k] = fmin(b.hi[k], fmax(b.lo[k], p[k]));
    gap_effect_state(e, p, &s);
    pseudo = *set;
    pseudo.m = malloc(set->n * sizeof *pseudo.m);
    if (pseudo.m == NULL)
        return NAN;
    memcpy(pseudo.m, set->m, set->n * sizeof *pseudo.m);
    for (size_t i = 0; i < set->n; i++) {
        struct gap_measurement *m = &pseudo.m[i];
        const struct cond *cd = &conds[c->mc[i]];
        struct gap_dem d;
        double v;

        cond_dem(cd, &s, &d);
        gap_predict(m, &d, &s, &v, pred_buf, NULL);
        if (m->observable == GAP_OBS_TEMPERATURE) {
            memcpy(m->temperature_c, pred_buf, m->n_points * sizeof *pred_buf);
        } else {
            m->sigma *= v / m->value;
            m->value = v;
        }
        if (e == GAP_EFFECT_FRICTION || e == GAP_EFFECT_DAMPING) {
            /* Expected chi^2 of the signature's own noise: the re-run
             * points' errors (their mean square) and the baseline's. */
            struct ctx c0 = *c;
            struct mres r;
            struct gap_state neutral;
            gap_state_neutral(&neutral);
            meas_resid(&c0, i, &neutral, c->z, &r);
            int q = m->observable == GAP_OBS_COLLISION_FREQ;
            double se = q ? cd->cf_se_rel : cd->p_se_rel;
            const struct axis *ax =
                e == GAP_EFFECT_FRICTION ? &cd->fric : &cd->rest;
            double bval = e == GAP_EFFECT_FRICTION ? cd->base_mu : cd->base_e;
            double rr = 0.0;
            int nrr = 0;
            for (int j = 0; j < ax->n; j++)
                if (ax->x[j] != bval) {
                    double sj = q ? ax->scf[j] : ax->sp[j];
                    rr += sj * sj;
                    nrr++;
                }
            if (nrr > 0)
                rr /= nrr;
            noise += ax->lev[q] * (rr + se * se) / (r.sigma_log * r.sigma_log);
        }
    }
    struct ctx cp = *c;
    struct bounds nb;
    struct fit f;
    cp.set = &pseudo;
    effect_bounds(&pseudo, conds, nc, GAP_EFFECT_SCALE_FACTOR, &nb);
    fit_effect(&cp, GAP_EFFECT_SCALE_FACTOR, &nb, all, &f);
    lambda = f.chi2 - noise;
    free(pseudo.m);
    return lambda;
}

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
static void series_time_slope(const struct ctx *c, const struct gap_state *s,
                              struct gap_slope *out)
{
    double sxx = 0.0, sxy = 0.0, syy = 0.0;
    size_t npts = 0, nser = 0;
    struct mres r;

    out->slope = out->stderr_ = NAN;
    for (size_t i = 0; i < c->set->n; i++) {
        const struct gap_measurement *m = &c->set->m[i];
        double sw = 0.0, st = 0.0, sr = 0.0, stt = 0.0, str = 0.0, srr = 0.0;
        size_t k = 1, np = 0;
        if (m->observable != GAP_OBS_TEMPERATURE)
            continue;
        meas_resid(c, i, s, c->z, &r);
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

ms_err gap_diagnose(const struct gap_set *set, const struct gap_opts *o,
                    const struct gap_plan *plan,
                    const struct ms_result *results, struct gap_report *out,
                    char *msg, size_t msglen)
{
    struct gap_report rep;
    struct cond *conds = NULL;
    struct fold folds[2 * GAP_MEAS_MAX];
    int nf = 0, given = 0;
    unsigned char *all = NULL;
    double *pred = NULL, *z = NULL;
    double *raw_err = NULL, *hb = NULL;
    int *hcount = NULL;
    ms_err err = MS_ENOMEM;
    size_t n = set->n;

    memset(&rep, 0, sizeof rep);
    memset(folds, 0, sizeof folds);
    if (plan->n_meas != n) {
        snprintf(msg, msglen, "plan: made for %zu measurements, set has %zu",
                 plan->n_meas, n);
        return MS_EINVAL;
    }
    conds = calloc(plan->n_conditions, sizeof *conds);
    all = malloc(n);
    pred = calloc(GAP_SERIES_MAX, sizeof *pred);
    z = calloc(2 * GAP_SERIES_MAX + 2, sizeof *z);
    raw_err = calloc(n, sizeof *raw_err);
    hb = calloc(n, sizeof *hb);
    hcount = calloc(n, sizeof *hcount);
    rep.per = calloc(n, sizeof *rep.per);
    if (!conds || !all || !pred || !z || !raw_err || !hb || !hcount || !rep.per)
        goto out;
    memset(all, 1, n);
    err = load_conds(plan, results, o, conds, rep.sim_se_scale, msg, msglen);
    if (err != MS_OK)
        goto out;
    err = MS_ENOMEM;
    smooth_axis(conds, plan->n_conditions, 0);
    smooth_axis(conds, plan->n_conditions, 1);
    for (size_t i = 0; i < plan->n_conditions; i++) {
        const struct cond *cd = &conds[i];
        rep.smoothed[0] |= cd->fric.lev[0] < 1.0 || cd->fric.lev[1] < 1.0;
        rep.smoothed[1] |= cd->rest.lev[0] < 1.0 || cd->rest.lev[1] < 1.0;
    }

    struct ctx c = {set, conds, plan->meas_condition, pred, z};
    struct gap_state neutral;
    gap_state_neutral(&neutral);

    /* 1-2. The raw gap. */
    double sum_e2 = 0.0, sum_wl = 0.0, sum_w = 0.0;
    rep.n = n;
    for (size_t i = 0; i < n; i++) {
        struct mres r;
        size_t nz = meas_resid(&c, i, &neutral, z, &r);
        struct gap_meas_report *pm = &rep.per[i];
        memcpy(pm->id, set->m[i].id, GAP_ID_MAX);
        pm->observable = set->m[i].observable;
        pm->measured = r.measured;
        pm->simulated = r.simulated;
        pm->log_ratio = r.level;
        pm->sigma_log = r.sigma_log;
        pm->error_log = r.error_log;
        pm->holdout_before = NAN;
        pm->holdout_after = NAN;
        raw_err[i] = r.error_log;
        for (size_t j = 0; j < nz; j++)
            rep.chi2 += z[j] * z[j];
        rep.dof += (int)nz;
        sum_e2 += r.error_log * r.error_log;
        sum_wl += r.level / (r.sigma_log * r.sigma_log);
        sum_w += 1.0 / (r.sigma_log * r.sigma_log);
    }
    rep.rms_log = sqrt(sum_e2 / (double)n);
    rep.bias_log = sum_wl / sum_w;
    rep.p_value = chi2_sf(rep.chi2, rep.dof);
    rep.significant = rep.p_value < GAP_ALPHA;

    /* 3. Dependence of the level on ln n, ln d, phi, ln chambers. */
    {
        enum { NV = GAP_DEP_TIME };
        double x[GAP_MEAS_MAX * (NV + 1)], y[GAP_MEAS_MAX], w[GAP_MEAS_MAX];
        double beta[NV + 1], cov[(NV + 1) * (NV + 1)];
        double mean[NV] = {0.0}, *vals = malloc(n * NV * sizeof *vals);
        int use[NV];
        size_t k = 1;
        if (vals == NULL)
            goto out;
        for (size_t i = 0; i < n; i++) {
            const struct cond *cd = &conds[plan->meas_condition[i]];
            double *v = &vals[i * NV];
            v[GAP_DEP_SPEED] = log(cd->n_rpm);
            v[GAP_DEP_MEDIA] = log(cd->d_mm);
            v[GAP_DEP_FILLING] = cd->phi;
            v[GAP_DEP_CHAMBERS] = log((double)set->m[i].chambers);
            for (int q = 0; q < NV; q++)
                mean[q] += v[q] / (double)n;
        }
        for (int q = 0; q < GAP_DEP_N; q++) {
            rep.dep[q].slope = NAN;
            rep.dep[q].stderr_ = NAN;
        }
        for (int q = 0; q < NV; q++) {
            double lo = INFINITY, hi = -INFINITY;
            for (size_t i = 0; i < n; i++) {
                lo = fmin(lo, vals[i * NV + q]);
                hi = fmax(hi, vals[i * NV + q]);
            }
            use[q] = isfinite(lo) && isfinite(hi) && hi - lo > 1e-9;
            k += (size_t)use[q];
        }
        for (size_t i = 0; i < n; i++) {
            size_t col = 0;
            x[i * k + col++] = 1.0;
            for (int q = 0; q < NV; q++)
                if (use[q])
                    x[i * k + col++] = vals[i * NV + q] - mean[q];
            y[i] = rep.per[i].log_ratio;
            w[i] = 1.0 / (rep.per[i].sigma_log * rep.per[i].sigma_log);
        }
        free(vals);
        if (n > k && wls(n, k, x, y, w, beta, cov) == 0) {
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
                    rep.dep[q].slope = beta[col];
                    rep.dep[q].stderr_ = sqrt(sc * cov[col * k + col]);
                    col++;
                }
        }
        series_time_slope(&c, &neutral, &rep.dep[GAP_DEP_TIME]);
    }

    /* 4. Candidates on the folds. */
    nf = make_folds(set, folds, (int)(sizeof folds / sizeof folds[0]), &given);
    if (nf == 0)
        goto out;
    rep.holdout_given = given;
    rep.n_folds = nf;
    double raw_h2 = 0.0, raw_hchi2 = 0.0;
    size_t raw_hn = 0;
    for (int f = 0; f < nf; f++)
        for (size_t i = 0; i < n; i++)
            if (folds[f].test[i]) {
                struct mres r;
                size_t nz = meas_resid(&c, i, &neutral, z, &r);
                for (size_t j = 0; j < nz; j++)
                    raw_hchi2 += z[j] * z[j];
                raw_h2 += raw_err[i] * raw_err[i];
                raw_hn++;
                hb[i] += raw_err[i] * raw_err[i];
                hcount[i]++;
            }
    if (raw_hn == 0) {
        snprintf(msg, msglen, "holdout: no measurement is held out");
        err = MS_EINVAL;
        goto out;
    }
    rep.rms_before = sqrt(raw_h2 / (double)raw_hn);

    double *cand_after = calloc((size_t)GAP_EFFECT_COUNT * n, sizeof(double));
    if (cand_after == NULL)
        goto out;
    int nc_out = 0;
    for (int e = 0; e < GAP_EFFECT_COUNT; e++) {
        struct gap_candidate *cd = &rep.cand[nc_out];
        struct bounds b;
        struct fit fall;
        unsigned char *train_all = given ? folds[0].train : all;

        effect_bounds(set, conds, plan->n_conditions, (enum gap_effect)e, &b);
        memset(cd, 0, sizeof *cd);
        cd->effect = (enum gap_effect)e;
        cd->n_params = b.n;
        for (int k = 0; k < GAP_PARAM_MAX; k++) {
            cd->params[k] = NAN;
            cd->param_stderr[k] = NAN;
        }
        if (bounds_empty(&b)) {
            /* No re-runs to interpolate in: nothing to fit. */
            cd->train_rms_log = NAN;
            cd->holdout_rms_log = NAN;
            cd->holdout_chi2 = NAN;
            cd->score = INFINITY;
            cd->lambda = 0.0;
            cd->identifiable = 0;
            snprintf(cd->note, sizeof cd->note,
                     "Not evaluated: the plan has no DEM re-runs for it.");
            nc_out++;
            continue;
        }
        fit_effect(&c, (enum gap_effect)e, &b, train_all, &fall);
        for (int k = 0; k < b.n; k++) {
            cd->params[k] = fall.p[k];
            cd->param_stderr[k] = fall.se[k];
        }
        {
            struct gap_state s;
            double s2 = 0.0;
            size_t cnt = 0;
            gap_effect_state((enum gap_effect)e, fall.p, &s);
            for (size_t i = 0; i < n; i++)
                if (train_all[i]) {
                    struct mres r;
                    meas_resid(&c, i, &s, z, &r);
                    s2 += r.error_log * r.error_log;
                    cnt++;
                }
            cd->train_rms_log = cnt ? sqrt(s2 / (double)cnt) : NAN;
        }
        double h2 = 0.0, hchi2 = 0.0;
        size_t hn = 0;
        for (int f = 0; f < nf; f++) {
            struct fit ff;
            struct gap_state s;
            if (given)
                ff = fall;
            else
                fit_effect(&c, (enum gap_effect)e, &b, folds[f].train, &ff);
            gap_effect_state((enum gap_effect)e, ff.p, &s);
            for (size_t i = 0; i < n; i++) {
                if (!folds[f].test[i])
                    continue;
                struct mres r;
                size_t nz = meas_resid(&c, i, &s, z, &r);
                for (size_t j = 0; j < nz; j++)
                    hchi2 += z[j] * z[j];
                h2 += r.error_log * r.error_log;
                hn++;
                cand_after[(size_t)e * n + i] += r.error_log * r.error_log;
            }
        }
        cd->holdout_rms_log = sqrt(h2 / (double)hn);
        cd->holdout_chi2 = hchi2;
        cd->score = cd->holdout_rms_log * (1.0 + GAP_PENALTY * b.n);
        if (e == GAP_EFFECT_SCALE_FACTOR) {
            cd->lambda = NAN;
            cd->identifiable = 1;
            snprintf(cd->note, sizeof cd->note,
                     "The null model: one constant on every observable.");
        } else {
            cd->lambda = effect_lambda(&c, conds, plan->n_conditions,
                                       (enum gap_effect)e, all, pred);
            cd->identifiable = cd->lambda >= GAP_LAMBDA_MIN;
            if (cd->identifiable)
                snprintf(cd->note, sizeof cd->note,
                         "Distinguishable from a plain factor (lambda %.0f).",
                         cd->lambda);
            else
                snprintf(cd->note, sizeof cd->note,
                         "Not identifiable with these observables: within "
                         "their noise it looks like a plain factor (lambda "
                         "%.1f < %.0f); %s.",
                         cd->lambda, GAP_LAMBDA_MIN,
                         gap_effect_hint((enum gap_effect)e));
        }
        nc_out++;
    }
    rep.n_candidates = nc_out;

    /* 6. Cause. */
    const struct gap_candidate *null = &rep.cand[GAP_EFFECT_SCALE_FACTOR];
    int best = -1;
    rep.cause = -1;
    if (rep.significant) {
        for (int e = 0; e < nc_out; e++) {
            const struct gap_candidate *cd = &rep.cand[e];
            if (!cd->identifiable || !isfinite(cd->score))
                continue;
            if (best < 0 || cd->score < rep.cand[best].score)
                best = e;
        }
        if (best >= 0 && best != GAP_EFFECT_SCALE_FACTOR &&
            null->holdout_chi2 - rep.cand[best].holdout_chi2 < GAP_CAUSE_DCHI2)
            best = GAP_EFFECT_SCALE_FACTOR;
        if (best == GAP_EFFECT_SCALE_FACTOR &&
            !(raw_hchi2 - null->holdout_chi2 >= GAP_CAUSE_DCHI2))
            best = -1;
        rep.cause = best;
    }
    rep.location = rep.cause >= 0
                       ? gap_effect_location((enum gap_effect)rep.cause)
                       : GAP_LOC_NONE;
    if (rep.cause >= 0)
        rep.rms_after = rep.cand[rep.cause].holdout_rms_log;
    else
        rep.rms_after = rep.rms_before;
    rep.shrink =
        rep.rms_before > 0.0 ? 1.0 - rep.rms_after / rep.rms_before : 0.0;
    for (size_t i = 0; i < n; i++) {
        if (hcount[i] == 0)
            continue;
        rep.per[i].holdout = 1;
        rep.per[i].holdout_before = sqrt(hb[i] / hcount[i]);
        double a2 =
            rep.cause >= 0 ? cand_after[(size_t)rep.cause * n + i] : hb[i];
        rep.per[i].holdout_after = sqrt(a2 / hcount[i]);
    }
    free(cand_after);
    write_summary(&rep);
    qsort(rep.cand, (size_t)rep.n_candidates, sizeof rep.cand[0], cmp_score);
    *out = rep;
    rep.per = NULL;
    err = MS_OK;
out:
    if (err == MS_ENOMEM)
        snprintf(msg, msglen, "out of memory");
    for (int f = 0; f < (int)(sizeof folds / sizeof folds[0]); f++) {
        free(folds[f].train);
        free(folds[f].test);
    }
    free(rep.per);
    free(conds);
    free(all);
    free(pred);
    free(z);
    free(raw_err);
    free(hb);
    free(hcount);
    return err;
}
