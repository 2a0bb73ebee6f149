/*
 * mesh_smooth.c — the smooth surface a mesh stands for (core/dem/meshgrid.h,
 * struct mtri's vn, smooth, bulge; docs/meshes.md#the-smooth-surface):
 * per-corner normals built once per run, after the grid, from the
 * triangles round each vertex.
 *
 * Invariant: a triangle is smooth only where it and a neighbour bend by
 * less than MESH_MERGE_DEG and by a tessellation hop below
 * MESH_SMOOTH_HOP r (smooth_pair); elsewhere its corner normals are its
 * own normal and dem_mesh_walls.c treats it as the flat facet it is. Geometry
 * only; no state beyond the grid it fills.
 */
#include "meshgrid.h"

#include <math.h>
#include <stdlib.h>
#include <string.h>

/* Corner k's angle of triangle t (radians). */
static double corner_angle(const struct mtri *t, int k)
{
    const double *c[5] = {t->c, t->a, t->b, t->c, t->a};
    double u[3], v[3];
    for (int i = 0; i < 3; i++) {
        u[i] = c[k][i] - c[k + 1][i];
        v[i] = c[k + 2][i] - c[k + 1][i];
    }
    double cs = vdot(u, v) / sqrt(vdot(u, u) * vdot(v, v));
    return acos(fmax(-1.0, fmin(1.0, cs)));
}

/* Extent of triangle u from its corner k along the unit in-plane
 * direction d (m). */
static double extent_along(const struct mtri *u, int k, const double d[3])
{
    const double *c[3] = {u->a, u->b, u->c};
    double x = 0.0;
    for (int i = 0; i < 3; i++) {
        double e[3];
        for (int j = 0; j < 3; j++)
            e[j] = c[i][j] - c[k][j];
        x = fmax(x, d ? fabs(vdot(e, d)) : sqrt(vdot(e, e)));
    }
    return x;
}

/*
 * Do triangles t and u, meeting at t's corner kt and u's corner ku, stand
 * for one smooth surface at the contact's scale? Their normals turn by
 * theta across the bend line b = n_t x n_u; each facet is a chord of the
 * surface, of width w across b, whose sagitta is s = w theta / 8 (the
 * circle of radius w / theta through its ends: R (1 - cos(theta / 2)) =
 * R theta^2 / 8). A medium rolling over the valley meets a wall turned by
 * theta and hops off by up to about 2 s (docs/meshes.md#diagnosis: 62 um
 * at 64 segments of a 50 mm cylinder, 153 nm at 1024). Taken with w the
 * narrower of the two (the fillet facet beside a broad face: the face's
 * own width is no part of the chord), the pair is smooth when that hop
 * 2 s = w theta / 4 is below hop, the largest overlap the contact law is
 * meant for (meshgrid.h: MESH_SMOOTH_HOP). Coplanar triangles are one
 * flat surface (hop 0).
 */
static int smooth_pair(const struct mtri *t, int kt, const struct mtri *u,
                       int ku, double hop)
{
    double b[3];
    vcross(t->n, u->n, b);
    double sn = sqrt(vdot(b, b));
    if (sn < 1e-12)
        return 1;
    for (int j = 0; j < 3; j++)
        b[j] /= sn;
    double dt[3], du[3];
    vcross(t->n, b, dt);
    vcross(u->n, b, du);
    double w = fmin(extent_along(t, kt, dt), extent_along(u, ku, du));
    double theta = atan2(sn, vdot(t->n, u->n));
    return 0.25 * w * theta < hop;
}

/* The normal at a vertex for triangle t: over the triangles round it
 * (incidences inc[lo .. hi), triangle * 3 + corner) within the merge
 * angle of t, the mean of their normals weighted by their angles there
 * and, given the unweighted mean n0, by the square of their extent across
 * the bend (along n_u x (n_u x n0), in their plane: how far each stays
 * flat in the direction its normal turns); n0 NULL: unweighted. */
static void vertex_normal(const struct mesh_grid *g, const struct mtri *t,
                          int kt, const int *inc, int lo, int hi, double cmerge,
                          double hop, const double *n0, double out[3])
{
    double sum[3] = {0, 0, 0};
    for (int e = lo; e < hi; e++) {
        const struct mtri *u = &g->t[inc[e] / 3];
        if (g->per_triangle || vdot(u->n, t->n) < cmerge ||
            !smooth_pair(t, kt, u, inc[e] % 3, hop))
            continue;
        double w = corner_angle(u, inc[e] % 3);
        if (n0) {
            double b[3], d[3];
            vcross(u->n, n0, b);
            vcross(u->n, b, d);
            double l = sqrt(vdot(d, d));
            for (int j = 0; j < 3; j++)
                d[j] /= l > 1e-12 ? l : 1.0;
            double x = extent_along(u, inc[e] % 3, l > 1e-12 ? d : NULL);
            w *= x * x;
        }
        for (int j = 0; j < 3; j++)
            sum[j] += w * u->n[j];
    }
    double l = sqrt(vdot(sum, sum));
    for (int j = 0; j < 3; j++)
        out[j] = l > 0.0 ? sum[j] / l : t->n[j];
}

/* Do the triangles round a vertex (incidences inc[lo .. hi)) pass
 * vertex_normal's two tests for every pair of them? A sufficient test, k
 * angles instead of k^2 pairs: with theta the largest angle between the
 * first one's normal and another's, every pair's normals are within 2
 * theta (the angle between unit vectors is a metric), and the width w of
 * smooth_pair is the extent of a triangle from its corner along a
 * direction, at most its longest edge from that corner, L. Taken with a
 * factor 2 of margin each, far above rounding: 2 theta below half the
 * merge angle (so the normals' dot is above cmerge), and the hop w (2
 * theta) / 4 below hop / 2. */
static int vertex_smooth_all(const struct mesh_grid *g, const int *inc, int lo,
                             int hi, double hop)
{
    const struct mtri *f = &g->t[inc[lo] / 3];
    double theta = 0.0, L = 0.0;
    for (int e = lo; e < hi; e++) {
        const struct mtri *u = &g->t[inc[e] / 3];
        double c[3];
        vcross(f->n, u->n, c);
        theta = fmax(theta, atan2(sqrt(vdot(c, c)), vdot(f->n, u->n)));
        L = fmax(L, extent_along(u, inc[e] % 3, NULL));
    }
    return 2.0 * theta < 0.5 * (MESH_MERGE_DEG * MS_PI / 180.0) &&
           0.25 * L * 2.0 * theta < 0.5 * hop;
}

/* The triangles round a vertex (incidences inc[lo .. hi)) all in one
 * plane (their normals within half smooth_pair's "no bend" of the first
 * one's, so within it of each other: sines add), or all smooth with each
 * other (vertex_smooth_all). Then every one of them passes
 * vertex_normal's tests for every other, so each takes the same
 * triangles, in the incidences' order, with the same weights (an angle,
 * and the extent towards the unweighted mean, which is then the same
 * too): the sums are the same bit for bit, and the normal is computed once
 * into out (1: a lid's fan of k slivers, or a fine jar's side vertex,
 * costs k, not k^2 for each of the two passes); else 2, each triangle
 * computes its own. */
static unsigned char vertex_shared(const struct mesh_grid *g, const int *inc,
                                   int lo, int hi, double cmerge, double hop,
                                   double out[3])
{
    const struct mtri *f = &g->t[inc[lo] / 3];
    int flat = 1;
    for (int e = lo + 1; e < hi && flat; e++) {
        const struct mtri *u = &g->t[inc[e] / 3];
        double c[3];
        vcross(f->n, u->n, c);
        if (vdot(f->n, u->n) <= 0.0 || vdot(c, c) >= 0.16e-24)
            flat = 0;
    }
    if (!flat && !vertex_smooth_all(g, inc, lo, hi, hop))
        return 2;
    double n0[3];
    vertex_normal(g, f, inc[lo] % 3, inc, lo, hi, cmerge, hop, NULL, n0);
    vertex_normal(g, f, inc[lo] % 3, inc, lo, hi, cmerge, hop, n0, out);
    return 1;
}

/* How far the smooth surface of t comes in front of its plane, into the
 * cavity (*bulge), and how far it is from the triangle anywhere (*sag),
 * in m: the displacement is quadratic in the barycentric coordinates, so
 * the largest over a grid of 28 points, with a quarter more for what
 * falls between them. */
static void smooth_bounds(const struct mtri *t, double edge, double *bulge,
                          double *sag)
{
    const int n = 6;
    double in = 0.0, any = 0.0;
    for (int i = 0; i <= n; i++)
        for (int j = 0; i + j <= n; j++) {
            double lb = (double)i / n, lc = (double)j / n, q[3], ns[3], dq[3];
            for (int k = 0; k < 3; k++)
                q[k] = t->a[k] + lb * (t->b[k] - t->a[k]) +
                       lc * (t->c[k] - t->a[k]);
            mtri_smooth_at(t, q, ns, dq);
            in = fmax(in, -vdot(dq, t->n));
            any = fmax(any, vdot(dq, dq));
        }
    *bulge = in > 1e-12 * edge ? 1.25 * in : 0.0;
    *sag = 1.25 * sqrt(any);
}

/* (meshgrid.h) A Lipschitz constant over triangle t of g(q) = nt(q) / (n .
 * nt(q)), nt = sum lambda_i N_i the interpolated normal (struct mtri's lip). nt
 * is affine in q: dnt v = (N_b - N_a) (grad lambda_b . v) + (N_c - N_a) (grad
 * lambda_c . v), |grad lambda_b| = 1 / h_b, |grad lambda_c| = 1 / h_c
 * (mtri_lam), so |dnt v| <= M1 |v| and |n . dnt v| <= M2 |v| with M1 = |N_b -
 * N_a| / h_b + |N_c - N_a| / h_c and M2 the same with |n . (N_k - N_a)|. And dg
 * v = (dnt v - g (n . dnt v)) / c, c = n . nt: over the triangle the lambda_i
 * are >= 0 and sum to 1, so c >= cmin = min_i n . N_i and |g| <= |nt| / c <= 1
 * / cmin. Hence |dg v| <= (M1 + M2 / cmin) / cmin |v| (the mean value
 * inequality over the convex triangle); infinite where some corner normal is 90
 * degrees or more from n (no bound: never within the merge angle). */
double mesh_smooth_lip(const struct mtri *t)
{
    double m1 = 0.0, m2 = 0.0, cmin = 1.0;
    for (int i = 0; i < 3; i++)
        cmin = fmin(cmin, vdot(t->n, t->vn[i]));
    for (int i = 1; i < 3; i++) {
        double d[3];
        for (int k = 0; k < 3; k++)
            d[k] = t->vn[i][k] - t->vn[0][k];
        m1 += sqrt(vdot(d, d)) * t->ih[i - 1];
        m2 += fabs(vdot(t->n, d)) * t->ih[i - 1];
    }
    if (!(cmin > 0.0))
        return INFINITY;
    return (m1 + m2 / cmin) / cmin;
}

/*
 * The smooth surface of every triangle (struct mtri's vn, smooth, bulge, sag):
 * at each corner the normal of the vertex, the mean of the normals of the
 * triangles round it weighted by their angles there (Thuermer & Wuethrich
 * 1998, so a quad split either way gives the same normal) times the
 * square of their extent across the bend (vertex_normal: a flat face or
 * a lid's fan next to a fine fillet, 10 times deeper across the tangent
 * line than the fillet's facets, weighs 100 times more, so at the tangent
 * line the face's normal is the surface's, the face stays flat and the
 * fillet bends from it; equal facets, a cylinder's, average exactly), over
 * the triangles round it whose normals are
 * within MESH_MERGE_DEG of this triangle's (a crease angle: the rim of a
 * lid and a side keeps two normals) and bend from it by a hop below
 * MESH_SMOOTH_HOP r (smooth_pair), and the inward bulge and the sag
 * (smooth_bounds), and the foot point's contraction (mesh_smooth_lip).
 */
/* The incidences of m's vertices (nt triangles): inc[start[v] ..
 * start[v + 1]) are vertex v's, each triangle * 3 + corner, in triangle
 * order. 0, or -1 out of memory (nothing to free). */
static int incidences(const struct ms_mesh *m, int nt, int **start_out,
                      int **inc_out)
{
    const int nv = m->nv;
    int *start = calloc((size_t)nv + 1, sizeof *start);
    int *inc = malloc(3 * (size_t)nt * sizeof *inc);
    if (!start || !inc) {
        free(start);
        free(inc);
        return -1;
    }
    for (int i = 0; i < 3 * nt; i++)
        start[m->tri[i] + 1]++;
    for (int v = 0; v < nv; v++)
        start[v + 1] += start[v];
    for (int i = 0; i < 3 * nt; i++) /* entries: 3 tri + corner */
        inc[start[m->tri[i]]++] = i;
    for (int v = nv; v > 0; v--)
        start[v] = start[v - 1];
    start[0] = 0;
    *start_out = start;
    *inc_out = inc;
    return 0;
}

/* Is some corner normal vn[k] of a triangle of normal n bent from it (a
 * sine above 1e-9)? If not, all three become n exactly (a flat
 * triangle). */
static int corners_bent(const double n[3], double (*vn)[3])
{
    double sine = 0.0;
    for (int k = 0; k < 3; k++) {
        double cr[3];
        vcross(vn[k], n, cr);
        sine = fmax(sine, sqrt(vdot(cr, cr)));
    }
    if (sine > 1e-9)
        return 1;
    for (int k = 0; k < 3; k++)
        for (int j = 0; j < 3; j++)
            vn[k][j] = n[j];
    return 0;
}

int mesh_smooth_corners(const struct mesh_grid *g, const struct ms_mesh *m,
                        double r, double *vn)
{
    int *start, *inc;
    if (incidences(m, g->nt, &start, &inc) != 0)
        return -1;
    const double cmerge = cos(MESH_MERGE_DEG * MS_PI / 180.0);
    const double hop = MESH_SMOOTH_HOP * r;
    for (int i = 0; i < g->nt; i++) {
        const struct mtri *t = &g->t[i];
        double tv[3][3];
        for (int k = 0; k < 3; k++) {
            const int v = m->tri[3 * i + k];
            double n0[3];
            vertex_normal(g, t, k, inc, start[v], start[v + 1], cmerge, hop,
                          NULL, n0);
            vertex_normal(g, t, k, inc, start[v], start[v + 1], cmerge, hop, n0,
                          tv[k]);
        }
        corners_bent(t->n, tv);
        memcpy(&vn[9 * (size_t)i], tv, sizeof tv);
    }
    free(start);
    free(inc);
    return 0;
}

int mesh_smooth_build(struct mesh_grid *g, const struct ms_mesh *m, double r)
{
    const int nv = m->nv, nt = g->nt;
    int *start, *inc;
    if (incidences(m, nt, &start, &inc) != 0)
        return -1;
    unsigned char *vstate = calloc((size_t)nv, 1);
    double *vnflat = malloc(3 * (size_t)nv * sizeof *vnflat);
    if (!vstate || !vnflat) {
        free(start);
        free(inc);
        free(vstate);
        free(vnflat);
        return -1;
    }
    const double cmerge = cos(MESH_MERGE_DEG * MS_PI / 180.0);
    const double hop = MESH_SMOOTH_HOP * r;
    for (int i = 0; i < nt; i++) {
        struct mtri *t = &g->t[i];
        for (int k = 0; k < 3; k++) {
            const int v = m->tri[3 * i + k];
            if (g->per_triangle) { /* vertex_normal takes no neighbour */
                for (int j = 0; j < 3; j++)
                    t->vn[k][j] = t->n[j];
                continue;
            }
            if (!vstate[v]) {
                vstate[v] = vertex_shared(g, inc, start[v], start[v + 1],
                                          cmerge, hop, &vnflat[3 * v]);
                g->vshared += vstate[v] == 1;
            }
            if (vstate[v] == 1) { /* one normal round v: the same for all */
                for (int j = 0; j < 3; j++)
                    t->vn[k][j] = vnflat[3 * v + j];
            } else {
                double n0[3];
                vertex_normal(g, t, k, inc, start[v], start[v + 1], cmerge, hop,
                              NULL, n0);
                vertex_normal(g, t, k, inc, start[v], start[v + 1], cmerge, hop,
                              n0, t->vn[k]);
            }
        }
        double edge = 0.0;
        const double *c[4] = {t->a, t->b, t->c, t->a};
        for (int k = 0; k < 3; k++) {
            double d[3];
            for (int j = 0; j < 3; j++)
                d[j] = c[k + 1][j] - c[k][j];
            edge = fmax(edge, sqrt(vdot(d, d)));
        }
        t->smooth = corners_bent(t->n, t->vn);
        t->bulge = t->sag = t->lip = 0.0;
        if (t->smooth) {
            smooth_bounds(t, edge, &t->bulge, &t->sag);
            t->lip = mesh_smooth_lip(t);
        }
        /* searched at most MESH_BULGE_MAX r beyond the triangle */
        t->bulge = fmin(t->bulge, MESH_BULGE_MAX * r);
        g->bulge_max = fmax(g->bulge_max, t->bulge);
    }
    free(start);
    free(inc);
    free(vstate);
    free(vnflat);
    /* mesh_patch.c and mesh_prim.c: both need smooth decided; then the
     * cells' blocks of their patches (mesh_block.c) */
    if (mesh_patch_build(g, m) != 0 || mesh_prim_build(g, m, r) != 0)
        return -1;
    mesh_block_build(g);
    return 0;
}
