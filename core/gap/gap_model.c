/*
 * gap_model.c — the model side of the gap diagnosis: the DEM counterparts
 * of a plan's conditions, the residuals of every measurement under a
 * candidate, the smoothing of the re-run signatures and the effect fits.
 *
 * Counterparts. Each condition of the set is one baseline DEM point (one
 * chamber, the geometric mean of its replicates). power_w and power_heat_w
 * are compared with chambers x P_drive, collision_frequency_hz with the
 * point's CF, a temperature series with the coolant curve that power
 * would give, T(t) = T_0 + chambers P_drive (t - t_0) / (m_f c_p) (Emax
 * paper, Eqs. 10-11 read backwards), each plus what the candidate adds
 * (gap_predict, gap_effects.c). DEM effects interpolate ln P and ln CF
 * piecewise linearly between the baseline and the re-runs of their
 * condition (the plan's grid), after the re-run signatures were smoothed
 * across the conditions (gap_smooth_axis).
 *
 * Residuals live in log space. Scalar observable: r = ln(y / y_sim),
 * sigma_log^2 = (sigma / y)^2 + (share x se / P)^2 (measurement and the
 * simulation's batch-means standard error, calibrated by the replicates
 * and with a relative floor). A series gives one log ratio per reading
 * that stands out of its noise, r_i = ln(rise_i / rise_sim_i),
 * sigma_i = sqrt(2) sigma_c / rise_i; its level is their weighted mean
 * (with the simulation's error and the series' own sigma_level_rel added:
 * an error common to every reading does not average out over them, GUM,
 * JCGM 100:2008, §5.2, correlated input quantities, with r = 1) and its
 * shape the deviations from that level. chi^2 = sum of squared
 * standardised levels and shapes.
 * error_log of a measurement is |r|, or the weighted RMS of r_i for a
 * series, so a curve that is right on average but bent the wrong way
 * still counts.
 *
 * Fits: bounded pattern search on chi^2 in the effect's search box (its
 * registry entry makes the box from the set's scales), the parameter
 * covariance from the Jacobian of the standardised residuals.
 *
 * Invariants: nothing here knows which effect made a set (the virtual
 * lab's truth never enters); every function is deterministic, with a
 * fixed order of operations, so a diagnosis repeats bit for bit; the
 * conditions are written only by gap_conds_load and gap_smooth_axis,
 * before the first residual is taken.
 */
#include "gap_int.h"

#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "stats.h"

#define GAP_GRID1 41 /* coarse grid of a 1-parameter fit */
#define GAP_GRID2 15 /* per axis, 2 parameters */

/* ------------------------------------------------------ DEM lookups */

static void axis_add(struct gap_axis *a, double x, double p, double cf,
                     double sp, double scf)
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
static double axis_eval(const struct gap_axis *a, const double *y, double x)
{
    int i = 0;

    if (a->n == 1)
        return y[0];
    while (i < a->n - 2 && x > a->x[i + 1])
        i++;
    return y[i] + (y[i + 1] - y[i]) * (x - a->x[i]) / (a->x[i + 1] - a->x[i]);
}

const struct gap_axis *gap_cond_axis(const struct gap_cond *c,
                                     enum gap_run_kind k)
{
    if (k == GAP_RUN_FRICTION)
        return &c->fric;
    if (k == GAP_RUN_RESTITUTION)
        return &c->rest;
    return NULL;
}

static void cond_dem(const struct gap_cond *c, const struct gap_state *s,
                     struct gap_dem *d)
{
    const struct gap_axis *a = NULL;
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

/* The same for the other files (cond_dem stays inlined in the residuals,
 * the inner loop of every fit). */
void gap_cond_dem(const struct gap_cond *c, const struct gap_state *s,
                  struct gap_dem *d)
{
    cond_dem(c, s, d);
}

/* Relative batch-means standard error of a result, with the floor. */
static double rel_se(double se, double v, double floor)
{
    return fmax(floor, (isfinite(se) ? se : 0.0) / v);
}

/* The point of run's kind and value in its condition, added if new. */
static struct gap_pt *cond_pt(struct gap_cond *c, const struct gap_run *run)
{
    for (int i = 0; i < c->n_pts; i++)
        if (c->pts[i].kind == run->kind &&
            (run->kind == GAP_RUN_BASE || c->pts[i].value == run->value))
            return &c->pts[i];
    if (c->n_pts == GAP_PTS_MAX)
        return NULL;
    struct gap_pt *p = &c->pts[c->n_pts++];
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
ms_err gap_conds_load(const struct gap_plan *plan, const struct ms_result *res,
                      const struct gap_opts *o, struct gap_cond *conds,
                      double *kappa, char *msg, size_t msglen)
{
    size_t nc = plan->n_conditions;
    double num[2] = {0.0, 0.0}, expect[2] = {0.0, 0.0};

    for (size_t r = 0; r < plan->n_runs; r++) {
        const struct gap_run *run = &plan->runs[r];
        const struct ms_result *x = &res[r];
        struct gap_cond *c = &conds[run->condition];

        if (!(x->power_drive_w > 0.0) || !(x->collision_frequency_hz > 0.0) ||
            !isfinite(x->power_drive_w) ||
            !isfinite(x->collision_frequency_hz)) {
            snprintf(msg, msglen,
                     "run %zu: DEM result has no positive drive power or "
                     "collision frequency (%g W, %g 1/s)",
                     r, x->power_drive_w, x->collision_frequency_hz);
            return MS_EINVAL;
        }
        struct gap_pt *p = cond_pt(c, run);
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
        const struct gap_pt *p = cond_pt(&conds[run->condition], run);
        if (p->n < 2)
            continue;
        double d[2] = {log(res[r].power_drive_w) - p->sum_l[0] / p->n,
                       log(res[r].collision_frequency_hz) - p->sum_l[1] / p->n};
        for (int q = 0; q < 2; q++)
            num[q] += d[q] * d[q];
    }
    for (size_t i = 0; i < nc; i++)
        for (int j = 0; j < conds[i].n_pts; j++) {
            const struct gap_pt *p = &conds[i].pts[j];
            for (int q = 0; q < 2 && p->n >= 2; q++)
                expect[q] += (p->n - 1) * p->sum_s2[q] / p->n;
        }
    for (int q = 0; q < 2; q++)
        kappa[q] = expect[q] > 0.0 ? sqrt(fmax(1.0, num[q] / expect[q])) : 1.0;
    for (size_t i = 0; i < nc; i++) {
        struct gap_cond *c = &conds[i];
        const struct gap_pt *b = NULL;
        for (int j = 0; j < c->n_pts; j++) {
            struct gap_pt *p = &c->pts[j];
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
            const struct gap_pt *p = &c->pts[j];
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

#define FILL_LEVELS_MAX (STATS_WLS_COLS_MAX - 3)

static int trend_basis(const struct gap_cond *conds, size_t nc, enum trend t,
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
    if (*k > STATS_WLS_COLS_MAX || nc < 2 * *k)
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
int gap_smooth_axis(struct gap_cond *conds, size_t nc, int which)
{
    double x[TREND_COUNT][GAP_MEAS_MAX * STATS_WLS_COLS_MAX];
    double y[GAP_MEAS_MAX], w[GAP_MEAS_MAX];
    double beta[STATS_WLS_COLS_MAX],
        cov[STATS_WLS_COLS_MAX * STATS_WLS_COLS_MAX];
    size_t kt[TREND_COUNT];
    int ok[TREND_COUNT], any = 0;

    if (nc < 2 || nc > GAP_MEAS_MAX)
        return 0;
    struct gap_axis *a0 = which ? &conds[0].rest : &conds[0].fric;
    if (a0->n < 2)
        return 0;
    for (size_t c = 1; c < nc; c++) {
        struct gap_axis *a = which ? &conds[c].rest : &conds[c].fric;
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
                struct gap_axis *a = which ? &conds[c].rest : &conds[c].fric;
                double *ly = q ? a->lcf : a->lp;
                y[c] = ly[j] - ly[base];
            }
            for (int t = 0; t < TREND_COUNT; t++) {
                size_t k = kt[t];
                const double *xt = x[t];
                if (!ok[t] || stats_wls(nc, k, xt, y, w, beta, cov) != 0)
                    continue;
                double chi = 0.0;
                for (size_t c = 0; c < nc; c++) {
                    struct gap_axis *a =
                        which ? &conds[c].rest : &conds[c].fric;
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
                    struct gap_axis *a =
                        which ? &conds[c].rest : &conds[c].fric;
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

/* ------------------------------------------------------- residuals */

/*
 * Standardised residuals of measurement i under state s into z (level
 * first, then the shape of a series). Returns the number written.
 */
size_t gap_meas_resid(const struct gap_ctx *c, size_t i,
                      const struct gap_state *s, double *z, struct gap_mres *r)
{
    const struct gap_measurement *m = &c->set->m[i];
    const struct gap_cond *cd = &c->conds[c->mc[i]];
    struct gap_dem d;
    double v, share;

    if (gap_observable_is_size(m->observable))
        return gap_white_resid(c, i, s, z, r);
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
        r->floor2 = sl * sl;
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
    double lvl = m->sigma_level_rel; /* common to every reading */
    size_t npts = (k - 1) / 2, nz = 1;
    for (size_t j = 0; j < npts; j++) {
        double lr = z[1 + 2 * j], sg = z[2 + 2 * j];
        z[nz++] = (lr - level) / sg;
    }
    r->level = level;
    r->sigma_log = sqrt(1.0 / sw + sim_log * sim_log + lvl * lvl);
    r->error_log = sqrt(fmax(swr2 / sw, 0.0));
    /* E[sum w r_j^2 / sum w] = npts / sum w for readings of variance
     * 1 / w, plus the simulation's share common to all. */
    r->floor2 = (double)npts / sw + sim_log * sim_log + lvl * lvl;
    r->simulated = v;
    r->measured = v * exp(level);
    z[0] = level / r->sigma_log;
    r->nz = nz;
    return nz;
}

/* chi^2 of the measurements with mask[i] set. */
static double chi2_of(const struct gap_ctx *c0, const struct gap_state *s,
                      const unsigned char *mask)
{
    double chi2 = 0.0;
    struct gap_mres r;
    struct gap_ctx cx = *c0, *c = &cx;

    cx.wmask = mask; /* the size rows whitened together (gap_white.c) */

    for (size_t i = 0; i < c->set->n; i++) {
        if (!mask[i])
            continue;
        size_t nz = gap_meas_resid(c, i, s, c->z, &r);
        for (size_t j = 0; j < nz; j++)
            chi2 += c->z[j] * c->z[j];
    }
    return chi2;
}

/* ------------------------------------------------------------- fits */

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

void gap_effect_bounds(const struct gap_set *set, const struct gap_cond *conds,
                       size_t nc, enum gap_effect e, struct gap_bounds *b)
{
    const struct gap_effect_desc *f = gap_effect_get(e);
    struct gap_scales sc = {.p_ref = 0.0,
                            .c_over_t = 0.0,
                            .rerun_lo = NAN,
                            .rerun_hi = NAN,
                            .size_min_um = INFINITY,
                            .size_max_um = 0.0};

    for (size_t i = 0; i < set->n; i++) {
        const struct gap_measurement *m = &set->m[i];
        sc.p_ref = fmax(sc.p_ref, power_scale(m));
        if (m->observable == GAP_OBS_X50) {
            sc.n_size++;
            sc.size_min_um = fmin(sc.size_min_um, m->value);
            sc.size_max_um = fmax(sc.size_max_um, m->value);
        }
        if (m->observable == GAP_OBS_PSD) {
            sc.n_size++;
            sc.size_min_um = fmin(sc.size_min_um, m->sizes_um[0]);
            sc.size_max_um = fmax(sc.size_max_um, m->sizes_um[m->n_sizes - 1]);
        }
        if (m->observable == GAP_OBS_TEMPERATURE)
            sc.c_over_t =
                fmax(sc.c_over_t, gap_coolant_heat_capacity(m) /
                                      (m->t_s[m->n_points - 1] - m->t_s[0]));
        if (m->observable == GAP_OBS_POWER_HEAT)
            sc.c_over_t =
                fmax(sc.c_over_t, gap_coolant_heat_capacity(m) / m->window_s);
    }
    if (!(sc.p_ref > 0.0))
        sc.p_ref = 100.0;
    if (!(sc.c_over_t > 0.0))
        sc.c_over_t = 1.0;
    if (f->rerun != GAP_RUN_BASE) {
        /* The range every condition's re-runs cover. */
        sc.rerun_lo = -INFINITY;
        sc.rerun_hi = INFINITY;
        for (size_t c = 0; c < nc; c++) {
            const struct gap_axis *a = gap_cond_axis(&conds[c], f->rerun);
            sc.rerun_lo = fmax(sc.rerun_lo, a->x[0]);
            sc.rerun_hi = fmin(sc.rerun_hi, a->x[a->n - 1]);
        }
    }
    *b = (struct gap_bounds){.n = f->n_params};
    f->bounds(&sc, b);
}

int gap_bounds_empty(const struct gap_bounds *b)
{
    for (int k = 0; k < b->n; k++)
        if (!(b->hi[k] > b->lo[k]))
            return 1;
    return 0;
}

static double from_unit(const struct gap_bounds *b, int k, double u)
{
    if (b->logscale[k])
        return exp(log(b->lo[k]) + u * (log(b->hi[k]) - log(b->lo[k])));
    return b->lo[k] + u * (b->hi[k] - b->lo[k]);
}

static double objective(const struct gap_ctx *c, enum gap_effect e,
                        const struct gap_bounds *b, const double *u,
                        const unsigned char *mask)
{
    double p[GAP_PARAM_MAX] = {0.0, 0.0};
    struct gap_state s;

    for (int k = 0; k < b->n; k++)
        p[k] = from_unit(b, k, u[k]);
    gap_effect_state(e, p, &s);
    return chi2_of(c, &s, mask);
}

/*
 * Standard errors of the fitted out->p: the covariance (J^T J)^-1 of the
 * standardised residuals z (J = dz/dp by central differences, clipped to
 * the box), the curvature matrix of chi^2 at its minimum (Numerical
 * Recipes, 3rd ed., §15.5), scaled by the reduced chi^2 out->chi2 /
 * (N - p) when the fit is worse than the noise (> 1). Leaves se NAN where
 * the curvature is not positive.
 */
static void fit_stderr(const struct gap_ctx *c0, enum gap_effect e,
                       const struct gap_bounds *b, const unsigned char *mask,
                       struct gap_fit *out)
{
    struct gap_ctx cx = *c0, *c = &cx;
    size_t nz = 0;

    cx.wmask = mask; /* the size rows whitened together (gap_white.c) */
    {
        struct gap_state s;
        struct gap_mres r;
        gap_effect_state(e, out->p, &s);
        for (size_t i = 0; i < c->set->n; i++)
            if (mask[i])
                nz += gap_meas_resid(c, i, &s, c->z, &r);
    }
    double *jac = calloc(nz * (size_t)b->n + 1, sizeof *jac);
    for (int k = 0; k < GAP_PARAM_MAX; k++)
        out->se[k] = NAN;
    if (jac == NULL)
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
            struct gap_mres r;
            size_t at = 0;
            gap_effect_state(e, side ? pm : pp, &s);
            for (size_t i = 0; i < c->set->n; i++) {
                if (!mask[i])
                    continue;
                size_t m = gap_meas_resid(c, i, &s, c->z, &r);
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
    double scale = nz > (size_t)b->n
                       ? fmax(1.0, out->chi2 / (double)(nz - (size_t)b->n))
                       : 1.0;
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
}

/*
 * Minimise chi^2 over the box: coarse grid, then a compass (pattern)
 * search that halves its step until 1e-7 of the range. Deterministic and
 * robust against the kinks of the piecewise-linear DEM interpolation.
 */
/* objective() as the pattern search's objective. */
struct effect_obj {
    const struct gap_ctx *c;
    enum gap_effect e;
    const struct gap_bounds *b;
    const unsigned char *mask;
};

static double effect_obj_at(const double *u, void *ctx)
{
    const struct effect_obj *o = ctx;
    return objective(o->c, o->e, o->b, u, o->mask);
}

void gap_fit_effect(const struct gap_ctx *c, enum gap_effect e,
                    const struct gap_bounds *b, const unsigned char *mask,
                    struct gap_fit *out)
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
    {
        struct effect_obj o = {c, e, b, mask};
        best = gap_pattern_search(b->n, u, best,
                                  1.0 / (b->n == 1 ? GAP_GRID1 : GAP_GRID2),
                                  1e-7, effect_obj_at, &o);
    }
    out->chi2 = best;
    for (int k = 0; k < b->n; k++)
        out->p[k] = from_unit(b, k, u[k]);
    fit_stderr(c, e, b, mask, out);
}
