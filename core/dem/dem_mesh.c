/*
 * dem_mesh.c — the candidates of mesh wall contacts (docs/meshes.md#speed).
 *
 * In the jar frame, as for the analytic walls. At each neighbour-list
 * rebuild every medium takes from its cell of the mesh grid
 * (core/dem/meshgrid.h) the triangles within r + skin/2 of it: its
 * candidates, valid, like the neighbour list, until the next rebuild
 * (no medium moves more than skin/2 relative to the jar before it), so a
 * step tests a medium against a few triangles, and one far from the walls
 * against none; the flat coplanar triangles it can touch only in their
 * face are listed once, as their plane patch (fold_patches). The same
 * pass answers the escape check. A step's contacts are
 * dem_mesh_walls.c's, from the near lists (dem_mesh_near.c) taken from
 * these candidates. The order of everything is fixed by the data, so the
 * determinism of dem.c holds.
 */
#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "dem_wall.h"
#include "meshgrid.h"

/* Room for medium's candidate nm in d->mlist. */
static ms_err mlist_room(struct dem *d, long nm)
{
    if (nm < d->mcap)
        return MS_OK;
    long cap = d->mcap ? 2 * d->mcap : 1024;
    int *nl = realloc(d->mlist, (size_t)cap * sizeof *nl);
    if (!nl)
        return MS_ENOMEM;
    d->mlist = nl;
    double *lb = realloc(d->mlb, (size_t)cap * sizeof *lb);
    if (!lb)
        return MS_ENOMEM;
    d->mlb = lb;
    d->mcap = cap;
    return MS_OK;
}

/* Squared distance from x to the segment u v. */
static double seg_dist2(const double x[3], const double u[3], const double v[3])
{
    double uv[3], ux[3];
    for (int k = 0; k < 3; k++) {
        uv[k] = v[k] - u[k];
        ux[k] = x[k] - u[k];
    }
    double l2 = vdot(uv, uv), f = l2 > 0.0 ? vdot(ux, uv) / l2 : 0.0;
    f = f < 0.0 ? 0.0 : f > 1.0 ? 1.0 : f;
    double d2 = 0.0;
    for (int k = 0; k < 3; k++) {
        double e = ux[k] - f * uv[k];
        d2 += e * e;
    }
    return d2;
}

#define MAXPATCH 8 /* patches one medium's list can fold */

/* A patch met in fold_patches's list: its number, the verdict so far (0
 * open, 1 folds, -1 not, 2 out of reach), and for a cylinder patch the
 * point x0 of the cylinder nearest p and the most that point moves (mv). */
struct fold {
    int id, ok;
    double x0[3], mv;
};

/* Open patch f of triangle t for p: a plane's x0 is t's. A cylinder's is
 * p's projection onto it; while p moves by move that point moves by at
 * most mv = move max(1, R / (rho - move)) (across the axis the projection
 * scales by R / rho; along it by 1). A point y of the cylinder within mv
 * of x0 is within sqrt(s^2 + max(1, rho / R) mv^2) of p (|p - y|^2 = s^2
 * + (rho / R) chord^2 + dz^2), and a border edge's points within the
 * patch's sag of the cylinder: beyond cut, such an edge may be missing
 * from the list, and the patch does not fold. A medium farther from the
 * cylinder than r + move and the surface's departure from it (twice
 * MESH_PRIM_SURF r, for the points between those the build checks, and
 * the vertices' res) cannot touch the patch before the
 * lists are taken again: out of reach, its triangles are dropped. */
static void fold_open(const struct mesh_grid *g, const struct mtri *t,
                      const double p[3], double r, double cut, double move,
                      struct fold *f)
{
    f->ok = 0;
    f->mv = move;
    if (t->prim < 0)
        return;
    const struct mesh_cyl *y = &g->cyl[t->prim];
    double n[3];
    const double s = mesh_cyl_s(y, p, n);
    const double rho = y->R + y->sgn * s;
    if (-s - move > (r + 2.0 * MESH_PRIM_SURF * r + y->res) * (1.0 + 1e-9)) {
        f->ok = 2;
        return;
    }
    if (!(rho > move)) {
        f->ok = -1;
        return;
    }
    f->mv = move * fmax(1.0, y->R / (rho - move));
    const double reach = sqrt(s * s + fmax(1.0, rho / y->R) * f->mv * f->mv);
    if (!((reach + y->sag) * (1.0 + 1e-9) < cut)) {
        f->ok = -1;
        return;
    }
    for (int k = 0; k < 3; k++)
        f->x0[k] = p[k] - s * n[k];
}

/* The patches among medium p's candidates list[0 .. n) that fold
 * (docs/meshes.md#speed): a plane patch to its plane, a cylinder patch
 * (mesh_prim.c) to its cylinder. The condition is the same: p projects
 * into a triangle of the patch, and no border edge of the patch comes
 * within move (the most p moves before the lists are taken again; for a
 * cylinder the most its projection moves then, fold_open) of that
 * projection, so wherever p goes until then it projects inside the
 * patch and meets it only where the plane or the cylinder is. The border
 * edges that near are of triangles within sqrt(s^2 + move^2) of p (s:
 * p's distance to the plane; for a cylinder |s| + mv), so in the list
 * when that is below cut; a patch farther off is not folded. pid[] gets
 * the folding patches; returns their number. */
static int fold_patches(const struct mesh_grid *g, const int *list, int n,
                        const double p[3], double r, double cut, double move,
                        int pid[MAXPATCH], int drop[MAXPATCH])
{
    struct fold f[MAXPATCH];
    int np = 0;
    const double far2 = cut * cut - move * move;
    for (int e = 0; e < n; e++) {
        if (list[e] < 0)
            continue; /* a cell's block listed as its patch */
        const struct mtri *t = &g->t[list[e]];
        const int id = mtri_patch(g, t);
        if (id < 0)
            continue;
        int a = 0;
        while (a < np && f[a].id != id)
            a++;
        if (a == np) {
            if (np == MAXPATCH)
                continue; /* its triangles stay listed one by one */
            f[np].id = id;
            fold_open(g, t, p, r, cut, move, &f[np++]);
        }
        if (f[a].ok < 0 || f[a].ok == 2)
            continue;
        const double *x0 = f[a].x0;
        double xp[3];
        if (t->prim < 0) { /* a plane: p's projection onto it */
            const double s = vdot(t->n, p) - t->off;
            if (s * s >= far2) {
                f[a].ok = -1;
                continue;
            }
            for (int k = 0; k < 3; k++)
                xp[k] = p[k] - s * t->n[k];
            x0 = xp;
        }
        const double mv = f[a].mv;
        /* m[k] lies in t's plane, so m[k] . x0 = m[k] . p for a plane's
         * projection (the first code's, bit for bit) */
        const double *xi = t->prim < 0 ? p : x0;
        const double *c[4] = {t->a, t->b, t->c, t->a};
        for (int k = 0; k < 3 && f[a].ok >= 0; k++) {
            if (!(t->pedge >> k & 1))
                continue;
            /* the segment is at least as far as its line, |m_k . x0 -
             * eo_k|: beyond mv by a margin far above rounding, no segment
             * distance needed (a lid's fan: every sliver's rim edge, far
             * from a medium over the lid) */
            const double el = fabs(vdot(t->m[k], xi) - t->eo[k]);
            if (el > mv * (1.0 + 1e-9))
                continue;
            if (seg_dist2(x0, c[k], c[k + 1]) <= mv * mv)
                f[a].ok = -1;
        }
        /* x0 over t's face (a cylinder's x0 is within the sagitta of t's
         * plane, and no border is within mv of it: inside the patch) */
        if (f[a].ok >= 0 && vdot(t->m[0], xi) <= t->eo[0] &&
            vdot(t->m[1], xi) <= t->eo[1] && vdot(t->m[2], xi) <= t->eo[2])
            f[a].ok = 1;
    }
    int nf = 0;
    for (int a = 0; a < np; a++)
        if (f[a].ok >= 1) {
            drop[nf] = f[a].ok == 2;
            pid[nf++] = f[a].id;
        }
    return nf;
}

/* The nearest triangle measured so far by cand_within: squared distance,
 * closest point in the face's interior, plane distance. */
struct nearest {
    double d2, s;
    int face;
};

/* mtri_within (meshgrid.h) for the candidate list, which also keeps in
 * *nb the nearest triangle it measures. Every triangle within dist of p
 * passes the bounds (lower bounds, with slack) and is measured, so when
 * nb->d2 < dist^2 it is the nearest of all the triangles tested, the
 * first of equals in list order: the one mesh_grid_gap finds. */
static int cand_within(const struct mtri *t, const double p[3], double dist,
                       struct nearest *nb, double *e2_out)
{
    double s;
    if (!mtri_bounds_pass(t, p, dist, &s))
        return 0;
    double q[3], dx[3];
    int region = mtri_closest(t, p, q);
    for (int k = 0; k < 3; k++)
        dx[k] = q[k] - p[k];
    double e2 = vdot(dx, dx);
    if (e2 < nb->d2) {
        nb->d2 = e2;
        nb->s = s;
        nb->face = region == MT_FACE;
    }
    *e2_out = e2;
    return e2 < dist * dist;
}

/* Has the medium at p, in surface cell c, left the chamber by more than
 * half its radius (the escape check: mesh_grid_gap < -r/2)? nb:
 * the nearest triangle of its cell within cut of p (nb->d2 >= cut^2 if
 * none). Within r/2 of the wall it has not, whatever the side; else the
 * side is the nearest face's (the segment to a point inside a face
 * crosses no other triangle, so p is on the side its plane says), or,
 * nearest an edge or a vertex or farther than cut from every triangle
 * (then more than r/2 from the wall on either side), the ray's. Farther
 * than cut, beyond half the cell's diagonal (g->far), the ray's answer is
 * the cell's for all such points (mesh_grid_inside_far): one ray per
 * cell, not per medium and rebuild (in the 197,136-triangle jar all the
 * rays were for media beyond the cut). */
static int mesh_escaped(const struct mesh_grid *g, int c, const double p[3],
                        const struct nearest *nb, double cut, double r)
{
    if (nb->d2 < cut * cut) {
        double dist = sqrt(nb->d2);
        if (dist <= 0.5 * r)
            return 0;
        if (nb->face && nb->s != 0.0)
            return nb->s > 0.0;
    } else if (cut > g->far) {
        return !mesh_grid_inside_far(g, c, p);
    }
    return !mesh_grid_inside(g, p);
}

/* What a medium at p does with its cell c's block k (mesh_block.c): scan
 * its triangles, skip them (none within the cut), list the patch, or drop
 * it (out of reach, fold_open). *lb: a lower bound of p's distance to the
 * block's triangles (its distance to the plane or cylinder less dev).
 * Skipped: every triangle is farther than the cut, so the scan would list
 * none and leave the nearest as it was. Listed or dropped only where p is
 * on the inner side of the surface by more than dev and the patch would
 * fold (the reach fold_patches asks: a plane's sqrt(s^2 + move^2) below
 * the cut, a cylinder's fold_open), or is out of reach; and where the
 * point x0 of the surface nearest p, with every point of the surface
 * within the most x0 moves (mv) of it, is within the block's rho of the
 * cell's centre: so over the patch, and no border of it within mv of x0.
 * That is the fold the scan would find, without the scan
 * (tests/core/test_mesh_near.c compares the two). */
enum { BLK_SCAN, BLK_SKIP, BLK_LIST, BLK_DROP };
static int block_verdict(const struct mesh_grid *g, size_t c,
                         const struct mesh_block *k, const double p[3],
                         double r, double cut, double move, double *lb)
{
    const struct mtri *t = &g->t[k->root];
    double n[3];
    double s;
    if (k->prim >= 0) {
        s = mesh_cyl_s(&g->cyl[k->prim], p, n);
    } else {
        s = vdot(t->n, p) - t->off;
        memcpy(n, t->n, sizeof n);
    }
    *lb = fabs(s) - k->dev;
    if (*lb >= cut * (1.0 + 1e-9))
        return BLK_SKIP;
    if (!(s < -k->dev) || k->rho < 0.0)
        return BLK_SCAN; /* on or beyond the wall: its triangles say */
    int v = BLK_LIST;
    double mv = move;
    if (k->prim >= 0) {
        struct fold f;
        fold_open(g, t, p, r, cut, move, &f);
        if (f.ok < 0)
            return BLK_SCAN;
        v = f.ok == 2 ? BLK_DROP : BLK_LIST;
        mv = f.ok == 2 ? 0.0 : f.mv;
    } else if (!(sqrt(s * s + move * move) * (1.0 + 1e-9) < cut)) {
        return BLK_SCAN;
    }
    double cc[3], dc[3];
    mesh_cell_centre(g, c, cc);
    for (int j = 0; j < 3; j++)
        dc[j] = p[j] - s * n[j] - cc[j];
    return (sqrt(vdot(dc, dc)) + mv) * (1.0 + 1e-9) <= k->rho ? v : BLK_SCAN;
}

/* One medium's scan of its cell's list: the cell, the medium, its cut,
 * the chunk boxes (NULL: none) with far2 the squared cut, the nearest. */
struct scan {
    const struct mesh_grid *g;
    int c;
    const double *p;
    double cut;
    const float *cb;
    double far2;
    struct nearest *nb;
};

/* The triangles of entries [from, to) of the cell's list within the cut
 * of p, appended to d's list from *nm with their distances; a run of the
 * list whose chunk box is beyond the cut is skipped (every triangle of it
 * is: meshgrid.h, and cand_within would reject it, leaving nb). */
static ms_err scan_range(struct dem *d, const struct scan *sc, int from, int to,
                         long *nm)
{
    const struct mesh_grid *g = sc->g;
    const int b0 = g->cstart[sc->c];
    for (int b = from; b < to;) {
        const int j = (b - b0) / MESH_CHUNK;
        const int ce = b0 + (j + 1) * MESH_CHUNK;
        const int be = ce < to ? ce : to;
        if (sc->cb &&
            mesh_chunk_dist2(&sc->cb[6 * (size_t)(g->cchunk[sc->c] + j)],
                             sc->p) > sc->far2) {
            b = be;
            continue;
        }
        for (int e = b; e < be; e++) {
            double e2;
            if (!cand_within(&g->t[g->clist[e]], sc->p, sc->cut, sc->nb, &e2))
                continue;
            if (mlist_room(d, *nm) != MS_OK)
                return MS_ENOMEM;
            d->mlb[*nm] = sqrt(e2); /* its distance (dem_mesh_near.c) */
            d->mlist[(*nm)++] = g->clist[e];
        }
        b = be;
    }
    return MS_OK;
}

ms_err dem_mesh_candidates(struct dem *d)
{
    const struct mesh_grid *g = d->p.geom.mesh;
    /* a medium moves less than skin/2 (jar frame) before the next
     * rebuild, and the grid lists every triangle within its reach of a
     * cell (place.h: MESH_REACH r >= r + skin/2 + the largest bulge
     * searched, at most MESH_BULGE_MAX r; 0 for a mesh with no convex
     * smooth patch) */
    const double cut = d->r + 0.5 * d->skin + g->bulge_max;
    /* the chunk boxes hold what is within reach of their cell: usable for
     * a cut within it (with a margin far above the rounding of distances) */
    const float *cb = g->cbox && cut <= g->reach ? g->cbox : NULL;
    const double far2 = cut * cut * (1.0 + 1e-9);
    long nm = 0;
    int out = 0; /* some medium has left the chamber (mesh_escaped) */
    for (int i = 0; i < d->n; i++) {
        d->mstart[i] = (int)nm;
        const double *p = &d->xj[3 * i];
        int c = mesh_grid_cell(g, p);
        if (c < 0 || g->cls[c] != CELL_SURF) {
            /* beyond reach of the wall: outside the grid or an empty
             * cell outside the jar is out by more than r/2 */
            out |= c < 0 || g->cls[c] == CELL_OUT;
            continue;
        }
        const long m0 = nm;
        struct nearest nb = {cut * cut, 0.0, 0};
        const int e0 = g->cstart[c], e1 = g->cstart[c + 1];
        const int kb = g->cblk ? g->cblk[c] : -1;
        const struct mesh_block *k = kb >= 0 ? &g->blk[kb] : NULL;
        double lb = 0.0;
        const int v =
            k ? block_verdict(g, (size_t)c, k, p, d->r, cut, 0.5 * d->skin, &lb)
              : BLK_SCAN;
        struct scan sc = {g, c, p, cut, cb, far2, &nb};
        if (v == BLK_SCAN) {
            if (scan_range(d, &sc, e0, e1, &nm) != MS_OK)
                return MS_ENOMEM;
        } else {
            if (scan_range(d, &sc, e0, k->b, &nm) != MS_OK)
                return MS_ENOMEM;
            if (v == BLK_LIST) {
                if (mlist_room(d, nm) != MS_OK)
                    return MS_ENOMEM;
                d->mlb[nm] = 0.0; /* a patch: measured at every refresh */
                d->mlist[nm++] = -1 - k->root;
            }
            if (scan_range(d, &sc, k->e, e1, &nm) != MS_OK)
                return MS_ENOMEM;
        }
        /* a listed or dropped block's triangles are at least lb from p,
         * which is on their inner side (block_verdict): nearer than that
         * the nearest measured says; else p is in */
        if (!out && (v == BLK_SCAN || v == BLK_SKIP || nb.d2 < lb * lb))
            out = mesh_escaped(g, c, p, &nb, cut, d->r);
        /* a folding patch is listed once, as -1 - its number (the
         * root's index: a plane's or a cylinder's, by its prim), where its
         * first triangle was */
        int pid[MAXPATCH], drop[MAXPATCH];
        int nf = fold_patches(g, &d->mlist[m0], (int)(nm - m0), p, d->r, cut,
                              0.5 * d->skin, pid, drop);
        if (nf == 0)
            continue;
        int done[MAXPATCH] = {0};
        long w = m0;
        for (long e = m0; e < nm; e++) {
            const int tp =
                d->mlist[e] < 0 ? -1 : mtri_patch(g, &g->t[d->mlist[e]]);
            int a = 0;
            while (a < nf && (tp < 0 || pid[a] != tp))
                a++;
            if (a == nf) {
                d->mlb[w] = d->mlb[e];
                d->mlist[w++] = d->mlist[e];
            } else if (!drop[a] && !done[a]++) {
                d->mlb[w] = 0.0; /* a patch: measured at every refresh */
                d->mlist[w++] = -1 - tp;
            }
        }
        nm = w;
    }
    d->mstart[d->n] = (int)nm;
    d->mcut = cut;
    /* the steps' near lists, and the slots' flags (mact), also when the
     * run has blown up */
    const ms_err err = dem_mesh_near_reset(d);
    return out ? MS_EUNSTABLE : err;
}
