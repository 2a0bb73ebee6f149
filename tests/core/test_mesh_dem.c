/*
 * test_mesh_dem.c — mesh walls against the analytic walls
 * (docs/meshes.md#regression).
 *
 * - a head-on impact on the flat lid of a triangulated cylinder, at the
 *   lid's centre (a vertex shared by every fan triangle), on an edge
 *   between two fan triangles and inside a face, and on the faceted side,
 *   gives back e like the analytic wall (merged contacts: one contact
 *   wherever it lands); per-triangle counting gives one event per touched
 *   triangle and the analytic e only inside a face (the artefact's
 *   figures of docs/meshes.md#contacts, asserted to 1 %);
 * - a fine (256-segment) cylinder mesh against the analytic cylinder, the
 *   same charge over a window of two seeds: P_drive within 3 %, CF and
 *   mean SE_normal within 5 %;
 * - the Emax stadium jar written as a fine (256-segment) mesh against the
 *   analytic stadium, within the same tolerances;
 * The 64-segment (the bench's) and a coarse 16-segment cylinder are not
 * tested here: their differences are figures of `millsim bench`
 * (cyl-300-m64, cyl-300-m16; docs/meshes.md#regression).
 * Meshes come from core/dem/surface.c's triangulation, the convention that
 * scripts/mesh_gen.py writes to files.
 */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "check.h"
#include "mesh_fixture.h"
#include "dem.h"
#include "meshgrid.h"
#include "millsim/dem/mesh.h"
#include "millsim/dem/surface.h"

#define RADIUS 5e-3
#define RHO    5900.0
#define SHEAR  8e10
#define NU     0.3

static char msg[512];

/* The chamber of a resolved analytic spec as a built mesh (jar frame,
 * metres) with `segments` pieces per turn; its sha256 is a stand-in. */
static void analytic_mesh(const struct ms_spec *s, int segments,
                          struct ms_mesh *m)
{
    fixture_surface(s, segments, 0, m);
    snprintf(m->sha256, sizeof m->sha256, "%064d", segments);
}

/* The spec of the same run on the mesh m (scale 1: the mesh is in m). */
static struct ms_spec on_mesh(const struct ms_spec *a, const struct ms_mesh *m,
                              enum ms_mesh_contacts mode)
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
    s.chamber.mesh_contacts = mode;
    s.chamber.mesh = m;
    s.filling_ratio = NAN; /* the same charge: media_count, not Eq. 3 */
    return s;
}

/* ------------------------------------------------------------ impacts */

/* One medium flying at v into the mesh wall at jar point `at` along the
 * outward normal nrm (unit); returns the measured e. */
static double mesh_impact(const struct ms_chamber *c, const double at[3],
                          const double nrm[3], double v, int *nevents)
{
    double e_star, g_star;
    dem_moduli(SHEAR, NU, &e_star, &g_star);
    ms_err err;
    struct mesh_grid *g = mesh_grid_new(c, 1.1 * RADIUS, &err, msg, sizeof msg);
    CHECK(g != NULL);
    CHECK(mesh_smooth_build(g, c->mesh, RADIUS) == 0);
    struct dem_params p = {
        .radius = RADIUS,
        .density = RHO,
        .e_star = e_star,
        .g_star = g_star,
        .restitution = 0.47,
        .mu_s = 0.58,
        .mu_r = 0.05,
        .dt = 0.2 * ms_rayleigh_step(RADIUS, RHO, SHEAR, NU),
        .walls = 1,
        .threads = 1,
    };
    p.geom.mesh = g;
    double xyz[3], vel[3], zero[3] = {0, 0, 0};
    for (int k = 0; k < 3; k++) {
        xyz[k] = at[k] - (RADIUS + 1e-6) * nrm[k];
        vel[k] = v * nrm[k];
    }
    struct dem *d = dem_new(&p, 1, xyz);
    CHECK(d != NULL);
    dem_set_velocity(d, 0, vel, zero);
    CHECK(dem_prime(d) == MS_OK);
    dem_set_measuring(d, 1);
    int touched = 0;
    for (long s = 0; s < (long)(1e-3 / p.dt); s++) {
        CHECK(dem_step(d, 1) == MS_OK);
        const double *x = dem_positions(d);
        double gap = 0.0;
        for (int k = 0; k < 3; k++)
            gap += (at[k] - x[k]) * nrm[k];
        if (gap < RADIUS)
            touched = 1;
        else if (touched)
            break;
    }
    struct dem_tally t;
    dem_take_tally(d, &t);
    *nevents = (int)t.events[DEM_MEDIA_WALL];
    double er = -vdot(dem_velocities(d), nrm) / v;
    dem_free(d);
    mesh_grid_free(g);
    return er;
}

static void test_impact_e(void)
{
    struct ms_spec s;
    CHECK(ms_spec_defaults(&s, "planetary", msg, sizeof msg) == MS_OK);
    s.speed_rpm = 400;
    s.media_diameter_mm = 10;
    s.media_count = 1;
    s.chamber.diameter_mm = 50;
    s.chamber.length_mm = 60;
    CHECK(ms_spec_resolve(&s, msg, sizeof msg) == MS_OK);
    struct ms_mesh m;
    analytic_mesh(&s, 64, &m);
    const double dn[3] = {0, 0, -1}, out[3] = {1, 0, 0};
    const double h = 0.03, a = 0.025 * cos(3.14159265358979 / 64);
    const double th = 3.14159265358979 / 64; /* half a segment */
    /* Per-triangle counting: one event per touched triangle (4 contact
     * slots at most), and e is the analytic wall's only where one triangle
     * is touched. Where several are, the extra pushes are the artefact
     * docs/meshes.md#contacts tabulates (e_tri): a deterministic
     * single-particle impact, so 1 % catches any change of the rule. */
    struct {
        const char *where;
        double at[3];
        const double *n;
        int tri_events;
        double e_tri;
    } cases[] = {
        {"lid centre (vertex of 64 triangles)", {0, 0, -h}, dn, 4, 0.1899},
        {"lid, edge of two fan triangles", {0.012, 0, -h}, dn, 2, 0.3379},
        {"lid, inside a face",
         {0.012 * cos(th), 0.012 * sin(th), -h},
         dn,
         1,
         0.47},
        {"side, middle of a facet",
         {a * cos(th), a * sin(th), 0},
         NULL,
         2,
         0.3379},
    };
    double side_n[3] = {cos(th), sin(th), 0};
    (void)out;
    for (int mode = 0; mode < 2; mode++) {
        struct ms_spec ms = on_mesh(&s, &m, (enum ms_mesh_contacts)mode);
        for (size_t i = 0; i < sizeof cases / sizeof cases[0]; i++) {
            const double *n = cases[i].n ? cases[i].n : side_n;
            int nev = 0;
            double e = mesh_impact(&ms.chamber, cases[i].at, n, 1.0, &nev);
            fprintf(stderr, "  %-13s %-38s e = %.4f, %d wall event(s)\n",
                    mode ? "per-triangle" : "merged", cases[i].where, e, nev);
            if (mode == MS_MESH_MERGED) {
                CHECK_REL(e, 0.47, 0.01);
                CHECK(nev == 1);
            } else {
                CHECK(nev == cases[i].tri_events);
                CHECK_REL(e, cases[i].e_tri, 0.01);
            }
        }
    }
    ms_mesh_free(&m);
}

/* ------------------------------------------------------- regressions */

struct sums {
    double cf, pdrive, pnormal, ptotal;
};

/* The mean over seeds 1..nseed of one spec (analytic, or on mesh m). */
static struct sums run_window(const struct ms_spec *base,
                              const struct ms_mesh *m, int nseed)
{
    struct sums s = {0};
    for (int seed = 1; seed <= nseed; seed++) {
        struct ms_spec sp = m ? on_mesh(base, m, MS_MESH_MERGED) : *base;
        sp.seed = (uint64_t)seed;
        struct ms_result r;
        struct ms_run_opts o = {.threads = 1};
        ms_err err = ms_run_spec(&sp, &o, &r, msg, sizeof msg);
        if (err != MS_OK)
            fprintf(stderr, "  run failed: %s\n", msg);
        CHECK(err == MS_OK);
        s.cf += r.collision_frequency_hz / nseed;
        s.pdrive += r.power_drive_w / nseed;
        s.pnormal += r.power_normal_w / nseed;
        s.ptotal += r.power_total_w / nseed;
    }
    return s;
}

/* Mesh against analytic (x: the analytic run's sums): P_drive within 3 %,
 * CF and mean SE_normal within 5 % (docs/meshes.md#regression). */
static void compare(const char *name, const struct ms_spec *a,
                    const struct sums *x, int segments, int nseed)
{
    struct ms_mesh m;
    analytic_mesh(a, segments, &m);
    struct sums y = run_window(a, &m, nseed);
    double sex = x->pnormal / x->cf, sey = y.pnormal / y.cf; /* Eq. 5 */
    fprintf(stderr,
            "  %s, %d segments (volume %+.2f %%), seeds 1..%d:\n"
            "    P_drive %.4g W analytic, %.4g W mesh (%+.2f %%)\n"
            "    CF      %.5g 1/s analytic, %.5g 1/s mesh (%+.2f %%)\n"
            "    SE_n    %.4g J analytic, %.4g J mesh (%+.2f %%)\n",
            name, segments,
            100.0 * (m.sum.volume * 1e6 / a->chamber.volume_ml - 1.0), nseed,
            x->pdrive, y.pdrive, 100.0 * (y.pdrive / x->pdrive - 1.0), x->cf,
            y.cf, 100.0 * (y.cf / x->cf - 1.0), sex, sey,
            100.0 * (sey / sex - 1.0));
    CHECK_REL(y.pdrive, x->pdrive, 0.03);
    CHECK_REL(y.cf, x->cf, 0.05);
    CHECK_REL(sey, sex, 0.05);
    ms_mesh_free(&m);
}

/* The bench's cylinder charge: 300 media of 5 mm, 52 x 52 mm, Emax. */
static struct ms_spec cylinder_charge(void)
{
    struct ms_spec s;
    CHECK(ms_spec_defaults(&s, "emax", msg, sizeof msg) == MS_OK);
    s.speed_rpm = 800;
    s.media_diameter_mm = 5;
    s.media_count = 300;
    s.chamber.shape = MS_SHAPE_CYLINDER;
    s.chamber.diameter_mm = 52;
    s.chamber.length_mm = 52;
    s.time.settle_s = 0.05;
    s.time.warmup_s = 0.05;
    s.time.measure_s = 0.1;
    CHECK(ms_spec_resolve(&s, msg, sizeof msg) == MS_OK);
    return s;
}

/* The fine (256-segment) cylinder; the coarser ones are bench figures. */
static void test_cylinder(void)
{
    struct ms_spec s = cylinder_charge();
    struct sums x = run_window(&s, NULL, 2);
    compare("cylinder 52 x 52 mm, 300 x 5 mm", &s, &x, 256, 2);
}

static void test_stadium(void)
{
    struct ms_spec s;
    CHECK(ms_spec_defaults(&s, "emax", msg, sizeof msg) == MS_OK);
    s.speed_rpm = 800;
    s.media_diameter_mm = 5;
    s.filling_ratio = 0.3;
    s.time.settle_s = 0.05;
    s.time.warmup_s = 0.05;
    s.time.measure_s = 0.1;
    CHECK(ms_spec_resolve(&s, msg, sizeof msg) == MS_OK);
    struct sums x = run_window(&s, NULL, 2);
    compare("Emax stadium 125 mL, 0.3 x 5 mm", &s, &x, 256, 2);
}

int main(void)
{
    RUN(test_impact_e);
    RUN(test_cylinder);
    RUN(test_stadium);
    return check_report();
}
