/*
 * test_grind_fit.c — the round trip of the fit (issue 21): size
 * distributions made by the model with known Vogel–Peukert parameters, plus
 * 2 % (relative, Gaussian, fixed seed) noise, at two settings, give back
 * f_mat and x W_min within two standard errors, and predict a third setting
 * within 3 % on x50. The settings are synthetic spectra (no DEM), so the
 * check is of the fit alone.
 *
 * The same with φ, γ, β of Austin's breakage function fitted beside them
 * (three settings, four times each): all five come back within two
 * standard errors and the fit says it is identifiable; at t = 0 (nothing
 * broken yet) the parameters have no effect and the fit says they are not
 * identifiable, naming one.
 */
#include "check.h"

#ifndef M_PI
#define M_PI 3.14159265358979323846
#endif

#include <math.h>
#include <stdio.h>
#include <string.h>

#include "millsim/grind/grind.h"
#include "millsim/grind/grind_fit.h"

static const double f_true = 200.0;  /* kg/(J m) */
static const double x_true = 2.0e-3; /* J m/kg */

/* A spectrum centred on 1e-4 scale J, 100 media of 5 mm. */
static void mill_at(struct grind_mill *m, double scale)
{
    memset(m, 0, sizeof *m);
    m->media_count = 100;
    m->media_diameter_m = 5e-3;
    m->wall_surface_m2 = 0.012;
    m->mantle_radius_m = INFINITY;
    for (int b = 0; b <= MS_SPECTRUM_BINS; b++)
        m->bin_edges_j[b] = 1e-12 * pow(10.0, b / 5.0);
    for (int b = 0; b < MS_SPECTRUM_BINS; b++) {
        double lc = log10(sqrt(m->bin_edges_j[b] * m->bin_edges_j[b + 1]));
        double z = (lc - (-4.0 + log10(scale))) / 0.6;
        m->collisions_per_s[0][b] = 2e3 * exp(-0.5 * z * z);
        m->collisions_per_s[1][b] = 1e3 * exp(-0.5 * (z + 0.5) * (z + 0.5));
    }
    m->power_normal_w = 2.0 * scale;
    m->power_total_w = 6.0 * scale;
}

static void powder(struct grind_powder *p)
{
    grind_powder_init(p);
    p->mass_g = 5.0;
    p->density_kg_m3 = 2700.0;
    p->bulk_porosity = 0.5;
    p->n_feed = 3;
    p->feed_sizes_um[0] = 100.0;
    p->feed_sizes_um[1] = 200.0;
    p->feed_sizes_um[2] = 400.0;
    p->feed_passing[0] = 0.0;
    p->feed_passing[1] = 0.3;
    p->feed_passing[2] = 1.0;
    p->min_size_um = 0.5;
}

/* Deterministic standard normal (LCG + Box–Muller). */
static double gauss(unsigned long long *s)
{
    double u[2];
    for (int k = 0; k < 2; k++) {
        *s = *s * 6364136223846793005ULL + 1442695040888963407ULL;
        u[k] = ((double)(*s >> 11) + 0.5) / 9007199254740992.0;
    }
    return sqrt(-2.0 * log(u[0])) * cos(2.0 * M_PI * u[1]);
}

static struct grind_fit_meas meas[16];

static void test_bad_problem(void)
{
    struct grind_mill mill;
    struct grind_fit_result fit;
    struct grind_fit_meas m;
    char msg[256];

    mill_at(&mill, 1.0);
    memset(&m, 0, sizeof m);
    powder(&m.powder);
    m.t_s = 10.0;
    m.n = 2;
    m.sizes_um[0] = 50.0;
    m.sizes_um[1] = 100.0;
    m.passing[0] = 0.1;
    m.passing[1] = 0.4;
    m.sigma[0] = 0.01;
    m.sigma[1] = 0.0;
    struct grind_fit_problem pr = {
        .nconditions = 1, .mills = &mill, .nmeas = 1, .meas = &m};
    CHECK(grind_fit_run(&pr, &fit, msg, sizeof msg) != 0);
    CHECK(strstr(msg, "measurements[0].sigma[1]") == msg);
}

static const double bf_true[3] = {0.35, 0.8, 3.2}; /* φ, γ, β */

/* Measurements of condition c at times[] made with parameters v (NAN φ,
 * γ, β: the powder's), plus 2 % noise; appended at meas[*n]. Points where
 * 2 % noise cannot push passing past 1 (clipping would bias the data) and
 * that carry some mass are kept. */
static void make_meas(const struct grind_mill *mills, int c,
                      const double *times, int ntimes,
                      const double v[GRIND_FIT_NPARAM],
                      unsigned long long *seed, int *n)
{
    const double sizes[] = {2, 5, 10, 20, 40, 60, 80, 100, 150, 200, 300};
    const int nsizes = (int)(sizeof sizes / sizeof sizes[0]);
    char msg[256];

    for (int t = 0; t < ntimes; t++) {
        struct grind_fit_meas *m = &meas[(*n)++];
        double q[GRIND_FIT_MAX_POINTS];
        memset(m, 0, sizeof *m);
        m->condition = c;
        powder(&m->powder);
        m->t_s = times[t];
        for (int k = 0; k < nsizes; k++)
            m->sizes_um[k] = sizes[k];
        m->n = nsizes;
        CHECK(grind_fit_predict_all(&mills[c], m, v, q, NULL, msg,
                                    sizeof msg) == 0);
        m->n = 0;
        for (int k = 0; k < nsizes; k++) {
            if (!(q[k] > 0.01 && q[k] < 0.95))
                continue;
            m->sizes_um[m->n] = sizes[k];
            m->passing[m->n] = q[k] * (1.0 + 0.02 * gauss(seed));
            m->sigma[m->n] = 0.02 * q[k];
            m->n++;
        }
    }
}

static void test_round_trip(void)
{
    struct grind_mill mills[3];
    const double scales[3] = {0.5, 2.0, 1.0}; /* the third is held back */
    const double times[3] = {0.1, 0.3, 1.0};
    const double v[GRIND_FIT_NPARAM] = {f_true, x_true, NAN, NAN, NAN};
    unsigned long long seed = 21;
    struct grind_fit_result fit;
    char msg[256];
    int n = 0;

    for (int c = 0; c < 3; c++)
        mill_at(&mills[c], scales[c]);
    for (int c = 0; c < 2; c++)
        make_meas(mills, c, times, 3, v, &seed, &n);
    struct grind_fit_problem pr = {
        .nconditions = 2, .mills = mills, .nmeas = n, .meas = meas};
    CHECK(grind_fit_run(&pr, &fit, msg, sizeof msg) == 0);
    double zf = (fit.f_mat_kg_per_j_m - f_true) / fit.f_mat_stderr;
    double zx = (fit.x_wmin_j_m_per_kg - x_true) / fit.x_wmin_stderr;
    fprintf(stderr,
            "  f_mat %.5g +- %.3g (true %g, z %.2f); x_wmin %.5g +- %.3g "
            "(true %g, z %.2f); corr %.3f; chi2 %.4g / %d dof, %d iter\n",
            fit.f_mat_kg_per_j_m, fit.f_mat_stderr, f_true, zf,
            fit.x_wmin_j_m_per_kg, fit.x_wmin_stderr, x_true, zx,
            fit.correlation, fit.chi2, fit.dof, fit.iterations);
    CHECK(fabs(zf) <= 2.0);
    CHECK(fabs(zx) <= 2.0);
    CHECK(fit.identifiable);
    CHECK(fit.f_mat_stderr > 0.0 && fit.x_wmin_stderr > 0.0);
    CHECK(fit.nheldout == 2);
    for (int k = 0; k < fit.nheldout; k++) {
        fprintf(stderr, "  held out %d: rms %.4g, |x50 err| %.4g\n",
                fit.heldout[k].condition, fit.heldout[k].rms_passing,
                fit.heldout[k].x50_rel_error);
        CHECK(isfinite(fit.heldout[k].rms_passing));
    }
    /* The third setting, never seen: x50 within 3 %. */
    for (int t = 0; t < 3; t++) {
        struct grind_fit_meas m = meas[t];
        double q[GRIND_FIT_MAX_POINTS], x_fit, x_ref;
        m.condition = 2;
        m.t_s = times[t];
        CHECK(grind_fit_predict(&mills[2], &m, f_true, x_true, q, &x_ref, msg,
                                sizeof msg) == 0);
        CHECK(grind_fit_predict(&mills[2], &m, fit.f_mat_kg_per_j_m,
                                fit.x_wmin_j_m_per_kg, q, &x_fit, msg,
                                sizeof msg) == 0);
        fprintf(stderr, "  third setting t %g s: x50 %.4g um (true %.4g)\n",
                times[t], x_fit, x_ref);
        CHECK(isfinite(x_ref) && fabs(x_fit / x_ref - 1.0) < 0.03);
    }
}

static void test_round_trip_bfun(void)
{
    struct grind_mill mills[3];
    const double scales[3] = {0.5, 1.0, 2.0};
    const double times[4] = {0.05, 0.15, 0.4, 1.0};
    const double truth[GRIND_FIT_NPARAM] = {f_true, x_true, bf_true[0],
                                            bf_true[1], bf_true[2]};
    unsigned long long seed = 22;
    struct grind_fit_result fit;
    char msg[256];
    int n = 0;

    for (int c = 0; c < 3; c++) {
        mill_at(&mills[c], scales[c]);
        make_meas(mills, c, times, 4, truth, &seed, &n);
    }
    struct grind_fit_problem pr = {.nconditions = 3,
                                   .mills = mills,
                                   .nmeas = n,
                                   .meas = meas,
                                   .params = {.fit = {0, 0, 1, 1, 1}}};
    CHECK(grind_fit_run(&pr, &fit, msg, sizeof msg) == 0);
    fprintf(stderr, "  five parameters: chi2 %.4g / %d dof, %d iter, %s\n",
            fit.chi2, fit.dof, fit.iterations,
            fit.identifiable ? "identifiable" : fit.why_not);
    CHECK(fit.identifiable);
    for (int a = 0; a < GRIND_FIT_NPARAM; a++) {
        double z = (fit.value[a] - truth[a]) / fit.stderr_[a];
        fprintf(stderr, "  %s %.5g +- %.3g (true %g, z %.2f)\n",
                grind_fit_param_name((enum grind_fit_param)a), fit.value[a],
                fit.stderr_[a], truth[a], z);
        CHECK(fit.fitted[a]);
        CHECK(fit.stderr_[a] > 0.0 && fabs(z) <= 2.0);
    }
    double cmax = 0.0;
    for (int a = 0; a < GRIND_FIT_NPARAM; a++)
        for (int b = 0; b < GRIND_FIT_NPARAM; b++) {
            CHECK(fabs(fit.corr[a][b] - fit.corr[b][a]) < 1e-9);
            if (a == b)
                CHECK(fabs(fit.corr[a][a] - 1.0) < 1e-9);
            else if (fabs(fit.corr[a][b]) > cmax)
                cmax = fabs(fit.corr[a][b]);
        }
    fprintf(stderr, "  largest |correlation| %.4f\n", cmax);
    CHECK(cmax < GRIND_FIT_CORR_MAX);
    CHECK(fit.value[GRIND_FIT_PHI] > 0.0 && fit.value[GRIND_FIT_PHI] < 1.0);
    CHECK(fit.value[GRIND_FIT_GAMMA] > 0.0 &&
          fit.value[GRIND_FIT_BETA] > fit.value[GRIND_FIT_GAMMA]);
}

static void test_not_identifiable(void)
{
    struct grind_mill mill;
    struct grind_fit_result fit;
    char msg[256];

    mill_at(&mill, 1.0);
    memset(&meas[0], 0, sizeof meas[0]);
    powder(&meas[0].powder);
    meas[0].t_s = 0.0; /* the feed: no parameter changes it */
    meas[0].n = 8;
    for (int k = 0; k < 8; k++) {
        meas[0].sizes_um[k] = 110.0 + 35.0 * k;
        meas[0].passing[k] = 0.05 + 0.1 * k;
        meas[0].sigma[k] = 0.01;
    }
    struct grind_fit_problem pr = {.nconditions = 1,
                                   .mills = &mill,
                                   .nmeas = 1,
                                   .meas = meas,
                                   .params = {.fit = {0, 0, 1, 1, 0}}};
    CHECK(grind_fit_run(&pr, &fit, msg, sizeof msg) == 0);
    fprintf(stderr, "  t = 0: %s\n", fit.why_not);
    CHECK(!fit.identifiable);
    CHECK(strstr(fit.why_not, "not determined") != NULL);
    CHECK(isnan(fit.stderr_[GRIND_FIT_PHI]));
}

int main(void)
{
    RUN(test_round_trip);
    RUN(test_round_trip_bfun);
    RUN(test_not_identifiable);
    RUN(test_bad_problem);
    return check_report();
}
