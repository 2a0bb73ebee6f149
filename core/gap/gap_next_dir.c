/*
 * gap_next_dir.c — the separation of two hypotheses and its update by
 * candidate measurements (gap_int.h: gap_separation, gap_next_dir_*;
 * the search that uses them is gap_next.c).
 *
 * SEPARATION. S(A, B) is the noncentrality of the chi^2 test between the
 * two: B is fitted to noise-free pseudo-data made by A, with the
 * measurements' own relative uncertainties, and its chi^2 at the minimum
 * is what B would miss by on average beyond the noise (Cox and Hinkley,
 * Theoretical Statistics, §9.3: the expected likelihood-ratio statistic
 * is its noncentrality plus the degrees of freedom). When A re-runs the
 * DEM (friction, restitution) and B does not, the re-run signature's own
 * noise would give part of that chi^2 by itself; its expected share, the
 * variance of the re-run points and the baseline over the measurement's
 * variance times the smoothing leverage, is subtracted (lambda of
 * gap_diagnose.c is S for a single effect against the null model).
 *
 * ADDING MEASUREMENTS. For a candidate set M the separation is
 * S(M) = S_0 + dS(M): B's fit to the set at p_B, linearised in its
 * parameters u (on the unit box), takes the new measurements' standardised
 * residuals z_M and Jacobians G_M; the least-squares minimum of the
 * linearised problem grows by
 *
 *     dS(M) = z^T z - (G^T z)^T (I_0 + G^T G)^-1 (G^T z)
 *
 * (the update of a linear least-squares fit by new observations, Björck,
 * Numerical Methods for Least Squares Problems, §3.2: the normal equations
 * gain G^T G and G^T z), I_0 = J^T J the information the set already gives
 * about B's parameters; the sums over M are additive, so every subset
 * costs one small solve. The re-run noise share of the new measurements is
 * subtracted as above.
 *
 * THE MATERIAL. With the set's material fitted and A or B acting on size
 * data, B refits the material as well (gap_next_mat.c): its two log
 * parameters join u, the set's own gradient b_0 in them enters the update
 * as dS = z^T z - (b_0 + G^T z)^T (I_0 + G^T G)^-1 (b_0 + G^T z)
 * + b_0^T I_0^-1 b_0, so a size candidate counts only what the material
 * cannot absorb. Size rows carry no re-run noise share (the re-runs bring
 * no spectra).
 *
 * Invariants: the set's measurements are never written (the pseudo-data
 * live in copies); a direction's sums are per candidate, so the gain of
 * any subset is one small solve; deterministic.
 */
#include "gap_int.h"

#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "stats.h"

#define ROWS_MAX (2 * GAP_SERIES_MAX + 2)
#define NP       GAP_COMBO_PARAMS
#define NK       GAP_NEXT_DIR_NK /* B's columns and the material's */

/* ------------------------------------------------------ separation */

/* The contact parameter a combination re-runs, GAP_RUN_BASE for none. */
static enum gap_run_kind rerun_of(const struct gap_combo *k)
{
    for (int j = 0; j < k->n; j++) {
        enum gap_run_kind r = gap_effect_get(k->e[j])->rerun;
        if (r != GAP_RUN_BASE)
            return r;
    }
    return GAP_RUN_BASE;
}

/* The expected chi^2 a re-run signature's own noise gives one measurement
 * of standardised scale sigma_log at condition cd (file top). */
static double rerun_noise(const struct gap_cond *cd, enum gap_run_kind kind,
                          int cf, double sigma_log)
{
    const struct gap_axis *ax = gap_cond_axis(cd, kind);
    double se = cf ? cd->cf_se_rel : cd->p_se_rel;
    double bval = kind == GAP_RUN_FRICTION ? cd->base_mu : cd->base_e;
    double rr = 0.0;
    int nrr = 0;

    for (int j = 0; j < ax->n; j++)
        if (ax->x[j] != bval) {
            double sj = cf ? ax->scf[j] : ax->sp[j];
            rr += sj * sj;
            nrr++;
        }
    if (nrr > 0)
        rr /= nrr;
    return ax->lev[cf] * (rr + se * se) / (sigma_log * sigma_log);
}

/* Noise share counted when A re-runs a contact parameter B does not. */
static enum gap_run_kind noise_kind(const struct gap_combo *a,
                                    const struct gap_combo *b)
{
    enum gap_run_kind ka = rerun_of(a);
    return ka != GAP_RUN_BASE && rerun_of(b) != ka ? ka : GAP_RUN_BASE;
}

/* Measurement *m made noise-free by state s at condition cd: the value
 * (keeping the relative sigma) or the series. */
static void pseudo_one(const struct gap_set *set, struct gap_measurement *m,
                       const struct gap_cond *cd, const struct gap_state *s,
                       double *pred)
{
    struct gap_dem d;
    double v;

    if (gap_observable_is_size(m->observable)) {
        gap_size_pseudo(set, cd, s, m);
        return;
    }
    gap_cond_dem(cd, s, &d);
    gap_predict(m, &d, s, &v, pred, NULL);
    if (m->observable == GAP_OBS_TEMPERATURE) {
        memcpy(m->temperature_c, pred, m->n_points * sizeof *pred);
    } else {
        m->sigma *= v / m->value;
        m->value = v;
    }
}

double gap_separation(const struct gap_ctx *c, const struct gap_cond *conds,
                      size_t nc, const struct gap_combo *a, const double *pa,
                      const struct gap_combo *b, struct gap_cfit *bfit)
{
    const struct gap_set *set = c->set;
    enum gap_run_kind kind = noise_kind(a, b);
    struct gap_set pseudo = *set;
    struct gap_state s, neutral;
    struct gap_cbounds cb;
    struct gap_cfit fit;
    double noise = 0.0, pred[GAP_SERIES_MAX];
    unsigned char *all = malloc(set->n);

    pseudo.m = malloc(set->n * sizeof *pseudo.m);
    if (pseudo.m == NULL || all == NULL) {
        free(pseudo.m);
        free(all);
        return NAN;
    }
    memcpy(pseudo.m, set->m, set->n * sizeof *pseudo.m);
    memset(all, 1, set->n);
    gap_combo_state(a, pa, &s);
    gap_state_neutral(&neutral);
    for (size_t i = 0; i < set->n; i++) {
        const struct gap_cond *cd = &conds[c->mc[i]];
        pseudo_one(set, &pseudo.m[i], cd, &s, pred);
        /* the re-runs bring no spectra: no noise share on size rows */
        if (kind != GAP_RUN_BASE &&
            !gap_observable_is_size(set->m[i].observable)) {
            struct gap_mres r;
            gap_meas_resid(c, i, &neutral, c->z, &r);
            noise += rerun_noise(cd, kind,
                                 set->m[i].observable == GAP_OBS_COLLISION_FREQ,
                                 r.sigma_log);
        }
    }
    struct gap_ctx cp = *c;
    cp.set = &pseudo;
    gap_combo_bounds(&pseudo, conds, nc, b, &cb);
    gap_combo_fit(&cp, b, &cb, all, NULL, &fit);
    if (bfit)
        *bfit = fit;
    free(pseudo.m);
    free(all);
    return fit.chi2 - noise;
}

/* -------------------------------------------------- one direction */

void gap_next_dir_free(struct gap_next_dir *d)
{
    free(d->a);
    free(d->b);
    free(d->h);
    free(d->noise);
}

/* Accumulate the rows of measurement i of *cx at p into (a, b, h): B's
 * columns, then km of the material (gap_next_mat.c; ps is cx's set). */
static void rows_into(const struct gap_ctx *cx, struct gap_set *ps,
                      const struct gap_combo *k, const struct gap_cbounds *cb,
                      const double *p, int km, size_t i, double *a, double *b,
                      double *h)
{
    double z[ROWS_MAX], g[ROWS_MAX * NP], gm[ROWS_MAX * GAP_MAT_NP];
    double row[NK];
    size_t m = gap_combo_rows(cx, k, cb, p, i, z, g);
    int n = cb->n, kk = n + km;

    if (km) {
        struct gap_state s;
        gap_combo_state(k, p, &s);
        gap_mat_cols(cx, ps, &s, i, m, gm);
    }
    for (size_t q = 0; q < m; q++) {
        for (int r = 0; r < n; r++)
            row[r] = g[q * (size_t)n + (size_t)r];
        for (int r = 0; r < km; r++)
            row[n + r] = gm[q * GAP_MAT_NP + (size_t)r];
        if (a)
            *a += z[q] * z[q];
        for (int r = 0; r < kk; r++) {
            if (b)
                b[r] += row[r] * z[q];
            for (int s = 0; s < kk; s++)
                h[r * kk + s] += row[r] * row[s];
        }
    }
}

ms_err gap_next_dir_make(const struct gap_work *w, const struct gap_xprob *x,
                         const struct gap_combo *A, const double *pa,
                         const struct gap_combo *B, struct gap_next_dir *d)
{
    size_t nt = x->set.n, ns = x->n_set, ncand = x->n_cand;
    enum gap_run_kind kind = noise_kind(A, B);
    struct gap_set ps = x->set;
    struct gap_state s, neutral;
    struct gap_cbounds cb;
    struct gap_cfit fit;
    unsigned char *mask = calloc(nt, 1);
    ms_err err = MS_ENOMEM;

    memset(d, 0, sizeof *d);
    ps.m = malloc(nt * sizeof *ps.m);
    d->a = calloc(ncand + 1, sizeof *d->a);
    d->b = calloc((ncand + 1) * NK, sizeof *d->b);
    d->h = calloc((ncand + 1) * NK * NK, sizeof *d->h);
    d->noise = calloc(ncand + 1, sizeof *d->noise);
    if (!ps.m || !mask || !d->a || !d->b || !d->h || !d->noise)
        goto out;
    memcpy(ps.m, x->set.m, nt * sizeof *ps.m);
    gap_combo_state(A, pa, &s);
    gap_state_neutral(&neutral);
    for (size_t i = 0; i < nt; i++) {
        struct gap_measurement *m = &ps.m[i];
        if (i >= ns && m->observable != GAP_OBS_TEMPERATURE) {
            m->value = 1.0; /* scaled to A's value below */
            m->sigma = 1.0;
        }
        pseudo_one(&ps, m, &x->conds[x->mc[i]], &s, w->c.pred);
        if (i >= ns) {
            const struct gap_xcand *xc = &x->cand[i - ns];
            if (m->observable == GAP_OBS_TEMPERATURE)
                m->sigma_c = xc->sigma_rel;
            else if (m->observable == GAP_OBS_PSD)
                for (size_t k = 0; k < m->n_sizes; k++)
                    m->sigma_passing[k] =
                        fmax(xc->sigma_rel * m->passing[k], xc->sigma_abs);
            else
                m->sigma = hypot(xc->sigma_rel * m->value, xc->sigma_abs);
        }
    }
    struct gap_ctx cx = {.set = &ps,
                         .conds = x->conds,
                         .mc = x->mc,
                         .pred = w->c.pred,
                         .z = w->c.z,
                         /* each candidate whitened with the set alone */
                         .wcut = ns};
    gap_combo_bounds(w->set, w->conds, x->nc_plan, B, &cb);
    memset(mask, 1, ns);
    gap_combo_fit(&cx, B, &cb, mask, NULL, &fit);
    d->km = gap_mat_active(w, A, B) ? GAP_MAT_NP : 0;
    for (int round = 0; d->km && round < 2; round++) {
        /* B refits the material as well (gap_next_mat.c), alternately */
        struct gap_state sb;
        double p0[NP];
        memcpy(p0, fit.p, sizeof p0);
        gap_combo_state(B, fit.p, &sb);
        gap_mat_refit(&cx, &ps, &sb, ns);
        gap_combo_fit(&cx, B, &cb, mask, p0, &fit);
    }
    d->k = cb.n + d->km;
    d->s0 = fit.chi2;
    for (size_t i = 0; i < nt; i++) {
        double nz = 0.0;
        if (kind != GAP_RUN_BASE &&
            !gap_observable_is_size(ps.m[i].observable)) {
            struct gap_mres r;
            const struct gap_ctx *c0 = i < ns ? &w->c : &cx;
            gap_meas_resid(c0, i, &neutral, w->c.z, &r);
            nz = rerun_noise(&x->conds[x->mc[i]], kind,
                             ps.m[i].observable == GAP_OBS_COLLISION_FREQ,
                             r.sigma_log);
        }
        if (i < ns) {
            double b0[NK] = {0.0};
            d->s0 -= nz;
            rows_into(&cx, &ps, B, &cb, fit.p, d->km, i, NULL, b0, d->info);
            for (int r = cb.n; r < d->k; r++)
                d->b0[r] += b0[r];
            continue;
        }
        size_t j = i - ns;
        d->noise[j] = nz;
        rows_into(&cx, &ps, B, &cb, fit.p, d->km, i, &d->a[j], &d->b[j * NK],
                  &d->h[j * NK * NK]);
    }
    err = MS_OK;
out:
    free(ps.m);
    free(mask);
    return err;
}

/* b^T m^-1 b of the k x k information m (regularised: an undetermined
 * parameter adds nothing). */
static double quad_form(int k, const double *m0, const double *b)
{
    double m[NK * NK], inv[NK * NK], top = 0.0, q = 0.0;

    memcpy(m, m0, (size_t)(k * k) * sizeof *m);
    for (int r = 0; r < k; r++)
        top = fmax(top, m[r * k + r]);
    for (int r = 0; r < k; r++)
        m[r * k + r] += 1e-9 * (1.0 + top);
    if (k > 0 && stats_sym_inverse((size_t)k, m, inv) == 0)
        for (int r = 0; r < k; r++)
            for (int s = 0; s < k; s++)
                q += b[r] * inv[r * k + s] * b[s];
    return q;
}

/* dS of the candidates sel[0..n) (file top): with b0 the set's own
 * gradient (zero but for the material's columns), dS = a_M
 * - (b0 + b_M)^T (I_0 + H_M)^-1 (b0 + b_M) + b0^T I_0^-1 b0. */
double gap_next_dir_gain(const struct gap_next_dir *d, const int *sel, int n)
{
    int k = d->k;
    double a = 0.0, nz = 0.0, b[NK], m[NK * NK];

    if (n == 0)
        return 0.0;
    memcpy(m, d->info, sizeof m);
    memcpy(b, d->b0, sizeof b);
    for (int t = 0; t < n; t++) {
        size_t j = (size_t)sel[t];
        a += d->a[j];
        nz += d->noise[j];
        for (int r = 0; r < k; r++) {
            b[r] += d->b[j * NK + (size_t)r];
            for (int s = 0; s < k; s++)
                m[r * k + s] += d->h[j * NK * NK + (size_t)(r * k + s)];
        }
    }
    return a - quad_form(k, m, b) + quad_form(k, d->info, d->b0) - nz;
}
