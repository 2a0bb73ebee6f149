/*
 * grind_fit.c — weighted least squares of the Vogel–Peukert parameters and,
 * optionally, of φ, γ, β of Austin's breakage function (grind_fit.h).
 * Levenberg–Marquardt (Press et al., Numerical Recipes, 3rd ed., §15.5.2)
 * on internal coordinates p with a central-difference Jacobian; the start
 * is the best point of a log grid of (f_mat, x W_min), since χ² is flat
 * where no event breaks anything.
 *
 * Internal coordinates (each maps the whole line onto the parameter's
 * allowed range, so no step leaves it):
 *   p_f = ln f_mat, p_x = ln x W_min;
 *   φ = s(p_φ), s the logistic function: 0 < φ < 1;
 *   γ = U s(p_γ), U = β when β is held, else GRIND_FIT_EXP_MAX: 0 < γ < U;
 *   β = γ + (E − γ) s(p_β), E = GRIND_FIT_EXP_MAX: γ < β < E.
 * The bounds are those of the form (Austin, Klimpel, Luckie, Process
 * Engineering of Size Reduction: Ball Milling, 1984, ch. 3: φ a mass
 * fraction, γ the slope of B at fine sizes and β > γ the slope of the
 * coarse term), with E the range grind_powder_check accepts.
 *
 * Covariance: C_p = (JᵀJ)⁻¹ at the minimum; the natural parameters'
 * C = G C_p Gᵀ with G = ∂(value)/∂p (the delta method), G written out in
 * grad(). Identifiability: JᵀJ is scaled to unit diagonal before it is
 * inverted (Gauss–Jordan with partial pivoting), a pivot below 1e-12 of
 * the scaled matrix, a parameter without effect or a |correlation| above
 * GRIND_FIT_CORR_MAX marks the fit not identifiable.
 *
 * Invariant: the fit never changes the problem; every model evaluation is
 * a full grind_run() of the measurement's powder in its condition's mill,
 * so the fitted parameters predict exactly what `millsim grind` computes.
 */
#include "millsim/grind/grind_fit.h"

#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#define NPMAX   GRIND_FIT_NPARAM
#define GRID_F  13
#define GRID_X  13
#define MAX_RES (GRIND_FIT_MAX_MEAS * GRIND_FIT_MAX_POINTS)

/* Scratch of one fit, on the heap (too large for a thread's stack). */
struct fit_ws {
    double r[MAX_RES], rt[MAX_RES], rp[MAX_RES], rm[MAX_RES];
    double jac[MAX_RES * NPMAX];
};

/* The fitted parameters of one fit: np of them, which[k] the enum of
 * internal coordinate k; held[] the values of the others. */
struct fit_map {
    int np;
    int which[NPMAX];
    int is_fit[NPMAX];
    double held[NPMAX];
};

static const double ln_f_lo = -6.9, ln_f_hi = 11.5; /* 1e-3 .. 1e5 */
static const double ln_x_lo = -13.8, ln_x_hi = 2.3; /* 1e-6 .. 10 */

static const char *const param_names[GRIND_FIT_NPARAM] = {
    "f_mat_kg_per_j_m", "x_wmin_j_m_per_kg", "phi", "gamma", "beta"};

const char *grind_fit_param_name(enum grind_fit_param p)
{
    return (unsigned)p < GRIND_FIT_NPARAM ? param_names[p] : "?";
}

int grind_fit_param_parse(const char *name)
{
    for (int k = 0; name != NULL && k < GRIND_FIT_NPARAM; k++)
        if (strcmp(name, param_names[k]) == 0)
            return k;
    return -1;
}

static double logistic(double p)
{
    return 1.0 / (1.0 + exp(-p));
}

static double logit(double v)
{
    return log(v / (1.0 - v));
}

/* The natural values of internal coordinates p. When one of φ, γ, β is
 * fitted the others are held at the first measurement's (one material);
 * when none is, they are NAN: each measurement's powder's own. */
static void values_of(const struct fit_map *mp, const double *p,
                      double v[GRIND_FIT_NPARAM])
{
    double q[GRIND_FIT_NPARAM];

    for (int a = 0; a < GRIND_FIT_NPARAM; a++)
        q[a] = NAN;
    for (int k = 0; k < mp->np; k++)
        q[mp->which[k]] = p[k];
    v[GRIND_FIT_F_MAT] = exp(q[GRIND_FIT_F_MAT]);
    v[GRIND_FIT_X_WMIN] = exp(q[GRIND_FIT_X_WMIN]);
    v[GRIND_FIT_PHI] = mp->is_fit[GRIND_FIT_PHI] ? logistic(q[GRIND_FIT_PHI])
                                                 : mp->held[GRIND_FIT_PHI];
    double beta_held = mp->held[GRIND_FIT_BETA];
    double ug = mp->is_fit[GRIND_FIT_BETA] ? GRIND_FIT_EXP_MAX : beta_held;
    v[GRIND_FIT_GAMMA] = mp->is_fit[GRIND_FIT_GAMMA]
                             ? ug * logistic(q[GRIND_FIT_GAMMA])
                             : mp->held[GRIND_FIT_GAMMA];
    v[GRIND_FIT_BETA] =
        mp->is_fit[GRIND_FIT_BETA]
            ? v[GRIND_FIT_GAMMA] + (GRIND_FIT_EXP_MAX - v[GRIND_FIT_GAMMA]) *
                                       logistic(q[GRIND_FIT_BETA])
            : beta_held;
    if (mp->np == 2) /* none fitted: each measurement's own */
        v[GRIND_FIT_PHI] = v[GRIND_FIT_GAMMA] = v[GRIND_FIT_BETA] = NAN;
}

/* The internal coordinates of natural values v (the inverse of
 * values_of; v inside the bounds). */
static void coords_of(const struct fit_map *mp, const double *v, double *p)
{
    for (int k = 0; k < mp->np; k++) {
        int a = mp->which[k];
        double ug = mp->is_fit[GRIND_FIT_BETA] ? GRIND_FIT_EXP_MAX
                                               : mp->held[GRIND_FIT_BETA];
        if (a == GRIND_FIT_F_MAT || a == GRIND_FIT_X_WMIN)
            p[k] = log(v[a]);
        else if (a == GRIND_FIT_PHI)
            p[k] = logit(v[a]);
        else if (a == GRIND_FIT_GAMMA)
            p[k] = logit(v[a] / ug);
        else
            p[k] = logit((v[a] - v[GRIND_FIT_GAMMA]) /
                         (GRIND_FIT_EXP_MAX - v[GRIND_FIT_GAMMA]));
    }
}

/* G[a][k] = ∂ value_a / ∂ p_k at natural values v. */
static void grad(const struct fit_map *mp, const double *v,
                 double g[GRIND_FIT_NPARAM][NPMAX])
{
    const double e = GRIND_FIT_EXP_MAX, gm = v[GRIND_FIT_GAMMA];
    const double bt = v[GRIND_FIT_BETA];
    double ug = mp->is_fit[GRIND_FIT_BETA] ? e : mp->held[GRIND_FIT_BETA];

    memset(g, 0, sizeof(double) * GRIND_FIT_NPARAM * NPMAX);
    for (int k = 0; k < mp->np; k++) {
        int a = mp->which[k];
        if (a == GRIND_FIT_F_MAT || a == GRIND_FIT_X_WMIN)
            g[a][k] = v[a];
        else if (a == GRIND_FIT_PHI)
            g[a][k] = v[a] * (1.0 - v[a]);
        else if (a == GRIND_FIT_GAMMA) {
            g[a][k] = gm * (1.0 - gm / ug);
            /* β = γ + (E − γ) s: ∂β/∂γ = 1 − s = (E − β)/(E − γ). */
            if (mp->is_fit[GRIND_FIT_BETA])
                g[GRIND_FIT_BETA][k] = g[a][k] * (e - bt) / (e - gm);
        } else {
            double d = bt - gm;
            g[a][k] = d * (1.0 - d / (e - gm));
        }
    }
}

int grind_fit_predict_all(const struct grind_mill *mill,
                          const struct grind_fit_meas *meas,
                          const double value[GRIND_FIT_NPARAM], double *q,
                          double *x50_um, char *msg, size_t msglen)
{
    static struct grind_report zero;
    struct grind_report r = zero;
    struct grind_powder p = meas->powder;

    p.breakage.model = GRIND_VOGEL_PEUKERT;
    p.breakage.f_mat_kg_per_j_m = value[GRIND_FIT_F_MAT];
    p.breakage.x_wmin_j_m_per_kg = value[GRIND_FIT_X_WMIN];
    if (!isnan(value[GRIND_FIT_PHI]))
        p.bfun.phi = value[GRIND_FIT_PHI];
    if (!isnan(value[GRIND_FIT_GAMMA]))
        p.bfun.gamma = value[GRIND_FIT_GAMMA];
    if (!isnan(value[GRIND_FIT_BETA]))
        p.bfun.beta = value[GRIND_FIT_BETA];
    if (grind_run(&p, mill, &meas->t_s, 1, NAN, &r, msg, msglen) != 0)
        return -1;
    for (int k = 0; k < meas->n; k++)
        q[k] = grind_passing_at(&r, &r.psd[0], meas->sizes_um[k]);
    if (x50_um != NULL)
        *x50_um = r.psd[0].x50_um;
    return 0;
}

int grind_fit_curves(const struct grind_fit_problem *pr,
                     const struct grind_fit_result *f,
                     struct grind_fit_curves *out, char *msg, size_t msglen)
{
    struct grind_report *r = malloc(sizeof *r);
    int rc = 0;

    if (r == NULL) {
        snprintf(msg, msglen, "measurements: out of memory");
        return -1;
    }
    out->nmeas = 0;
    for (int i = 0; rc == 0 && i < pr->nmeas; i++) {
        const struct grind_fit_meas *m = &pr->meas[i];
        struct grind_powder p = m->powder;
        p.breakage.model = GRIND_VOGEL_PEUKERT;
        p.breakage.f_mat_kg_per_j_m = f->value[GRIND_FIT_F_MAT];
        p.breakage.x_wmin_j_m_per_kg = f->value[GRIND_FIT_X_WMIN];
        if (f->fitted[GRIND_FIT_PHI] || f->fitted[GRIND_FIT_GAMMA] ||
            f->fitted[GRIND_FIT_BETA]) {
            p.bfun.phi = f->value[GRIND_FIT_PHI];
            p.bfun.gamma = f->value[GRIND_FIT_GAMMA];
            p.bfun.beta = f->value[GRIND_FIT_BETA];
        }
        rc = grind_run(&p, &pr->mills[m->condition], &m->t_s, 1, NAN, r, msg,
                       msglen);
        if (rc != 0)
            break;
        out->n[i] = r->nsieve;
        for (int k = 0; k < r->nsieve; k++) {
            out->size_um[i][k] = r->sieve_um[k];
            out->passing[i][k] = r->psd[0].passing[k];
        }
        out->nmeas = i + 1;
    }
    free(r);
    return rc;
}

int grind_fit_predict(const struct grind_mill *mill,
                      const struct grind_fit_meas *meas, double f_mat,
                      double x_wmin, double *q, double *x50_um, char *msg,
                      size_t msglen)
{
    const double v[GRIND_FIT_NPARAM] = {f_mat, x_wmin, NAN, NAN, NAN};

    return grind_fit_predict_all(mill, meas, v, q, x50_um, msg, msglen);
}

double grind_fit_measured_x50(const struct grind_fit_meas *m)
{
    for (int k = 0; k + 1 < m->n; k++) {
        double lo = m->passing[k], hi = m->passing[k + 1];
        if (lo <= 0.5 && hi >= 0.5 && hi > lo) {
            double f = (0.5 - lo) / (hi - lo);
            return exp(log(m->sizes_um[k]) +
                       f * log(m->sizes_um[k + 1] / m->sizes_um[k]));
        }
    }
    return NAN;
}

/* Weighted residuals of every measurement not of condition `skip`. */
static int residuals(const struct grind_fit_problem *pr,
                     const struct fit_map *mp, int skip, const double *p,
                     double *res, int *nres)
{
    char msg[8];
    double q[GRIND_FIT_MAX_POINTS], v[GRIND_FIT_NPARAM];
    int n = 0;

    values_of(mp, p, v);
    for (int i = 0; i < pr->nmeas; i++) {
        const struct grind_fit_meas *m = &pr->meas[i];
        if (m->condition == skip)
            continue;
        if (grind_fit_predict_all(&pr->mills[m->condition], m, v, q, NULL, msg,
                                  sizeof msg) != 0)
            return -1;
        for (int k = 0; k < m->n; k++)
            res[n++] = (q[k] - m->passing[k]) / m->sigma[k];
    }
    *nres = n;
    return 0;
}

static double sumsq(const double *r, int n)
{
    double s = 0.0;
    for (int k = 0; k < n; k++)
        s += r[k] * r[k];
    return s;
}

/* JᵀJ and Jᵀr at p (central differences of step h in p). */
static int normal_eq(const struct grind_fit_problem *pr,
                     const struct fit_map *mp, int skip, const double *p,
                     struct fit_ws *ws, int n, double jtj[NPMAX][NPMAX],
                     double jtr[NPMAX])
{
    const double h = 1e-5;
    const int np = mp->np;
    const double *r = ws->r;
    double *rp = ws->rp, *rm = ws->rm, *jac = ws->jac;
    int nn;

    for (int a = 0; a < np; a++) {
        double pp[NPMAX], pm[NPMAX];
        memcpy(pp, p, sizeof pp[0] * (size_t)np);
        memcpy(pm, p, sizeof pm[0] * (size_t)np);
        pp[a] += h;
        pm[a] -= h;
        if (residuals(pr, mp, skip, pp, rp, &nn) != 0 || nn != n ||
            residuals(pr, mp, skip, pm, rm, &nn) != 0 || nn != n)
            return -1;
        for (int k = 0; k < n; k++)
            jac[k * np + a] = (rp[k] - rm[k]) / (2.0 * h);
    }
    for (int a = 0; a < np; a++) {
        jtr[a] = 0.0;
        for (int b = 0; b < np; b++)
            jtj[a][b] = 0.0;
        for (int k = 0; k < n; k++) {
            jtr[a] += jac[k * np + a] * r[k];
            for (int b = 0; b < np; b++)
                jtj[a][b] += jac[k * np + a] * jac[k * np + b];
        }
    }
    return 0;
}

/*
 * The inverse of the symmetric n x n m, scaled to unit diagonal first
 * (D^-1/2 m D^-1/2) so that the pivot test is one of correlation, not of
 * units: Gauss–Jordan with partial pivoting (Press et al. §2.1). -1 when a
 * diagonal is not > 0 or a scaled pivot falls below 1e-12 (singular);
 * *bad gets the index of the first parameter found so.
 */
static int inv_sym(int n, double m[NPMAX][NPMAX], double out[NPMAX][NPMAX],
                   int *bad)
{
    double a[NPMAX][2 * NPMAX], d[NPMAX];

    for (int i = 0; i < n; i++) {
        if (!(m[i][i] > 0.0) || !isfinite(m[i][i])) {
            *bad = i;
            return -1;
        }
        d[i] = 1.0 / sqrt(m[i][i]);
    }
    for (int i = 0; i < n; i++)
        for (int j = 0; j < n; j++) {
            a[i][j] = m[i][j] * d[i] * d[j];
            a[i][n + j] = i == j ? 1.0 : 0.0;
        }
    for (int c = 0; c < n; c++) {
        int piv = c;
        for (int i = c + 1; i < n; i++)
            if (fabs(a[i][c]) > fabs(a[piv][c]))
                piv = i;
        if (!(fabs(a[piv][c]) > 1e-12)) {
            *bad = c;
            return -1;
        }
        for (int j = 0; j < 2 * n; j++) {
            double t = a[c][j];
            a[c][j] = a[piv][j];
            a[piv][j] = t;
        }
        double inv = 1.0 / a[c][c];
        for (int j = 0; j < 2 * n; j++)
            a[c][j] *= inv;
        for (int i = 0; i < n; i++) {
            double f = a[i][c];
            if (i == c || f == 0.0)
                continue;
            for (int j = 0; j < 2 * n; j++)
                a[i][j] -= f * a[c][j];
        }
    }
    for (int i = 0; i < n; i++)
        for (int j = 0; j < n; j++)
            out[i][j] = a[i][n + j] * d[i] * d[j];
    return 0;
}

/* Levenberg–Marquardt from p (np coordinates) to the minimum of χ²; r
 * holds the residuals at p. -1 when the model cannot be evaluated. */
static int minimise(const struct grind_fit_problem *pr,
                    const struct fit_map *mp, int skip, struct fit_ws *ws,
                    int n, double *p, double *chi2_out, int *iters)
{
    const int np = mp->np;
    double *r = ws->r, *rt = ws->rt;
    double jtj[NPMAX][NPMAX], jtr[NPMAX], lambda = 1e-3;
    double chi2 = sumsq(r, n);
    int it, bad;

    for (it = 0; it < 200; it++) {
        if (normal_eq(pr, mp, skip, p, ws, n, jtj, jtr) != 0)
            return -1;
        int improved = 0;
        while (lambda < 1e12) {
            double m[NPMAX][NPMAX], mi[NPMAX][NPMAX], step[NPMAX], pt[NPMAX];
            double stepsum = 0.0;
            int nt;
            for (int a = 0; a < np; a++)
                for (int b = 0; b < np; b++)
                    m[a][b] = jtj[a][b] * (a == b ? 1.0 + lambda : 1.0);
            for (int a = 0; a < np; a++)
                if (m[a][a] == 0.0) /* a coordinate without effect */
                    m[a][a] = lambda;
            if (inv_sym(np, m, mi, &bad) != 0) {
                lambda *= 10.0;
                continue;
            }
            for (int a = 0; a < np; a++) {
                step[a] = 0.0;
                for (int b = 0; b < np; b++)
                    step[a] -= mi[a][b] * jtr[b];
                pt[a] = p[a] + step[a];
                stepsum += fabs(step[a]);
            }
            if (residuals(pr, mp, skip, pt, rt, &nt) != 0 || nt != n)
                return -1;
            double ct = sumsq(rt, n);
            if (ct < chi2) {
                double drop = chi2 - ct;
                memcpy(p, pt, sizeof p[0] * (size_t)np);
                memcpy(r, rt, sizeof r[0] * (size_t)n);
                chi2 = ct;
                lambda = lambda > 1e-12 ? lambda * 0.1 : lambda;
                improved = 1 + (drop < 1e-12 * (1.0 + chi2) && stepsum < 1e-10);
                break;
            }
            lambda *= 10.0;
        }
        if (!improved || improved == 2)
            break;
    }
    *chi2_out = chi2;
    *iters = it;
    return 0;
}

/* Standard errors, correlations and identifiability of the fit at p into
 * out (value[] set). -1 when the model cannot be evaluated. */
static int uncertainty(const struct grind_fit_problem *pr,
                       const struct fit_map *mp, int skip, struct fit_ws *ws,
                       int n, const double *p, struct grind_fit_result *out)
{
    const int np = mp->np;
    double jtj[NPMAX][NPMAX], jtr[NPMAX], cp[NPMAX][NPMAX];
    double g[GRIND_FIT_NPARAM][NPMAX], c[GRIND_FIT_NPARAM][GRIND_FIT_NPARAM];
    int bad = 0;

    for (int a = 0; a < GRIND_FIT_NPARAM; a++) {
        out->stderr_[a] = NAN;
        for (int b = 0; b < GRIND_FIT_NPARAM; b++)
            out->corr[a][b] = NAN;
    }
    out->ln_stderr[0] = out->ln_stderr[1] = NAN;
    out->f_mat_stderr = out->x_wmin_stderr = out->correlation = NAN;
    out->identifiable = 1;
    out->why_not[0] = '\0';
    if (normal_eq(pr, mp, skip, p, ws, n, jtj, jtr) != 0)
        return -1;
    if (inv_sym(np, jtj, cp, &bad) != 0) {
        out->identifiable = 0;
        snprintf(out->why_not, sizeof out->why_not,
                 "singular normal equations: %s is not determined by these "
                 "data beside the other fitted parameters",
                 param_names[mp->which[bad]]);
        return 0;
    }
    grad(mp, out->value, g);
    for (int a = 0; a < GRIND_FIT_NPARAM; a++)
        for (int b = 0; b < GRIND_FIT_NPARAM; b++) {
            c[a][b] = 0.0;
            for (int k = 0; k < np; k++)
                for (int l = 0; l < np; l++)
                    c[a][b] += g[a][k] * cp[k][l] * g[b][l];
        }
    for (int a = 0; a < GRIND_FIT_NPARAM; a++)
        if (out->fitted[a])
            out->stderr_[a] = sqrt(c[a][a]);
    for (int a = 0; a < GRIND_FIT_NPARAM; a++)
        for (int b = 0; b < GRIND_FIT_NPARAM; b++) {
            if (!out->fitted[a] || !out->fitted[b])
                continue;
            double r =
                a == b ? 1.0 : c[a][b] / (out->stderr_[a] * out->stderr_[b]);
            out->corr[a][b] = r;
            if (a < b && fabs(r) > GRIND_FIT_CORR_MAX && out->identifiable) {
                out->identifiable = 0;
                snprintf(out->why_not, sizeof out->why_not,
                         "%s and %s are not separately identifiable from "
                         "these data (correlation %+.4f)",
                         param_names[a], param_names[b], r);
            }
        }
    out->ln_stderr[0] = sqrt(cp[0][0]);
    out->ln_stderr[1] = sqrt(cp[1][1]);
    out->f_mat_stderr = out->stderr_[GRIND_FIT_F_MAT];
    out->x_wmin_stderr = out->stderr_[GRIND_FIT_X_WMIN];
    out->correlation = cp[0][1] / (out->ln_stderr[0] * out->ln_stderr[1]);
    return 0;
}

/* The fit without condition skip (-1: all). */
static int fit_once(const struct grind_fit_problem *pr,
                    const struct fit_map *mp, const double *start, int skip,
                    struct fit_ws *ws, struct grind_fit_result *out, char *msg,
                    size_t msglen)
{
    double best = INFINITY, p[NPMAX], chi2;
    int n = 0, it = 0;

    coords_of(mp, start, p);
    double rest[NPMAX];
    memcpy(rest, p, sizeof rest);
    for (int a = 0; a < GRID_F; a++)
        for (int b = 0; b < GRID_X; b++) {
            double g[NPMAX];
            memcpy(g, rest, sizeof g);
            g[0] = ln_f_lo + (ln_f_hi - ln_f_lo) * a / (GRID_F - 1);
            g[1] = ln_x_lo + (ln_x_hi - ln_x_lo) * b / (GRID_X - 1);
            if (residuals(pr, mp, skip, g, ws->r, &n) != 0)
                goto bad_model;
            double c = sumsq(ws->r, n);
            if (c < best) {
                best = c;
                p[0] = g[0];
                p[1] = g[1];
            }
        }
    if (n <= mp->np) {
        snprintf(msg, msglen, "measurements: %d points for %d parameters", n,
                 mp->np);
        return -1;
    }
    if (residuals(pr, mp, skip, p, ws->r, &n) != 0 ||
        minimise(pr, mp, skip, ws, n, p, &chi2, &it) != 0)
        goto bad_model;
    for (int a = 0; a < GRIND_FIT_NPARAM; a++)
        out->fitted[a] = mp->is_fit[a];
    values_of(mp, p, out->value);
    for (int a = GRIND_FIT_PHI; a < GRIND_FIT_NPARAM; a++)
        if (!mp->is_fit[a])
            out->value[a] = mp->held[a];
    if (uncertainty(pr, mp, skip, ws, n, p, out) != 0)
        goto bad_model;
    out->f_mat_kg_per_j_m = out->value[GRIND_FIT_F_MAT];
    out->x_wmin_j_m_per_kg = out->value[GRIND_FIT_X_WMIN];
    out->chi2 = chi2;
    out->npoints = n;
    out->dof = n - mp->np;
    out->iterations = it;
    return 0;
bad_model:
    snprintf(msg, msglen,
             "measurements: the model cannot be evaluated for "
             "these powders");
    return -1;
}

int grind_fit_check(const struct grind_fit_problem *pr, char *msg,
                    size_t msglen)
{
    if (pr->nconditions < 1 || pr->nconditions > GRIND_FIT_MAX_CONDITIONS ||
        pr->nmeas < 1 || pr->nmeas > GRIND_FIT_MAX_MEAS) {
        snprintf(msg, msglen,
                 "measurements: need 1 to %d measurements over "
                 "1 to %d conditions (got %d, %d)",
                 GRIND_FIT_MAX_MEAS, GRIND_FIT_MAX_CONDITIONS, pr->nmeas,
                 pr->nconditions);
        return -1;
    }
    for (int i = 0; i < pr->nmeas; i++) {
        const struct grind_fit_meas *m = &pr->meas[i];
        if (m->condition < 0 || m->condition >= pr->nconditions) {
            snprintf(msg, msglen, "measurements[%d].conditions: unknown", i);
            return -1;
        }
        if (!(isfinite(m->t_s) && m->t_s >= 0.0)) {
            snprintf(msg, msglen,
                     "measurements[%d].t_s: must be >= 0 (got "
                     "%g)",
                     i, m->t_s);
            return -1;
        }
        if (m->n < 1 || m->n > GRIND_FIT_MAX_POINTS) {
            snprintf(msg, msglen,
                     "measurements[%d].sizes_um: need 1 to %d "
                     "sizes",
                     i, GRIND_FIT_MAX_POINTS);
            return -1;
        }
        for (int k = 0; k < m->n; k++) {
            const char *f = NULL;
            if (!(isfinite(m->sizes_um[k]) && m->sizes_um[k] > 0.0) ||
                (k > 0 && !(m->sizes_um[k] > m->sizes_um[k - 1])))
                f = "sizes_um";
            else if (!(isfinite(m->passing[k]) && m->passing[k] >= 0.0 &&
                       m->passing[k] <= 1.0))
                f = "passing";
            else if (!(isfinite(m->sigma[k]) && m->sigma[k] > 0.0))
                f = "sigma";
            if (f != NULL) {
                snprintf(msg, msglen,
                         "measurements[%d].%s[%d]: sizes must "
                         "increase and be > 0, passing lie in [0, 1], sigma "
                         "be > 0",
                         i, f, k);
                return -1;
            }
        }
    }
    return 0;
}

/* The map of the problem's fitted parameters and the start values (the
 * held and starting φ, γ, β are the first measurement's, defaulted by
 * grind_powder_check). -1 with msg when a start lies outside the bounds. */
static int fit_map_make(const struct grind_fit_problem *pr,
                        const struct grind_powder *p0, struct fit_map *mp,
                        double start[GRIND_FIT_NPARAM], char *msg,
                        size_t msglen)
{
    const struct grind_bfun *bf = &p0->bfun;

    memset(mp, 0, sizeof *mp);
    for (int a = 0; a < GRIND_FIT_NPARAM; a++) {
        mp->is_fit[a] = a <= GRIND_FIT_X_WMIN || pr->params.fit[a] != 0;
        if (mp->is_fit[a])
            mp->which[mp->np++] = a;
    }
    mp->held[GRIND_FIT_PHI] = start[GRIND_FIT_PHI] = bf->phi;
    mp->held[GRIND_FIT_GAMMA] = start[GRIND_FIT_GAMMA] = bf->gamma;
    mp->held[GRIND_FIT_BETA] = start[GRIND_FIT_BETA] = bf->beta;
    start[GRIND_FIT_F_MAT] = start[GRIND_FIT_X_WMIN] = 1.0;
    if ((mp->is_fit[GRIND_FIT_PHI] && !(bf->phi > 0.0 && bf->phi < 1.0)) ||
        ((mp->is_fit[GRIND_FIT_GAMMA] || mp->is_fit[GRIND_FIT_BETA]) &&
         !(bf->gamma < bf->beta && bf->beta < GRIND_FIT_EXP_MAX))) {
        snprintf(msg, msglen,
                 "measurements[0].powder.breakage_function: the start of a "
                 "fitted phi, gamma, beta must satisfy 0 < phi < 1 and "
                 "0 < gamma < beta < %g",
                 GRIND_FIT_EXP_MAX);
        return -1;
    }
    return 0;
}

/* The held-out error of condition c: refit without it, predict it. */
static void heldout(const struct grind_fit_problem *pr,
                    const struct fit_map *mp, const double *start, int c,
                    struct fit_ws *ws, struct grind_fit_heldout *ho)
{
    static struct grind_fit_result zero;
    struct grind_fit_result h = zero;
    double q[GRIND_FIT_MAX_POINTS], ss = 0.0, err = 0.0, x50 = NAN;
    char sub[256];
    int npt = 0, nx = 0;

    ho->condition = c;
    ho->rms_passing = ho->x50_rel_error = NAN;
    if (fit_once(pr, mp, start, c, ws, &h, sub, sizeof sub) != 0)
        return;
    for (int i = 0; i < pr->nmeas; i++) {
        const struct grind_fit_meas *m = &pr->meas[i];
        if (m->condition != c ||
            grind_fit_predict_all(&pr->mills[c], m, h.value, q, &x50, sub,
                                  sizeof sub) != 0)
            continue;
        for (int k = 0; k < m->n; k++, npt++)
            ss += (q[k] - m->passing[k]) * (q[k] - m->passing[k]);
        double xm = grind_fit_measured_x50(m);
        if (isfinite(xm) && isfinite(x50)) {
            err += fabs(x50 / xm - 1.0);
            nx++;
        }
    }
    ho->rms_passing = npt ? sqrt(ss / npt) : NAN;
    ho->x50_rel_error = nx ? err / nx : NAN;
}

int grind_fit_run(const struct grind_fit_problem *pr,
                  struct grind_fit_result *out, char *msg, size_t msglen)
{
    static struct grind_fit_result zero;
    struct grind_fit_result f = zero;
    struct grind_powder p0;
    struct fit_map mp;
    double start[GRIND_FIT_NPARAM];
    char sub[256];
    struct fit_ws *ws = NULL;
    int rc = -1;

    if (grind_fit_check(pr, msg, msglen) != 0)
        return -1;
    for (int i = 0; i < pr->nmeas; i++) {
        p0 = pr->meas[i].powder;
        if (grind_powder_check(&p0, 0, sub, sizeof sub) != 0) {
            snprintf(msg, msglen, "measurements[%d].powder.%s", i, sub);
            return -1;
        }
    }
    p0 = pr->meas[0].powder; /* checked above: the defaults filled */
    (void)grind_powder_check(&p0, 0, sub, sizeof sub);
    if (fit_map_make(pr, &p0, &mp, start, msg, msglen) != 0)
        return -1;
    ws = malloc(sizeof *ws);
    if (ws == NULL) {
        snprintf(msg, msglen, "measurements: out of memory");
        return -1;
    }
    if (fit_once(pr, &mp, start, -1, ws, &f, msg, msglen) != 0)
        goto out;
    for (int c = 0; pr->nconditions > 1 && c < pr->nconditions; c++)
        heldout(pr, &mp, start, c, ws, &f.heldout[f.nheldout++]);
    *out = f;
    rc = 0;
out:
    free(ws);
    return rc;
}
