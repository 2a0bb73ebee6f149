/*
 * gap_combo.c — combinations of effects for the compound cause and the
 * next experiments: their state, joint search box, joint fit, covariance
 * and the Jacobian of their residuals (gap_int.h).
 *
 * A combination acts through one gap_state: the neutral state, then every
 * member's registry function, which writes only that effect's own fields
 * (drive losses c1, c3; heat loss h; pump heat; friction; restitution), so
 * the members add up exactly as the forward model composes them
 * (gap_predict: P_in = chambers P_drive(mu or e) + P_loss + P_pump into a
 * Newton-cooled coolant). Two DEM effects are never combined: the plan
 * re-runs one contact parameter at a time, and a combination of both would
 * need runs at both values jointly.
 *
 * The joint fit minimises chi^2 over the box on the unit cube: a grid scan
 * of each parameter in turn (coordinate descent on a grid, twice round),
 * then a compass search that halves its step until 1e-7 of the range, as
 * gap_fit_effect does for one effect (which a single-member combination
 * calls, so that a compound cause of one effect is the candidate itself,
 * bit for bit). The covariance is s^2 (J^T J)^-1 of the standardised
 * residuals z, J = dz/du by central differences on the unit box, s^2 the
 * reduced chi^2 when above 1 (Numerical Recipes, 3rd ed., §15.5), mapped
 * to the parameters' units by dp/du.
 *
 * Invariants: deterministic, fixed order of operations; a combination's
 * parameters are its members' in member order.
 */
#include "gap_int.h"

#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "stats.h"

#define COMBO_GRID   41   /* grid points per parameter of a scan */
#define COMBO_SWEEPS 2    /* scans round all parameters */
#define COMBO_STEP   1e-7 /* compass step at which the search stops */
#define COMBO_H      1e-4 /* difference step on the unit box */
#define ROWS_MAX     (2 * GAP_SERIES_MAX + 2)

void gap_combo_state(const struct gap_combo *k, const double *p,
                     struct gap_state *s)
{
    int off = 0;

    gap_state_neutral(s);
    for (int j = 0; j < k->n; j++) {
        const struct gap_effect_desc *f = gap_effect_get(k->e[j]);
        f->state(p + off, s);
        off += f->n_params;
    }
}

int gap_combo_compatible(const struct gap_combo *k, enum gap_effect e)
{
    const struct gap_effect_desc *f = gap_effect_get(e);

    if (f == NULL || k->n >= GAP_COMBO_MAX)
        return 0;
    if (e == GAP_EFFECT_SCALE_FACTOR && k->n > 0)
        return 0; /* the null model is the reference, never a member */
    for (int j = 0; j < k->n; j++) {
        const struct gap_effect_desc *g = gap_effect_get(k->e[j]);
        if (k->e[j] == e || k->e[j] == GAP_EFFECT_SCALE_FACTOR)
            return 0;
        if (f->rerun != GAP_RUN_BASE && g->rerun != GAP_RUN_BASE)
            return 0;
    }
    return 1;
}

int gap_combo_bounds(const struct gap_set *set, const struct gap_cond *conds,
                     size_t nc, const struct gap_combo *k,
                     struct gap_cbounds *b)
{
    int empty = 0;

    memset(b, 0, sizeof *b);
    for (int j = 0; j < k->n; j++) {
        struct gap_bounds one;
        gap_effect_bounds(set, conds, nc, k->e[j], &one);
        empty |= gap_bounds_empty(&one);
        b->off[j] = b->n;
        for (int q = 0; q < one.n; q++) {
            b->lo[b->n] = one.lo[q];
            b->hi[b->n] = one.hi[q];
            b->logscale[b->n] = one.logscale[q];
            b->n++;
        }
    }
    return empty;
}

static double from_unit(const struct gap_cbounds *b, int j, double u)
{
    if (b->logscale[j])
        return exp(log(b->lo[j]) + u * (log(b->hi[j]) - log(b->lo[j])));
    return b->lo[j] + u * (b->hi[j] - b->lo[j]);
}

static double to_unit(const struct gap_cbounds *b, int j, double x)
{
    double u;
    if (b->logscale[j])
        u = (log(x) - log(b->lo[j])) / (log(b->hi[j]) - log(b->lo[j]));
    else
        u = (x - b->lo[j]) / (b->hi[j] - b->lo[j]);
    return isfinite(u) ? fmin(1.0, fmax(0.0, u)) : 0.5;
}

/* dp/du at p (the map's slope). */
static double unit_slope(const struct gap_cbounds *b, int j, double p)
{
    if (b->logscale[j])
        return p * (log(b->hi[j]) - log(b->lo[j]));
    return b->hi[j] - b->lo[j];
}

static double chi2_at(const struct gap_ctx *c0, const struct gap_combo *k,
                      const struct gap_cbounds *b, const double *u,
                      const unsigned char *mask)
{
    double p[GAP_COMBO_PARAMS], chi2 = 0.0;
    struct gap_state s;
    struct gap_mres r;
    struct gap_ctx cx = *c0, *c = &cx;

    cx.wmask = mask; /* the size rows whitened together (gap_white.c) */

    for (int j = 0; j < b->n; j++)
        p[j] = from_unit(b, j, u[j]);
    gap_combo_state(k, p, &s);
    for (size_t i = 0; i < c->set->n; i++) {
        if (!mask[i])
            continue;
        size_t nz = gap_meas_resid(c, i, &s, c->z, &r);
        for (size_t q = 0; q < nz; q++)
            chi2 += c->z[q] * c->z[q];
    }
    return chi2;
}

/*
 * Covariance of the fitted out->p (see the file top): J on the unit box by
 * central differences clipped to it, (J^T J)^-1 scaled by the reduced
 * chi^2 when above 1, mapped by dp/du.
 */
static void combo_cov(const struct gap_ctx *c0, const struct gap_combo *k,
                      const struct gap_cbounds *b, const unsigned char *mask,
                      struct gap_cfit *out)
{
    struct gap_ctx cx = *c0, *c = &cx;
    int n = b->n;

    cx.wmask = mask; /* the size rows whitened together (gap_white.c) */
    double a[GAP_COMBO_PARAMS * GAP_COMBO_PARAMS] = {0.0};
    double inv[GAP_COMBO_PARAMS * GAP_COMBO_PARAMS];
    double z[ROWS_MAX], g[ROWS_MAX * GAP_COMBO_PARAMS];
    size_t rows = 0;

    for (int j = 0; j < n * n; j++)
        out->cov[j] = NAN;
    for (int j = 0; j < n; j++)
        out->se[j] = NAN;
    for (size_t i = 0; i < c->set->n; i++) {
        if (!mask[i])
            continue;
        size_t m = gap_combo_rows(c, k, b, out->p, i, z, g);
        for (size_t q = 0; q < m; q++)
            for (int r = 0; r < n; r++)
                for (int s = 0; s < n; s++)
                    a[r * n + s] += g[q * n + r] * g[q * n + s];
        rows += m;
    }
    if (stats_sym_inverse((size_t)n, a, inv) != 0)
        return;
    double scale = rows > (size_t)n
                       ? fmax(1.0, out->chi2 / (double)(rows - (size_t)n))
                       : 1.0;
    for (int r = 0; r < n; r++)
        for (int s = 0; s < n; s++)
            out->cov[r * n + s] = scale * inv[r * n + s] *
                                  unit_slope(b, r, out->p[r]) *
                                  unit_slope(b, s, out->p[s]);
    for (int r = 0; r < n; r++)
        if (out->cov[r * n + r] > 0.0)
            out->se[r] = sqrt(out->cov[r * n + r]);
}

size_t gap_combo_rows(const struct gap_ctx *c, const struct gap_combo *k,
                      const struct gap_cbounds *b, const double *p, size_t i,
                      double *z, double *g)
{
    struct gap_state s;
    struct gap_mres r;
    double zp[ROWS_MAX], zm[ROWS_MAX];
    size_t m;

    gap_combo_state(k, p, &s);
    m = gap_meas_resid(c, i, &s, z, &r);
    for (int j = 0; j < b->n; j++) {
        double pp[GAP_COMBO_PARAMS], pm[GAP_COMBO_PARAMS];
        double u = to_unit(b, j, p[j]);
        double up = fmin(1.0, u + COMBO_H), dn = fmax(0.0, u - COMBO_H);
        memcpy(pp, p, (size_t)b->n * sizeof *p);
        memcpy(pm, p, (size_t)b->n * sizeof *p);
        pp[j] = from_unit(b, j, up);
        pm[j] = from_unit(b, j, dn);
        gap_combo_state(k, pp, &s);
        gap_meas_resid(c, i, &s, zp, &r);
        gap_combo_state(k, pm, &s);
        gap_meas_resid(c, i, &s, zm, &r);
        for (size_t q = 0; q < m; q++)
            g[q * (size_t)b->n + (size_t)j] = (zp[q] - zm[q]) / (up - dn);
    }
    return m;
}

/* A single effect: gap_fit_effect() in its own box. */
static void fit_single(const struct gap_ctx *c, const struct gap_combo *k,
                       const struct gap_cbounds *b, const unsigned char *mask,
                       struct gap_cfit *out)
{
    struct gap_bounds one = {.n = b->n};
    struct gap_fit f;

    for (int j = 0; j < b->n; j++) {
        one.lo[j] = b->lo[j];
        one.hi[j] = b->hi[j];
        one.logscale[j] = b->logscale[j];
    }
    gap_fit_effect(c, k->e[0], &one, mask, &f);
    out->chi2 = f.chi2;
    for (int j = 0; j < b->n; j++)
        out->p[j] = f.p[j];
    combo_cov(c, k, b, mask, out);
    for (int j = 0; j < b->n; j++)
        out->se[j] = f.se[j]; /* the candidate's own, bit for bit */
}

/* chi2_at as the pattern search's objective. */
struct combo_obj {
    const struct gap_ctx *c;
    const struct gap_combo *k;
    const struct gap_cbounds *b;
    const unsigned char *mask;
};

static double combo_obj_at(const double *u, void *ctx)
{
    const struct combo_obj *o = ctx;
    return chi2_at(o->c, o->k, o->b, u, o->mask);
}

void gap_combo_fit(const struct gap_ctx *c, const struct gap_combo *k,
                   const struct gap_cbounds *b, const unsigned char *mask,
                   const double *start, struct gap_cfit *out)
{
    double u[GAP_COMBO_PARAMS], best;
    int n = b->n;

    memset(out, 0, sizeof *out);
    if (k->n == 1) {
        fit_single(c, k, b, mask, out);
        return;
    }
    for (int j = 0; j < n; j++)
        u[j] = start ? to_unit(b, j, start[j]) : 0.5;
    best = chi2_at(c, k, b, u, mask);
    for (int sweep = 0; sweep < COMBO_SWEEPS; sweep++)
        for (int j = 0; j < n; j++)
            for (int g = 0; g < COMBO_GRID; g++) {
                double t[GAP_COMBO_PARAMS];
                memcpy(t, u, (size_t)n * sizeof *u);
                t[j] = (double)g / (COMBO_GRID - 1);
                double f = chi2_at(c, k, b, t, mask);
                if (f < best) {
                    best = f;
                    u[j] = t[j];
                }
            }
    {
        struct combo_obj o = {c, k, b, mask};
        best = gap_pattern_search(n, u, best, 1.0 / COMBO_GRID, COMBO_STEP,
                                  combo_obj_at, &o);
    }
    out->chi2 = best;
    for (int j = 0; j < n; j++)
        out->p[j] = from_unit(b, j, u[j]);
    combo_cov(c, k, b, mask, out);
}
