/*
 * test_mesh_converge.c — refined mesh jars converge to the analytic jar
 * (docs/meshes.md#refinement), per contact class.
 *
 * Each jar runs as the analytic chamber and as meshes of 1024 and 4096
 * segments per turn (core/dem/surface.c's triangulation, the one
 * scripts/mesh_gen.py writes), the same charge and seed; asserted per
 * class:
 * - media-wall: collision frequency, mean SE_normal, and the spectrum (the
 *   largest difference of the two normalised cumulative spectra);
 * - media-media: collision frequency and mean SE_normal;
 * - totals: P_drive and the collision frequency.
 * The tolerance of each is the discretisation bound the issue states (3 %
 * for the wall class and the spectrum, 2 % for the totals) plus twice the
 * combined standard error of the two runs: the total's batch standard
 * error from the result, scaled to a class by sqrt(CF_total / CF_class)
 * (batch counts that scatter like Poisson counts), and for the spectrum
 * the two-sample Kolmogorov bound 1.36 sqrt(1/n1 + 1/n2) of the events
 * counted. The windows are shorter than the table's (docs/meshes.md) to
 * keep the test near two minutes on one core: settle 0.05 s, warm-up
 * 0.05 s, window 0.15 s for 5 mm media, 0.6 s for 10 mm.
 */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "check.h"
#include "mesh_fixture.h"
#include "millsim/dem/mesh.h"
#include "millsim/dem/millsim.h"
#include "millsim/dem/surface.h"

static char msg[512];

static void analytic_mesh(const struct ms_spec *s, int segments,
                          struct ms_mesh *m)
{
    fixture_surface(s, segments, 0, m);
    snprintf(m->sha256, sizeof m->sha256, "%064d", segments);
}

static struct ms_spec on_mesh(const struct ms_spec *a, const struct ms_mesh *m)
{
    struct ms_spec s = *a;
    s.chamber.shape = MS_SHAPE_MESH;
    s.chamber.diameter_mm = s.chamber.length_mm = NAN;
    s.chamber.width_mm = s.chamber.depth_mm = s.chamber.volume_ml = NAN;
    snprintf(s.chamber.mesh_sha256, sizeof s.chamber.mesh_sha256, "%s",
             m->sha256);
    s.chamber.mesh_scale = 1.0;
    s.chamber.mesh_axis = 2;
    for (int k = 0; k < 3; k++)
        s.chamber.mesh_center[k] = 0.0;
    s.chamber.mesh_contacts = MS_MESH_MERGED;
    s.chamber.mesh = m;
    s.filling_ratio = NAN; /* the same charge: media_count */
    return s;
}

static void run(const struct ms_spec *s, struct ms_result *r)
{
    struct ms_run_opts o = {.threads = 1};
    ms_err err = ms_run_spec(s, &o, r, msg, sizeof msg);
    if (err != MS_OK)
        fprintf(stderr, "  run failed: %s\n", msg);
    CHECK(err == MS_OK);
}

/* Relative standard error of a class's CF and mean SE_n (see the top). */
static double rel_cf(const struct ms_result *r, double cf_class)
{
    return r->stderr_.collision_frequency_hz / r->collision_frequency_hz *
           sqrt(r->collision_frequency_hz / cf_class);
}

static double rel_se(const struct ms_result *r, double cf_class)
{
    return r->stderr_.normal_mean / r->se_normal_mean_j *
           sqrt(r->collision_frequency_hz / cf_class);
}

/* x (mesh) against y (analytic) within bound + 2 sqrt(sx^2 + sy^2). */
static void within(const char *what, double x, double y, double bound,
                   double sx, double sy)
{
    double tol = bound + 2.0 * sqrt(sx * sx + sy * sy);
    double d = x / y - 1.0;
    fprintf(stderr, "    %-26s %+7.2f %% (tolerance %.2f %%)\n", what,
            100.0 * d, 100.0 * tol);
    CHECK(fabs(d) <= tol);
}

/* Largest difference of the normalised cumulative spectra. */
static double ks(const double *a, const double *b)
{
    double sa = 0.0, sb = 0.0, ca = 0.0, cb = 0.0, m = 0.0;
    for (int k = 0; k < MS_SPECTRUM_BINS; k++) {
        sa += a[k];
        sb += b[k];
    }
    for (int k = 0; k < MS_SPECTRUM_BINS; k++) {
        ca += a[k] / sa;
        cb += b[k] / sb;
        m = fmax(m, fabs(ca - cb));
    }
    return m;
}

static void compare(const char *jar, const struct ms_result *a,
                    const struct ms_result *m, int segments)
{
    const struct ms_by_contact *aw = &a->media_wall, *mw = &m->media_wall;
    const struct ms_by_contact *am = &a->media_media, *mm = &m->media_media;
    fprintf(stderr, "  %s, %d segments against the analytic jar:\n", jar,
            segments);
    within("media-wall CF", mw->collision_frequency_hz,
           aw->collision_frequency_hz, 0.03,
           rel_cf(m, mw->collision_frequency_hz),
           rel_cf(a, aw->collision_frequency_hz));
    within("media-wall mean SE_n", mw->normal_mean_j, aw->normal_mean_j, 0.03,
           rel_se(m, mw->collision_frequency_hz),
           rel_se(a, aw->collision_frequency_hz));
    within("media-media CF", mm->collision_frequency_hz,
           am->collision_frequency_hz, 0.02,
           rel_cf(m, mm->collision_frequency_hz),
           rel_cf(a, am->collision_frequency_hz));
    within("media-media mean SE_n", mm->normal_mean_j, am->normal_mean_j, 0.03,
           rel_se(m, mm->collision_frequency_hz),
           rel_se(a, am->collision_frequency_hz));
    within("total CF", m->collision_frequency_hz, a->collision_frequency_hz,
           0.02, m->stderr_.collision_frequency_hz / m->collision_frequency_hz,
           a->stderr_.collision_frequency_hz / a->collision_frequency_hz);
    within("P_drive", m->power_drive_w, a->power_drive_w, 0.02,
           m->stderr_.power_drive / m->power_drive_w,
           a->stderr_.power_drive / a->power_drive_w);
    double na = aw->collision_frequency_hz * a->measured_s,
           nm = mw->collision_frequency_hz * m->measured_s;
    double d = ks(mw->collisions_per_s, aw->collisions_per_s);
    double tol = 0.03 + 1.36 * sqrt(1.0 / na + 1.0 / nm);
    fprintf(stderr, "    %-26s %7.4f   (tolerance %.4f)\n",
            "media-wall spectrum, KS", d, tol);
    CHECK(d <= tol);
}

static void jar(const char *name, struct ms_spec *s)
{
    s->seed = 5;
    CHECK(ms_spec_resolve(s, msg, sizeof msg) == MS_OK);
    struct ms_result a;
    run(s, &a);
    const int segs[] = {1024, 4096};
    for (int i = 0; i < 2; i++) {
        struct ms_mesh m;
        analytic_mesh(s, segs[i], &m);
        struct ms_spec ms = on_mesh(s, &m);
        struct ms_result r;
        run(&ms, &r);
        compare(name, &a, &r, segs[i]);
        ms_mesh_free(&m);
    }
}

static void emax(struct ms_spec *s, double d_mm, double window)
{
    CHECK(ms_spec_defaults(s, "emax", msg, sizeof msg) == MS_OK);
    s->speed_rpm = 800;
    s->media_diameter_mm = d_mm;
    s->time.settle_s = 0.05;
    s->time.warmup_s = 0.05;
    s->time.measure_s = window;
}

/* The cylinder of issue 18: 50 x 63.7 mm, 332 media of 5 mm. */
static void test_cylinder(void)
{
    struct ms_spec s;
    emax(&s, 5, 0.15);
    s.media_count = 332;
    s.chamber.shape = MS_SHAPE_CYLINDER;
    s.chamber.diameter_mm = 50;
    s.chamber.length_mm = 63.7;
    jar("cylinder 50 x 63.7 mm, 332 x 5 mm", &s);
}

static void test_stadium5(void)
{
    struct ms_spec s;
    emax(&s, 5, 0.15);
    s.filling_ratio = 0.3;
    jar("Emax stadium, 0.3 x 5 mm", &s);
}

static void test_stadium10(void)
{
    struct ms_spec s;
    emax(&s, 10, 0.6);
    s.filling_ratio = 0.3;
    jar("Emax stadium, 0.3 x 10 mm", &s);
}

/* test_mesh_converge [cylinder|stadium5|stadium10]: all jars (ctest), or
 * the one named (to re-run a part by hand). */
int main(int argc, char **argv)
{
    const char *only = argc > 1 ? argv[1] : NULL;
    if (!only || strcmp(only, "cylinder") == 0)
        RUN(test_cylinder);
    if (!only || strcmp(only, "stadium5") == 0)
        RUN(test_stadium5);
    if (!only || strcmp(only, "stadium10") == 0)
        RUN(test_stadium10);
    return check_report();
}
