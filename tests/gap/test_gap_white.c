/*
 * test_gap_white.c — the whitening of the DEM's modes per condition
 * (core/gap/gap_white.c) against a direct solve: rows of covariance
 * C = D + U U^T, D diagonal, U one mode (the level) or GAP_MODES (the
 * level and the baseline replicates' shape modes, gap_shape.c). The sequential
 * (Kalman innovation) form and, for one mode, the symmetric
 * Sherman-Morrison form give |z|^2 = r^T C^-1 r, with
 * C solved by Gaussian elimination with partial pivoting; a pure mode
 * shift r = k u counts k^2 s / (1 + s), s = u^T D^-1 u (Golub and Van
 * Loan, Matrix Computations, 4th ed., §2.1.4), where adding u_k^2 to each
 * row's variance in quadrature would count sum k^2 u_k^2 / (d_k + u_k^2),
 * up to n times more; and a subset of the rows (a held-out fold) whitened
 * alone is r^T C^-1 r of that subset's own C (Woodbury's identity for
 * several modes, the same reference).
 */
#include <math.h>
#include <stdio.h>

#include "check.h"
#include "gap_int.h"

#define N 12

/* r^T C^-1 r for C = diag(d) + U U^T, U[k][0..nm) row k's modes, by
 * Gaussian elimination. */
static double direct_modes(int n, int nm, const double *r, const double *d,
                           const double (*U)[GAP_MODES])
{
    double a[N][N + 1], x[N];

    for (int i = 0; i < n; i++) {
        for (int j = 0; j < n; j++) {
            a[i][j] = i == j ? d[i] : 0.0;
            for (int q = 0; q < nm; q++)
                a[i][j] += U[i][q] * U[j][q];
        }
        a[i][n] = r[i];
    }
    for (int c = 0; c < n; c++) {
        int p = c;
        for (int i = c + 1; i < n; i++)
            if (fabs(a[i][c]) > fabs(a[p][c]))
                p = i;
        for (int j = 0; j <= n; j++) {
            double t = a[c][j];
            a[c][j] = a[p][j];
            a[p][j] = t;
        }
        for (int i = c + 1; i < n; i++) {
            double f = a[i][c] / a[c][c];
            for (int j = c; j <= n; j++)
                a[i][j] -= f * a[c][j];
        }
    }
    for (int i = n - 1; i >= 0; i--) {
        double v = a[i][n];
        for (int j = i + 1; j < n; j++)
            v -= a[i][j] * x[j];
        x[i] = v / a[i][i];
    }
    double q = 0.0;
    for (int i = 0; i < n; i++)
        q += r[i] * x[i];
    return q;
}

/* The one-mode U of u. */
static void one_mode(int n, const double *u, double (*U)[GAP_MODES])
{
    for (int k = 0; k < n; k++)
        for (int q = 0; q < GAP_MODES; q++)
            U[k][q] = q == 0 ? u[k] : 0.0;
}

static double direct(int n, const double *r, const double *d, const double *u)
{
    double U[N][GAP_MODES];

    one_mode(n, u, U);
    return direct_modes(n, 1, r, d, (const double(*)[GAP_MODES])U);
}

/* Sum of the squared sequential innovations of rows 0..n) with nm modes. */
static double sequential_modes(int n, int nm, const double *r, const double *d,
                               const double (*U)[GAP_MODES])
{
    struct gap_white w;
    double q = 0.0;

    gap_white_init(&w, nm);
    for (int k = 0; k < n; k++) {
        double z = gap_white_step(&w, r[k], d[k], U[k]);
        q += z * z;
    }
    return q;
}

static double sequential(int n, const double *r, const double *d,
                         const double *u)
{
    double U[N][GAP_MODES];

    one_mode(n, u, U);
    return sequential_modes(n, 1, r, d, (const double(*)[GAP_MODES])U);
}

/* A condition's 3 psd of 4 sizes: passing sigmas 0.002-0.02, a DEM mode
 * of the size of the noise and larger, residuals of both signs. */
static void fixture(double *r, double *d, double *u)
{
    for (int k = 0; k < N; k++) {
        double sg = 0.002 + 0.0015 * (double)((k * 7) % N);
        d[k] = sg * sg;
        u[k] = 0.01 * sin(0.7 * (double)k + 0.3) + 0.004;
        r[k] = 0.013 * cos(1.3 * (double)k) - 0.5 * u[k];
    }
}

static void test_direct(void)
{
    double r[N], d[N], u[N], z[N];

    fixture(r, d, u);
    double q = direct(N, r, d, u);
    CHECK(q > 0.0);
    CHECK_REL(sequential(N, r, d, u), q, 1e-12);
    CHECK_REL(gap_white_sym(N, r, d, u, z), q, 1e-12);
    /* and without a mode, the rows are r_k / sqrt(d_k) */
    double u0[N] = {0.0}, q0 = 0.0;
    for (int k = 0; k < N; k++)
        q0 += r[k] * r[k] / d[k];
    CHECK_REL(sequential(N, r, d, u0), q0, 1e-14);
}

static void test_mode_shift(void)
{
    double r[N], d[N], u[N], z[N], s = 0.0, quad = 0.0;
    const double k = 3.0;

    fixture(r, d, u);
    for (int j = 0; j < N; j++) {
        r[j] = k * u[j];
        s += u[j] * u[j] / d[j];
        quad += k * k * u[j] * u[j] / (d[j] + u[j] * u[j]);
    }
    double want = k * k * s / (1.0 + s);
    CHECK_REL(sequential(N, r, d, u), want, 1e-12);
    CHECK_REL(gap_white_sym(N, r, d, u, z), want, 1e-12);
    CHECK_REL(direct(N, r, d, u), want, 1e-10);
    /* a shift of k sigma of the mode costs less than k^2 (it is one
     * deviate of N(0, 1) seen through noisy rows) ... */
    CHECK(want < k * k);
    /* ... where the quadrature form counts it per row: here more than
     * twice, and more than k^2 */
    printf("mode shift k = %g: s %.1f, whitened %.3f, quadrature %.3f, "
           "no mode %.1f\n",
           k, s, want, quad, k * k * s);
    CHECK(quad > 2.0 * want);
    CHECK(quad > k * k);
}

/* A fold's own rows: every third row held out, whitened alone, is the
 * direct solve of those rows' C (the mask of gap_white_resid). */
static void test_subset(void)
{
    double r[N], d[N], u[N], rs[N], ds[N], us[N];
    int n = 0;

    fixture(r, d, u);
    for (int k = 0; k < N; k += 3) {
        rs[n] = r[k];
        ds[n] = d[k];
        us[n] = u[k];
        n++;
    }
    double qs = direct(n, rs, ds, us);
    CHECK_REL(sequential(n, rs, ds, us), qs, 1e-12);
}

/* The level and GAP_MODES - 1 further modes: each a smooth bump
 * over the sizes of each of the 3 times (of both signs, overlapping), the
 * level the mode of the fixture. The sequential form with all modes is the
 * direct solve of D + U U^T, over all rows and over a fold's own rows,
 * and adding modes only lowers r^T C^-1 r (C grows). */
static void test_modes(void)
{
    double r[N], d[N], u[N], U[N][GAP_MODES], rs[N], ds[N], Us[N][GAP_MODES];
    int n = 0;

    fixture(r, d, u);
    for (int k = 0; k < N; k++) {
        double x = (double)(k % 4) / 3.0; /* place among a psd's 4 sizes */
        U[k][0] = u[k];
        for (int b = 1; b < GAP_MODES; b++) {
            double c = (double)(b - 1) / (GAP_MODES - 2);
            U[k][b] = 0.006 * (b % 2 ? 1.0 : -0.7) *
                      exp(-(x - c) * (x - c) / 0.2) * (1.0 + 0.3 * (k / 4));
        }
    }
    const double(*Uc)[GAP_MODES] = (const double(*)[GAP_MODES])U;
    double q = direct_modes(N, GAP_MODES, r, d, Uc);
    CHECK(q > 0.0);
    CHECK_REL(sequential_modes(N, GAP_MODES, r, d, Uc), q, 1e-12);
    double ql = direct(N, r, d, u);
    CHECK(q < ql);
    for (int k = 1; k < N; k += 2) {
        rs[n] = r[k];
        ds[n] = d[k];
        for (int b = 0; b < GAP_MODES; b++)
            Us[n][b] = U[k][b];
        n++;
    }
    const double(*Usc)[GAP_MODES] = (const double(*)[GAP_MODES])Us;
    CHECK_REL(sequential_modes(n, GAP_MODES, rs, ds, Usc),
              direct_modes(n, GAP_MODES, rs, ds, Usc), 1e-12);
    /* a pure shift of a band mode, r = k U_b with the other modes present,
     * costs at most k^2 (C >= D + U_b U_b^T) */
    for (int j = 0; j < N; j++)
        r[j] = 3.0 * U[j][2];
    double qb = sequential_modes(N, GAP_MODES, r, d, Uc);
    CHECK_REL(qb, direct_modes(N, GAP_MODES, r, d, Uc), 1e-12);
    CHECK(qb < 9.0);
    printf("%d modes: chi2 %.4f (level only %.4f); band shift k = 3: %.3f\n",
           GAP_MODES, q, ql, qb);
}

/* gap_shape_modes: R = 3 replicate predictions of 4 rows give modes that
 * sum to 0 per row and whose sum_r u_r u_r^T is the sample covariance of
 * the mean, S / R, S = sum_r d_r d_r^T / (R - 1) (the standard error of a
 * mean); a row with a NAN has none; R = 1 gives none. The rank-deficient
 * U (R modes of rank R - 1) is whitened like the direct solve. */
static void test_replicate_modes(void)
{
    enum { R = 3, M = 4 };
    const double v[R * M] = {0.30, 0.52,  0.71, -1.10, 0.33, 0.50,
                             0.69, -1.02, 0.28, 0.55,  0.74, NAN};
    double u[M * GAP_REPLICATES_MAX], mean[M] = {0.0};

    gap_shape_modes(M, R, v, u);
    for (int j = 0; j < M; j++)
        for (int r = 0; r < R; r++)
            mean[j] += v[r * M + j] / R;
    for (int j = 0; j < 3; j++)
        for (int l = 0; l < 3; l++) {
            double s = 0.0, uu = 0.0;
            for (int r = 0; r < R; r++) {
                s += (v[r * M + j] - mean[j]) * (v[r * M + l] - mean[l]) /
                     (R - 1);
                uu += u[j * GAP_REPLICATES_MAX + r] *
                      u[l * GAP_REPLICATES_MAX + r];
            }
            CHECK_REL(uu, s / R, 1e-12);
        }
    for (int j = 0; j < M; j++) {
        double sum = 0.0;
        for (int r = 0; r < GAP_REPLICATES_MAX; r++)
            sum += u[j * GAP_REPLICATES_MAX + r];
        CHECK(fabs(sum) < 1e-15);
    }
    for (int r = 0; r < GAP_REPLICATES_MAX; r++) {
        CHECK(u[3 * GAP_REPLICATES_MAX + r] == 0.0);
        CHECK(r < R || u[0 * GAP_REPLICATES_MAX + r] == 0.0);
    }
    gap_shape_modes(M, 1, v, u);
    for (int k = 0; k < M * GAP_REPLICATES_MAX; k++)
        CHECK(u[k] == 0.0);
    /* the three rank-2 modes beside a level mode, against the direct solve */
    double rr[3] = {0.02, -0.01, 0.015}, d[3] = {4e-4, 4e-4, 4e-4};
    double U[3][GAP_MODES] = {{0.0}};
    gap_shape_modes(M, R, v, u);
    for (int j = 0; j < 3; j++) {
        U[j][0] = 0.01 * (j + 1);
        for (int r = 0; r < R; r++)
            U[j][1 + r] = u[j * GAP_REPLICATES_MAX + r];
    }
    const double(*Uc)[GAP_MODES] = (const double(*)[GAP_MODES])U;
    CHECK_REL(sequential_modes(3, GAP_MODES, rr, d, Uc),
              direct_modes(3, GAP_MODES, rr, d, Uc), 1e-12);
}

int main(void)
{
    RUN(test_direct);
    RUN(test_mode_shift);
    RUN(test_replicate_modes);
    RUN(test_subset);
    RUN(test_modes);
    return check_report();
}
