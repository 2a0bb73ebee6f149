/*
 * dem_mesh_near.c — each medium's near list of mesh triangles: the few it
 * can touch in the next steps (docs/meshes.md#speed).
 *
 * Two levels, like a Verlet list inside a Verlet list. At each
 * neighbour-list rebuild dem_mesh_candidates (dem_mesh.c) gives every
 * medium the triangles within mcut = h + skin/2 of it (h: the distance
 * within which a step's contact search accepts a triangle), valid until
 * the next rebuild. On a fine mesh that is tens to hundreds of triangles
 * (a 5 mm medium at the side wall of a 4096-segment jar: about 60,
 * tests/core/test_mesh_near.c), nearly all
 * of which the step rejects. So the first step that needs it takes from
 * that list the triangles within h + s/2 of the medium, and keeps
 * them, with the medium's position xref, while the medium stays within
 * s/2 of xref.
 *
 * Invariant (why a step finds exactly what it found before): a triangle
 * within h of the medium at p, with |p - xref| < s/2, is within
 * h + s/2 of xref (triangle inequality), so it is in the near
 * list, which is the rebuild's list with the triangles dropped that
 * cannot be hit before the next refresh, in the same order. Every
 * triangle a step's search accepts is in it, in the order it had, so the
 * hits, their order and everything after are what they were.
 *
 * (s = MESH_NEAR_SKIN skin, dem_int.h.) A medium with at most MESH_NEAR_MIN
 * candidates steps with the candidates themselves (a superset of its near list
 * in the same order: the same hits). A near list lives in the rebuild's storage
 * layout (mnear[mstart[i] .. mstart[i] + mnn[i])), each entry's plane (n, off:
 * a patch's, or the triangle's) beside it in mpl, four doubles an entry, so a
 * step rejects most entries without reading the triangle's 328-byte record
 * (on a fine mesh the records are tens of MB, and a near list's are scattered
 * over them); mnn[i] < 0 marks it stale.
 * Medium i's list is written only by the worker that owns i.
 *
 * The plane band (why a step reads one number for most entries). A
 * step's first test rejects an entry whose plane is lim = r + the mesh's
 * largest bulge or farther from the medium (find_hits, dem_mesh_walls.c); on a
 * fine wall that is nearly all of them (a 10 mm medium at the side of a
 * 4096-segment jar: ~47 entries, of which one or two pass). Each entry's
 * plane offset at the list's position, s_e = n_e . xref - off_e, is kept
 * in msr beside it, and per list a reference normal n0 (the entry of
 * largest s) and the spread W = max |n_e - n0|. At p = xref + D the offset
 * is exactly s_e + n0 . D + (n_e - n0) . D, and |(n_e - n0) . D| <= W |D|
 * (Cauchy-Schwarz). So with u = n0 . D and w = W |D| + a slack far above
 * rounding, an entry with s_e >= lim - u + w is at lim or beyond, one
 * with s_e <= -lim - u - w at -lim or below: the plane test rejects both,
 * on one comparison of one number, and the entries between go through
 * the same tests as before, in list order (the same hits in the same
 * order: the same bits). A medium moving along a fine wall barely changes
 * u, so the band stays narrow: about a fifth of the list.
 */
#include <math.h>
#include <stdlib.h>

#include "dem_int.h"
#include "meshgrid.h"

/* Slack of the band's bounds, times r: far above the rounding of the
 * plane offsets (ulps of the jar's coordinates, ~1e-17 m in a 0.1 m jar),
 * far below anything that would keep entries in the band. */
#define BAND_SLACK 1e-7

/* Doubles per near list's band record (mband): the reference normal n0,
 * the spread W, and the least and the largest offset s_e. */
#define BAND_REC 6

/* The same for the candidates' distance bounds (mlb): a candidate is left
 * out of a refresh only when its bound exceeds the cut by this fraction,
 * far above the rounding of distances and of the bounds' decrements. */
#define LB_SLACK 1e-7

/* mtri_within (meshgrid.h: the same bounds, the same expressions, so the
 * same verdict) that also leaves in *lb a lower bound of the distance from
 * p to t: the bound that rejected it (the plane's distance, the distance
 * beyond an edge line, or the two by Pythagoras), else the closest
 * point's distance, each less a relative 1e-12 against rounding. */
static int mtri_within_lb(const struct mtri *t, const double p[3], double dist,
                          double *lb)
{
    const double lo = 1.0 - 1e-12;
    double s = vdot(t->n, p) - t->off, em = 0.0;
    if (s <= -dist || s >= dist) {
        *lb = fabs(s) * lo;
        return 0;
    }
    for (int k = 0; k < 3; k++) {
        double e = vdot(t->m[k], p) - t->eo[k];
        if (e >= dist) {
            *lb = e * lo;
            return 0;
        }
        em = e > em ? e : em;
    }
    if (!(s * s + em * em <= dist * dist * (1.0 + 1e-9))) {
        *lb = sqrt(s * s + em * em) * lo;
        return 0;
    }
    double q[3], dx[3];
    mtri_closest(t, p, q);
    for (int k = 0; k < 3; k++)
        dx[k] = q[k] - p[k];
    const double e2 = vdot(dx, dx);
    *lb = sqrt(e2) * lo;
    return e2 < dist * dist;
}

ms_err dem_mesh_near_reset(struct dem *d)
{
    if (!d->mnn) {
        d->mnn = malloc((size_t)d->n * sizeof *d->mnn);
        d->mref = malloc(3 * (size_t)d->n * sizeof *d->mref);
        if (!d->mnn || !d->mref)
            return MS_ENOMEM;
    }
    if (d->mncap < d->mcap) {
        int *nl = realloc(d->mnear, (size_t)d->mcap * sizeof *nl);
        if (!nl)
            return MS_ENOMEM;
        d->mnear = nl;
        double *pl = realloc(d->mpl, 4 * (size_t)d->mcap * sizeof *pl);
        if (!pl)
            return MS_ENOMEM;
        d->mpl = pl;
        double *sr = realloc(d->msr, (size_t)d->mcap * sizeof *sr);
        if (!sr)
            return MS_ENOMEM;
        d->msr = sr;
        d->mncap = d->mcap;
    }
    if (!d->mband) {
        d->mband = malloc(BAND_REC * (size_t)d->n * sizeof *d->mband);
        if (!d->mband)
            return MS_ENOMEM;
    }
    if (!d->mact) {
        d->mact = malloc((size_t)d->n * sizeof *d->mact);
        if (!d->mact)
            return MS_ENOMEM;
    }
    for (int i = 0; i < d->n; i++) {
        /* the slots were renumbered with the media (dem_list.c); none
         * in a dem that only takes lists (tests/core/test_mesh_near.c) */
        int active = 0;
        for (int s = 0; d->msl && s < MSLOT; s++)
            active |= d->msl[MSLOT * i + s].w.active != 0;
        d->mact[i] = (unsigned char)active;
        d->mnn[i] = -1;
        for (int k = 0; k < 3; k++) /* mlb's position: the rebuild's */
            d->mref[3 * i + k] = d->xj[3 * i + k];
    }
    return MS_OK;
}

/* Medium i's plane band (above) for its near list of nn entries just
 * taken at mref: the offsets, the reference normal and the spread. */
static void band_build(struct dem *d, int i, int nn)
{
    const int c0 = d->mstart[i];
    const double *ref = &d->mref[3 * i];
    const double *pl = &d->mpl[4 * (size_t)c0];
    double *sr = &d->msr[c0];
    double *nb = &d->mband[BAND_REC * (size_t)i];
    /* A cylinder entry's plane is 0 (dem_mesh_near_refresh): its offset
     * is 0 wherever the medium is, inside every band (lo < -lim + |D| and
     * hi > lim - |D|, |D| < the near skin's half, far below lim), so it is
     * always tested; it takes no part in n0 and W, and its offset 0 in
     * the least and the largest keeps the band from being empty. */
    int top = -1;
    for (int e = 0; e < nn; e++) {
        const double *n = &pl[4 * e];
        sr[e] = vdot(n, ref) - pl[4 * e + 3];
        if ((n[0] != 0.0 || n[1] != 0.0 || n[2] != 0.0) &&
            (top < 0 || sr[e] > sr[top]))
            top = e;
    }
    double spread = 0.0;
    for (int k = 0; k < 3; k++)
        nb[k] = top >= 0 ? pl[4 * top + k] : 0.0;
    for (int e = 0; e < nn && top >= 0; e++) {
        const double *n = &pl[4 * e];
        if (n[0] == 0.0 && n[1] == 0.0 && n[2] == 0.0)
            continue;
        const double a = n[0] - nb[0], b = n[1] - nb[1], c = n[2] - nb[2];
        spread = fmax(spread, a * a + b * b + c * c);
    }
    nb[3] = sqrt(spread) * (1.0 + 1e-12);
    double lo = sr[0], hi = sr[0];
    for (int e = 1; e < nn; e++) {
        lo = sr[e] < lo ? sr[e] : lo;
        hi = sr[e] > hi ? sr[e] : hi;
    }
    nb[4] = lo;
    nb[5] = hi;
}

int dem_mesh_near_refresh(struct dem *d, int i, const int **cand)
{
    const int c0 = d->mstart[i], nc = d->mstart[i + 1] - c0;
    const double *p = &d->xj[3 * i];
    double *ref = &d->mref[3 * i];
    const double half = 0.5 * MESH_NEAR_SKIN * d->skin;
    const struct mesh_grid *g = d->p.geom.mesh;
    const double h = d->mcut - 0.5 * d->skin;
    const double cut = (h + half) * (1.0 + MESH_NEAR_SLACK);
    /* how far the medium has come since mlb's bounds were taken (at mref:
     * the last refresh, or the rebuild) */
    const double dr[3] = {p[0] - ref[0], p[1] - ref[1], p[2] - ref[2]};
    const double moved = sqrt(vdot(dr, dr)) * (1.0 + 1e-12);
    const double skip = cut * (1.0 + LB_SLACK);
    const int lb_ok = isfinite(moved);
    int nn = 0;
    for (int e = c0; e < c0 + nc; e++) {
        double *lb = &d->mlb[e];
        if (lb_ok && *lb - moved > skip) {
            *lb -= moved; /* still farther than cut: still a bound */
            continue;
        }
        const int x = d->mlist[e];
        const struct mtri *t = &g->t[x < 0 ? -1 - x : x];
        const int cyl = x < 0 && t->prim >= 0;
        if (x < 0) { /* a plane or cylinder patch (dem_mesh.c): its
                      * plane's or cylinder's distance */
            double s = cyl ? mesh_cyl_s(&g->cyl[t->prim], p, NULL)
                           : vdot(t->n, p) - t->off;
            *lb = 0.0;
            if (!(s > -cut && s < cut))
                continue;
        } else if (!mtri_within_lb(t, p, cut, lb)) {
            continue;
        }
        /* the plane beside the index: a step's first test reads these
         * 32 bytes, not the triangle's record (find_hits, dem_mesh_walls.c);
         * a cylinder has none, 0 (its plane test always passes) */
        double *pl = &d->mpl[4 * ((size_t)c0 + (size_t)nn)];
        for (int k = 0; k < 3; k++)
            pl[k] = cyl ? 0.0 : t->n[k];
        pl[3] = cyl ? 0.0 : t->off;
        d->mnear[c0 + nn++] = x;
    }
    for (int k = 0; k < 3; k++)
        ref[k] = p[k];
    if (nn >= MESH_BAND_MIN)
        band_build(d, i, nn);
    d->mnn[i] = nn;
    *cand = &d->mnear[c0];
    return nn;
}

int dem_mesh_near_band(const struct dem *d, int i, double *lo, double *hi)
{
    const double *p = &d->xj[3 * i], *ref = &d->mref[3 * i];
    const double *nb = &d->mband[BAND_REC * (size_t)i];
    const double dx[3] = {p[0] - ref[0], p[1] - ref[1], p[2] - ref[2]};
    const double dist = sqrt(vdot(dx, dx)), u = vdot(nb, dx);
    if (!isfinite(dist + u))
        return 0;
    const double lim = d->r + d->p.geom.mesh->bulge_max;
    const double w = nb[3] * dist + BAND_SLACK * d->r;
    *hi = lim - u + w;
    *lo = -lim - u - w;
    /* every offset beyond one end: no entry within the plane test's reach
     * (most steps of a medium near a fine wall but not touching it) */
    return nb[4] >= *hi || nb[5] <= *lo ? 2 : 1;
}
