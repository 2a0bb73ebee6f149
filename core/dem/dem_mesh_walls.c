/*
 * dem_mesh_walls.c — a step's wall contacts of one medium in a mesh
 * chamber (docs/meshes.md#contacts, #speed): which triangles of its near
 * list (dem_mesh_near.c) it touches, measured to the flat triangle or to
 * the smooth surface it stands for, the contacts they make, and each
 * contact's history slot and force (the analytic walls' law, dem_wall.h).
 * The rebuild's candidates are dem_mesh.c's.
 *
 * A triangle is in contact when the closest point q on it (face, edge or
 * vertex; Ericson, Real-Time Collision Detection, 2005, §5.1.5) lies
 * within r of p: a face contact has the triangle's outward normal and the
 * signed plane gap, an edge or vertex contact the direction p -> q and
 * |q - p|.
 *
 * Merging (MS_MESH_MERGED, the default). The triangles of one smooth
 * surface that a medium touches at once are one contact, not several:
 * the candidates are taken deepest first; an edge or vertex candidate
 * whose point lies on the border of a triangle that the medium touches in
 * its face is dropped (that face carries the contact: the rim edge
 * between a jar's lid and side, seen from the lid's triangles, would
 * otherwise be a third contact beside the two faces), and a candidate
 * whose normal is within MERGE_DEG of an accepted contact's is part of
 * that contact and dropped. So a medium on the shared edge of two facets
 * (the same closest point on both), or in the shallow crease between two
 * facets of a faceted cylinder, makes one contact, while the lid and the
 * side of a jar (90 degrees apart) make two, as with the analytic walls.
 * The force is the deepest candidate's. An edge or vertex entry that
 * would sort after the deepest face hit and merge into it whatever it
 * measures is not measured (find_hits_merged): the same contacts, bit for
 * bit.
 *
 * The smooth surface (merged counting). A mesh of a round jar is its
 * chords: a medium rolling along it meets, at each valley between two
 * facets, a wall turned by theta towards it, a new impact at v theta, and
 * hops off (tests/core/test_mesh_refine.c: 686 events for one turn round
 * a 1024-segment cylinder, the analytic one 1). So a triangle of a smooth
 * patch (corner normals that differ from its own: mesh_smooth.c, only
 * where the facets' hop is below MESH_SMOOTH_HOP r, so a coarse polygon
 * stays the flat jar it describes) is measured to the surface it stands
 * for, Phong tessellation's (Boubekeur & Alexa, "Phong Tessellation", ACM
 * TOG 27(5), 2008, Eq. 2, shape factor 1/2: the circle through the
 * corners to second order): the point q of the triangle whose
 * interpolated normal ns passes through p (fixed-point steps), the gap
 * ns . (q + dq - p) to the displaced point, and ns the contact normal (the
 * contact law's R* stays r, as on a flat wall). Flat patches and real
 * corners (corner normals equal to the triangle's) are the flat
 * triangles.
 *
 * Per-triangle counting (MS_MESH_PER_TRIANGLE, EDEM's): every triangle in
 * contact is its own contact, in list order; its triangles are flat.
 *
 * History. Each medium has MSLOT slots (dem_int.h). A contact of this step
 * takes the active slot it continues (merged: the one whose normal is
 * nearest, within MATCH_DEG; per triangle: the one of its triangle), or
 * else a free slot, where it begins an event. An active slot no contact
 * took has ended (event_end). So a merged contact keeps its tangential
 * spring and its event as it moves across triangle edges. More than
 * MSLOT simultaneous contacts (a medium in a corner of four walls) drop
 * the shallowest.
 *
 * Invariant: the contacts depend only on the entries and p, never on
 * anything a step left behind, and their order is fixed by the data, so
 * the determinism of dem.c holds.
 */
#include <math.h>

#include "dem_wall.h"
#include "meshgrid.h"

/* The most triangles one search keeps (the deepest; at the centre of a
 * lid's fan every fan triangle is within r). */
#define MAXHIT 16

#define MATCH_DEG 45.0 /* the same contact as last step's: within this */

/* One contact of a medium with the mesh. */
struct hit {
    double gap;
    double n[3]; /* outward, jar frame */
    double q[3]; /* contact point (edge or vertex hits) */
    int tri;
    /* closest point inside the face (1; 2 on a folded cylinder patch,
     * whose tri is the patch's root), or on an edge or vertex (0) */
    int face;
};

#define MERGE_DEG MESH_MERGE_DEG /* one smooth surface: normals within */

/* Room for hit x among h[0..*nh): append, or when full replace the
 * shallowest if x is deeper; NULL if x is not kept. */
static struct hit *hit_slot(struct hit *h, int *nh, double gap)
{
    if (*nh < MAXHIT)
        return &h[(*nh)++];
    int worst = 0;
    for (int k = 1; k < MAXHIT; k++)
        if (h[k].gap > h[worst].gap)
            worst = k;
    return gap < h[worst].gap ? &h[worst] : NULL;
}

/* Triangle ce (t) of a smooth patch: is the smooth surface there within
 * r of p? Then its gap and normal along its normal (face) or along p -> q
 * (edge or vertex) into h[0 .. *nh) (hit_slot). The fields are written
 * one by one from registers: a struct built on the stack and copied there
 * read each 16 bytes back from two 8-byte stores, which the store buffer
 * does not forward (a stall of a dozen cycles at the copy: a quarter of
 * add_hit's time by the samples of docs/meshes.md#speed). */
static void smooth_hit(const struct mtri *t, int ce, const double p[3],
                       double r, double s, int in_face, struct hit *h, int *nh)
{
    double q[3], dx[3], ns[3], dq[3];
    int region = MT_FACE;
    /* The smooth surface is within t->sag of the triangle, so a medium
     * r + sag or farther from the flat triangle cannot touch it (the
     * common case of a candidate within the skin): no Phong evaluation. */
    if (in_face) {
        if (-s >= r + t->sag)
            return;
        for (int k = 0; k < 3; k++)
            q[k] = p[k] - s * t->n[k];
    } else {
        region = mtri_closest(t, p, q);
        for (int k = 0; k < 3; k++)
            dx[k] = q[k] - p[k];
        const double far = r + t->sag;
        if (vdot(dx, dx) >= far * far)
            return;
    }
    /* In the face: the foot point, the point whose smooth normal passes
     * through p (meshgrid.h: mtri_smooth_foot), from the projection. */
    double lam[3];
    if (in_face)
        mtri_smooth_foot(t, p, s, r, q, lam);
    else
        mtri_lam(t, q, lam);
    mtri_smooth_eval(t, q, lam, ns, dq);
    for (int k = 0; k < 3; k++)
        dx[k] = q[k] - p[k];
    double gap, n[3];
    int face;
    double d2 = vdot(dx, dx);
    if (region == MT_FACE || d2 <= 0.0) {
        double qs[3] = {dx[0] + dq[0], dx[1] + dq[1], dx[2] + dq[2]};
        gap = vdot(ns, qs);
        for (int k = 0; k < 3; k++)
            n[k] = ns[k];
        face = 1;
    } else {
        double dist = sqrt(d2);
        for (int k = 0; k < 3; k++)
            n[k] = dx[k] / dist;
        gap = dist + vdot(n, dq);
        face = 0;
    }
    if (gap >= r)
        return;
    struct hit *x = hit_slot(h, nh, gap);
    if (!x)
        return;
    x->tri = ce;
    x->gap = gap;
    x->face = face;
    for (int k = 0; k < 3; k++) {
        x->n[k] = n[k];
        x->q[k] = q[k];
    }
}

/* What find_hits's first tests leave of one entry: its plane distance s
 * (> 0 beyond the plane), how far p lies outside its farthest edge line
 * (em; <= 0 in the face) and whether p projects into the face. */
struct screen {
    double s, em;
    int in_face;
};

/* The first tests of entry ce (a triangle, or -1 - a plane patch) of a
 * contact search at p: 0 when they reject it (it is not within r, or
 * r + its bulge and sag for a smooth triangle), else 1 with *o. ple: the
 * entry's copied plane (n, off; dem_mesh_near.c), or NULL; lim_max: r +
 * the mesh's largest bulge, the widest plane test. */
static int screen_entry(const struct mesh_grid *g, int ce, const double *ple,
                        const double p[3], double r, double lim_max,
                        struct screen *o)
{
    /* an entry whose plane is lim_max or farther is rejected from its
     * copied plane alone, the same bits as the triangle's own (the same
     * vdot of the same numbers) */
    if (ple) {
        double s = vdot(ple, p) - ple[3];
        if (s <= -lim_max || s >= lim_max)
            return 0;
    }
    if (ce < 0) { /* a plane or cylinder patch (dem_mesh_candidates) */
        const struct mtri *t = &g->t[-1 - ce];
        double s = t->prim >= 0 ? mesh_cyl_s(&g->cyl[t->prim], p, NULL)
                                : vdot(t->n, p) - t->off;
        if (s <= -r || s >= r)
            return 0;
        o->s = s;
        o->em = 0.0;
        o->in_face = 1;
        return 1;
    }
    const struct mtri *t = &g->t[ce];
    const double lim = r + t->bulge;   /* 0 unless convex smooth */
    double s = vdot(t->n, p) - t->off; /* > 0: beyond the plane */
    if (s <= -lim || s >= lim)
        return 0;
    /* Outside an edge by lim or more: too far. Inside all three: the
     * face, at distance |s|. Else the closest point decides. */
    double e0 = vdot(t->m[0], p) - t->eo[0], e1 = vdot(t->m[1], p) - t->eo[1],
           e2 = vdot(t->m[2], p) - t->eo[2];
    if (e0 >= lim || e1 >= lim || e2 >= lim)
        return 0;
    o->s = s;
    o->in_face = e0 <= 0.0 && e1 <= 0.0 && e2 <= 0.0;
    const double e01 = e0 > e1 ? e0 : e1; /* fmax, inline: no NaN here */
    o->em = e01 > e2 ? e01 : e2;
    if (!o->in_face) {
        /* Outside an edge by em: the triangle lies behind every edge
         * line, so the point of its plane nearest p is em or more from
         * it, and the triangle is at least sqrt(s^2 + em^2) away
         * (Pythagoras). Beyond the farthest the closest-point test of
         * add_hit accepts (r, or r + sag measured to the smooth surface),
         * with a slack far above rounding, it is dropped without that
         * test: the same hits, cheaper (a fine side wall's near list is
         * mostly the strips beside the one the medium faces). */
        const double far = t->smooth ? r + t->sag : r;
        if (s * s + o->em * o->em > far * far * (1.0 + 1e-9))
            return 0;
    }
    return 1;
}

/* The contact of entry ce that screen_entry passed (*o), if it is one,
 * into h[0 .. *nh) (hit_slot). */
static void add_hit(const struct mesh_grid *g, int ce, const double p[3],
                    double r, const struct screen *o, struct hit *h, int *nh)
{
    const double s = o->s;
    /* a plane patch: its face; a cylinder patch: the cylinder's (face 2:
     * covered() asks the cylinder) */
    if (ce < 0) {
        const struct mtri *t = &g->t[-1 - ce];
        struct hit *x = hit_slot(h, nh, -s);
        if (x) {
            x->tri = -1 - ce;
            x->gap = -s;
            x->face = 1;
            if (t->prim >= 0) {
                mesh_cyl_s(&g->cyl[t->prim], p, x->n);
                x->face = 2;
            } else {
                for (int k = 0; k < 3; k++)
                    x->n[k] = t->n[k];
            }
        }
        return;
    }
    const struct mtri *t = &g->t[ce];
    if (t->smooth) {
        smooth_hit(t, ce, p, r, s, o->in_face, h, nh);
        return;
    }
    if (o->in_face) {
        struct hit *x = hit_slot(h, nh, -s);
        if (x) {
            x->tri = ce;
            x->gap = -s;
            x->face = 1;
            for (int k = 0; k < 3; k++)
                x->n[k] = t->n[k];
        }
        return;
    }
    double q[3], dx[3];
    int region = mtri_closest(t, p, q);
    for (int k = 0; k < 3; k++)
        dx[k] = q[k] - p[k];
    double d2 = vdot(dx, dx);
    if (d2 >= r * r)
        return;
    int face = region == MT_FACE || d2 <= 0.0;
    double dist = face ? -s : sqrt(d2);
    struct hit *x = hit_slot(h, nh, dist);
    if (!x)
        return;
    x->tri = ce;
    x->gap = dist;
    x->face = face;
    for (int k = 0; k < 3; k++) {
        x->n[k] = face ? t->n[k] : dx[k] / dist;
        x->q[k] = q[k];
    }
}

/* The triangles within r of p, the MAXHIT deepest (at the centre of a
 * lid's fan, every fan triangle is within r), in list order. A triangle of
 * a smooth patch (t->smooth) is searched within r + its bulge and then
 * measured to the smooth surface (smooth_hit). pl: the entries' planes
 * (n, off; dem_mesh_near.c), or NULL. */
static int find_hits(const struct mesh_grid *g, const int *cand, int ncand,
                     const double *pl, const double p[3], double r,
                     struct hit *h)
{
    int nh = 0;
    const double lim_max = r + g->bulge_max;
    for (int e = 0; e < ncand; e++) {
        struct screen o;
        if (screen_entry(g, cand[e], pl ? &pl[4 * e] : NULL, p, r, lim_max, &o))
            add_hit(g, cand[e], p, r, &o, h, &nh);
    }
    return nh;
}

/* Would entry ce, outside its face (screen *o), be dropped by the merge
 * behind the face hit y whatever it measures? When its smooth gap, at
 * least its flat distance sqrt(s^2 + em^2) less its sag (twice it here,
 * against the sampling of the sag), is beyond y's by a margin, it sorts
 * after y; and its normal, the direction p -> q to a point of its plane
 * (q - p = -s n_t + the rest, |q - p| < r + sag for a hit), has
 * cos(n, n_y) >= -s / (r + sag) - |n_y - n_t| (Cauchy-Schwarz), which
 * above cos(MERGE_DEG) by a margin makes it part of y's contact. *lb:
 * that lower bound of its gap. */
static int dominated(const struct mesh_grid *g, int ce, const struct screen *o,
                     double r, const struct hit *y, double cmerge, double *lb)
{
    const struct mtri *t = &g->t[ce];
    /* p beyond an edge line by far more than rounding: the closest point
     * is on the border, not in the face (a face hit's normal and gap are
     * another matter) */
    if (!(o->em > 1e-9 * r))
        return 0;
    const double sag2 = 2.0 * t->sag;
    *lb = sqrt(o->s * o->s + o->em * o->em) * (1.0 - 1e-9) - sag2;
    if (!(*lb > y->gap + 1e-9 * r))
        return 0;
    const double dn[3] = {y->n[0] - t->n[0], y->n[1] - t->n[1],
                          y->n[2] - t->n[2]};
    const double c = -o->s / (r + sag2) - sqrt(vdot(dn, dn)) * (1.0 + 1e-9);
    return c > cmerge + 1e-9;
}

/* What find_hits_merged left out: the face hit y they merge into (its
 * triangle; -1 when nothing was left out), how many entries (left) and
 * the least lower bound of their gaps (lb). */
struct pruned {
    int y_tri, left;
    double lb;
};

#define SCREEN_CAP 64 /* entries find_hits_merged screens; more: find_hits */

/* find_hits for merged counting, with the same merged contacts at less
 * cost (docs/meshes.md#speed): the face hits first; then an entry outside
 * its face that would sort after the deepest face hit y and merge into it
 * (dominated) is not measured. A dominated entry is an edge or vertex
 * hit, which covers nothing, and merge_hits's decisions up to y see the
 * same hits (the dominated ones sort after y); after y it drops them, if
 * y is kept (merge_ok checks). Were the hits more than MAXHIT,
 * find_hits would have kept the MAXHIT deepest: the left-out entries
 * could then push out hits beyond their bound pr->lb, which merge_ok requires
 * to be edge hits that merge drops. When more than MAXHIT hits are
 * measured here, it is find_hits. With nothing left out, the hits are
 * find_hits's in another order, and merge_hits sorts them by gap and triangle.
 */
static int find_hits_merged(const struct mesh_grid *g, const int *cand,
                            int ncand, const double *pl, const double p[3],
                            double r, struct hit *h, struct pruned *pr)
{
    struct screen so[SCREEN_CAP];
    int se[SCREEN_CAP], ns = 0, nh = 0;
    const double lim_max = r + g->bulge_max;
    pr->y_tri = -1;
    pr->left = 0;
    pr->lb = INFINITY;
    for (int e = 0; e < ncand; e++) {
        struct screen o;
        if (!screen_entry(g, cand[e], pl ? &pl[4 * e] : NULL, p, r, lim_max,
                          &o))
            continue;
        if (ns == SCREEN_CAP)
            return find_hits(g, cand, ncand, pl, p, r, h);
        so[ns] = o;
        se[ns++] = cand[e];
    }
    for (int k = 0; k < ns; k++) {
        if (!so[k].in_face)
            continue;
        if (nh == MAXHIT) /* more face hits than room: find_hits's choice */
            return find_hits(g, cand, ncand, pl, p, r, h);
        add_hit(g, se[k], p, r, &so[k], h, &nh);
    }
    int y = -1;
    for (int a = 0; a < nh; a++)
        if (h[a].face && (y < 0 || h[a].gap < h[y].gap ||
                          (h[a].gap == h[y].gap && h[a].tri < h[y].tri)))
            y = a;
    const double cmerge = cos(MERGE_DEG * MS_PI / 180.0);
    for (int k = 0; k < ns; k++) {
        double lb;
        if (so[k].in_face)
            continue;
        if (y >= 0 && se[k] >= 0 &&
            dominated(g, se[k], &so[k], r, &h[y], cmerge, &lb)) {
            pr->left++;
            pr->lb = fmin(pr->lb, lb);
            continue;
        }
        if (nh == MAXHIT)
            return pr->left = 0, find_hits(g, cand, ncand, pl, p, r, h);
        add_hit(g, se[k], p, r, &so[k], h, &nh);
    }
    if (pr->left)
        pr->y_tri = h[y].tri;
    /* beyond MAXHIT with the left-out entries: a face hit they could
     * push out might cover an edge hit of another contact */
    for (int a = 0; pr->left && nh + pr->left > MAXHIT && a < nh; a++)
        if (h[a].face && h[a].gap >= pr->lb)
            return pr->left = 0, find_hits(g, cand, ncand, pl, p, r, h);
    return nh;
}

/* After merge_hits of find_hits_merged's nh0 hits into h[0 .. nh): are
 * these find_hits's merged contacts? Yes when y is among them and, if the
 * left-out entries could have crowded out hits beyond their bound lb, no
 * contact is one of those. */
static int merge_ok(const struct hit *h, int nh, int nh0,
                    const struct pruned *pr)
{
    int y_kept = 0;
    for (int a = 0; a < nh; a++) {
        y_kept |= h[a].face && h[a].tri == pr->y_tri;
        if (nh0 + pr->left > MAXHIT && h[a].gap >= pr->lb)
            return 0;
    }
    return y_kept;
}

/* Is the edge or vertex point q on the border of a triangle that some
 * face hit touches? Then that face already carries the contact. */
static int covered(const struct mesh_grid *g, const struct hit *h, int nh,
                   const double q[3], double tol2)
{
    /* (a slack of 1e-3 tol, far above the plane distance's rounding: a
     * few 1e-17 m in a jar of 0.1 m, against tol = 1e-6 r) */
    const double tol = sqrt(tol2) * (1.0 + 1e-3);
    for (int b = 0; b < nh; b++) {
        if (!h[b].face)
            continue;
        /* q farther than tol from the triangle's plane is farther from
         * the triangle: no closest point needed (the side wall's edges
         * beside a lid's face hit) */
        const struct mtri *t = &g->t[h[b].tri];
        if (h[b].face == 2) { /* a cylinder: q on it, to its vertices' fit */
            const struct mesh_cyl *y = &g->cyl[t->prim];
            if (fabs(mesh_cyl_s(y, q, NULL)) <= tol + y->res * (1.0 + 1e-3))
                return 1;
            continue;
        }
        const double s = vdot(t->n, q) - t->off;
        if (s > tol || s < -tol)
            continue;
        double c[3], d[3];
        mtri_closest(t, q, c);
        for (int k = 0; k < 3; k++)
            d[k] = c[k] - q[k];
        if (vdot(d, d) <= tol2)
            return 1;
    }
    return 0;
}

/* Merged counting: deepest first (insertion sort on gap, ties by
 * triangle); an edge or vertex hit on the border of a face hit's triangle
 * is dropped, and so is a hit within MERGE_DEG of a kept contact. */
static int merge_hits(const struct mesh_grid *g, struct hit *h, int nh,
                      double r)
{
    for (int a = 1; a < nh; a++) {
        struct hit t = h[a];
        int b = a - 1;
        while (b >= 0 &&
               (h[b].gap > t.gap || (h[b].gap == t.gap && h[b].tri > t.tri))) {
            h[b + 1] = h[b];
            b--;
        }
        h[b + 1] = t;
    }
    const double cmerge = cos(MERGE_DEG * MS_PI / 180.0);
    const double tol2 = 1e-12 * r * r;
    char drop[MAXHIT] = {0};
    for (int a = 0; a < nh; a++)
        drop[a] = !h[a].face && covered(g, h, nh, h[a].q, tol2);
    int kept = 0;
    for (int a = 0; a < nh; a++) {
        int same = drop[a];
        for (int b = 0; b < kept && !same; b++)
            same = vdot(h[a].n, h[b].n) > cmerge;
        if (!same)
            h[kept++] = h[a];
    }
    return kept;
}

/* The contacts of the medium at p (jar frame, radius r) with the entries
 * cand[0 .. nc) of its near list into h, their number: for merged counting
 * the merged contacts, deepest first; per triangle, every triangle within
 * r in list order. pl: the entries' planes, or NULL. */
static int mesh_contacts(const struct mesh_grid *g, const int *cand, int nc,
                         const double *pl, const double p[3], double r,
                         struct hit *h)
{
    if (nc <= 0)
        return 0;
    if (g->per_triangle)
        return find_hits(g, cand, nc, pl, p, r, h);
    struct pruned pr;
    int nh = find_hits_merged(g, cand, nc, pl, p, r, h, &pr);
    const int nh0 = nh;
    if (nh > 1)
        nh = merge_hits(g, h, nh, r);
    if (pr.left && !merge_ok(h, nh, nh0, &pr)) {
        /* what was left out may be a contact of its own */
        nh = find_hits(g, cand, nc, pl, p, r, h);
        if (nh > 1)
            nh = merge_hits(g, h, nh, r);
    }
    return nh;
}

/* The slot that contact x continues, else a free one; -1 when all are
 * taken. */
static int pick_slot(const struct mslot *sl, const int *taken,
                     const struct hit *x, int per_triangle)
{
    const double cmatch = cos(MATCH_DEG * MS_PI / 180.0);
    int best = -1;
    double best_c = cmatch;
    for (int s = 0; s < MSLOT; s++) {
        if (taken[s] || !sl[s].w.active)
            continue;
        if (per_triangle) {
            if (sl[s].tri == x->tri)
                return s;
        } else {
            double c = vdot(sl[s].key, x->n);
            if (c > best_c) {
                best_c = c;
                best = s;
            }
        }
    }
    if (best >= 0)
        return best;
    for (int s = 0; s < MSLOT; s++)
        if (!taken[s] && !sl[s].w.active)
            return s;
    return -1;
}

/* Of medium i's near list (*cand, *pl; nc entries), the entries within
 * its plane band (dem_mesh_near.c), copied in list order into bc and
 * bpl, *cand and *pl pointing at them: their number. Every entry left
 * out fails find_hits's plane test, so find_hits finds the same hits in
 * the same order. None when every offset lies beyond one end of the band
 * (an O(1) test of the least and largest); the whole list when the band
 * holds more than MESH_BAND_CAP or there is none. */
static int band_select(const struct dem *d, int i, const int **cand,
                       const double **pl, int nc, int *bc, double *bpl)
{
    double lo, hi;
    const int band = dem_mesh_near_band(d, i, &lo, &hi);
    if (band == 0)
        return nc;
    if (band == 2)
        return 0; /* every entry fails the plane test */
    const double *sr = &d->msr[d->mstart[i]];
    int k = 0;
    for (int e = 0; e < nc; e++) {
        if (sr[e] <= lo || sr[e] >= hi)
            continue;
        if (k == MESH_BAND_CAP)
            return nc;
        bc[k] = (*cand)[e];
        for (int c = 0; c < 4; c++)
            bpl[4 * k + c] = (*pl)[4 * e + c];
        k++;
    }
    *cand = bc;
    *pl = bpl;
    return k;
}

void dem_mesh_walls_of(struct dem *d, int i, struct dem_tally *ta,
                       struct ev_buf *eb, double *uel)
{
    const struct mesh_grid *g = d->p.geom.mesh;
    struct mslot *sl = &d->msl[MSLOT * i];
    struct hit h[MAXHIT];
    const int *cand;
    int nc = dem_mesh_near(d, i, &cand); /* dem_mesh_near.c */
    const int c0 = d->mstart[i];
    const double *pl =
        nc > 0 && cand == &d->mnear[c0] ? &d->mpl[4 * (size_t)c0] : NULL;
    int bc[MESH_BAND_CAP];
    double bpl[4 * MESH_BAND_CAP];
    if (pl && nc >= MESH_BAND_MIN)
        nc = band_select(d, i, &cand, &pl, nc, bc, bpl);
    /* the merged contacts, or per triangle every one */
    int nh = mesh_contacts(g, cand, nc, pl, &d->xj[3 * i], d->r, h);
    if (nh == 0 && !d->mact[i])
        return; /* no contact, none to end: the slots are not read */
    int taken[MSLOT] = {0};
    for (int a = 0; a < nh; a++) {
        int s = pick_slot(sl, taken, &h[a], g->per_triangle);
        if (s < 0)
            continue; /* more contacts than slots: drop the shallowest */
        taken[s] = 1;
        for (int k = 0; k < 3; k++)
            sl[s].key[k] = h[a].n[k];
        sl[s].tri = h[a].tri;
        wall_contact(d, i, &sl[s].w, MS_WALL_MESH, h[a].gap, h[a].n, 0.0, d->f,
                     d->tq, ta, eb, uel);
    }
    int active = 0;
    for (int s = 0; s < MSLOT; s++) {
        if (!taken[s] && sl[s].w.active)
            event_end(d, ta, eb, &sl[s].w.active, sl[s].w.xi, &sl[s].w.ut,
                      &sl[s].w.diss);
        active |= sl[s].w.active != 0;
    }
    d->mact[i] = (unsigned char)active; /* dem_mesh_walls's test (dem_int.h) */
}
