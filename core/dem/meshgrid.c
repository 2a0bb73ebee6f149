/*
 * meshgrid.c — the jar-frame mesh and its cell grid (core/dem/meshgrid.h):
 * transform, index (the cells' lists: mesh_list.c), classify the empty cells,
 * box the runs of each cell's list (the chunk boxes the candidates' pass skips
 * by), the signed gap that placement uses and the inside test under it and
 * under the escape check (dem_mesh.c). Geometry only; the contact law is the
 * analytic walls' (dem_wall.h, used by dem_mesh_walls.c).
 */
#include "meshgrid.h"

#include <math.h>
#include <stdatomic.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#define MAX_CELLS (4L * 1024 * 1024) /* grid coarsened beyond this */
#define CELL_FRACTION                                                          \
    0.5 /* cell side / reach: smaller cells list fewer                         \
           triangles each, at more memory */

void mesh_to_jar(const struct ms_chamber *c, const double v[3], double o[3])
{
    const int a = c->mesh_axis;
    double s = c->mesh_scale;
    double q[3] = {s * (v[0] - c->mesh_center[0]),
                   s * (v[1] - c->mesh_center[1]),
                   s * (v[2] - c->mesh_center[2])};
    o[0] = q[(a + 1) % 3];
    o[1] = q[(a + 2) % 3];
    o[2] = q[a];
}

void mesh_grid_free(struct mesh_grid *g)
{
    if (!g)
        return;
    free(g->t);
    free(g->cstart);
    free(g->clist);
    free(g->cls);
    free(g->cchunk);
    free(g->cbox);
    free(g->cside);
    free(g->cyl);
    free(g->cblk); /* the blocks (mesh_block.c) */
    free(g->blk);
    free(g);
}

/* Transform the triangles and take their box. */
static int load_triangles(struct mesh_grid *g, const struct ms_chamber *c)
{
    const struct ms_mesh *m = c->mesh;
    g->nt = m->nt;
    g->t =
        calloc((size_t)m->nt, sizeof *g->t); /* flat until mesh_smooth_build */
    if (!g->t)
        return -1;
    for (int k = 0; k < 3; k++) {
        g->lo[k] = INFINITY;
        g->hi[k] = -INFINITY;
    }
    for (int i = 0; i < m->nt; i++) {
        struct mtri *t = &g->t[i];
        t->patch = -1; /* in no plane patch until mesh_patch_build */
        t->prim = -1;  /* nor on a cylinder until mesh_prim_build */
        mesh_to_jar(c, &m->xyz[3 * m->tri[3 * i]], t->a);
        mesh_to_jar(c, &m->xyz[3 * m->tri[3 * i + 1]], t->b);
        mesh_to_jar(c, &m->xyz[3 * m->tri[3 * i + 2]], t->c);
        double e1[3], e2[3];
        for (int k = 0; k < 3; k++) {
            e1[k] = t->b[k] - t->a[k];
            e2[k] = t->c[k] - t->a[k];
            g->lo[k] = fmin(g->lo[k], fmin(t->a[k], fmin(t->b[k], t->c[k])));
            g->hi[k] = fmax(g->hi[k], fmax(t->a[k], fmax(t->b[k], t->c[k])));
        }
        vcross(e1, e2, t->n); /* counter-clockwise from outside: outward */
        double l = sqrt(vdot(t->n, t->n));
        for (int k = 0; k < 3; k++)
            t->n[k] /= l;
        t->off = vdot(t->n, t->a);
        const double *corner[4] = {t->a, t->b, t->c, t->a};
        for (int e = 0; e < 3; e++) {
            double ed[3];
            for (int k = 0; k < 3; k++)
                ed[k] = corner[e + 1][k] - corner[e][k];
            vcross(ed, t->n, t->m[e]); /* edge x n: outwards (CCW) */
            double le = sqrt(vdot(t->m[e], t->m[e]));
            for (int k = 0; k < 3; k++)
                t->m[e][k] /= le;
            t->eo[e] = vdot(t->m[e], corner[e]);
        }
        /* heights of b over ca and c over ab (struct mtri: ih) */
        t->ih[0] = 1.0 / (t->eo[2] - vdot(t->m[2], t->b));
        t->ih[1] = 1.0 / (t->eo[0] - vdot(t->m[0], t->c));
    }
    for (int k = 0; k < 3; k++)
        g->half[k] = fmax(fabs(g->lo[k]), fabs(g->hi[k]));
    return 0;
}

/* Empty cells reachable from the border without crossing a listed cell
 * are outside; the other empty cells are inside. */
static int classify(struct mesh_grid *g, size_t ncell)
{
    g->cls = malloc(ncell);
    int *queue = malloc(ncell * sizeof *queue);
    if (!g->cls || !queue) {
        free(queue);
        return -1;
    }
    for (size_t c = 0; c < ncell; c++)
        g->cls[c] = g->cstart[c + 1] > g->cstart[c] ? CELL_SURF : CELL_IN;
    long head = 0, tail = 0;
    /* cell 0 is a border cell, empty by the margin of mesh_grid_new */
    g->cls[0] = CELL_OUT;
    queue[tail++] = 0;
    const int nx = g->nc[0], ny = g->nc[1], nz = g->nc[2];
    while (head < tail) {
        int c = queue[head++];
        int x = c % nx, y = (c / nx) % ny, z = c / (nx * ny);
        const int nb[6][3] = {{x - 1, y, z}, {x + 1, y, z}, {x, y - 1, z},
                              {x, y + 1, z}, {x, y, z - 1}, {x, y, z + 1}};
        for (int k = 0; k < 6; k++) {
            const int *q = nb[k];
            if (q[0] < 0 || q[0] >= nx || q[1] < 0 || q[1] >= ny || q[2] < 0 ||
                q[2] >= nz)
                continue;
            int e = (q[2] * ny + q[1]) * nx + q[0];
            if (g->cls[e] == CELL_IN) {
                g->cls[e] = CELL_OUT;
                queue[tail++] = e;
            }
        }
    }
    free(queue);
    return 0;
}

/* v rounded down (dir < 0) or up to a float. */
static float float_out(double v, int dir)
{
    float f = (float)v;
    if (dir < 0 && (double)f > v)
        f = nextafterf(f, -INFINITY);
    if (dir > 0 && (double)f < v)
        f = nextafterf(f, INFINITY);
    return f;
}

/* The chunk boxes (struct mesh_grid's cchunk, cbox): for each run of
 * MESH_CHUNK entries of a cell's list, the union of its triangles' boxes,
 * each clipped to the box of the ball of radius reach plus the cell's half
 * diagonal round the cell's centre. A point of a triangle within reach of
 * a point of the cell lies in that ball (triangle inequality), so in the
 * box: a medium in the cell farther than its cut (<= reach) from the box
 * is farther from every triangle of the run (dem_mesh_candidates skips
 * it). Long strips of a fine jar's side run over many cells; clipped, a
 * run of them is a box the size of the cell along them and of the run's
 * width across. Without memory for them, none (skipping nothing). */
static void chunk_boxes(struct mesh_grid *g, size_t ncell)
{
    long nchunk = 0;
    for (size_t c = 0; c < ncell; c++)
        nchunk +=
            (g->cstart[c + 1] - g->cstart[c] + MESH_CHUNK - 1) / MESH_CHUNK;
    if (nchunk > MESH_CHUNK_MAX)
        return;
    g->cchunk = malloc(ncell * sizeof *g->cchunk);
    g->cbox = malloc(6 * (size_t)(nchunk > 0 ? nchunk : 1) * sizeof *g->cbox);
    double *tb = malloc(6 * (size_t)g->nt * sizeof *tb); /* triangles' boxes */
    if (!g->cchunk || !g->cbox || !tb) {
        free(g->cchunk);
        free(g->cbox);
        free(tb);
        g->cchunk = NULL;
        g->cbox = NULL;
        return;
    }
    for (int i = 0; i < g->nt; i++) {
        const struct mtri *t = &g->t[i];
        for (int k = 0; k < 3; k++) {
            double lo = t->a[k], hi = t->a[k];
            lo = t->b[k] < lo ? t->b[k] : lo;
            lo = t->c[k] < lo ? t->c[k] : lo;
            hi = t->b[k] > hi ? t->b[k] : hi;
            hi = t->c[k] > hi ? t->c[k] : hi;
            tb[6 * (size_t)i + (size_t)k] = lo;
            tb[6 * (size_t)i + 3 + (size_t)k] = hi;
        }
    }
    const double lim = (g->reach + 0.8660254037844387 * g->h) * (1.0 + 1e-6);
    const size_t nx = (size_t)g->nc[0], ny = (size_t)g->nc[1];
    long j = 0;
    for (size_t c = 0; c < ncell; c++) {
        g->cchunk[c] = (int)j;
        const size_t xyz[3] = {c % nx, c / nx % ny, c / (nx * ny)};
        double clo[3], chi[3];
        for (int k = 0; k < 3; k++) {
            const double cen = g->glo[k] + ((double)xyz[k] + 0.5) * g->h;
            clo[k] = cen - lim;
            chi[k] = cen + lim;
        }
        const int e1 = g->cstart[c + 1];
        for (int b = g->cstart[c]; b < e1; b += MESH_CHUNK, j++) {
            double lo[3] = {chi[0], chi[1], chi[2]},
                   hi[3] = {clo[0], clo[1], clo[2]};
            const int be = b + MESH_CHUNK < e1 ? b + MESH_CHUNK : e1;
            for (int e = b; e < be; e++) {
                const double *x = &tb[6 * (size_t)g->clist[e]];
                for (int k = 0; k < 3; k++) {
                    lo[k] = x[k] < lo[k] ? x[k] : lo[k];
                    hi[k] = x[3 + k] > hi[k] ? x[3 + k] : hi[k];
                }
            }
            for (int k = 0; k < 3; k++) { /* clipped to the ball's box */
                lo[k] = lo[k] < clo[k] ? clo[k] : lo[k];
                hi[k] = hi[k] > chi[k] ? chi[k] : hi[k];
                g->cbox[6 * j + k] = float_out(lo[k], -1);
                g->cbox[6 * j + 3 + k] = float_out(hi[k], 1);
            }
        }
    }
    free(tb);
}

void mesh_grid_chunk_boxes(struct mesh_grid *g)
{
    free(g->cchunk);
    free(g->cbox);
    g->cchunk = NULL;
    g->cbox = NULL;
    chunk_boxes(g, (size_t)g->nc[0] * (size_t)g->nc[1] * (size_t)g->nc[2]);
}

/* Grids built since the process started (tests/core/test_prepare.c). */
static atomic_long mesh_grid_count;

long mesh_grid_builds(void)
{
    return atomic_load(&mesh_grid_count);
}

struct mesh_grid *mesh_grid_new(const struct ms_chamber *c, double reach,
                                ms_err *err, char *msg, size_t msglen)
{
    atomic_fetch_add(&mesh_grid_count, 1);
    struct mesh_grid *g = calloc(1, sizeof *g);
    *err = MS_ENOMEM;
    snprintf(msg, msglen, "out of memory");
    if (!g || load_triangles(g, c) != 0) {
        mesh_grid_free(g);
        return NULL;
    }
    g->reach = reach;
    g->per_triangle = c->mesh_contacts == MS_MESH_PER_TRIANGLE;
    /* Cells of side reach / 2 (coarser for huge jars), over the box plus
     * reach plus two cells of margin, so the border cells are empty. */
    double h = CELL_FRACTION * reach;
    for (;;) {
        double cells = 1.0;
        for (int k = 0; k < 3; k++)
            cells *= ceil((g->hi[k] - g->lo[k] + 2.0 * reach) / h) + 4.0;
        if (cells <= (double)MAX_CELLS)
            break;
        h *= 1.25;
    }
    g->h = h;
    size_t ncell = 1;
    for (int k = 0; k < 3; k++) {
        g->nc[k] = (int)ceil((g->hi[k] - g->lo[k] + 2.0 * reach) / h) + 4;
        g->glo[k] = g->lo[k] - reach - 2.0 * h;
        ncell *= (size_t)g->nc[k];
    }
    int rc = mesh_list_fill(g, ncell, msg, msglen);
    if (rc == 0)
        rc = classify(g, ncell);
    /* the chunk boxes wait for the lists' final order (mesh_block_build) */
    /* zero bits are a lock-free atomic_uchar's 0 (C11 7.17.2.1) */
    g->cside = calloc(ncell, sizeof *g->cside); /* NULL: no memo */
    g->far = 0.5 * sqrt(3.0) * g->h * (1.0 + 1e-6);
    if (rc != 0) {
        *err = rc == -2 ? MS_EINVAL : MS_ENOMEM;
        if (rc == -1)
            snprintf(msg, msglen, "out of memory");
        mesh_grid_free(g);
        return NULL;
    }
    *err = MS_OK;
    msg[0] = '\0';
    return g;
}

/* Cell index along axis k of coordinate x: the one formula of
 * mesh_grid_cell, so a point on the boundary of two cells is in exactly
 * one of them. */
static int cell_index(const struct mesh_grid *g, int k, double x)
{
    return (int)floor((x - g->glo[k]) / g->h);
}

/*
 * Is p inside the jar? Parity of the crossings of a ray from p along a grid
 * axis (Jordan; e.g. O'Rourke, Computational Geometry in C, §7.4), up to the
 * first empty cell: its class (the flood fill's) is the side the ray is on
 * there, so p is on it when the crossings before it are even (the grid's
 * border cells are empty and outside). Of the six axis directions the ray
 * takes the one that reaches an empty cell in the fewest cells (a medium
 * in the layer of cells along a lid crosses the lid, not the layer: the
 * escape check at each rebuild ran along the whole layer's triangles).
 * The parity is the same along any ray out of a closed surface. The ray
 * starts a hair off p across its axis, by amounts no lattice or mesh
 * coordinate shares, so it meets no edge or vertex exactly.
 *
 * A crossing counts in the cell whose index cell_index gives its
 * coordinate along the ray, so a triangle listed in several cells counts
 * once, and a crossing on the boundary of two cells in exactly one. (A
 * test of the cell's own bounds, lo <= x < lo + h with lo = glo + i h,
 * lost it there: the upper bound of cell i - 1, computed as
 * (glo + (i - 1) h) + h, and the lower bound of cell i, glo + i h, round
 * apart. The grid starts 2 h + reach = 4 h below the mesh's box, so the
 * mesh's lowest face in each axis lies on a cell boundary; a medium near
 * that face whose shortest ray ran down through it, as in server_harden's
 * cube jar centred on its edge, lost the crossing and was classed outside.)
 */
int mesh_grid_inside_far(const struct mesh_grid *g, int c, const double p[3])
{
    if (g->cside) {
        const unsigned char side =
            atomic_load_explicit(&g->cside[c], memory_order_relaxed);
        if (side != 0)
            return side == 2;
    }
    const int in = mesh_grid_inside(g, p);
    if (g->cside)
        atomic_store_explicit(&g->cside[c], (unsigned char)(in ? 2 : 1),
                              memory_order_relaxed);
    return in;
}

int mesh_grid_inside(const struct mesh_grid *g, const double p[3])
{
    const double hair[3] = {0.4142135623730950, 0.7071067811865476,
                            0.5772156649015329};
    int best_a = 0, best_sg = 1, best_n = -1;
    double q[3];
    int ic[3];
    for (int a = 0; a < 3; a++)
        for (int sg = 1; sg >= -1; sg -= 2) {
            double qa[3];
            int ia[3];
            for (int k = 0; k < 3; k++) {
                qa[k] = p[k] + (k == a ? 0.0 : 1.234567e-7 * g->h * hair[k]);
                double f = floor((qa[k] - g->glo[k]) / g->h);
                if (!(f >= 0.0 && f < (double)g->nc[k]))
                    return 0;
                ia[k] = (int)f;
            }
            const int stride[3] = {1, g->nc[0], g->nc[0] * g->nc[1]};
            const int c = (ia[2] * g->nc[1] + ia[1]) * g->nc[0] + ia[0];
            int n = 1, x = ia[a] + sg;
            while (x >= 0 && x < g->nc[a] &&
                   g->cls[c + n * sg * stride[a]] == CELL_SURF &&
                   (best_n < 0 || n < best_n)) {
                n++;
                x += sg;
            }
            if (best_n < 0 || n < best_n) {
                best_n = n;
                best_a = a;
                best_sg = sg;
                for (int k = 0; k < 3; k++) {
                    q[k] = qa[k];
                    ic[k] = ia[k];
                }
            }
        }
    const int a = best_a, u = (a + 1) % 3, v = (a + 2) % 3;
    const int stride = a == 0 ? 1 : a == 1 ? g->nc[0] : g->nc[0] * g->nc[1];
    const int c0 = (ic[2] * g->nc[1] + ic[1]) * g->nc[0] + ic[0];
    int cross = 0;
    for (int n = 0; n < best_n; n++) {
        const int x = ic[a] + n * best_sg, c = c0 + n * best_sg * stride;
        for (int e = g->cstart[c]; e < g->cstart[c + 1]; e++) {
            const struct mtri *t = &g->t[g->clist[e]];
            /* (u, v) barycentric coordinates of the ray in the triangle */
            double bu = t->b[u] - t->a[u], bv = t->b[v] - t->a[v];
            double cu = t->c[u] - t->a[u], cv = t->c[v] - t->a[v];
            double det = bu * cv - bv * cu;
            if (det == 0.0)
                continue; /* parallel to the ray */
            double ru = q[u] - t->a[u], rv = q[v] - t->a[v];
            double s1 = (ru * cv - rv * cu) / det,
                   s2 = (bu * rv - bv * ru) / det;
            if (s1 < 0.0 || s2 < 0.0 || s1 + s2 > 1.0)
                continue;
            double hx =
                t->a[a] + s1 * (t->b[a] - t->a[a]) + s2 * (t->c[a] - t->a[a]);
            if ((hx - q[a]) * best_sg > 0.0 && cell_index(g, a, hx) == x)
                cross ^= 1;
        }
    }
    const int x = ic[a] + best_n * best_sg;
    if (x < 0 || x >= g->nc[a])
        return cross; /* beyond the grid: outside */
    return cross ^ (g->cls[c0 + best_n * best_sg * stride] == CELL_IN);
}

double mesh_grid_gap(const struct mesh_grid *g, const double p[3])
{
    int c = mesh_grid_cell(g, p);
    if (c < 0 || !isfinite(p[0]) || !isfinite(p[1]) || !isfinite(p[2]))
        return -g->reach;
    if (g->cls[c] != CELL_SURF)
        return g->cls[c] == CELL_IN ? g->reach : -g->reach;
    /* The nearest triangle: a triangle whose lower bound (mesh_tri_bound)
     * exceeds the nearest distance so far cannot be nearer and is not
     * measured (the slack: rounding cannot drop the nearest). */
    double d2 = g->reach * g->reach, s_best = 0.0;
    int face = 0, in;
    for (int e = g->cstart[c]; e < g->cstart[c + 1]; e++) {
        const struct mtri *t = &g->t[g->clist[e]];
        double lb = mesh_tri_bound(t, p, &in);
        if (lb * lb > d2 * (1.0 + MESH_GAP_SLACK))
            continue;
        double s = vdot(t->n, p) - t->off;
        double q[3], dx[3];
        int region = mtri_closest(t, p, q);
        for (int k = 0; k < 3; k++)
            dx[k] = q[k] - p[k];
        double e2 = vdot(dx, dx);
        if (e2 < d2) {
            face = region == MT_FACE;
            s_best = s;
            d2 = e2;
        }
    }
    double dist = sqrt(d2);
    /* Closest in a face's interior: the segment p -> q crosses no other
     * triangle (it would hold a nearer point), so p is on the side of
     * that face its plane says (outward normals). Else (an edge, a
     * vertex, nothing within reach) the parity of a ray's crossings. */
    if (face && s_best != 0.0)
        return s_best < 0.0 ? dist : -dist;
    return mesh_grid_inside(g, p) ? dist : -dist;
}
