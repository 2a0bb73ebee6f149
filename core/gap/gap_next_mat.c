/*
 * gap_next_mat.c — the fitted material as nuisance parameters of the
 * next-experiment separation (gap_int.h: gap_mat_active, gap_mat_refit,
 * gap_mat_cols; docs/gap.md#next-experiments).
 *
 * When the set's material (Vogel-Peukert f_mat and x W_m,min) was fitted
 * (report material 2), every hypothesis is judged with the material it
 * would be fitted with: B, fitted to A's pseudo-data, refits the material
 * too, so an effect the material absorbs (capture_mismatch against f_mat)
 * is separated by what the material cannot absorb only. The material
 * enters as two more parameters of B, v = (ln f_mat, ln x W_m,min):
 *
 *   refit    Gauss-Newton on v with B's own parameters held, on the set's
 *            rows (the normal equations of the linearised least-squares
 *            problem, Björck, Numerical Methods for Least Squares
 *            Problems, §9.2), each step at most GAP_MAT_STEP in ln; B is
 *            then refitted at the new material by the caller;
 *   columns  the derivatives of each standardised residual row with
 *            respect to v (central differences, step GAP_MAT_H in ln),
 *            appended to B's Jacobian, so that the linearised update of
 *            gap_next.c counts what a candidate measurement tells about
 *            the material as well as about B.
 *
 * Only size measurements depend on the material: the rows of every other
 * observable get zero columns without a kinetics run.
 *
 * Invariants: the material lives in ps->powder.breakage of the caller's
 * pseudo-set only (the set's own is never written); the kinetics' cache is
 * keyed by the material (gap_size.c), so a perturbed material never reads
 * a stale entry; deterministic.
 */
#include "gap_int.h"

#include <math.h>
#include <string.h>

#include "stats.h"

#define GAP_MAT_H     1e-3 /* central-difference step in ln */
#define GAP_MAT_STEP  1.0  /* largest Gauss-Newton step in ln */
#define GAP_MAT_ITERS 8
#define ROWS_MAX      (2 * GAP_SERIES_MAX + 2)

static int acts_on_size(const struct gap_combo *k)
{
    for (int j = 0; k && j < k->n; j++)
        if (gap_effect_get(k->e[j])->needs != 0)
            return 1;
    return 0;
}

int gap_mat_active(const struct gap_work *w, const struct gap_combo *a,
                   const struct gap_combo *b)
{
    return w->rep.material == 2 && gap_set_has_size(w->set) &&
           (acts_on_size(a) || acts_on_size(b));
}

/* The material's two numbers as v (ln) and back. */
static double *mat_ptr(struct gap_set *ps, int j)
{
    return j == 0 ? &ps->powder.breakage.f_mat_kg_per_j_m
                  : &ps->powder.breakage.x_wmin_j_m_per_kg;
}

size_t gap_mat_cols(const struct gap_ctx *cx, struct gap_set *ps,
                    const struct gap_state *s, size_t i, size_t m, double *gm)
{
    double zp[ROWS_MAX], zm[ROWS_MAX];
    struct gap_mres r;

    memset(gm, 0, m * GAP_MAT_NP * sizeof *gm);
    if (!gap_observable_is_size(ps->m[i].observable))
        return m;
    for (int j = 0; j < GAP_MAT_NP; j++) {
        double *v = mat_ptr(ps, j), v0 = *v;
        *v = v0 * exp(GAP_MAT_H);
        gap_meas_resid(cx, i, s, zp, &r);
        *v = v0 * exp(-GAP_MAT_H);
        gap_meas_resid(cx, i, s, zm, &r);
        *v = v0;
        for (size_t q = 0; q < m; q++)
            gm[q * GAP_MAT_NP + (size_t)j] =
                (zp[q] - zm[q]) / (2.0 * GAP_MAT_H);
    }
    return m;
}

/* The set's rows 0..n) at the material in ps: chi^2, and with g the normal
 * equations over v. */
static double mat_normal(const struct gap_ctx *cx, struct gap_set *ps,
                         const struct gap_state *s, size_t n, double *h,
                         double *g)
{
    double z[ROWS_MAX], gm[ROWS_MAX * GAP_MAT_NP], chi2 = 0.0;
    struct gap_mres r;

    if (h) {
        memset(h, 0, GAP_MAT_NP * GAP_MAT_NP * sizeof *h);
        memset(g, 0, GAP_MAT_NP * sizeof *g);
    }
    for (size_t i = 0; i < n; i++) {
        if (!gap_observable_is_size(ps->m[i].observable))
            continue;
        size_t m = gap_meas_resid(cx, i, s, z, &r);
        for (size_t q = 0; q < m; q++)
            chi2 += z[q] * z[q];
        if (!h)
            continue;
        gap_mat_cols(cx, ps, s, i, m, gm);
        for (size_t q = 0; q < m; q++)
            for (int a = 0; a < GAP_MAT_NP; a++) {
                g[a] += gm[q * GAP_MAT_NP + (size_t)a] * z[q];
                for (int b = 0; b < GAP_MAT_NP; b++)
                    h[a * GAP_MAT_NP + b] += gm[q * GAP_MAT_NP + (size_t)a] *
                                             gm[q * GAP_MAT_NP + (size_t)b];
            }
    }
    return chi2;
}

double gap_mat_refit(const struct gap_ctx *cx, struct gap_set *ps,
                     const struct gap_state *s, size_t n)
{
    double h[GAP_MAT_NP * GAP_MAT_NP], inv[GAP_MAT_NP * GAP_MAT_NP];
    double g[GAP_MAT_NP], chi2 = mat_normal(cx, ps, s, n, h, g);

    for (int it = 0; it < GAP_MAT_ITERS; it++) {
        double dv[GAP_MAT_NP], v0[GAP_MAT_NP], big = 0.0;
        for (int a = 0; a < GAP_MAT_NP; a++)
            h[a * GAP_MAT_NP + a] += 1e-9 * (1.0 + h[a * GAP_MAT_NP + a]);
        if (stats_sym_inverse(GAP_MAT_NP, h, inv) != 0)
            break;
        for (int a = 0; a < GAP_MAT_NP; a++) {
            dv[a] = 0.0;
            for (int b = 0; b < GAP_MAT_NP; b++)
                dv[a] -= inv[a * GAP_MAT_NP + b] * g[b];
            big = fmax(big, fabs(dv[a]));
        }
        if (big > GAP_MAT_STEP)
            for (int a = 0; a < GAP_MAT_NP; a++)
                dv[a] *= GAP_MAT_STEP / big;
        /* Halve the step until chi^2 does not rise (a damped Gauss-Newton
         * step, Björck §9.2.1). */
        for (int a = 0; a < GAP_MAT_NP; a++)
            v0[a] = *mat_ptr(ps, a);
        double c1 = INFINITY;
        for (int half = 0; half < 6; half++) {
            for (int a = 0; a < GAP_MAT_NP; a++)
                *mat_ptr(ps, a) = v0[a] * exp(dv[a]);
            c1 = mat_normal(cx, ps, s, n, NULL, NULL);
            if (c1 <= chi2)
                break;
            for (int a = 0; a < GAP_MAT_NP; a++)
                dv[a] *= 0.5;
        }
        if (!(c1 <= chi2)) {
            for (int a = 0; a < GAP_MAT_NP; a++)
                *mat_ptr(ps, a) = v0[a];
            break;
        }
        double drop = chi2 - c1;
        chi2 = mat_normal(cx, ps, s, n, h, g);
        if (drop < 1e-6 * (1.0 + chi2))
            break;
    }
    return chi2;
}
