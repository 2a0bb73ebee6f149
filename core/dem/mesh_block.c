/*
 * mesh_block.c — each grid cell's block (core/dem/meshgrid.h, struct
 * mesh_block; docs/meshes.md#speed): the run of a cell's list that holds
 * one plane or cylinder patch, away from the patch's border, so that a
 * medium in the cell that would fold the patch lists it without the scan
 * of its triangles.
 *
 * Why. At every neighbour-list rebuild a medium takes from its cell the
 * triangles within its cut (dem_mesh_candidates). Near the side of a fine
 * jar a cell lists hundreds of strips (a 10 mm medium at the side of a
 * 4096-segment stadium: ~800) and a lid's cell the slivers of the fan;
 * the scan reads each 328-byte record, and on a jar larger than the
 * cache (a 197,136-triangle jar is 65 MB) those reads are most of the
 * wall's cost, while the patch then folds to one entry anyway.
 *
 * The guarantee (used by dem_mesh.c: block_verdict). Let L = reach +
 * h/2: a triangle within L of a cell's centre is within reach of a point
 * of the cell (the cube holds the ball of radius h/2), so it is in the
 * cell's list. The block's patch P has no border edge within B <= L of
 * the centre (its triangles that come within L are all in the list, and
 * their border edges are measured: B is the nearest, or L). Project P
 * onto its plane or cylinder S (each point moves at most dev, the most
 * P's flat triangles lie from S): the projection's boundary is the
 * projected border, farther than B - dev from the centre, so within the
 * ball of radius rho = B - dev the projection is open and closed in S.
 * S inside a ball is connected (a plane's disc; a cylinder's: a z
 * interval about the centre's for each angle of a connected range), so
 * the projection holds all of it or none; it holds the projection of
 * P's point nearest the centre when that point is nearer than rho - dev
 * (checked here), so all of it: every point of S within rho of the
 * centre lies over P, away from its border. A block whose border is
 * nearer than BLOCK_CLEAR L, or whose patch is not that near, keeps
 * rho = -1: it serves only the medium farther from S than its cut, whose
 * distance to every triangle of P is at least that less dev, so none is
 * within the cut and the run is skipped.
 *
 * Invariant: the reorder is stable (the entries before the patch's first
 * keep their places, the others their order after the patch's run), so
 * a patch that folds is listed where its first triangle was; geometry
 * only, once per grid; a block needs BLOCK_MIN entries.
 */
#include "meshgrid.h"

#include <math.h>
#include <stdlib.h>
#include <string.h>

/* The fewest entries that make a block: below it the scan is cheap. */
#define BLOCK_MIN 16

/* A block's patch has no border within this fraction of L of its cell's
 * centre (nearer, a medium's fold needs more than the block can say). */
#define BLOCK_CLEAR 0.5

/* The most patches one cell is searched for (more: the first ones). */
#define CELL_PATCHES 8

/* Distinct patches among a cell's entries and their counts. */
struct cell_patches {
    int n;
    int id[CELL_PATCHES], cnt[CELL_PATCHES];
    double bl2[CELL_PATCHES];
};

/* dev of every patch (struct mesh_block): a plane patch's vertices from
 * its root's plane; a cylinder patch's flat triangles from the cylinder.
 * Across the axis, a chord of length w between points at least R - res
 * from the axis is at least sqrt((R - res)^2 - w^2 / 4) from it (its
 * nearest point to the axis, as for a circle's chord), and a flat
 * triangle's distance from the axis is largest at a corner (a convex
 * function): its points lie within max(res, R - sqrt((R - res)^2 - w^2 /
 * 4)) of the cylinder, w its longest edge's length across the axis (a
 * side strip's is its width, not its length). pdev[root] for a plane patch,
 * cdev[prim] for a cylinder. */
static void patch_devs(const struct mesh_grid *g, double *pdev, double *cdev)
{
    for (int y = 0; y < g->ncyl; y++)
        cdev[y] = g->cyl[y].res;
    for (int i = 0; i < g->nt; i++) {
        const struct mtri *t = &g->t[i];
        const double *v[3] = {t->a, t->b, t->c};
        if (t->patch >= 0) {
            const struct mtri *o = &g->t[t->patch];
            for (int k = 0; k < 3; k++)
                pdev[t->patch] =
                    fmax(pdev[t->patch], fabs(vdot(o->n, v[k]) - o->off));
        } else if (t->prim >= 0) {
            const struct mesh_cyl *y = &g->cyl[t->prim];
            double w2 = 0.0; /* the longest edge across the axis */
            for (int k = 0; k < 3; k++) {
                double d[3];
                for (int j = 0; j < 3; j++)
                    d[j] = v[(k + 1) % 3][j] - v[k][j];
                const double ax = vdot(d, y->a);
                w2 = fmax(w2, vdot(d, d) - ax * ax);
            }
            const double in = (y->R - y->res) * (y->R - y->res) - 0.25 * w2;
            cdev[t->prim] =
                in > 0.0 ? fmax(cdev[t->prim], y->R - sqrt(in)) : INFINITY;
        }
    }
}

/* Squared distance from x to the segment uv. */
static double seg_dist2(const double x[3], const double u[3], const double v[3])
{
    double d[3], w[3];
    for (int k = 0; k < 3; k++) {
        d[k] = v[k] - u[k];
        w[k] = x[k] - u[k];
    }
    const double dd = vdot(d, d);
    double f = dd > 0.0 ? vdot(w, d) / dd : 0.0;
    f = f < 0.0 ? 0.0 : f > 1.0 ? 1.0 : f;
    for (int k = 0; k < 3; k++)
        w[k] -= f * d[k];
    return vdot(w, w);
}

/* The squared distance from cc to the nearest border edge of triangle t
 * (struct mtri's pedge), at most b2. (A side strip of a jar runs from lid
 * to lid: its rim edges are its patch's border, far from most cells it is
 * listed in.) */
static double border_d2(const struct mtri *t, const double cc[3], double b2)
{
    const double *c[4] = {t->a, t->b, t->c, t->a};
    for (int k = 0; k < 3; k++) {
        if (!(t->pedge >> k & 1))
            continue;
        /* the edge lies in its edge plane: no nearer than that */
        const double el = vdot(t->m[k], cc) - t->eo[k];
        if (el * el < b2)
            b2 = fmin(b2, seg_dist2(cc, c[k], c[k + 1]));
    }
    return b2;
}

/* The patches among cell list[0 .. n) of centre cc: tp[i] triangle i's
 * patch, bd[i] whether it has a border edge; each patch's border is
 * measured from cc up to L (bl2: the squared distance, at most L^2). */
static void cell_scan(const struct mesh_grid *g, const int *list, int n,
                      const int *tp, const unsigned char *bd,
                      const double cc[3], double L, struct cell_patches *cp)
{
    cp->n = 0;
    for (int e = 0; e < n; e++) {
        const int i = list[e], id = tp[i];
        if (id < 0)
            continue;
        int a = 0;
        while (a < cp->n && cp->id[a] != id)
            a++;
        if (a == cp->n) {
            if (cp->n == CELL_PATCHES)
                continue;
            cp->id[a] = id;
            cp->cnt[a] = 0;
            cp->bl2[a] = L * L;
            cp->n++;
        }
        cp->cnt[a]++;
        if (bd[i])
            cp->bl2[a] = border_d2(&g->t[i], cc, cp->bl2[a]);
    }
}

/* Is some triangle of patch id among list[0 .. n) nearer the centre cc
 * than lim? */
static int patch_near(const struct mesh_grid *g, const int *list, int n,
                      const int *tp, int id, const double cc[3], double lim)
{
    for (int e = 0; e < n; e++) {
        if (tp[list[e]] != id)
            continue;
        const struct mtri *t = &g->t[list[e]];
        const double s = vdot(t->n, cc) - t->off; /* a lower bound */
        if (s * s >= lim * lim)
            continue;
        double q[3], d[3];
        mtri_closest(t, cc, q);
        for (int k = 0; k < 3; k++)
            d[k] = q[k] - cc[k];
        if (vdot(d, d) < lim * lim)
            return 1;
    }
    return 0;
}

/* Stable: list[0 .. n)'s entries of patch id as one run where its first
 * was (tmp: room for n); returns where the run starts. */
static int gather(int *list, int n, const int *tp, int id, int *tmp)
{
    int f = 0;
    while (tp[list[f]] != id)
        f++;
    int w = 0;
    for (int e = f; e < n; e++)
        if (tp[list[e]] == id)
            tmp[w++] = list[e];
    for (int e = f; e < n; e++)
        if (tp[list[e]] != id)
            tmp[w++] = list[e];
    memcpy(&list[f], tmp, (size_t)(n - f) * sizeof *list);
    return f;
}

void mesh_block_build(struct mesh_grid *g)
{
    if (g->per_triangle || g->nt == 0) {
        mesh_grid_chunk_boxes(g);
        return;
    }
    const size_t ncell = (size_t)g->nc[0] * (size_t)g->nc[1] * (size_t)g->nc[2];
    int maxn = 0;
    for (size_t c = 0; c < ncell; c++)
        if (g->cstart[c + 1] - g->cstart[c] > maxn)
            maxn = g->cstart[c + 1] - g->cstart[c];
    int *tp = malloc((size_t)g->nt * sizeof *tp);
    unsigned char *bd = malloc((size_t)g->nt);
    double *pdev = calloc((size_t)g->nt, sizeof *pdev);
    double *cdev = malloc((size_t)(g->ncyl > 0 ? g->ncyl : 1) * sizeof *cdev);
    int *tmp = malloc((size_t)(maxn > 0 ? maxn : 1) * sizeof *tmp);
    int *cblk = malloc(ncell * sizeof *cblk);
    int nblk = 0, cap = 0;
    struct mesh_block *blk = NULL;
    if (!tp || !bd || !pdev || !cdev || !tmp || !cblk)
        goto out;
    for (int i = 0; i < g->nt; i++) {
        tp[i] = mtri_patch(g, &g->t[i]);
        bd[i] = g->t[i].pedge != 0;
    }
    patch_devs(g, pdev, cdev);
    /* every triangle within L of a cell's centre is in its list (the
     * guarantee above), less 1e-9 for the rounding of distances */
    const double L = (g->reach + 0.5 * g->h) * (1.0 - 1e-9);
    for (size_t c = 0; c < ncell; c++) {
        cblk[c] = -1;
        int *list = &g->clist[g->cstart[c]];
        const int n = g->cstart[c + 1] - g->cstart[c];
        if (n < BLOCK_MIN)
            continue;
        double cc[3];
        mesh_cell_centre(g, c, cc);
        struct cell_patches cp;
        cell_scan(g, list, n, tp, bd, cc, L, &cp);
        /* the largest patch */
        int best = -1;
        for (int a = 0; a < cp.n; a++)
            if (cp.cnt[a] >= BLOCK_MIN &&
                (best < 0 || cp.cnt[a] > cp.cnt[best]))
                best = a;
        if (best < 0)
            continue;
        const int id = cp.id[best], prim = g->t[id].prim;
        const double dev = prim >= 0 ? cdev[prim] : pdev[id];
        /* no border within sqrt(bl2) (less its rounding) nor L */
        const double rho = sqrt(cp.bl2[best]) * (1.0 - 1e-9) - dev;
        /* not covered: the block still lets a medium farther than its cut
         * skip the patch's triangles */
        const int covered = cp.bl2[best] > BLOCK_CLEAR * BLOCK_CLEAR * L * L &&
                            rho - dev > 0.0 &&
                            patch_near(g, list, n, tp, id, cc, rho - dev);
        if (nblk == cap) {
            cap = cap ? 2 * cap : 1024;
            struct mesh_block *nb = realloc(blk, (size_t)cap * sizeof *nb);
            if (!nb)
                goto out; /* the lists reordered so far stay valid */
            blk = nb;
        }
        const int f = gather(list, n, tp, id, tmp);
        blk[nblk] = (struct mesh_block){.b = g->cstart[c] + f,
                                        .e = g->cstart[c] + f + cp.cnt[best],
                                        .prim = prim,
                                        .root = id,
                                        .rho = covered ? rho : -1.0,
                                        .dev = dev};
        cblk[c] = nblk++;
    }
    g->cblk = cblk;
    g->blk = blk;
    g->nblk = nblk;
    cblk = NULL;
    blk = NULL;
out:
    /* the chunk boxes bound runs of the lists in their final order: taken
     * once, here (mesh_grid_new leaves none) */
    mesh_grid_chunk_boxes(g);
    free(tp);
    free(bd);
    free(pdev);
    free(cdev);
    free(tmp);
    free(cblk);
    free(blk);
}

void mesh_block_free(struct mesh_grid *g)
{
    free(g->cblk);
    free(g->blk);
    g->cblk = NULL;
    g->blk = NULL;
    g->nblk = 0;
}
