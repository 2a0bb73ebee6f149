/*
 * gap_white.c — the DEM's own error on the size data as a few modes per
 * condition (docs/gap.md#size-distributions), whitened.
 *
 * The model of a condition's size rows (every psd size and x50 of all its
 * grinding times) is the kinetics on one DEM run's spectra, which are
 * uncertain in level, by one relative shift delta of the collision rates
 * (mode 0, in units of the condition's calibrated error; gap_size.c's
 * size_dem), and in shape, by the spread of its baseline replicates'
 * kinetics (modes 1..R, gap_shape.c; none with R = 1): coefficients a_j ~
 * N(0, 1), independent, U's column j the change of each row's model for
 * one unit of a_j. The covariance of the condition's residuals r is then
 *
 *     C = D + U U^T,   D = diag(d_k) the measurements' variances,
 *
 * correlated inputs in the sense of GUM (JCGM 100:2008, §5.2), not
 * independent errors added in quadrature per row (which counts one mode up
 * to n times). chi^2 = r^T C^-1 r, by the Woodbury identity (Golub and Van
 * Loan, Matrix Computations, 4th ed., §2.1.4; Sherman-Morrison for one
 * mode):
 *
 *     C^-1 = D^-1 - D^-1 U (I + U^T D^-1 U)^-1 U^T D^-1.
 *
 * The residuals are whitened row by row in the sequential (innovation)
 * form of a Kalman filter on a (prior mean 0, covariance I): for row k of
 * modes h = U's row k,
 *
 *     S_k = d_k + h^T P h,   z_k = (r_k - h^T m) / sqrt(S_k),
 *     g = P h,   m += g (r_k - h^T m) / S_k,   P -= g g^T / S_k,
 *
 * so sum z_k^2 = r^T C^-1 r (the prediction-error decomposition of a
 * Gaussian likelihood; Harvey, Forecasting, Structural Time Series
 * Models and the Kalman Filter, 1989, ch. 3), z = L^-1 r with C = L L^T
 * lower triangular. A pure shift r = k u of one mode counts k^2 s / (1 +
 * s). gap_white_sym is the symmetric form for one mode, z = z0 - alpha w
 * (w^T z0), w = D^-1/2 u, z0 = D^-1/2 r, alpha = (1 - 1/sqrt(1 + s)) / s,
 * s = u^T D^-1 u, with the same |z|^2 (the test's cross-check).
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

void gap_white_init(struct gap_white *w, int n)
{
    w->n = n < GAP_MODES ? n : GAP_MODES;
    w->act = 0;
    for (int i = 0; i < GAP_MODES; i++) {
        w->m[i] = 0.0;
        for (int j = 0; j < GAP_MODES; j++)
            w->p[i][j] = i == j ? 1.0 : 0.0;
    }
}

double gap_white_step(struct gap_white *w, double r, double d, const double *h)
{
    double g[GAP_MODES], S = d, e = r;
    int any = 0, n;

    /* A mode no row has carried yet has m 0, P's row and column those of
     * I, and h 0 in every earlier row: it adds exact zeros to g, S and e
     * and is left as it is by the update, so only modes 0..act) are
     * walked, act growing with the highest mode a row carries. */
    for (int i = w->act; i < w->n; i++)
        if (h[i] != 0.0)
            w->act = i + 1;
    n = w->act;
    for (int i = 0; i < n; i++) {
        g[i] = 0.0;
        for (int j = 0; j < n; j++)
            g[i] += w->p[i][j] * h[j];
        S += h[i] * g[i];
        e -= h[i] * w->m[i];
        any |= h[i] != 0.0;
    }
    if (!(S > 0.0))
        return 0.0;
    for (int i = 0; any && i < n; i++) {
        w->m[i] += g[i] * e / S;
        for (int j = 0; j < n; j++)
            w->p[i][j] -= g[i] * g[j] / S;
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
    double e[GAP_PSD_MAX], d[GAP_PSD_MAX], u[GAP_PSD_MAX * GAP_MODES];
    struct gap_white w;
    struct gap_mres rj;
    size_t n = gap_size_rows(set, cd, &set->m[i], s, e, d, u, r);
    int mode = 0;

    gap_white_init(&w, GAP_MODES);
    for (size_t k = 0; k < n * GAP_MODES; k++)
        mode |= u[k] != 0.0;
    /* A measurement without the modes is independent of the others. */
    for (size_t j = 0; mode && j < i; j++) {
        double ej[GAP_PSD_MAX], dj[GAP_PSD_MAX], uj[GAP_PSD_MAX * GAP_MODES];
        if (!white_with(c, j, i))
            continue;
        size_t nj = gap_size_rows(set, cd, &set->m[j], s, ej, dj, uj, &rj);
        for (size_t k = 0; k < nj; k++)
            gap_white_step(&w, ej[k], dj[k], &uj[k * GAP_MODES]);
    }
    for (size_t k = 0; k < n; k++)
        z[k] = gap_white_step(&w, e[k], d[k], &u[k * GAP_MODES]);
    return n;
}
