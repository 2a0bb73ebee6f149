/*
 * mesh_list.c — the cell lists of a mesh grid (core/dem/meshgrid.h,
 * struct mesh_grid's cstart, clist; docs/meshes.md#speed): which
 * triangles each cell lists, made by mesh_grid_new.
 *
 * The rule (tri_near_cell): triangle i is in cell c's list when its
 * closest point to c's centre is within reach + h sqrt(3)/2, the ball
 * round the centre that holds every point within reach of the cell; so a
 * medium in the cell finds in its list every triangle within reach of it.
 * The lists are in ascending triangle order (the blocks of mesh_block.c
 * reorder them later).
 *
 * How they are made: each triangle's box (plus reach) is walked in rows
 * along its longest axis, each row narrowed first by bounds that reject
 * whole stretches of it (row_span), then tested from each end to its
 * first accepted cell; the cells between are accepted untested (the
 * points within a distance of a convex triangle make a convex set, which
 * meets a line in one segment). Every shortcut decides a cell the way the
 * closest point's test does, with the relative slack MESH_GAP_SLACK where
 * a bound meets the rule (tests/core/test_mesh_grid.c measures every cell
 * of every box and finds the same lists). The count pass records its runs
 * of cells, so the fill repeats no test.
 *
 * Geometry only; called once per grid.
 */
#include "meshgrid.h"

#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#define MAX_ENTRIES (64L * 1024 * 1024) /* triangle listings in all cells */

/* Cell range [c0, c1] per axis covered by triangle i's box plus reach. */
static void tri_cells(const struct mesh_grid *g, int i, int c0[3], int c1[3])
{
    const struct mtri *t = &g->t[i];
    for (int k = 0; k < 3; k++) {
        double lo = fmin(t->a[k], fmin(t->b[k], t->c[k])) - g->reach;
        double hi = fmax(t->a[k], fmax(t->b[k], t->c[k])) + g->reach;
        c0[k] = (int)floor((lo - g->glo[k]) / g->h);
        c1[k] = (int)floor((hi - g->glo[k]) / g->h);
        if (c0[k] < 0)
            c0[k] = 0;
        if (c1[k] >= g->nc[k])
            c1[k] = g->nc[k] - 1;
    }
}

/* Does triangle i come within reach of some point of the cell of centre
 * c? A conservative test: within reach plus the cell's half diagonal of
 * the cell's centre. Long thin triangles (a lid's fan) are so listed only
 * where they are, not over their whole bounding box. */
static int tri_near_cell(const struct mesh_grid *g, int i, const double c[3])
{
    const struct mtri *t = &g->t[i];
    double lim = g->reach + 0.8660254037844387 * g->h; /* sqrt(3)/2 */
    /* The bound decides most cells without the closest point: beyond lim
     * (most cells of a long triangle's box), or over the face well within
     * it. The slack leaves the close calls to the closest point, so the
     * lists are the ones it alone makes. */
    int in;
    double lb = mesh_tri_bound(t, c, &in);
    if (lb > lim * (1.0 + MESH_GAP_SLACK))
        return 0;
    if (in && lb < lim * (1.0 - MESH_GAP_SLACK))
        return 1;
    double q[3], d[3];
    mtri_closest(t, c, q);
    for (int k = 0; k < 3; k++)
        d[k] = q[k] - c[k];
    return vdot(d, d) <= lim * lim;
}

/* The count pass's record of its entries, so the fill need not test the
 * cells again: runs[tstart[i] .. tstart[i + 1]) are triangle i's runs of
 * cells, each the len cells from cell along its row (stride[i] apart, the
 * row axis's step in the cell index), in the order the pass found them.
 * Kept only up to REC_MAX runs (a bigger grid is filled by a second pass:
 * the same lists). */
#define REC_MAX (16L * 1024 * 1024)
struct list_run {
    int cell, len;
};
struct list_rec {
    struct list_run *run;
    long n, cap;
    long *tstart; /* nt + 1 */
    int *stride;  /* nt */
    int ok;
};

/* Append the run of len cells from cell c to rec; on failure or beyond
 * REC_MAX stop recording. */
static void rec_add(struct list_rec *rec, int c, int len)
{
    if (!rec->ok)
        return;
    if (rec->n == rec->cap) {
        long cap = rec->cap ? 2 * rec->cap : 65536;
        struct list_run *nr =
            cap <= REC_MAX ? realloc(rec->run, (size_t)cap * sizeof *nr) : NULL;
        if (!nr) {
            rec->ok = 0;
            return;
        }
        rec->run = nr;
        rec->cap = cap;
    }
    rec->run[rec->n++] = (struct list_run){c, len};
}

/* Cell centre of cell index idx (x, y, z). */
static void cell_centre3(const struct mesh_grid *g, const int idx[3],
                         double c[3])
{
    for (int k = 0; k < 3; k++)
        c[k] = g->glo[k] + (idx[k] + 0.5) * g->h;
}

/* Narrow [*u0, *u1] to the integers u where f0 + u df <= b may hold (df
 * the change per cell). b carries the relative slack MESH_GAP_SLACK, which
 * moves the bound's root by far more than its rounding, so no integer
 * where f <= b / (1 + MESH_GAP_SLACK) is cut off. */
static void row_clip(double f0, double df, double b, double *u0, double *u1)
{
    if (df == 0.0) {
        if (f0 > b)
            *u1 = *u0 - 1.0;
        return;
    }
    const double u = (b - f0) / df;
    if (df > 0.0)
        *u1 = fmin(*u1, floor(u));
    else
        *u0 = fmax(*u0, ceil(u));
}

/* The cells of a row, n of them from centre p on, step h along axis a,
 * that triangle t may be within lim of: [*lo, *hi] (offsets from p's
 * cell; *lo > *hi if none). Each cell outside is rejected by
 * tri_near_cell, so skipping it lists the same cells:
 * - mesh_tri_bound's bound is at least |s| and at least each edge excess e_k,
 *   and s and e_k are linear along the row: a cell where |s| or some e_k
 *   exceeds b = lim (1 + MESH_GAP_SLACK) has its bound beyond b, and
 *   tri_near_cell rejects it by that bound alone;
 * - the triangle lies within rad of its centroid gc, so a cell centre
 *   farther than lim + rad from gc is farther than lim from it (its
 *   closest point's test rejects it); a row meets that ball, radius
 *   enlarged by MESH_GAP_SLACK, in the chord u h = -w_a +- sqrt((lim +
 *   rad)^2 - |w|^2 + w_a^2), w = p - gc. This cuts the rows of a small
 *   triangle (a fine jar's) to the few cells round it. */
static void row_span(const struct mtri *t, const double gc[3], double rad,
                     const double p[3], int a, double h, int n, double lim,
                     int *lo, int *hi)
{
    const double b = lim * (1.0 + MESH_GAP_SLACK);
    double u0 = 0.0, u1 = n - 1;
    const double s0 = vdot(t->n, p) - t->off, ds = t->n[a] * h;
    row_clip(s0, ds, b, &u0, &u1);   /*  s <= b */
    row_clip(-s0, -ds, b, &u0, &u1); /* -s <= b */
    for (int k = 0; k < 3; k++)
        row_clip(vdot(t->m[k], p) - t->eo[k], t->m[k][a] * h, b, &u0, &u1);
    const double w[3] = {p[0] - gc[0], p[1] - gc[1], p[2] - gc[2]};
    const double rb = (lim + rad) * (1.0 + MESH_GAP_SLACK),
                 disc = rb * rb - vdot(w, w) + w[a] * w[a];
    if (disc < 0.0) {
        u1 = u0 - 1.0;
    } else {
        const double sq = sqrt(disc);
        u0 = fmax(u0, ceil((-w[a] - sq) / h));
        u1 = fmin(u1, floor((-w[a] + sq) / h));
    }
    *lo = 0;
    *hi = -1;
    if (u0 <= u1) { /* then 0 <= u0 <= u1 <= n - 1: in int's range */
        *lo = (int)u0;
        *hi = (int)u1;
    }
}

/* The centroid gc of triangle t and the radius rad round it that holds
 * its corners (so all of it). */
static void tri_ball(const struct mtri *t, double gc[3], double *rad)
{
    const double *v[3] = {t->a, t->b, t->c};
    for (int k = 0; k < 3; k++)
        gc[k] = (t->a[k] + t->b[k] + t->c[k]) / 3.0;
    double r2 = 0.0;
    for (int j = 0; j < 3; j++) {
        const double d[3] = {v[j][0] - gc[0], v[j][1] - gc[1], v[j][2] - gc[2]};
        r2 = fmax(r2, vdot(d, d));
    }
    *rad = sqrt(r2) * (1.0 + 1e-12);
}

/* tri_near_cell for cell idx, first by the ball round triangle i's
 * centroid gc of radius^2 ri2 = ((lim - rad) (1 - MESH_GAP_SLACK))^2 (tri_ball;
 * -1 if none): a centre within it is within lim - rad of gc, so nearer
 * than lim to all of the triangle, robustly inside, and accepted by
 * tri_near_cell's test too. */
static int cell_near(const struct mesh_grid *g, int i, const int idx[3],
                     const double gc[3], double ri2)
{
    double p[3];
    cell_centre3(g, idx, p);
    const double w[3] = {p[0] - gc[0], p[1] - gc[1], p[2] - gc[2]};
    if (vdot(w, w) <= ri2)
        return 1;
    return tri_near_cell(g, i, p);
}

/* The listings of triangle i in the n cells from cell c, stride apart:
 * counted (fill = 0, recorded into rec if not NULL) or filled. */
static void list_put(struct mesh_grid *g, int i, int c, int n, int stride,
                     int *cur, int fill, struct list_rec *rec)
{
    if (fill) {
        for (int u = 0; u < n; u++)
            g->clist[cur[c + u * stride]++] = i;
    } else {
        for (int u = 0; u < n; u++)
            g->cstart[c + u * stride + 1]++;
        if (rec)
            rec_add(rec, c, n);
    }
}

/* Count (fill = 0, recording into rec if not NULL), then fill, the CSR
 * lists: the same cells both times, the cells tri_near_cell accepts in
 * each triangle's box. The box is walked in rows along its longest axis.
 * A row is first narrowed to the cells its plane and edge bounds leave
 * (row_span); the cells within reach of a convex triangle along a line
 * are one run (the points within lim of a convex set make a convex set),
 * so the row is tested from each end to its first accepted cell and the
 * cells between are accepted untested. A side strip of a fine jar spans
 * the jar's height in one row, and a lid's sliver crosses a row in a few
 * cells: a few tests, not one per cell of the box. */
static long list_pass(struct mesh_grid *g, int *cur, int fill,
                      struct list_rec *rec)
{
    long total = 0;
    const double lim = g->reach + 0.8660254037844387 * g->h;
    for (int i = 0; i < g->nt; i++) {
        if (rec && rec->ok)
            rec->tstart[i] = rec->n;
        int c0[3], c1[3];
        tri_cells(g, i, c0, c1);
        int a = 0; /* the row axis: the box's longest */
        for (int k = 1; k < 3; k++)
            if (c1[k] - c0[k] > c1[a] - c0[a])
                a = k;
        const int b = (a + 1) % 3, d = (a + 2) % 3,
                  stride = a == 0   ? 1
                           : a == 1 ? g->nc[0]
                                    : g->nc[0] * g->nc[1];
        if (rec && rec->ok)
            rec->stride[i] = stride;
        double gc[3], rad;
        tri_ball(&g->t[i], gc, &rad);
        const double ri = (lim - rad) * (1.0 - MESH_GAP_SLACK),
                     ri2 = ri > 0.0 ? ri * ri : -1.0;
        int idx[3];
        for (idx[d] = c0[d]; idx[d] <= c1[d]; idx[d]++)
            for (idx[b] = c0[b]; idx[b] <= c1[b]; idx[b]++) {
                double p[3];
                idx[a] = c0[a];
                cell_centre3(g, idx, p);
                int lo, hi;
                row_span(&g->t[i], gc, rad, p, a, g->h, c1[a] - c0[a] + 1, lim,
                         &lo, &hi);
                lo += c0[a];
                hi += c0[a];
                for (; lo <= hi; lo++) {
                    idx[a] = lo;
                    if (cell_near(g, i, idx, gc, ri2))
                        break;
                }
                for (; hi > lo; hi--) {
                    idx[a] = hi;
                    if (cell_near(g, i, idx, gc, ri2))
                        break;
                }
                if (lo > hi)
                    continue;
                idx[a] = lo;
                total += hi - lo + 1;
                if (total > MAX_ENTRIES)
                    return -1;
                list_put(g, i, (idx[2] * g->nc[1] + idx[1]) * g->nc[0] + idx[0],
                         hi - lo + 1, stride, cur, fill, rec);
            }
    }
    if (rec && rec->ok)
        rec->tstart[g->nt] = rec->n;
    return total;
}

static void rec_free(struct list_rec *rec)
{
    free(rec->run);
    free(rec->tstart);
    free(rec->stride);
    rec->run = NULL;
    rec->tstart = NULL;
    rec->stride = NULL;
}

int mesh_list_fill(struct mesh_grid *g, size_t ncell, char *msg, size_t msglen)
{
    g->cstart = calloc(ncell + 1, sizeof *g->cstart);
    if (!g->cstart)
        return -1;
    struct list_rec rec = {NULL, 0, 0, NULL, NULL, 1};
    rec.tstart = malloc(((size_t)g->nt + 1) * sizeof *rec.tstart);
    rec.stride = malloc(((size_t)g->nt + 1) * sizeof *rec.stride);
    rec.ok = rec.tstart != NULL && rec.stride != NULL;
    long total = list_pass(g, NULL, 0, &rec);
    if (total < 0 || !rec.ok)
        rec_free(&rec);
    if (total < 0) {
        snprintf(msg, msglen,
                 "chamber.mesh: indexing the mesh needs more than %ld "
                 "cell entries (a fine mesh over a large jar for small "
                 "media); use fewer triangles",
                 (long)MAX_ENTRIES);
        return -2;
    }
    for (size_t c = 0; c < ncell; c++)
        g->cstart[c + 1] += g->cstart[c];
    g->clist = malloc(((size_t)total + 1) * sizeof *g->clist);
    int *cur = malloc(ncell * sizeof *cur);
    if (!g->clist || !cur) {
        free(cur);
        rec_free(&rec);
        return -1;
    }
    memcpy(cur, g->cstart, ncell * sizeof *cur);
    if (rec.tstart) { /* the count pass's runs, in its order */
        for (int i = 0; i < g->nt; i++)
            for (long e = rec.tstart[i]; e < rec.tstart[i + 1]; e++)
                list_put(g, i, rec.run[e].cell, rec.run[e].len, rec.stride[i],
                         cur, 1, NULL);
    } else {
        list_pass(g, cur, 1, NULL);
    }
    free(cur);
    rec_free(&rec);
    return 0;
}
