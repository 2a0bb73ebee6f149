/*
 * test_mesh_refine.c — one mesh wall contact is one event until it really
 * ends (docs/meshes.md#contacts), single media against analytic truth:
 *
 * - a ball of 5 mm rolling once round the inside of a cylinder 50 mm
 *   across (no gravity: the wall holds it on its circle, pressing it in by
 *   16 nm) is one wall event, as on the analytic cylinder, at 256, 1024
 *   and 4096 segments; on the flat facets it was 171, 686 and 1
 *   (docs/meshes.md#diagnosis); at 64 segments the facets are coarse for
 *   5 mm media (MESH_SMOOTH_HOP) and it hops at their valleys, as a ball
 *   in a 64-sided jar does;
 * - the rule that decides it (mesh_smooth.c: smooth_pair): a bend is
 *   smooth when twice its chord's sagitta, w theta / 4, is below
 *   MESH_SMOOTH_HOP r, checked on each side of the threshold;
 * - a ball bouncing off a convex 90-degree edge (the inner corner of an
 *   L-shaped jar) head on is one event, and so is one sliding over it;
 * - a ball sliding on a flat floor onto a fillet (radius 4 mm in NFIL
 *   facets) and up it is one event;
 * - the corner normals that mesh_smooth_build computes once per vertex
 *   (vertex_shared) are bit for bit each corner's own
 *   (mesh_smooth_corners), on a fine cylinder, the stadium and the fillet;
 * - the smooth surface's evaluation (meshgrid.h: mtri_smooth_at, the
 *   barycentric coordinates from the edge lines and one reciprocal for the
 *   normal) is the textbook formula's (Gram-matrix barycentric
 *   coordinates, three divisions for the normal) to rounding, on random
 *   points of random triangles and of the 4096-segment cylinder's strips;
 *   and the foot point's fixed point (mtri_smooth_foot), stopped by its
 *   contraction bound, is within MESH_SMOOTH_TOL r of the true foot point.
 *
 * Each case also prints what the engine saw: the steps with a slot
 * active, the steps with none while the ball was within r of the flat
 * triangles ("missed": on a concave smooth patch the smooth surface lies
 * behind them, so there this counts the facets' own error, not a
 * triangle the search missed; on the flat L-shaped jar it must be 0), and
 * the deepest separation between two events.
 */
#include <float.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "bench_mesh.h"
#include "check.h"
#include "mesh_fixture.h"
#include "dem.h"
#include "dem_int.h"
#include "meshgrid.h"
#include "millsim/dem/mesh.h"
#include "millsim/dem/surface.h"
#include "place.h"

#define RHO   7800.0
#define SHEAR 8e10
#define NU    0.3
#define PI    3.14159265358979323846
#define NFIL  32 /* fillet facets (a quarter turn) */

static char msg[512];

/* A prism: the closed polygon (x, y)[np] counter-clockwise, fanned from
 * its vertex 0 (which must see every other vertex), between z = -hz and
 * +hz. */
static void prism_mesh(const double (*xy)[2], int np, double hz,
                       struct ms_mesh *m)
{
    int nt = 2 * np + 2 * (np - 2);
    double *soup = malloc(9 * (size_t)nt * sizeof *soup), *o = soup;
#define PUT(x, y, z) (o[0] = (x), o[1] = (y), o[2] = (z), o += 3)
    for (int k = 0; k < np; k++) {
        int k1 = (k + 1) % np;
        PUT(xy[k][0], xy[k][1], -hz);
        PUT(xy[k1][0], xy[k1][1], -hz);
        PUT(xy[k1][0], xy[k1][1], hz);
        PUT(xy[k][0], xy[k][1], -hz);
        PUT(xy[k1][0], xy[k1][1], hz);
        PUT(xy[k][0], xy[k][1], hz);
    }
    for (int k = 1; k + 1 < np; k++) {
        PUT(xy[0][0], xy[0][1], hz);
        PUT(xy[k][0], xy[k][1], hz);
        PUT(xy[k + 1][0], xy[k + 1][1], hz);
        PUT(xy[0][0], xy[0][1], -hz);
        PUT(xy[k + 1][0], xy[k + 1][1], -hz);
        PUT(xy[k][0], xy[k][1], -hz);
    }
#undef PUT
    CHECK(ms_mesh_build(soup, nt, m, msg, sizeof msg) == MS_OK);
    CHECK(m->sum.closed == 1);
    free(soup);
}

struct seen {
    int events;     /* wall events begun */
    long contact;   /* steps with a slot active */
    long missed;    /* steps with none active while within r of the mesh */
    double max_sep; /* deepest separation between two events (m) */
};

/* One medium of radius r at lab = jar position x0 with velocity v0 in
 * the mesh jar m (or the analytic chamber an when m is NULL), gravity g,
 * for t seconds. */
static struct seen run_one(struct ms_mesh *m, const struct chamber_geom *an,
                           double r, const double x0[3], const double v0[3],
                           const double g[3], double t)
{
    struct seen out = {0};
    double e_star, g_star;
    dem_moduli(SHEAR, NU, &e_star, &g_star);
    struct ms_chamber ch;
    struct mesh_grid *grid = NULL;
    if (m) {
        ch = fixture_chamber(m);
        ms_err err;
        grid = mesh_grid_new(&ch, MESH_REACH * r, &err, msg, sizeof msg);
        CHECK(grid != NULL);
        CHECK(mesh_smooth_build(grid, m, r) == 0);
    }
    struct dem_params p = {
        .radius = r,
        .density = RHO,
        .e_star = e_star,
        .g_star = g_star,
        .restitution = 0.47,
        .mu_s = 0.58,
        .mu_r = 0.05,
        .dt = 0.2 * ms_rayleigh_step(r, RHO, SHEAR, NU),
        .walls = 1,
        .threads = 1,
    };
    for (int k = 0; k < 3; k++)
        p.gravity[k] = g[k];
    if (grid)
        p.geom.mesh = grid;
    else
        p.geom = *an;
    struct dem *d = dem_new(&p, 1, x0);
    CHECK(d != NULL);
    const double zero[3] = {0, 0, 0};
    dem_set_velocity(d, 0, v0, zero);
    dem_set_measuring(d, 1);
    CHECK(dem_prime(d) == MS_OK);
    long n = (long)(t / p.dt);
    int was = 0, began = 0;
    double sep = 0.0;
    for (long s = 0; s < n; s++) {
        CHECK(dem_step(d, 1) == MS_OK);
        int act = 0;
        if (grid) {
            for (int k = 0; k < MSLOT; k++)
                act |= d->msl[k].w.active != 0;
        } else {
            for (int k = 0; k < NSLOT; k++)
                act |= d->ws[k].active != 0;
        }
        out.contact += act;
        if (grid && !act) {
            double gap = mesh_grid_gap(grid, dem_positions(d)) - r;
            if (gap < 0.0)
                out.missed++;
            else if (was)
                sep = gap;
            else
                sep = fmax(sep, gap);
        }
        if (act && !was && began)
            out.max_sep = fmax(out.max_sep, sep);
        began |= act;
        was = act;
    }
    struct dem_tally ta;
    dem_take_tally(d, &ta);
    out.events = (int)ta.events[DEM_MEDIA_WALL];
    dem_free(d);
    mesh_grid_free(grid);
    return out;
}

static void show(const char *what, const struct seen *s)
{
    fprintf(stderr,
            "  %-46s %6d event(s), %7ld steps in contact, %ld missed, "
            "deepest separation between events %.3g nm\n",
            what, s->events, s->contact, s->missed, 1e9 * s->max_sep);
}

/* Rolling once round the inside of a cylinder 50 x 60 mm: media of 5 mm
 * at 1 m/s along the wall, no gravity. */
static void test_roll(void)
{
    const double a = 0.025, r = 0.0025, v = 1.0;
    const double x0[3] = {a - r, 0, 0}, v0[3] = {0, v, 0}, g[3] = {0, 0, 0};
    const double turn = 2.0 * PI * (a - r) / v;
    struct chamber_geom an = {.a = a, .hz = 0.03};
    struct seen s = run_one(NULL, &an, r, x0, v0, g, turn);
    show("analytic cylinder, one turn", &s);
    CHECK(s.events == 1);
    const int segs[] = {64, 256, 1024, 4096};
    for (size_t i = 0; i < sizeof segs / sizeof segs[0]; i++) {
        /* 64 segments: flat facets, one event per valley or so (the flat
         * law: 34 in this setup) */
        const int flat = segs[i] == 64;
        struct ms_mesh m;
        fixture_cylinder(50, 60, segs[i], &m);
        /* the vertices are on the circle: start touching it there */
        s = run_one(&m, NULL, r, x0, v0, g, turn);
        char what[64];
        snprintf(what, sizeof what, "%d-segment cylinder, one turn", segs[i]);
        show(what, &s);
        CHECK(flat ? s.events > segs[i] / 4 : s.events == 1);
        ms_mesh_free(&m);
    }
}

/* Smooth triangles of grid of mesh m for media of radius r. */
static int smooth_count(struct ms_mesh *m, double r)
{
    struct ms_chamber ch = fixture_chamber(m);
    ms_err err;
    struct mesh_grid *grid =
        mesh_grid_new(&ch, MESH_REACH * r, &err, msg, sizeof msg);
    CHECK(grid != NULL);
    CHECK(mesh_smooth_build(grid, m, r) == 0);
    int n = 0;
    for (int i = 0; i < grid->nt; i++)
        n += grid->t[i].smooth != 0;
    mesh_grid_free(grid);
    return n;
}

/* The cylinder 50 x 60 mm at N segments: its side bends by theta = 2 pi / N
 * over chords w = 2 a sin(pi / N), a hop w theta / 4 (64: 60.2 um, 128:
 * 15.1 um). Smooth, all 2 N side triangles, when that is below
 * MESH_SMOOTH_HOP r; the lids' fans are flat either way. */
static void test_smooth_rule(void)
{
    const double a = 0.025;
    const int segs[] = {64, 128};
    for (size_t i = 0; i < sizeof segs / sizeof segs[0]; i++) {
        const int n = segs[i];
        const double th = 2.0 * PI / n, w = 2.0 * a * sin(PI / n);
        const double r = 0.25 * w * th / MESH_SMOOTH_HOP; /* at threshold */
        struct ms_mesh m;
        fixture_cylinder(50, 60, n, &m);
        int below = smooth_count(&m, 0.98 * r),
            above = smooth_count(&m, 1.02 * r);
        int five = smooth_count(&m, 0.0025), ten = smooth_count(&m, 0.005);
        fprintf(stderr,
                "  %d segments: hop %.3g um, smooth from r = %.3g mm; "
                "5 mm media %d, 10 mm media %d smooth triangles\n",
                n, 1e6 * 0.25 * w * th, 1e3 * r, five, ten);
        CHECK(below == 0);
        CHECK(above == 2 * n);
        CHECK(five == (n == 64 ? 0 : 2 * n));
        CHECK(ten == (n == 64 ? 0 : 2 * n));
        ms_mesh_free(&m);
    }
}

/* The smooth surface at q of t as it was first written (Boubekeur & Alexa
 * 2008, Eq. 2): barycentric coordinates from the Gram matrix of the edges
 * (Ericson 2005, §3.4), the normal divided by its length, in floating
 * type T: double (the old code) and long double (64-bit significand on
 * x86: the reference). The Gram determinant d00 d11 - d01^2 cancels as
 * (L / h)^2 on a sliver of length L and height h, so in double the old
 * coordinates are off by ~eps (L / h)^2 there (4e-10 on the 4096-segment
 * cylinder's strips, L / h = 1300), where the edge-line form is off by
 * ~eps |q| / h. */
#define REF_SMOOTH_AT(NAME, T)                                                 \
    static void NAME(const struct mtri *t, const double q[3], T lam[3],        \
                     T ns[3], T dq[3])                                         \
    {                                                                          \
        T v0[3], v1[3], v2[3];                                                 \
        for (int k = 0; k < 3; k++) {                                          \
            v0[k] = (T)t->b[k] - t->a[k];                                      \
            v1[k] = (T)t->c[k] - t->a[k];                                      \
            v2[k] = (T)q[k] - t->a[k];                                         \
        }                                                                      \
        T d00 = 0, d01 = 0, d11 = 0, d20 = 0, d21 = 0;                         \
        for (int k = 0; k < 3; k++) {                                          \
            d00 += v0[k] * v0[k], d01 += v0[k] * v1[k];                        \
            d11 += v1[k] * v1[k], d20 += v2[k] * v0[k];                        \
            d21 += v2[k] * v1[k];                                              \
        }                                                                      \
        T den = d00 * d11 - d01 * d01;                                         \
        lam[1] = (d11 * d20 - d01 * d21) / den;                                \
        lam[2] = (d00 * d21 - d01 * d20) / den;                                \
        lam[0] = 1 - lam[1] - lam[2];                                          \
        const double *corner[3] = {t->a, t->b, t->c};                          \
        for (int k = 0; k < 3; k++)                                            \
            ns[k] = dq[k] = 0;                                                 \
        for (int i = 0; i < 3; i++) {                                          \
            T h = 0;                                                           \
            for (int k = 0; k < 3; k++)                                        \
                h += ((T)corner[i][k] - q[k]) * t->vn[i][k];                   \
            h *= (T)MESH_PHONG_ALPHA * lam[i];                                 \
            for (int k = 0; k < 3; k++) {                                      \
                ns[k] += lam[i] * t->vn[i][k];                                 \
                dq[k] += h * t->vn[i][k];                                      \
            }                                                                  \
        }                                                                      \
        T l = 0;                                                               \
        for (int k = 0; k < 3; k++)                                            \
            l += ns[k] * ns[k];                                                \
        l = sqrtl(l);                                                          \
        for (int k = 0; k < 3; k++)                                            \
            ns[k] /= l;                                                        \
    }
REF_SMOOTH_AT(old_smooth_at, double)
REF_SMOOTH_AT(ref_smooth_at, long double)

static double urand(unsigned long long *s) /* [0, 1), xorshift64* */
{
    *s ^= *s >> 12;
    *s ^= *s << 25;
    *s ^= *s >> 27;
    return (double)((*s * 2685821657736338717ULL) >> 11) * 0x1p-53;
}

/* Worst differences from the long double reference (compare_eval). */
struct eval_err {
    double lam;  /* coordinates, in units of eps |q| / h (h: least height) */
    double ns;   /* unit normal, absolute */
    double dq;   /* displacement over the longest edge */
    double old;  /* the old double formula's coordinates, absolute */
    double diff; /* new against old, largest of the above, absolute */
};

/* mtri_smooth_at (and mtri_lam) at npt random points (random barycentric
 * coordinates) of triangle t against ref_smooth_at, into *w. */
static void compare_eval(const struct mtri *t, int npt, unsigned long long *rs,
                         struct eval_err *w)
{
    double edge = 0.0, area2, cr[3], ab[3], ac[3], qmax = 0.0;
    const double *c[4] = {t->a, t->b, t->c, t->a};
    for (int k = 0; k < 3; k++) {
        double d[3];
        for (int j = 0; j < 3; j++)
            d[j] = c[k + 1][j] - c[k][j];
        edge = fmax(edge, sqrt(vdot(d, d)));
        ab[k] = t->b[k] - t->a[k];
        ac[k] = t->c[k] - t->a[k];
        for (int j = 0; j < 3; j++)
            qmax = fmax(qmax, fabs(c[k][j]));
    }
    vcross(ab, ac, cr);
    area2 = sqrt(vdot(cr, cr));
    const double hmin = area2 / edge; /* the least height */
    const double ulp = DBL_EPSILON * qmax / hmin;
    for (int i = 0; i < npt; i++) {
        double lb = urand(rs), lc = urand(rs);
        if (lb + lc > 1.0)
            lb = 1.0 - lb, lc = 1.0 - lc;
        double q[3], lam1[3], ns1[3], dq1[3], lo[3], no[3], dqo[3];
        long double lam0[3], ns0[3], dq0[3];
        for (int k = 0; k < 3; k++)
            q[k] = t->a[k] + lb * ab[k] + lc * ac[k];
        ref_smooth_at(t, q, lam0, ns0, dq0);
        old_smooth_at(t, q, lo, no, dqo);
        mtri_lam(t, q, lam1);
        mtri_smooth_at(t, q, ns1, dq1);
        for (int k = 0; k < 3; k++) {
            w->lam = fmax(w->lam, (double)fabsl(lam1[k] - lam0[k]) / ulp);
            w->ns = fmax(w->ns, (double)fabsl(ns1[k] - ns0[k]));
            w->dq = fmax(w->dq, (double)fabsl(dq1[k] - dq0[k]) / edge);
            w->old = fmax(w->old, (double)fabsl(lo[k] - lam0[k]));
            w->diff = fmax(w->diff, fmax(fabs(lam1[k] - lo[k]),
                                         fmax(fabs(ns1[k] - no[k]),
                                              fabs(dq1[k] - dqo[k]) / edge)));
        }
    }
}

static void show_eval(const char *what, int n, const struct eval_err *w)
{
    fprintf(stderr,
            "  %d %s: against long double, lambda %.2g eps |q| / h, normal "
            "%.2g, displacement %.2g of the edge; the old formula's lambda "
            "%.2g; new - old %.2g\n",
            n, what, w->lam, w->ns, w->dq, w->old, w->diff);
}

/* A random tetrahedron of size 1e-4 to 5e-2 m somewhere within 5 cm of
 * the origin, as a mesh (into *m) and its grid (cells of size / 4): NULL,
 * *m not built, for a degenerate draw; *size its size. */
static struct mesh_grid *random_tet(unsigned long long *rs, double *size,
                                    struct ms_mesh *m)
{
    static const int face[4][3] = {{0, 1, 2}, {0, 3, 1}, {1, 3, 2}, {0, 2, 3}};
    double o[3], v[4][3], soup[36];
    *size = 1e-4 * pow(500.0, urand(rs));
    for (int k = 0; k < 3; k++)
        o[k] = 0.1 * (urand(rs) - 0.5);
    for (int j = 0; j < 4; j++)
        for (int k = 0; k < 3; k++)
            v[j][k] = o[k] + *size * (urand(rs) - 0.5);
    for (int f = 0; f < 4; f++)
        for (int c = 0; c < 3; c++)
            memcpy(&soup[9 * f + 3 * c], v[face[f][c]], sizeof v[0]);
    if (ms_mesh_build(soup, 4, m, msg, sizeof msg) != MS_OK)
        return NULL;
    struct ms_chamber ch = fixture_chamber(m);
    ms_err err;
    struct mesh_grid *g =
        mesh_grid_new(&ch, 0.25 * *size, &err, msg, sizeof msg);
    CHECK(g != NULL);
    if (g == NULL)
        ms_mesh_free(m);
    return g;
}

/* Triangle t made smooth with random unit corner normals within ~0.3 rad
 * of its face's normal. */
static void jitter_normals(struct mtri *t, unsigned long long *rs)
{
    for (int c = 0; c < 3; c++) {
        double l = 0.0;
        for (int k = 0; k < 3; k++) {
            t->vn[c][k] = t->n[k] + 0.3 * (urand(rs) - 0.5);
            l += t->vn[c][k] * t->vn[c][k];
        }
        for (int k = 0; k < 3; k++)
            t->vn[c][k] /= sqrt(l);
    }
    t->smooth = 1;
}

/* The smooth surface's evaluation against the textbook formula: random
 * tetrahedra (corners in a 0.1 m box, edges from 0.1 mm to 50 mm, as a
 * jar's facets are) given random corner normals within ~0.3 rad of each
 * face's, and the smooth strips of the 4096-segment cylinder 52 x 52 mm
 * for 10 mm media (0.04 mm across, 52 mm long), 200 points each, against
 * the formula in long double: the coordinates within a few roundings of
 * q itself (eps |q| / h: the most any formula in double can promise), the
 * normal and the displacement to 1e-12. The same surface; on random
 * triangles also the old double formula's numbers to ~1e-12, on the
 * slivers closer to the truth than those. */
static void test_smooth_eval(void)
{
    unsigned long long rs = 0x9e3779b97f4a7c15ULL;
    struct eval_err w = {0};
    int ntri = 0;
    for (int it = 0; it < 200; it++) {
        double size;
        struct ms_mesh m;
        struct mesh_grid *g = random_tet(&rs, &size, &m);
        if (g == NULL)
            continue; /* a degenerate draw */
        for (int i = 0; i < g->nt; i++) {
            jitter_normals(&g->t[i], &rs);
            compare_eval(&g->t[i], 200, &rs, &w);
            ntri++;
        }
        mesh_grid_free(g);
        ms_mesh_free(&m);
    }
    show_eval("random triangles", ntri, &w);
    CHECK(ntri >= 700);
    CHECK(w.lam < 16.0 && w.ns < 1e-12 && w.dq < 1e-12);
    CHECK(w.diff < 1e-11);
    struct ms_mesh m;
    fixture_cylinder(52, 52, 4096, &m);
    struct ms_chamber ch = fixture_chamber(&m);
    ms_err err;
    const double r = 0.005;
    struct mesh_grid *g =
        mesh_grid_new(&ch, MESH_REACH * r, &err, msg, sizeof msg);
    CHECK(g != NULL);
    CHECK(mesh_smooth_build(g, &m, r) == 0);
    struct eval_err wc = {0};
    int ns = 0;
    for (int i = 0; i < g->nt; i += 7)
        if (g->t[i].smooth) {
            compare_eval(&g->t[i], 200, &rs, &wc);
            ns++;
        }
    show_eval("strips of the 4096-segment cylinder", ns, &wc);
    CHECK(ns > 1000);
    CHECK(wc.lam < 16.0 && wc.ns < 1e-12 && wc.dq < 1e-12);
    mesh_grid_free(g);
    ms_mesh_free(&m);
}

/* Foot points of triangle t checked by check_foot. */
struct foot_seen {
    long tol, edge, steps; /* how mtri_smooth_foot ended (FOOT_*) */
    double worst; /* largest |q - q*| / (MESH_SMOOTH_TOL r), FOOT_TOL */
};

/* npt media of radius r with a known foot point on smooth triangle t:
 * q* at random barycentric coordinates of at least 0.05, p = q* - d
 * ns(q*) at depth d in (0.2 r, 1.2 r) behind the normal there, so the
 * interpolated normal at q* passes through p and q* is the fixed point
 * of F (to rounding). mtri_smooth_foot from the projection; where it
 * stopped by its bound, |q - q*| <= MESH_SMOOTH_TOL r is checked. */
static void check_foot(const struct mtri *t, double r, int npt,
                       unsigned long long *rs, struct foot_seen *o)
{
    for (int i = 0; i < npt; i++) {
        double lam[3];
        lam[0] = 0.05 + 0.85 * urand(rs);
        lam[1] = 0.05 + (0.9 - lam[0]) * urand(rs); /* sum <= 0.95 */
        lam[2] = 1.0 - lam[0] - lam[1];
        double qs[3], ns[3], dq[3], p[3], q[3], lq[3];
        for (int k = 0; k < 3; k++)
            qs[k] = lam[0] * t->a[k] + lam[1] * t->b[k] + lam[2] * t->c[k];
        mtri_smooth_at(t, qs, ns, dq);
        const double d = r * (0.2 + urand(rs));
        for (int k = 0; k < 3; k++)
            p[k] = qs[k] - d * ns[k];
        const double s = vdot(t->n, p) - t->off;
        for (int k = 0; k < 3; k++)
            q[k] = p[k] - s * t->n[k];
        const int how = mtri_smooth_foot(t, p, s, r, q, lq);
        if (how == FOOT_TOL) {
            double e[3];
            for (int k = 0; k < 3; k++)
                e[k] = q[k] - qs[k];
            o->worst = fmax(o->worst, sqrt(vdot(e, e)) / (MESH_SMOOTH_TOL * r));
            CHECK(sqrt(vdot(e, e)) <= MESH_SMOOTH_TOL * r);
        }
        o->tol += how == FOOT_TOL;
        o->edge += how == FOOT_EDGE;
        o->steps += how == FOOT_STEPS;
    }
}

/* The foot point where mtri_smooth_foot stops by its contraction bound
 * is within MESH_SMOOTH_TOL r of the true one (test_smooth_eval's
 * argument for the fixed point): the smooth side triangles of the 52 x
 * 52 mm cylinder at 256, 1024 and 4096 segments for 5 mm and 10 mm media,
 * 20 points each, and random tetrahedra (edges 0.1 to 50 mm) with random
 * corner normals (within ~0.3 rad) for media of 0.3 to 3 edges, where
 * kappa is larger (there many reach an edge or the step cap instead). */
static void test_smooth_foot(void)
{
    unsigned long long rs = 0x243f6a8885a308d3ULL;
    struct foot_seen o = {0};
    const int segs[] = {256, 1024, 4096};
    const double radii[] = {0.0025, 0.005};
    for (int a = 0; a < 3; a++)
        for (int b = 0; b < 2; b++) {
            struct ms_mesh m;
            fixture_cylinder(52, 52, segs[a], &m);
            struct ms_chamber ch = fixture_chamber(&m);
            ms_err err;
            const double r = radii[b];
            struct mesh_grid *g =
                mesh_grid_new(&ch, MESH_REACH * r, &err, msg, sizeof msg);
            CHECK(g != NULL);
            CHECK(mesh_smooth_build(g, &m, r) == 0);
            for (int i = 0; i < g->nt; i += 1 + segs[a] / 256)
                if (g->t[i].smooth)
                    check_foot(&g->t[i], r, 20, &rs, &o);
            mesh_grid_free(g);
            ms_mesh_free(&m);
        }
    fprintf(stderr,
            "  cylinders: %ld stopped by the bound (worst %.6g of the "
            "tolerance), %ld at an edge, %ld after %d steps\n",
            o.tol, o.worst, o.edge, o.steps, MESH_SMOOTH_STEPS);
    CHECK(o.tol > 20 * o.edge && o.tol > 20000);
    struct foot_seen w = {0};
    for (int it = 0; it < 200; it++) {
        double size;
        struct ms_mesh m;
        struct mesh_grid *g = random_tet(&rs, &size, &m);
        if (g == NULL)
            continue;
        for (int i = 0; i < g->nt; i++) {
            struct mtri *t = &g->t[i];
            jitter_normals(t, &rs);
            t->lip = mesh_smooth_lip(t);
            check_foot(t, size * (0.3 + 2.7 * urand(&rs)), 50, &rs, &w);
        }
        mesh_grid_free(g);
        ms_mesh_free(&m);
    }
    fprintf(stderr,
            "  random triangles: %ld stopped by the bound (worst %.6g of "
            "the tolerance), %ld at an edge, %ld after %d steps\n",
            w.tol, w.worst, w.edge, w.steps, MESH_SMOOTH_STEPS);
    CHECK(w.tol > 5000);
}

/* The inner corner of an L-shaped jar (a convex 90-degree edge along z at
 * the origin, its faces x = 0 and y = 0): a ball of 5 mm flying at 1 m/s
 * along the diagonal onto the edge, and one grazing it. */
static void test_edge(void)
{
    const double L[][2] = {{0, 0},         {0.03, 0},     {0.03, -0.02},
                           {-0.02, -0.02}, {-0.02, 0.03}, {0, 0.03}};
    struct ms_mesh m;
    prism_mesh(L, 6, 0.02, &m);
    const double r = 0.0025, c = sqrt(0.5);
    const double g[3] = {0, 0, 0};
    double x0[3] = {-(r + 2e-4) * c, -(r + 2e-4) * c, 0};
    double v0[3] = {c, c, 0};
    struct seen s = run_one(&m, NULL, r, x0, v0, g, 2e-3);
    show("90-degree edge, head on", &s);
    CHECK(s.events == 1 && s.missed == 0);
    /* sliding along the ceiling y = 0 (gravity pressing it on) and over
     * the edge, where it pivots and leaves */
    double x1[3] = {0.01, -r, 0}, v1[3] = {-1.0, 0, 0}, g1[3] = {0, 9.81, 0};
    s = run_one(&m, NULL, r, x1, v1, g1, 0.015);
    show("90-degree edge, sliding over it", &s);
    CHECK(s.events == 1 && s.missed == 0);
    ms_mesh_free(&m);
}

/* A box 40 x 30 mm whose floor (y = 0) meets its wall (x = 0) in a fillet
 * of radius 4 mm in NFIL facets; a ball of 5 mm slides along the floor at
 * 0.12 m/s under gravity onto the fillet, up it (not high enough to reach
 * the wall: its centre would have to rise 1.5 mm) and back. */
static void fillet_box(struct ms_mesh *m)
{
    const double rf = 0.004;
    double xy[40][2];
    int np = 0;
    xy[np][0] = 0.04, xy[np][1] = 0, np++;
    xy[np][0] = 0.04, xy[np][1] = 0.03, np++;
    xy[np][0] = 0, xy[np][1] = 0.03, np++;
    for (int k = 0; k <= NFIL; k++) { /* (0, rf) .. (rf, 0) round (rf, rf) */
        double th = PI + 0.5 * PI * k / NFIL;
        xy[np][0] = rf + rf * cos(th);
        xy[np][1] = rf + rf * sin(th);
        np++;
    }
    /* fan from (0.04, 0): it sees every other vertex */
    prism_mesh((const double(*)[2])xy, np, 0.02, m);
}

static void test_fillet(void)
{
    struct ms_mesh m;
    fillet_box(&m);
    const double r = 0.0025;
    double x0[3] = {0.008, r, 0}, v0[3] = {-0.12, 0, 0}, g[3] = {0, -9.81, 0};
    struct seen s = run_one(&m, NULL, r, x0, v0, g, 0.1);
    show("floor onto a fillet", &s);
    CHECK(s.events == 1);
    ms_mesh_free(&m);
}

/* The corner normals mesh_smooth_build gives, where it computes one per
 * vertex (a flat fan's, or a vertex whose triangles are all smooth with
 * each other: vertex_shared), equal bit for bit the ones each corner
 * computes alone (mesh_smooth_corners), on jars with fans, a fine side and
 * a fillet; and the smooth corners are most of them (the shared path is
 * taken, not only the flat one). */
static void check_shared(const char *what, struct ms_mesh *m, double r,
                         int least_shared)
{
    struct ms_chamber ch = fixture_chamber(m);
    ms_err err;
    struct mesh_grid *g =
        mesh_grid_new(&ch, MESH_REACH * r, &err, msg, sizeof msg);
    CHECK(g != NULL);
    if (!g)
        return;
    CHECK(mesh_smooth_build(g, m, r) == 0);
    double *vn = malloc(9 * (size_t)g->nt * sizeof *vn);
    CHECK(vn && mesh_smooth_corners(g, m, r, vn) == 0);
    long unlike = 0, bent = 0;
    for (int i = 0; vn && i < g->nt; i++)
        for (int k = 0; k < 3; k++) {
            unlike += memcmp(g->t[i].vn[k], &vn[9 * i + 3 * k],
                             sizeof g->t[i].vn[k]) != 0;
            bent += memcmp(g->t[i].vn[k], g->t[i].n, sizeof g->t[i].n) != 0;
        }
    printf("  %s: %d corners, %ld bent from their face, %d of %d vertices "
           "shared, %ld unlike\n",
           what, 3 * g->nt, bent, g->vshared, m->nv, unlike);
    CHECK(unlike == 0);
    CHECK(bent > g->nt);
    CHECK(g->vshared >= least_shared);
    free(vn);
    mesh_grid_free(g);
}

static void test_shared_normals(void)
{
    struct ms_mesh m;
    /* the bench's jar of even triangles, 40 lid rings: 57,600 triangles of
     * ~0.68 mm, whose side vertices (all but the lids' and rims') pass
     * vertex_smooth_all for 5 mm media */
    double *soup;
    int nt;
    CHECK(bench_mesh_cylinder(0.052, 0.052, 40, &soup, &nt) == 0);
    CHECK(ms_mesh_build(soup, nt, &m, msg, sizeof msg) == MS_OK);
    free(soup);
    check_shared("even cylinder 52 x 52 mm, 57,600 triangles", &m, 0.0025,
                 m.nv / 2);
    ms_mesh_free(&m);
    fixture_cylinder(50, 60, 512, &m);
    check_shared("cylinder 50 x 60 mm, 512 segments", &m, 0.0025, 1);
    ms_mesh_free(&m);
    fixture_emax_stadium(1024, &m);
    check_shared("Emax stadium, 1024 segments", &m, 0.005, 1);
    ms_mesh_free(&m);
    fillet_box(&m);
    check_shared("box with a 4 mm fillet", &m, 0.0025, 0);
    ms_mesh_free(&m);
}

int main(void)
{
    RUN(test_shared_normals);
    RUN(test_smooth_rule);
    RUN(test_smooth_eval);
    RUN(test_smooth_foot);
    RUN(test_roll);
    RUN(test_edge);
    RUN(test_fillet);
    return check_report();
}
