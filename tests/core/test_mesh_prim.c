/*
 * test_mesh_prim.c — the cylinder patches of a mesh (core/dem/mesh_prim.c,
 * docs/meshes.md#speed): a fine side wall whose smooth surface is the
 * cylinder through its vertices is found, and a medium over it is measured
 * to that cylinder, as on the analytic jar.
 *
 * - Which patches are found: the side of a cylinder 52 x 52 mm at 256,
 *   1024 and 4096 segments (one patch, every side strip, the radius and
 *   the axis exact), the same from float32 coordinates (a binary STL's),
 *   the two half cylinders of the Emax oval, and none where the facets are
 *   coarse (64 segments: flat facets), with per-triangle counting, or on
 *   the lids.
 * - What a patch claims: its vertices lie within MESH_PRIM_POS r of the
 *   cylinder, its smooth (Phong) surface within MESH_PRIM_SURF r and its
 *   normals within MESH_PRIM_ANG (twice, for the points between the
 *   samples the build checks) of the cylinder's, at 28 points of every
 *   triangle.
 * - What the step then does: a single medium hitting the side, head on
 *   and at 30 and 60 degrees, rebounds as from the smooth surface (the
 *   same run with the cylinder forgotten) and as from the analytic
 *   cylinder: one wall event, the same steps in contact (to 2 of ~100),
 *   the same normal restitution (to 2e-3; e = 0.47 head on, the contact
 *   law's, tests/core/test_contact.c), and the analytic one's to 5e-3
 *   (its law takes the wall's curvature in R*, a mesh's does not); and
 *   the cylinder was the entry it was measured by.
 */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "check.h"
#include "dem.h"
#include "dem_int.h"
#include "mesh_fixture.h"
#include "meshgrid.h"
#include "place.h"

#define PI 3.14159265358979323846

/* The grid and smooth surface of mesh m for media of radius r. */
static struct mesh_grid *grid_of(struct ms_mesh *m, double r, int per_triangle)
{
    char msg[256];
    struct ms_chamber ch = fixture_chamber(m);
    if (per_triangle)
        ch.mesh_contacts = MS_MESH_PER_TRIANGLE;
    ms_err err;
    struct mesh_grid *g =
        mesh_grid_new(&ch, MESH_REACH * r, &err, msg, sizeof msg);
    CHECK(g != NULL);
    if (g)
        CHECK(mesh_smooth_build(g, m, r) == 0);
    return g;
}

/* Triangles on cylinder patch k. */
static int patch_size(const struct mesh_grid *g, int k)
{
    int n = 0;
    for (int t = 0; t < g->nt; t++)
        n += g->t[t].prim == k;
    return n;
}

/* The Emax oval (its default chamber: 50 x 75 mm across, 125 ml). */
static void oval_mesh(int segments, int f32, struct ms_mesh *m)
{
    char msg[256];
    struct ms_spec s;
    CHECK(ms_spec_defaults(&s, "emax", msg, sizeof msg) == MS_OK);
    s.speed_rpm = 800;
    s.media_diameter_mm = 5;
    s.media_count = 1;
    CHECK(ms_spec_resolve(&s, msg, sizeof msg) == MS_OK);
    fixture_surface(&s, segments, f32, m);
}

/* The worst departure of patch k's smooth surface from its cylinder over
 * a grid of 28 points of every triangle: position (m) and normal (rad). */
static void patch_departure(const struct mesh_grid *g, int k, double *pos,
                            double *ang)
{
    const struct mesh_cyl *y = &g->cyl[k];
    *pos = *ang = 0.0;
    for (int t = 0; t < g->nt; t++) {
        const struct mtri *u = &g->t[t];
        if (u->prim != k)
            continue;
        for (int i = 0; i <= 6; i++)
            for (int j = 0; i + j <= 6; j++) {
                const double lb = i / 6.0, lc = j / 6.0;
                double q[3], ns[3], dq[3], n[3];
                for (int c = 0; c < 3; c++)
                    q[c] = u->a[c] + lb * (u->b[c] - u->a[c]) +
                           lc * (u->c[c] - u->a[c]);
                mtri_smooth_at(u, q, ns, dq);
                for (int c = 0; c < 3; c++)
                    q[c] += dq[c];
                *pos = fmax(*pos, fabs(mesh_cyl_s(y, q, n)));
                double cr[3];
                vcross(ns, n, cr);
                *ang = fmax(*ang, asin(fmin(1.0, sqrt(vdot(cr, cr)))));
            }
    }
}

/* Mesh m for media of radius r holds `want` cylinder patches of `tris`
 * triangles each (tris_lo .. tris triangles: the strips beside a flat
 * face may be left to the smooth surface), radius R, axis z, concave;
 * each patch's surface within its tolerances. */
static void check_found(const char *what, struct ms_mesh *m, double r, int want,
                        int tris_lo, int tris, double R, double rtol)
{
    struct mesh_grid *g = grid_of(m, r, 0);
    if (!g)
        return;
    fprintf(stderr, "  %-42s %d cylinder patch(es):", what, g->ncyl);
    CHECK(g->ncyl == want);
    for (int k = 0; k < g->ncyl; k++) {
        const struct mesh_cyl *y = &g->cyl[k];
        double pos, ang;
        patch_departure(g, k, &pos, &ang);
        const int n = patch_size(g, k);
        fprintf(stderr,
                " [%d triangles, R %.9f mm, axis at (%.6f, %.6f) mm, "
                "vertices within %.2g nm, surface within %.3g nm and %.2g "
                "rad]",
                n, 1e3 * y->R, 1e3 * y->c[0], 1e3 * y->c[1], 1e9 * y->res,
                1e9 * pos, ang);
        CHECK(n >= tris_lo && n <= tris);
        CHECK(fabs(y->R - R) <= rtol * R);
        CHECK(fabs(fabs(y->a[2]) - 1.0) < 1e-9);
        CHECK(y->sgn == 1.0);
        CHECK(y->res <= MESH_PRIM_POS * r);
        CHECK(pos <= MESH_PRIM_SURF * r);
        CHECK(ang <= 2.0 * MESH_PRIM_ANG);
        CHECK(g->t[y->root].prim == k);
        for (int t = 0; t < y->root; t++)
            CHECK(g->t[t].prim != k); /* the root is the lowest */
    }
    fprintf(stderr, "\n");
    /* a lid (flat fan) is never on a cylinder */
    for (int t = 0; t < g->nt; t++)
        if (g->t[t].prim >= 0)
            CHECK(g->t[t].smooth && fabs(g->t[t].n[2]) < 1e-6);
    mesh_grid_free(g);
}

static void test_found(void)
{
    const double r5 = 2.5e-3, r10 = 5e-3, a = 0.026;
    const int segs[] = {256, 1024, 4096};
    for (size_t i = 0; i < sizeof segs / sizeof segs[0]; i++) {
        struct ms_mesh m;
        fixture_cylinder(52, 52, segs[i], &m);
        char what[64];
        snprintf(what, sizeof what, "cylinder, %d segments, 5 mm", segs[i]);
        check_found(what, &m, r5, 1, 2 * segs[i], 2 * segs[i], a, 1e-12);
        ms_mesh_free(&m);
    }
    struct ms_mesh m;
    /* float32 coordinates: vertices off the circle by up to an ulp of
     * 26 mm (1.9 nm) */
    char msg[256];
    struct ms_spec s;
    CHECK(ms_spec_defaults(&s, "planetary", msg, sizeof msg) == MS_OK);
    s.speed_rpm = 400;
    s.media_diameter_mm = 5;
    s.media_count = 1;
    s.chamber.diameter_mm = 52;
    s.chamber.length_mm = 52;
    CHECK(ms_spec_resolve(&s, msg, sizeof msg) == MS_OK);
    fixture_surface(&s, 4096, 1, &m);
    check_found("cylinder, 4096 segments, float32, 5 mm", &m, r5, 1, 8192, 8192,
                a, 1e-7);
    check_found("cylinder, 4096 segments, float32, 10 mm", &m, r10, 1, 8192,
                8192, a, 1e-7);
    ms_mesh_free(&m);

    /* coarse facets are the flat jar they describe: no smooth surface,
     * no cylinder; per-triangle counting keeps every triangle */
    fixture_cylinder(52, 52, 64, &m);
    check_found("cylinder, 64 segments (flat), 5 mm", &m, r5, 0, 0, 0, a, 0);
    ms_mesh_free(&m);
    fixture_cylinder(52, 52, 1024, &m);
    struct mesh_grid *g = grid_of(&m, r5, 1);
    if (g) {
        CHECK(g->ncyl == 0);
        mesh_grid_free(g);
    }
    ms_mesh_free(&m);

    /* the oval: two half cylinders of R 25 mm, axes 12.5 mm off centre */
    oval_mesh(4096, 1, &m);
    check_found("Emax oval, 4096 segments, float32, 10 mm", &m, r10, 2,
                4096 - 8, 4096, 0.025, 1e-7);
    g = grid_of(&m, r10, 0);
    if (g) {
        for (int k = 0; k < g->ncyl; k++)
            CHECK(fabs(fabs(g->cyl[k].c[0]) - 0.0125) < 1e-8 &&
                  fabs(g->cyl[k].c[1]) < 1e-8);
        if (g->ncyl == 2)
            CHECK(g->cyl[0].c[0] * g->cyl[1].c[0] < 0.0);
        mesh_grid_free(g);
    }
    ms_mesh_free(&m);
}

/* What one impact did. */
struct impact {
    int events;
    long contact, on_cyl; /* steps in contact; of them, measured by a
                           * cylinder entry */
    double e;             /* normal restitution */
};

/* A medium of radius r from x0 at v0 (jar frame, no gravity, the jar at
 * rest) into mesh m (cylinders forgotten when forget) or the analytic
 * jar an, for t seconds; u: the wall's normal where it hits. */
static struct impact impact(struct ms_mesh *m, const struct chamber_geom *an,
                            int forget, double r, const double x0[3],
                            const double v0[3], const double u[3], double t)
{
    struct impact out = {0};
    double e_star, g_star;
    dem_moduli(8e10, 0.3, &e_star, &g_star);
    struct mesh_grid *g = m ? grid_of(m, r, 0) : NULL;
    if (g && forget) {
        for (int k = 0; k < g->nt; k++)
            g->t[k].prim = -1;
        mesh_block_free(g); /* the blocks of the plane patches alone */
        mesh_block_build(g);
    }
    struct dem_params p = {
        .radius = r,
        .density = 7800.0,
        .e_star = e_star,
        .g_star = g_star,
        .restitution = 0.47,
        .mu_s = 0.58,
        .mu_r = 0.05,
        .dt = 0.2 * ms_rayleigh_step(r, 7800.0, 8e10, 0.3),
        .walls = 1,
        .threads = 1,
    };
    if (g)
        p.geom.mesh = g;
    else
        p.geom = *an;
    struct dem *d = dem_new(&p, 1, x0);
    CHECK(d != NULL);
    const double zero[3] = {0, 0, 0};
    dem_set_velocity(d, 0, v0, zero);
    dem_set_measuring(d, 1);
    CHECK(dem_prime(d) == MS_OK);
    const long n = (long)(t / p.dt);
    for (long s = 0; s < n; s++) {
        CHECK(dem_step(d, 1) == MS_OK);
        int act = 0;
        for (int k = 0; g && k < MSLOT; k++)
            act |= d->msl[k].w.active != 0;
        for (int k = 0; !g && k < NSLOT; k++)
            act |= d->ws[k].active != 0;
        out.contact += act;
        int cyl = 0; /* the analytic jar (no g) has no mesh lists */
        for (int e = g ? d->mstart[0] : 0; g && e < d->mstart[1]; e++)
            cyl |= d->mlist[e] < 0 && g->t[-1 - d->mlist[e]].prim >= 0;
        out.on_cyl += act && cyl;
    }
    const double vn_in = vdot(v0, u), vn_out = vdot(dem_velocities(d), u);
    out.e = -vn_out / vn_in;
    struct dem_tally ta;
    dem_take_tally(d, &ta);
    out.events = (int)ta.events[DEM_MEDIA_WALL];
    dem_free(d);
    mesh_grid_free(g);
    return out;
}

/* Impacts on the side of mesh m at the point of direction u from its
 * first cylinder's axis (an: the analytic twin, or NULL), head on and at
 * 30 and 60 degrees (the tangential part along the axis). */
static void impacts_on(const char *what, struct ms_mesh *m,
                       const struct chamber_geom *an, double r)
{
    struct mesh_grid *g = grid_of(m, r, 0);
    if (!g || g->ncyl < 1) {
        CHECK(g != NULL && g->ncyl >= 1);
        mesh_grid_free(g);
        return;
    }
    const struct mesh_cyl y = g->cyl[0];
    mesh_grid_free(g);
    /* the middle of the patch's arc: away from the jar's centre */
    double u[3] = {y.c[0], y.c[1], 0.0};
    double l = sqrt(vdot(u, u));
    if (l < 1e-9) {
        u[0] = 1.0;
        u[1] = 0.0;
    } else {
        u[0] /= l;
        u[1] /= l;
    }
    const double gap0 = 0.2 * r, v = 1.0;
    const double angles[] = {0.0, 30.0, 60.0};
    for (size_t i = 0; i < sizeof angles / sizeof angles[0]; i++) {
        const double th = angles[i] * PI / 180.0;
        double x0[3], v0[3];
        for (int k = 0; k < 2; k++)
            x0[k] = y.c[k] + (y.R - r - gap0) * u[k];
        x0[2] = 0.0;
        v0[0] = v * cos(th) * u[0];
        v0[1] = v * cos(th) * u[1];
        v0[2] = v * sin(th);
        /* to the wall, the contact (~0.1 ms at 1 m/s) and as far back */
        const double t = 2.5 * gap0 / (v * cos(th)) + 2e-4;
        struct impact c = impact(m, NULL, 0, r, x0, v0, u, t);
        struct impact s = impact(m, NULL, 1, r, x0, v0, u, t);
        fprintf(stderr,
                "  %s, %2.0f deg: cylinder e %.5f, %d event(s), %ld steps in "
                "contact (%ld by the cylinder); smooth surface e %.5f, %d, "
                "%ld (%ld)",
                what, angles[i], c.e, c.events, c.contact, c.on_cyl, s.e,
                s.events, s.contact, s.on_cyl);
        CHECK(c.events == 1 && s.events == 1);
        CHECK(labs(c.contact - s.contact) <= 2);
        CHECK(c.contact > 20);
        CHECK(c.on_cyl == c.contact); /* the cylinder measured it */
        CHECK(s.on_cyl == 0);
        CHECK(fabs(c.e - s.e) <= 2e-3);
        if (i == 0)
            CHECK(fabs(c.e - 0.47) <= 0.01); /* head on: the law's e */
        if (an) {
            struct impact a = impact(NULL, an, 0, r, x0, v0, u, t);
            fprintf(stderr, "; analytic e %.5f, %d, %ld", a.e, a.events,
                    a.contact);
            CHECK(a.events == 1);
            /* the analytic concave wall's law takes its curvature,
             * 1/R* = 1/r - 1/a (core/dem/dem_wall.h), a mesh's R* = r
             * (dem_mesh_walls.c), as on its smooth surface: R* 10.6 %
             * larger there, e 0.2-0.5 % higher, a step shorter */
            CHECK(labs(c.contact - a.contact) <= 2);
            CHECK(fabs(c.e - a.e) <= 5e-3);
        }
        fprintf(stderr, "\n");
    }
}

static void test_impacts(void)
{
    struct ms_mesh m;
    fixture_cylinder(52, 52, 1024, &m);
    const struct chamber_geom an = {.a = 0.026, .hz = 0.026};
    impacts_on("cylinder 1024, 5 mm", &m, &an, 2.5e-3);
    ms_mesh_free(&m);
    oval_mesh(4096, 1, &m);
    impacts_on("oval 4096 (float32), 10 mm", &m, NULL, 5e-3);
    ms_mesh_free(&m);
}

int main(void)
{
    RUN(test_found);
    RUN(test_impacts);
    return check_report();
}
