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
 * Rows. psd: one row per measured size, the residual Q_k - Q_model(x_k)
 * with variance sigma_k^2, passing being a fraction in [0, 1]. x50_um: one
 * row, ln(x50 / x50_model) with variance (sigma / x50)^2. Each row also
 * carries the DEM's own error on it (size_dem): the modes of the
 * condition's rows, its level and the spread of its baseline replicates'
 * kinetics (gap_shape.c), whitened across all of them by gap_white.c. The
 * measurement's level and error_log are ln(x50 measured / x50 model)
 * (psd: its measured x50 read log-linearly between the points that
 * bracket 0.5), with sigma_log the sigma of passing there over the slope
 * dQ/d ln x (first-order propagation, GUM, JCGM 100:2008, §5.1.2).
 *
 * The material (given, or fitted once to the training size data) is
 * gap_size_mat.c's.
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
    /* the shape modes (gap_shape.c): each baseline replicate's own
     * spectrum and its kinetics at tdem (all or none run) */
    int nrep, rep_ok;
    struct grind_mill rep_mill[GAP_REPLICATES_MAX];
    struct grind_report rep_rep[GAP_REPLICATES_MAX];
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
        if (need[run->condition] == 1 && c->size_cache == NULL &&
            (c->size_cache = calloc(1, sizeof *c->size_cache)) == NULL) {
            err = MS_ENOMEM;
            goto out;
        }
        if (need[run->condition] == 1 &&
            c->size_cache->nrep < GAP_REPLICATES_MAX)
            c->size_cache->rep_mill[c->size_cache->nrep++] = m;
        if (c->has_mill == 0) {
            c->mill = m;
        } else {
            for (int k = 0; k < GRIND_NCONTACT; k++)
                for (int b = 0; b < MS_SPECTRUM_BINS; b++)
                    c->mill.collisions_per_s[k][b] += m.collisions_per_s[k][b];
            c->mill.power_normal_w += m.power_normal_w;
            c->mill.power_total_w += m.power_total_w;
        }
        c->mill_t_s += res[r].measured_s;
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
        /* t for the shape modes, t (1 + delta) for the level */
        for (int j = 0; j < 1 + (dem_rel(c) > 0.0); j++) {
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

/* The kinetics under the neutral state of cd's mill at the level mode's
 * times, and of each baseline replicate's own mill (gap_shape.c), into c
 * once. */
static void dem_once(const struct gap_set *set, const struct gap_cond *cd,
                     struct gap_size_cache *c)
{
    struct grind_adjust adj;
    struct gap_state s;
    char msg[256];

    c->dem_done = 1;
    gap_state_neutral(&s);
    adjust_of(&s, limit_factor, &adj);
    c->dem_ok =
        grind_run_adjusted(&set->powder, &cd->mill, &adj, c->tdem, c->ntdem,
                           NAN, &c->dem_rep, msg, sizeof msg) == 0;
    c->rep_ok = c->dem_ok && c->nrep >= 2;
    for (int r = 0; c->rep_ok && r < c->nrep; r++)
        c->rep_ok = grind_run_adjusted(&set->powder, &c->rep_mill[r], &adj,
                                       c->tdem, c->ntdem, NAN, &c->rep_rep[r],
                                       msg, sizeof msg) == 0;
}

/* The shape modes 1..R of *m at time index i0 (gap_shape.c) into
 * sq[k GAP_MODES + 1 + r] and sx[1 + r]: each replicate's passing at
 * m's sizes and ln x50, their deviations from the replicates' mean. */
static void rep_modes(const struct gap_size_cache *c, int i0,
                      const struct gap_measurement *m, double *sq, double *sx)
{
    size_t n = (sq ? m->n_sizes : 0) + 1;
    double v[GAP_REPLICATES_MAX * (GAP_PSD_MAX + 1)];
    double u[(GAP_PSD_MAX + 1) * GAP_REPLICATES_MAX];

    for (int r = 0; r < c->nrep; r++) {
        const struct grind_report *rr = &c->rep_rep[r];
        double x = rr->psd[i0].x50_um;
        for (size_t k = 0; k + 1 < n; k++)
            v[(size_t)r * n + k] =
                grind_passing_at(rr, &rr->psd[i0], m->sizes_um[k]);
        v[(size_t)r * n + n - 1] = x > 0.0 ? log(x) : NAN;
    }
    gap_shape_modes(n, c->nrep, v, u);
    for (int r = 0; r < c->nrep; r++) {
        for (size_t k = 0; k + 1 < n; k++)
            sq[k * GAP_MODES + 1 + r] = u[k * GAP_REPLICATES_MAX + r];
        sx[1 + r] = u[(n - 1) * GAP_REPLICATES_MAX + r];
    }
}

/* Mode j of kinetics r against the neutral r0 (time indices i1, i0): the
 * change in passing at m's sizes into sq[k GAP_MODES + j] and in ln x50
 * into sx[j]. */
static void dem_mode(const struct grind_report *r0, int i0,
                     const struct grind_report *r, int i1,
                     const struct gap_measurement *m, int j, double *sq,
                     double *sx)
{
    for (size_t k = 0; sq && k < m->n_sizes; k++) {
        double a = grind_passing_at(r0, &r0->psd[i0], m->sizes_um[k]);
        double b = grind_passing_at(r, &r->psd[i1], m->sizes_um[k]);
        sq[k * GAP_MODES + j] = isfinite(a) && isfinite(b) ? b - a : 0.0;
    }
    double x0 = r0->psd[i0].x50_um, x1 = r->psd[i1].x50_um;
    sx[j] = x0 > 0.0 && x1 > 0.0 ? log(x1 / x0) : 0.0;
}

/*
 * The DEM's own error on the model of *m, per mode j (gap_int.h
 * GAP_MODES) per size into sq[k GAP_MODES + j] (psd) and in ln x50 into
 * sx[j], signed: the change of the neutral kinetics for mode 0, rates 1 +
 * delta x the simulated ones (dem_time), delta the condition's calibrated
 * relative error of its collision rates, and for mode 1 + r, baseline
 * replicate r's deviation from the replicates' mean (gap_shape.c); 0
 * where a mode is absent. The modes of the condition's size rows that
 * gap_white.c whitens. Evaluated once, under the neutral state, so that every
 * candidate is weighed with the same covariance. 0, or -1 (nothing
 * written) when there is no such error.
 */
static int size_dem(const struct gap_set *set, const struct gap_cond *cd,
                    const struct gap_measurement *m, double *sq, double *sx)
{
    struct gap_size_cache *c = cd->size_cache;
    int i0, i1, any = 0;

    if (c == NULL || !cd->has_mill || !set->has_powder)
        return -1;
    if (!c->dem_done)
        dem_once(set, cd, c);
    i0 = dem_index(c, m->t_grind_s);
    i1 = dem_rel(cd) > 0.0 ? dem_index(c, dem_time(m->t_grind_s, dem_rel(cd)))
                           : -1;
    if (!c->dem_ok || i0 < 0)
        return -1;
    for (size_t k = 0; sq && k < m->n_sizes * GAP_MODES; k++)
        sq[k] = 0.0;
    for (int j = 0; j < GAP_MODES; j++)
        sx[j] = 0.0;
    const struct grind_report *r = &c->dem_rep;
    if (i1 >= 0) {
        dem_mode(r, i0, r, i1, m, 0, sq, sx);
        any = 1;
    }
    if (c->rep_ok) {
        rep_modes(c, i0, m, sq, sx);
        any = 1;
    }
    return any ? 0 : -1;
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

size_t gap_size_rows(const struct gap_set *set, const struct gap_cond *cd,
                     const struct gap_measurement *m, const struct gap_state *s,
                     double *e, double *d, double *u, struct gap_mres *r)
{
    double q[GAP_PSD_MAX], sq[GAP_PSD_MAX * GAP_MODES], sx[GAP_MODES];
    double x50s = NAN, xm, sl;
    double *qp = m->observable == GAP_OBS_PSD ? q : NULL;
    int ok = gap_size_model(set, cd, m, s, qp, &x50s) == 0 && isfinite(x50s) &&
             x50s > 0.0;
    /* The DEM's own error (size_dem): the modes u of the rows, and in
     * quadrature in the sigma of the level (first-order propagation of
     * independent modes, GUM, JCGM 100:2008, §5.1.2). */
    int dem = ok && size_dem(set, cd, m, qp ? sq : NULL, sx) == 0;
    /* Without the replicates' shape modes (R = 1) the level mode stays in
     * quadrature per row, main's rule before the whitening: whitened
     * alone it exposes the seed's shape error, which the per-row sigma
     * partly covers (docs/gap.md#size-effects-through-both-doors). */
    int quad = dem && !cd->size_cache->rep_ok;

    if (m->observable == GAP_OBS_X50) {
        xm = m->value;
        sl = m->sigma / m->value;
    } else {
        double slope = NAN, sqx = NAN;
        xm = psd_x50(m, &slope, &sqx);
        sl = isfinite(xm) && slope > 0.0 ? sqx / slope : 1.0;
    }
    double sl0 = sl;
    for (int j = 0; dem && j < GAP_MODES; j++)
        sl = hypot(sl, sx[j]);
    double lr = ok && isfinite(xm) ? log(xm / x50s) : ok ? 0.0 : SIZE_FAIL_LOG;
    r->level = lr;
    r->sigma_log = sl;
    r->error_log = fabs(lr);
    r->simulated = ok ? x50s : NAN;
    r->measured = xm;
    r->floor2 = sl * sl;
    if (m->observable == GAP_OBS_X50) {
        e[0] = lr;
        d[0] = quad ? sl * sl : sl0 * sl0;
        for (int j = 0; j < GAP_MODES; j++)
            u[j] = dem && !quad ? sx[j] : 0.0;
        r->nz = 1;
        return 1;
    }
    for (size_t j = 0; j < m->n_sizes; j++) {
        /* a failed kinetics: a fixed large row, outside the mode */
        e[j] = ok ? m->passing[j] - q[j] : SIZE_FAIL_LOG;
        d[j] = ok ? m->sigma_passing[j] * m->sigma_passing[j] : 1e-4;
        if (ok && quad)
            d[j] += sq[j * GAP_MODES] * sq[j * GAP_MODES];
        for (int k = 0; k < GAP_MODES; k++)
            u[j * GAP_MODES + k] =
                ok && dem && !quad ? sq[j * GAP_MODES + k] : 0.0;
    }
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
