/*
 * gap_size.c — the size observables of the gap diagnosis (x50_um, psd;
 * docs/gap.md#size-distributions): what a lab measures most, the product
 * fineness after t seconds of grinding.
 *
 * Counterpart. A size measurement of a condition is compared with the
 * kinetics of core/grind (grind_run_adjusted: active mass, breakage
 * probability, selection S_i from the per-class SE spectrum, Austin's
 * breakage function, the batch grinding equation; docs/grinding.md) on
 * that condition's baseline DEM spectra (the mean of its replicates),
 * with the set's powder and material, at the measurement's t_s. A
 * candidate acts through the state: active_factor multiplies m_A,
 * x_lim_um cuts S_i off below it, cushion_um makes SE per event eta SE
 * (eta = 1 / (1 + L / L_c)), size_factor is the instrument's reading
 * of sizes (the passing read at size x is the true passing at x /
 * size_factor, the x50 read is size_factor x the true one). A state with
 * friction or restitution set reads the condition's re-runs: the
 * kinetics of the two re-runs (or baseline) that bracket the parameter,
 * their passing and ln x50 interpolated linearly in it (state_bracket),
 * so the DEM effects act on the size data as on power.
 *
 * Residuals. psd: one row per measured size, z_k = (Q_k - Q_model(x_k)) /
 * sigma_k, passing being a fraction in [0, 1]. x50_um: one row, ln(x50 /
 * x50_model) / (sigma / x50). The measurement's level and error_log are
 * ln(x50 measured / x50 model) (psd: its measured x50 read log-linearly
 * between the points that bracket 0.5), with sigma_log the sigma of
 * passing there over the slope dQ/d ln x (first-order propagation, GUM,
 * JCGM 100:2008, §5.1.2).
 *
 * Material. Given when the powder's breakage passes grind_powder_check;
 * otherwise the Vogel-Peukert f_mat and x W_m,min are fitted once, by
 * grind_fit_run (least squares in log parameters, docs/grinding.md#the-fit)
 * on the training size data against the raw DEM, shared by the whole set
 * and then held fixed for every candidate: the report says which. A
 * capture or sizing factor that trades off against them is then partly
 * absorbed, which the identifiability judgement shows (docs/gap.md).
 *
 * Invariants: the kinetics are core/grind's own (no equation here
 * restates them); a failing kinetics gives a fixed large residual, never
 * NAN, so a fit stays defined.
 */
#include "gap_int.h"

#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "millsim/grind/grind_fit.h"
#include "stats.h"

/* The cache of a condition: the kinetics at all its grinding times for
 * the last SIZE_CACHE_N (active_factor, x_lim_um, cushion, material)
 * keys, round robin (the next-experiment search refits the material). A
 * fit moves those two only for the capture and limit candidates; every
 * other candidate, and sizing_offset, reads the same entry. */
#define SIZE_CACHE_N 8

struct size_entry {
    int used, ok;
    double active, xlim, cushion;
    double f_mat, x_wmin; /* the material it ran with */
    int point;            /* its mill: -1 the baseline, else size_point */
    struct grind_report rep;
};

/* A DEM parameter axis of a condition's spectra: the baseline and the
 * re-runs of one kind (friction [0], restitution [1]), each the mean of
 * its replicates, sorted by value. */
struct size_axis {
    int n;
    double x[GAP_AXIS_MAX];
    int count[GAP_AXIS_MAX];
    struct grind_mill mill[GAP_AXIS_MAX];
};

struct gap_size_cache {
    int ntimes;
    double t[GRIND_MAX_TIMES];
    int next;
    struct size_entry e[SIZE_CACHE_N];
    /* The DEM's error (size_dem): the kinetics under the neutral state at
     * every time t and t (1 + delta) (dem_time), computed once. */
    int ntdem, dem_done, dem_ok;
    double tdem[GRIND_MAX_TIMES];
    struct grind_report dem_rep;
    struct size_axis ax[2];
};

void gap_size_cache_free(struct gap_cond *conds, size_t nc)
{
    for (size_t i = 0; conds && i < nc; i++) {
        free(conds[i].size_cache);
        conds[i].size_cache = NULL;
    }
}

/* Residual of a measurement whose kinetics failed (no mill, no breakage):
 * as far off as ln(1e4). */
#define SIZE_FAIL_LOG 9.2

int gap_set_has_size(const struct gap_set *set)
{
    for (size_t i = 0; i < set->n; i++)
        if (gap_observable_is_size(set->m[i].observable))
            return 1;
    return 0;
}

/* The relative standard error of a condition's collision rates, the
 * level of its spectra (the calibrated CF error of gap_conds_load). */
static double dem_rel(const struct gap_cond *cd)
{
    return isfinite(cd->cf_se_rel) && cd->cf_se_rel > 0.0 ? cd->cf_se_rel : 0.0;
}

/* The grinding time that stands for the DEM's error on the kinetics: the
 * batch grinding equation depends on the rates only through S_i t, and
 * every S_i is linear in the collision rates (docs/grinding.md), so rates
 * (1 + delta) x the simulated ones give the products of time t (1 +
 * delta). */
static double dem_time(double t, double delta)
{
    return t * (1.0 + delta);
}

/* Point of value x on axis a (added, zeroed, if new); NULL when full. */
static struct grind_mill *axis_point(struct size_axis *a, double x)
{
    int i = 0;

    while (i < a->n && a->x[i] != x)
        i++;
    if (i < a->n) {
        a->count[i]++;
        return &a->mill[i];
    }
    if (a->n == GAP_AXIS_MAX)
        return NULL;
    a->n++;
    a->x[i] = x;
    a->count[i] = 1;
    memset(&a->mill[i], 0, sizeof a->mill[i]);
    return &a->mill[i];
}

/* The friction and restitution axes of every condition with a cache:
 * its baseline mill at the baseline's value, and every re-run's spectra
 * (the mean of a value's replicates), sorted by value. */
static ms_err load_axes(const struct gap_plan *plan,
                        const struct ms_result *res, struct gap_cond *conds,
                        char *msg, size_t msglen)
{
    for (size_t i = 0; i < plan->n_conditions; i++) {
        struct gap_size_cache *sc = conds[i].size_cache;
        if (sc == NULL)
            continue;
        double x[2] = {conds[i].base_mu, conds[i].base_e};
        for (int w = 0; w < 2; w++) {
            struct grind_mill *p = axis_point(&sc->ax[w], x[w]);
            *p = conds[i].mill;
        }
    }
    for (size_t r = 0; r < plan->n_runs; r++) {
        const struct gap_run *run = &plan->runs[r];
        struct gap_size_cache *sc = conds[run->condition].size_cache;
        struct grind_mill m, *p;
        char sub[200];
        int w = run->kind == GAP_RUN_FRICTION      ? 0
                : run->kind == GAP_RUN_RESTITUTION ? 1
                                                   : -1;
        if (sc == NULL || w < 0)
            continue;
        if (grind_mill_from_dem(&run->spec, &res[r], &m, sub, sizeof sub)) {
            snprintf(msg, msglen, "run %zu: %s (size measurements need it)", r,
                     sub);
            return MS_EINVAL;
        }
        if ((p = axis_point(&sc->ax[w], run->value)) == NULL)
            continue;
        if (sc->ax[w].count[p - sc->ax[w].mill] == 1) {
            *p = m;
            continue;
        }
        for (int k = 0; k < GRIND_NCONTACT; k++)
            for (int b = 0; b < MS_SPECTRUM_BINS; b++)
                p->collisions_per_s[k][b] += m.collisions_per_s[k][b];
        p->power_normal_w += m.power_normal_w;
        p->power_total_w += m.power_total_w;
    }
    for (size_t i = 0; i < plan->n_conditions; i++) {
        struct gap_size_cache *sc = conds[i].size_cache;
        for (int w = 0; sc && w < 2; w++) {
            struct size_axis *a = &sc->ax[w];
            for (int j = 0; j < a->n; j++) {
                double k = (double)a->count[j];
                for (int q = 0; q < GRIND_NCONTACT && k > 1.0; q++)
                    for (int b = 0; b < MS_SPECTRUM_BINS; b++)
                        a->mill[j].collisions_per_s[q][b] /= k;
                if (k > 1.0) {
                    a->mill[j].power_normal_w /= k;
                    a->mill[j].power_total_w /= k;
                }
            }
            for (int j = 1; j < a->n; j++) /* insertion sort by value */
                for (int q = j; q > 0 && a->x[q - 1] > a->x[q]; q--) {
                    double tx = a->x[q];
                    int tc = a->count[q];
                    struct grind_mill tm = a->mill[q];
                    a->x[q] = a->x[q - 1];
                    a->count[q] = a->count[q - 1];
                    a->mill[q] = a->mill[q - 1];
                    a->x[q - 1] = tx;
                    a->count[q - 1] = tc;
                    a->mill[q - 1] = tm;
                }
        }
    }
    return MS_OK;
}

/*
 * Where a state with friction or restitution set lies on the condition's
 * axis of that parameter (the baseline and the re-runs' mean spectra,
 * sorted): *w the axis, *i the lower of the two points that bracket the
 * value (the end pair outside them), *f its place, 0 at point i and 1 at
 * i + 1 (linear extrapolation beyond). 1 when the model interpolates;
 * 0 (the baseline mill alone) when the state sets neither or the axis
 * has fewer than two points.
 *
 * The model interpolates the kinetics' outputs, not their input spectra:
 * to first order in the parameter the two agree (the kinetics are smooth
 * in the rates, Taylor's theorem), as gap_model.c interpolates ln P and
 * ln CF, and this way a fit over the parameter needs the kinetics of the
 * axis points only, not one run of them per value tried.
 */
static int state_bracket(const struct gap_cond *cd, const struct gap_state *s,
                         int *w, int *i, double *f)
{
    const struct size_axis *a;
    double x;

    if (cd->size_cache == NULL)
        return 0;
    if (isfinite(s->friction)) {
        *w = 0;
        x = s->friction;
    } else if (isfinite(s->restitution)) {
        *w = 1;
        x = s->restitution;
    } else {
        return 0;
    }
    a = &cd->size_cache->ax[*w];
    if (a->n < 2)
        return 0;
    *i = 0;
    while (*i < a->n - 2 && x > a->x[*i + 1])
        (*i)++;
    *f = (x - a->x[*i]) / (a->x[*i + 1] - a->x[*i]);
    return 1;
}

ms_err gap_size_conds(const struct gap_set *set, const struct gap_plan *plan,
                      const struct ms_result *res, struct gap_cond *conds,
                      char *msg, size_t msglen)
{
    size_t nc = plan->n_conditions;
    int *need = calloc(nc + 1, sizeof *need);
    ms_err err = MS_OK;

    if (need == NULL)
        return MS_ENOMEM;
    /* 1: a condition with size data; 2: any other of a set with size
     * data, where the next-experiment search may propose some
     * (gap_next_cand.c): its kinetics are optional. */
    for (size_t i = 0; i < nc && gap_set_has_size(set); i++)
        need[i] = 2;
    for (size_t i = 0; i < set->n; i++)
        if (gap_observable_is_size(set->m[i].observable))
            need[plan->meas_condition[i]] = 1;
    for (size_t r = 0; r < plan->n_runs; r++) {
        const struct gap_run *run = &plan->runs[r];
        struct gap_cond *c = &conds[run->condition];
        struct grind_mill m;
        char sub[200];

        if (run->kind != GAP_RUN_BASE || !need[run->condition])
            continue;
        if (grind_mill_from_dem(&run->spec, &res[r], &m, sub, sizeof sub)) {
            if (need[run->condition] == 2)
                continue;
            snprintf(msg, msglen, "run %zu: %s (size measurements need it)", r,
                     sub);
            err = MS_EINVAL;
            goto out;
        }
        if (c->has_mill == 0) {
            c->mill = m;
        } else {
            for (int k = 0; k < GRIND_NCONTACT; k++)
                for (int b = 0; b < MS_SPECTRUM_BINS; b++)
                    c->mill.collisions_per_s[k][b] += m.collisions_per_s[k][b];
            c->mill.power_normal_w += m.power_normal_w;
            c->mill.power_total_w += m.power_total_w;
        }
        c->has_mill++;
    }
    for (size_t i = 0; i < nc; i++) {
        struct gap_cond *c = &conds[i];
        double k = (double)c->has_mill;
        if (c->has_mill <= 1)
            continue;
        for (int q = 0; q < GRIND_NCONTACT; q++)
            for (int b = 0; b < MS_SPECTRUM_BINS; b++)
                c->mill.collisions_per_s[q][b] /= k;
        c->mill.power_normal_w /= k;
        c->mill.power_total_w /= k;
        c->has_mill = 1;
    }
    /* The caches, with every grinding time of the condition's size data. */
    for (size_t i = 0; i < set->n; i++) {
        const struct gap_measurement *m = &set->m[i];
        struct gap_cond *c = &conds[plan->meas_condition[i]];
        int k = 0;
        if (!gap_observable_is_size(m->observable) || !c->has_mill)
            continue;
        if (c->size_cache == NULL) {
            c->size_cache = calloc(1, sizeof *c->size_cache);
            if (c->size_cache == NULL) {
                err = MS_ENOMEM;
                goto out;
            }
        }
        struct gap_size_cache *sc = c->size_cache;
        double tt[2] = {m->t_grind_s, dem_time(m->t_grind_s, dem_rel(c))};
        while (k < sc->ntimes && sc->t[k] != m->t_grind_s)
            k++;
        if (k == sc->ntimes && k < GRIND_MAX_TIMES)
            sc->t[sc->ntimes++] = m->t_grind_s;
        for (int j = 0; j < 2 && dem_rel(c) > 0.0; j++) {
            k = 0;
            while (k < sc->ntdem && sc->tdem[k] != tt[j])
                k++;
            if (k == sc->ntdem && k < GRIND_MAX_TIMES)
                sc->tdem[sc->ntdem++] = tt[j];
        }
    }
    err = load_axes(plan, res, conds, msg, msglen);
out:
    free(need);
    return err;
}

/* eta = 1 / (1 + L / L_c) of layer_cushioning (gap_effect_cushion.c). */
static double cushion_factor(double layer_m, const void *ctx)
{
    return 1.0 / (1.0 + layer_m * 1e6 / *(const double *)ctx);
}

/* The caller's adjustments of state s (struct grind_adjust). */
static void adjust_of(const struct gap_state *s,
                      double (*limit)(double, const void *),
                      struct grind_adjust *adj)
{
    *adj = (struct grind_adjust){
        .active_factor = s->active_factor,
        .selection_factor = s->x_lim_um > 0.0 ? limit : NULL,
        .ctx = &s->x_lim_um,
        .energy_factor = s->cushion_um > 0.0 ? cushion_factor : NULL,
        .energy_ctx = &s->cushion_um};
}

/* The smooth cut-off of grinding_limit on S_i (gap_effect_limit.c). */
static double limit_factor(double size_um, const void *ctx)
{
    double u = size_um / *(const double *)ctx, u4 = u * u * u * u;
    return u4 / (1.0 + u4);
}

static int size_direct(const struct gap_set *set, const struct gap_cond *cd,
                       const struct gap_measurement *m,
                       const struct gap_state *s, double t, double *q,
                       double *x50_um);

/* The kinetics of cd's mill (the baseline, point -1, or an axis point)
 * under s at time t from its cache: *r and the index of t in it; 0, or
 * -1 when t is not cached or the kinetics fail. */
static int cached(const struct gap_set *set, const struct gap_cond *cd,
                  const struct gap_state *s, const struct grind_mill *mill,
                  int point, double t, const struct grind_report **r, int *it)
{
    struct gap_size_cache *c = cd->size_cache;
    struct grind_adjust adj;
    char msg[256];
    int k = 0, j;

    while (k < c->ntimes && c->t[k] != t)
        k++;
    if (k == c->ntimes)
        return -1;
    for (j = 0; j < SIZE_CACHE_N; j++)
        if (c->e[j].used && c->e[j].active == s->active_factor &&
            c->e[j].xlim == s->x_lim_um && c->e[j].cushion == s->cushion_um &&
            c->e[j].f_mat == set->powder.breakage.f_mat_kg_per_j_m &&
            c->e[j].x_wmin == set->powder.breakage.x_wmin_j_m_per_kg &&
            c->e[j].point == point)
            break;
    if (j == SIZE_CACHE_N) {
        struct size_entry *e = &c->e[c->next];
        c->next = (c->next + 1) % SIZE_CACHE_N;
        adjust_of(s, limit_factor, &adj);
        e->used = 1;
        e->active = s->active_factor;
        e->xlim = s->x_lim_um;
        e->cushion = s->cushion_um;
        e->f_mat = set->powder.breakage.f_mat_kg_per_j_m;
        e->x_wmin = set->powder.breakage.x_wmin_j_m_per_kg;
        e->point = point;
        e->ok = grind_run_adjusted(&set->powder, mill, &adj, c->t, c->ntimes,
                                   NAN, &e->rep, msg, sizeof msg) == 0;
        j = (int)(e - c->e);
    }
    if (!c->e[j].ok)
        return -1;
    *r = &c->e[j].rep;
    *it = k;
    return 0;
}

/* The passing at m's sizes as the instrument reads them (factor k) and
 * the x50 of kinetics r at time index it. */
static void size_read(const struct grind_report *r, int it,
                      const struct gap_measurement *m, double k, double *q,
                      double *x50_um)
{
    for (size_t j = 0; q && j < m->n_sizes; j++) {
        double v = grind_passing_at(r, &r->psd[it], m->sizes_um[j] / k);
        /* 0 below the finest modelled sieve; rounding kept in [0, 1] */
        q[j] = isfinite(v) ? fmin(1.0, fmax(0.0, v)) : 0.0;
    }
    *x50_um = k * r->psd[it].x50_um;
}

/* gap_size_model at grinding time t instead of the measurement's. A
 * state on a DEM axis reads the two bracketing points' kinetics and
 * interpolates passing linearly and x50 in ln x50 (state_bracket). */
static int size_at(const struct gap_set *set, const struct gap_cond *cd,
                   const struct gap_measurement *m, const struct gap_state *s,
                   double t, double *q, double *x50_um)
{
    const struct grind_report *cr;
    double q0[GAP_PSD_MAX], x0, f, k = s->size_factor;
    int it, w, i;

    if (!cd->has_mill || !set->has_powder || !(k > 0.0) ||
        cd->size_cache == NULL)
        return size_direct(set, cd, m, s, t, q, x50_um);
    if (!state_bracket(cd, s, &w, &i, &f)) {
        if (cached(set, cd, s, &cd->mill, -1, t, &cr, &it) != 0)
            return size_direct(set, cd, m, s, t, q, x50_um);
        size_read(cr, it, m, k, q, x50_um);
        return 0;
    }
    const struct size_axis *a = &cd->size_cache->ax[w];
    /* point i read whole before point i + 1 may take its cache slot */
    if (cached(set, cd, s, &a->mill[i], w * GAP_AXIS_MAX + i, t, &cr, &it))
        return -1;
    size_read(cr, it, m, k, q ? q0 : NULL, &x0);
    if (cached(set, cd, s, &a->mill[i + 1], w * GAP_AXIS_MAX + i + 1, t, &cr,
               &it))
        return -1;
    size_read(cr, it, m, k, q, x50_um);
    for (size_t j = 0; q && j < m->n_sizes; j++)
        q[j] = fmin(1.0, fmax(0.0, q0[j] + f * (q[j] - q0[j])));
    if (x0 > 0.0 && *x50_um > 0.0)
        *x50_um = exp(log(x0) + f * (log(*x50_um) - log(x0)));
    return 0;
}

int gap_size_model(const struct gap_set *set, const struct gap_cond *cd,
                   const struct gap_measurement *m, const struct gap_state *s,
                   double *q, double *x50_um)
{
    return size_at(set, cd, m, s, m->t_grind_s, q, x50_um);
}

/* Index of t in the DEM list of c, or -1. */
static int dem_index(const struct gap_size_cache *c, double t)
{
    for (int k = 0; k < c->ntdem; k++)
        if (c->tdem[k] == t)
            return k;
    return -1;
}

/*
 * The DEM's own error on the model of *m: the change of the neutral
 * kinetics for rates 1 + delta x the simulated ones (dem_time), delta the
 * condition's calibrated relative error of its collision rates — per
 * size into sq (psd) and in ln x50 into *sx. Evaluated once, under the
 * neutral state, so that every candidate is weighed with the same sigma.
 * 0, or -1 (nothing written) when there is no such error.
 */
static int size_dem(const struct gap_set *set, const struct gap_cond *cd,
                    const struct gap_measurement *m, double *sq, double *sx)
{
    struct gap_size_cache *c = cd->size_cache;
    struct grind_adjust adj;
    struct gap_state s;
    char msg[256];
    int i0, i1;

    if (c == NULL || !cd->has_mill || !set->has_powder || !(dem_rel(cd) > 0.0))
        return -1;
    if (!c->dem_done) {
        gap_state_neutral(&s);
        adjust_of(&s, limit_factor, &adj);
        c->dem_done = 1;
        c->dem_ok =
            grind_run_adjusted(&set->powder, &cd->mill, &adj, c->tdem, c->ntdem,
                               NAN, &c->dem_rep, msg, sizeof msg) == 0;
    }
    i0 = dem_index(c, m->t_grind_s);
    i1 = dem_index(c, dem_time(m->t_grind_s, dem_rel(cd)));
    if (!c->dem_ok || i0 < 0 || i1 < 0)
        return -1;
    const struct grind_report *r = &c->dem_rep;
    for (size_t j = 0; sq && j < m->n_sizes; j++) {
        double a = grind_passing_at(r, &r->psd[i0], m->sizes_um[j]);
        double b = grind_passing_at(r, &r->psd[i1], m->sizes_um[j]);
        sq[j] = isfinite(a) && isfinite(b) ? fabs(b - a) : 0.0;
    }
    double x0 = r->psd[i0].x50_um, x1 = r->psd[i1].x50_um;
    *sx = x0 > 0.0 && x1 > 0.0 ? fabs(log(x1 / x0)) : 0.0;
    return 0;
}

/* size_at without a cache. */
static int size_direct(const struct gap_set *set, const struct gap_cond *cd,
                       const struct gap_measurement *m,
                       const struct gap_state *s, double t, double *q,
                       double *x50_um)
{
    struct grind_adjust adj;
    struct grind_report *r;
    char msg[256];
    double k = s->size_factor;
    int rc = -1;

    if (!cd->has_mill || !set->has_powder || !(k > 0.0))
        return -1;
    adjust_of(s, limit_factor, &adj);
    r = malloc(sizeof *r);
    if (r == NULL)
        return -1;
    if (grind_run_adjusted(&set->powder, &cd->mill, &adj, &t, 1, NAN, r, msg,
                           sizeof msg) != 0)
        goto out;
    for (size_t j = 0; q && j < m->n_sizes; j++) {
        double v = grind_passing_at(r, &r->psd[0], m->sizes_um[j] / k);
        /* 0 below the finest modelled sieve; rounding kept in [0, 1] */
        q[j] = isfinite(v) ? fmin(1.0, fmax(0.0, v)) : 0.0;
    }
    *x50_um = k * r->psd[0].x50_um;
    rc = 0;
out:
    free(r);
    return rc;
}

/* The measured x50 of a psd and the slope dQ/d ln x there (log-linear
 * between the points bracketing 0.5); NAN when none bracket it. */
static double psd_x50(const struct gap_measurement *m, double *slope,
                      double *sigma)
{
    for (size_t j = 0; j + 1 < m->n_sizes; j++) {
        double q0 = m->passing[j], q1 = m->passing[j + 1];
        if (q0 <= 0.5 && q1 >= 0.5 && q1 > q0) {
            double l0 = log(m->sizes_um[j]), l1 = log(m->sizes_um[j + 1]);
            double f = (0.5 - q0) / (q1 - q0);
            *slope = (q1 - q0) / (l1 - l0);
            *sigma = m->sigma_passing[j] +
                     f * (m->sigma_passing[j + 1] - m->sigma_passing[j]);
            return exp(l0 + f * (l1 - l0));
        }
    }
    return NAN;
}

size_t gap_size_resid(const struct gap_set *set, const struct gap_cond *cd,
                      const struct gap_measurement *m,
                      const struct gap_state *s, double *z, struct gap_mres *r)
{
    double q[GAP_PSD_MAX], sq[GAP_PSD_MAX], x50s = NAN, sx = 0.0, xm, sl;
    double *qp = m->observable == GAP_OBS_PSD ? q : NULL;
    int ok = gap_size_model(set, cd, m, s, qp, &x50s) == 0 && isfinite(x50s) &&
             x50s > 0.0;
    /* The DEM's own error (size_dem), added in quadrature to the
     * measurement's sigma (first-order propagation, GUM, JCGM 100:2008,
     * §5.1.2). */
    int dem = ok && size_dem(set, cd, m, qp ? sq : NULL, &sx) == 0;

    if (m->observable == GAP_OBS_X50) {
        xm = m->value;
        sl = m->sigma / m->value;
    } else {
        double slope = NAN, sqx = NAN;
        xm = psd_x50(m, &slope, &sqx);
        sl = isfinite(xm) && slope > 0.0 ? sqx / slope : 1.0;
    }
    if (dem)
        sl = hypot(sl, sx);
    double lr = ok && isfinite(xm) ? log(xm / x50s) : ok ? 0.0 : SIZE_FAIL_LOG;
    r->level = lr;
    r->sigma_log = sl;
    r->error_log = fabs(lr);
    r->simulated = ok ? x50s : NAN;
    r->measured = xm;
    r->floor2 = sl * sl;
    if (m->observable == GAP_OBS_X50) {
        z[0] = lr / sl;
        r->nz = 1;
        return 1;
    }
    for (size_t j = 0; j < m->n_sizes; j++)
        z[j] = ok ? (m->passing[j] - q[j]) /
                        hypot(m->sigma_passing[j], dem ? sq[j] : 0.0)
                  : SIZE_FAIL_LOG / 0.01;
    r->nz = m->n_sizes;
    return m->n_sizes;
}

void gap_size_pseudo(const struct gap_set *set, const struct gap_cond *cd,
                     const struct gap_state *s, struct gap_measurement *m)
{
    double q[GAP_PSD_MAX], x50 = NAN;

    if (gap_size_model(set, cd, m, s, m->observable == GAP_OBS_PSD ? q : NULL,
                       &x50) != 0)
        return;
    if (m->observable == GAP_OBS_X50 && isfinite(x50) && x50 > 0.0) {
        m->sigma *= x50 / m->value;
        m->value = x50;
    } else if (m->observable == GAP_OBS_PSD) {
        memcpy(m->passing, q, m->n_sizes * sizeof *q);
    }
}

/* One size measurement as a measurement of grind_fit (x50_um: a single
 * point, passing 0.5 at x50 with sigma 0.5 sigma/x50, the slope of a
 * distribution of unit width in ln x). */
static void fit_meas(const struct gap_set *set, const struct gap_measurement *m,
                     int cond, struct grind_fit_meas *f)
{
    memset(f, 0, sizeof *f);
    f->condition = cond;
    f->powder = set->powder;
    f->t_s = m->t_grind_s;
    if (m->observable == GAP_OBS_X50) {
        f->n = 1;
        f->sizes_um[0] = m->value;
        f->passing[0] = 0.5;
        f->sigma[0] = 0.5 * m->sigma / m->value;
        return;
    }
    f->n = (int)m->n_sizes;
    for (size_t j = 0; j < m->n_sizes; j++) {
        f->sizes_um[j] = m->sizes_um[j];
        f->passing[j] = m->passing[j];
        f->sigma[j] = m->sigma_passing[j];
    }
}

/* How well the fitted material (now in set->powder) fits the training
 * size data on the raw DEM: chi^2 of their residuals, whose sigmas carry
 * the DEM's own error as the diagnosis' do (gap_size_resid), and its
 * degrees of freedom (rows - 2 material parameters). */
static void material_quality(const struct gap_set *set,
                             const struct gap_cond *conds, const size_t *mc,
                             const unsigned char *mask, struct gap_report *rep)
{
    struct gap_state s;
    struct gap_mres r;
    double z[GAP_PSD_MAX], chi2 = 0.0;
    int rows = 0;

    gap_state_neutral(&s);
    for (size_t i = 0; i < set->n; i++) {
        const struct gap_measurement *m = &set->m[i];
        if (!gap_observable_is_size(m->observable) || !mask[i])
            continue;
        size_t nz = gap_size_resid(set, &conds[mc[i]], m, &s, z, &r);
        for (size_t k = 0; k < nz; k++)
            chi2 += z[k] * z[k];
        rows += (int)nz;
    }
    rep->material_chi2 = chi2;
    rep->material_dof = rows - 2;
    rep->material_p = stats_chi2_sf(chi2, rows - 2);
}

ms_err gap_size_material(struct gap_set *set, const struct gap_cond *conds,
                         const size_t *mc, const unsigned char *mask,
                         struct gap_report *rep, char *msg, size_t msglen)
{
    struct grind_powder p;
    struct grind_mill *mills = NULL;
    struct grind_fit_meas *meas = NULL;
    struct grind_fit_result fr;
    size_t map[GRIND_FIT_MAX_CONDITIONS];
    int nmills = 0, nmeas = 0;
    char sub[256];
    ms_err err = MS_OK;

    rep->material = 0;
    rep->f_mat_kg_per_j_m = rep->x_wmin_j_m_per_kg = NAN;
    rep->f_mat_stderr = rep->x_wmin_stderr = NAN;
    rep->material_correlation = NAN;
    rep->material_chi2 = rep->material_p = NAN;
    rep->material_dof = rep->material_poor = 0;
    if (!gap_set_has_size(set))
        return MS_OK;
    if (!set->has_powder) {
        snprintf(msg, msglen,
                 "powder: a set with size measurements needs the powder "
                 "they grind");
        return MS_EINVAL;
    }
    p = set->powder;
    if (grind_powder_check(&p, 1, sub, sizeof sub) == 0) {
        rep->material = 1;
        rep->f_mat_kg_per_j_m = p.breakage.f_mat_kg_per_j_m;
        rep->x_wmin_j_m_per_kg = p.breakage.x_wmin_j_m_per_kg;
        return MS_OK;
    }
    mills = calloc(GRIND_FIT_MAX_CONDITIONS, sizeof *mills);
    meas = calloc(GRIND_FIT_MAX_MEAS, sizeof *meas);
    if (mills == NULL || meas == NULL) {
        err = MS_ENOMEM;
        goto out;
    }
    for (size_t i = 0; i < set->n; i++) {
        const struct gap_measurement *m = &set->m[i];
        int c = 0;
        if (!gap_observable_is_size(m->observable) || !mask[i])
            continue;
        while (c < nmills && map[c] != mc[i])
            c++;
        if (c == nmills) {
            if (nmills == GRIND_FIT_MAX_CONDITIONS) {
                snprintf(msg, msglen,
                         "powder.breakage: to fit the material, at most %d "
                         "conditions with size data (give breakage instead)",
                         GRIND_FIT_MAX_CONDITIONS);
                err = MS_EINVAL;
                goto out;
            }
            map[nmills] = mc[i];
            mills[nmills++] = conds[mc[i]].mill;
        }
        if (nmeas == GRIND_FIT_MAX_MEAS) {
            snprintf(msg, msglen,
                     "powder.breakage: to fit the material, at most %d size "
                     "measurements (give breakage instead)",
                     GRIND_FIT_MAX_MEAS);
            err = MS_EINVAL;
            goto out;
        }
        fit_meas(set, m, c, &meas[nmeas++]);
    }
    struct grind_fit_problem pr = {
        .nconditions = nmills, .mills = mills, .nmeas = nmeas, .meas = meas};
    if (grind_fit_run(&pr, &fr, sub, sizeof sub) != 0) {
        snprintf(msg, msglen, "powder.breakage: not given and not fitted: %s",
                 sub);
        err = MS_EINVAL;
        goto out;
    }
    set->powder.breakage.model = GRIND_VOGEL_PEUKERT;
    set->powder.breakage.f_mat_kg_per_j_m = fr.f_mat_kg_per_j_m;
    set->powder.breakage.x_wmin_j_m_per_kg = fr.x_wmin_j_m_per_kg;
    rep->material = 2;
    rep->f_mat_kg_per_j_m = fr.f_mat_kg_per_j_m;
    rep->x_wmin_j_m_per_kg = fr.x_wmin_j_m_per_kg;
    rep->f_mat_stderr = fr.f_mat_stderr;
    rep->x_wmin_stderr = fr.x_wmin_stderr;
    rep->material_correlation = fr.correlation;
    material_quality(set, conds, mc, mask, rep);
    rep->material_poor = fr.dof > 0 && rep->material_p < GAP_MATERIAL_P_POOR;
out:
    free(mills);
    free(meas);
    return err;
}

double gap_size_material_absorbs(const struct gap_ctx *c,
                                 const struct gap_state *s)
{
    const struct gap_set *set = c->set;
    struct grind_mill *mills = calloc(GRIND_FIT_MAX_CONDITIONS, sizeof *mills);
    struct grind_fit_meas *meas = calloc(GRIND_FIT_MAX_MEAS, sizeof *meas);
    struct gap_measurement *pm = malloc(sizeof *pm);
    struct grind_fit_result fr;
    size_t map[GRIND_FIT_MAX_CONDITIONS];
    int nmills = 0, nmeas = 0;
    char sub[256];
    double out = NAN;

    if (mills == NULL || meas == NULL || pm == NULL)
        goto done;
    for (size_t i = 0; i < set->n; i++) {
        const struct gap_measurement *m = &set->m[i];
        int k = 0;
        if (!gap_observable_is_size(m->observable) || m->holdout == 1)
            continue;
        while (k < nmills && map[k] != c->mc[i])
            k++;
        if (k == nmills) {
            if (nmills == GRIND_FIT_MAX_CONDITIONS)
                goto done;
            map[nmills] = c->mc[i];
            mills[nmills++] = c->conds[c->mc[i]].mill;
        }
        if (nmeas == GRIND_FIT_MAX_MEAS)
            goto done;
        *pm = *m;
        gap_size_pseudo(set, &c->conds[c->mc[i]], s, pm);
        fit_meas(set, pm, k, &meas[nmeas++]);
    }
    if (nmeas == 0) {
        out = INFINITY;
        goto done;
    }
    struct grind_fit_problem pr = {
        .nconditions = nmills, .mills = mills, .nmeas = nmeas, .meas = meas};
    if (grind_fit_run(&pr, &fr, sub, sizeof sub) == 0)
        out = fr.chi2;
done:
    free(mills);
    free(meas);
    free(pm);
    return out;
}
