/*
 * gap_white.c — the DEM's own error on the size data as one mode per
 * condition (docs/gap.md#size-distributions), whitened.
 *
 * The model of a condition's size rows (every psd size and x50 of all its
 * grinding times) is the kinetics on one DEM run's spectra, whose level
 * is uncertain by one relative shift delta of the collision rates
 * (delta ~ N(0, 1) in units of the condition's calibrated error; u_k the
 * change of row k's model for a shift of one such unit, gap_size.c's
 * size_dem). The covariance of the condition's residuals r is then
 *
 *     C = D + u u^T,   D = diag(d_k) the measurements' variances,
 *
 * correlated inputs in the sense of GUM (JCGM 100:2008, §5.2), not n
 * independent errors added in quadrature (which counts one mode n times).
 * chi^2 = r^T C^-1 r, by the Sherman-Morrison formula (Golub and Van
 * Loan, Matrix Computations, 4th ed., §2.1.4):
 *
 *     C^-1 = D^-1 - D^-1 u u^T D^-1 / (1 + s),   s = u^T D^-1 u.
 *
 * The residuals are whitened row by row in the sequential (innovation)
 * form of a Kalman filter on delta (prior mean 0, variance 1): for row k,
 *
 *     S_k = d_k + u_k^2 P,   z_k = (r_k - u_k m) / sqrt(S_k),
 *     K = P u_k / S_k,        m += K (r_k - u_k m),   P -= K u_k P,
 *
 * so sum z_k^2 = r^T C^-1 r (the prediction-error decomposition of a
 * Gaussian likelihood; Harvey, Forecasting, Structural Time Series
 * Models and the Kalman Filter, 1989, ch. 3), z = L^-1 r with C = L L^T
 * lower triangular. A pure mode shift r = k u counts k^2 s / (1 + s).
 * gap_white_sym is the symmetric form z = z0 - alpha w (w^T z0), w =
 * D^-1/2 u, z0 = D^-1/2 r, alpha = (1 - 1/sqrt(1 + s)) / s, with the
 * same |z|^2 (the test's cross-check).
 *
 * Invariants: the rows of measurement i are whitened given the earlier
 * rows (index order) of its condition that are in the context's wmask
 * (NULL: all) and below its wcut (0: no cut; a row at or above wcut sees
 * only those below it, and itself), so a sum over the rows of any
 * index-ordered mask is r^T C^-1 r of exactly those rows: a held-out fold
 * whitens only its own. The power observables are not touched.
 */
#include "gap_int.h"

#include <math.h>

void gap_white_init(struct gap_white *w)
{
    w->m = 0.0;
    w->p = 1.0;
}

double gap_white_step(struct gap_white *w, double r, double d, double u)
{
    double S = d + u * u * w->p;
    double e = r - u * w->m;

    if (!(S > 0.0))
        return 0.0;
    if (u != 0.0) {
        double k = w->p * u / S;
        w->m += k * e;
        w->p -= k * u * w->p;
    }
    return e / sqrt(S);
}

double gap_white_sym(size_t n, const double *r, const double *d,
                     const double *u, double *z)
{
    double s = 0.0, wz = 0.0, z2 = 0.0;

    for (size_t k = 0; k < n; k++) {
        double sd = sqrt(d[k]);
        s += u[k] * u[k] / d[k];
        wz += (u[k] / sd) * (r[k] / sd);
    }
    double alpha = s > 0.0 ? (1.0 - 1.0 / sqrt(1.0 + s)) / s : 0.0;
    for (size_t k = 0; k < n; k++) {
        double sd = sqrt(d[k]);
        z[k] = r[k] / sd - alpha * (u[k] / sd) * wz;
        z2 += z[k] * z[k];
    }
    return z2;
}

/* 1 when measurement j is whitened together with measurement i of c. */
static int white_with(const struct gap_ctx *c, size_t j, size_t i)
{
    if (c->mc[j] != c->mc[i] ||
        !gap_observable_is_size(c->set->m[j].observable))
        return 0;
    if (c->wmask && !c->wmask[j])
        return 0;
    return c->wcut == 0 || i < c->wcut || j < c->wcut;
}

size_t gap_white_resid(const struct gap_ctx *c, size_t i,
                       const struct gap_state *s, double *z, struct gap_mres *r)
{
    const struct gap_set *set = c->set;
    const struct gap_cond *cd = &c->conds[c->mc[i]];
    double e[GAP_PSD_MAX], d[GAP_PSD_MAX], u[GAP_PSD_MAX];
    struct gap_white w;
    struct gap_mres rj;
    size_t n = gap_size_rows(set, cd, &set->m[i], s, e, d, u, r);
    int mode = 0;

    gap_white_init(&w);
    for (size_t k = 0; k < n; k++)
        mode |= u[k] != 0.0;
    /* A measurement without the mode is independent of the others. */
    for (size_t j = 0; mode && j < i; j++) {
        double ej[GAP_PSD_MAX], dj[GAP_PSD_MAX], uj[GAP_PSD_MAX];
        if (!white_with(c, j, i))
            continue;
        size_t nj = gap_size_rows(set, cd, &set->m[j], s, ej, dj, uj, &rj);
        for (size_t k = 0; k < nj; k++)
            gap_white_step(&w, ej[k], dj[k], uj[k]);
    }
    for (size_t k = 0; k < n; k++)
        z[k] = gap_white_step(&w, e[k], d[k], u[k]);
    return n;
}
