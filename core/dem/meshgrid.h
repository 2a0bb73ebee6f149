/*
 * meshgrid.h — a chamber mesh in the jar frame, indexed by a cell grid
 * (core-internal; docs/meshes.md#speed).
 *
 * The mesh is fixed in the jar frame, so it is transformed and indexed
 * once per run: every triangle is listed in each cell of a uniform grid
 * that lies within `reach` of the triangle's bounding box. A sphere of
 * radius <= reach centred anywhere in a cell can then only touch the
 * triangles of that cell. Cells listing no triangle are classified once,
 * by a flood fill from the grid's border, as outside or inside the jar
 * (the cells a closed surface passes through separate the two, so no
 * 6-connected chain of empty cells crosses it). Each triangle also knows
 * the smooth surface it stands for (corner normals, struct mtri), the
 * same at a shared corner for every triangle of one smooth patch, so that
 * surface is continuous across the patch's edges (dem_mesh.c).
 *
 * Jar frame from the file (docs/meshes.md#the-spec): p = P(s (v - c)),
 * s = chamber.mesh_scale, c = chamber.mesh_center, P the cyclic
 * permutation of the axes that takes the file's axis mesh_axis to z (a
 * rotation, so the winding and the outward normals survive).
 */
#ifndef MILLSIM_MESHGRID_H
#define MILLSIM_MESHGRID_H

#include <stdatomic.h>

#include "millsim/dem/mesh.h"
#include "millsim/dem/millsim.h"
#include "vec.h"

/* A triangle, jar frame (m): corners, outward unit normal n, off = n . a,
 * and for each edge (ab, bc, ca) the unit normal m[k] in the triangle's
 * plane pointing away from it with eo[k] = m[k] . (a point of the edge):
 * m[k] . p - eo[k] > 0 is outside that edge (the cheap test of
 * dem_mesh_walls.c). The fields a step's first tests read (n, off, bulge, sag,
 * m, eo, the flags) come first, so that a triangle the step rejects costs
 * two or three cache lines of its 328 bytes, not five (the corners and
 * the corner normals are read only for the few that pass). */
struct mtri {
    double n[3], off;
    /* bulge bounds how far the smooth surface (vn below) comes in front
     * of the triangle's plane, into the cavity (m; 0 where it is concave,
     * as a jar's wall: there it lies behind the plane; at most
     * MESH_BULGE_MAX r, the most the search allows) */
    double bulge;
    double sag; /* bounds |q + dq - q| over the triangle (m; 0 if flat) */
    double m[3][3], eo[3];
    int smooth; /* 0: flat (vn all n) */
    /* The plane patch (merged counting; mesh_patch.c): the lowest index of
     * the flat coplanar triangles joined to this one edge to edge, -1 if
     * none is (or smooth, or per-triangle counting); bit k of pedge set:
     * edge k (ab, bc, ca) is on the patch's border (no triangle of the
     * patch across it). */
    int patch;
    unsigned char pedge;
    /* The cylinder patch (merged counting; mesh_prim.c): the index in
     * struct mesh_grid's cyl of the connected smooth triangles that lie on
     * one cylinder, -1 if none (flat, or on no cylinder found); then bit k
     * of pedge set: edge k is on that patch's border. (In the padding
     * before a: the record stays 328 bytes.) */
    int prim;
    double a[3], b[3], c[3];
    /* The smooth surface the triangle stands for (merged counting;
     * docs/meshes.md#contacts): the unit normal of that surface at each
     * corner (vn[0] at a, vn[1] at b, vn[2] at c), the angle-weighted mean
     * of the normals of the triangles round the corner within
     * MESH_MERGE_DEG of this one's whose bend from it is below the
     * MESH_SMOOTH_HOP r hop (mesh_smooth_build); smooth is 0 when all three are
     * n (a flat patch, a real corner, or per-triangle counting), and then the
     * triangle is flat. */
    double vn[3][3];
    /* ih[0] = 1 / h_b, ih[1] = 1 / h_c: the reciprocal heights of corners
     * b and c over the edges opposite them (ca and ab), h_b = eo[2] - m[2]
     * . b, h_c = eo[0] - m[0] . c (meshgrid.c), so that q's barycentric
     * coordinates are two dot products and two multiplies (mtri_lam). Read
     * only for smooth triangles, so last (the record is 328 bytes). */
    double ih[2];
    /* A Lipschitz constant over the triangle (1/m) of g(q) = nt / (n . nt),
     * nt the interpolated normal (mesh_smooth.c mesh_smooth_lip): the foot
     * point's fixed-point map p - s g(q) contracts by |s| lip per step
     * (dem_mesh_walls.c smooth_hit). 0 if flat. */
    double lip;
};

/* One smooth surface: neighbouring normals within this (degrees). */
#define MESH_MERGE_DEG 30.0

/* A bend between two facets is part of a smooth surface when the hop it
 * causes, twice its chord's sagitta (mesh_smooth.c: smooth_pair), is
 * below this fraction of the media radius r: the largest overlap the
 * contact law is meant for. Hertz's solution holds while the contact
 * radius a = sqrt(r delta) stays small against r (Johnson, Contact
 * Mechanics, 1985, §4.1), a <= r / 10, so delta <= r / 100; a facet that
 * departs from the surface it stands for by more than that is a shape the
 * contact resolves, and is taken as the flat facet it is (a 64-segment
 * cylinder of 50 mm for 5 mm media: hop 2.4 % of r, flat; 256 segments
 * 0.15 %, smooth). */
#define MESH_SMOOTH_HOP 0.01

/* Phong tessellation's shape factor (Boubekeur & Alexa 2008, Eq. 2):
 * 1/2 puts a triangle's edge between two vertices of a circle onto the
 * circle to second order (its sagitta w theta / 8 at the middle). */
#define MESH_PHONG_ALPHA 0.5

/* The bulge a contact search allows, as a fraction of the media radius:
 * the candidates (r + skin/2 + this) stay within the grid's reach
 * (place.h: MESH_REACH 1.15 r; skin/2 = 0.1 r). */
#define MESH_BULGE_MAX 0.04

/*
 * A cylinder that a patch of smooth triangles lies on (mesh_prim.c;
 * docs/meshes.md#speed): its vertices within res <= MESH_PRIM_POS r of
 * it, its smooth (Phong) surface within MESH_PRIM_SURF r, its corner
 * normals within MESH_PRIM_ANG of the cylinder's. A medium that stays
 * over the patch, away from its border, meets that surface where the
 * cylinder is, so it is measured to the cylinder: one distance and one
 * normal (dem_mesh.c folds such a patch into one entry of its list, as it
 * folds a plane patch into its plane).
 */
struct mesh_cyl {
    double c[3]; /* a point of the axis (m) */
    double a[3]; /* unit axis */
    double R;    /* radius (m) */
    double sgn;  /* +1: the cavity inside it (a jar's wall); -1: outside */
    double res;  /* the largest |rho - R| of its vertices (m) */
    double sag;  /* the largest sag of its triangles (m; struct mtri) */
    int root;    /* the patch's lowest triangle index (its list entry) */
};

/* A cylinder's vertices lie within this times r of it: 1e-5 of a 5 mm
 * medium's radius is 25 nm, ten times a float32 STL's rounding (2 nm at
 * 26 mm) and far below a mill's overlaps (micrometres). */
#define MESH_PRIM_POS 1e-5

/* Its smooth surface (Phong's, at the edge midpoints and the centroid)
 * within this times r of it. Where a medium's list is taken with the
 * patch folded and where not, the wall is the cylinder or that surface:
 * the two differ by at most this, 1 % of the hop the smooth rule admits
 * (MESH_SMOOTH_HOP). It is not 0 on a CAD export: its side strips run
 * the jar's height (26 mm) and a corner normal tipped along them by 1e-5
 * rad (by the fillet's facets round the corner) moves the middle of the
 * strip by 140 nm; the vertices, and so the jar, are on the cylinder. */
#define MESH_PRIM_SURF 1e-4

/* ... and its corner normals by at most this (radians) from the
 * cylinder's: 20 times the scatter of a 4096-segment float32 cylinder's
 * corner normals (5e-5); turning the contact's normal by 1e-3 rad changes
 * its normal force by 5e-7 of itself. */
#define MESH_PRIM_ANG 1e-3

/* The fewest triangles a cylinder patch holds: a smaller one is left to
 * the smooth surface (its fit would rest on too few vertices, and a
 * medium seldom stays over it long enough to gain from the fold). */
#define MESH_PRIM_MIN 16

/* The signed distance of p from cylinder y, > 0 beyond the wall (in the
 * solid), and with n non-NULL the outward unit normal there: rho the
 * distance from the axis, s = sgn (rho - R), n = sgn (radial unit). p is
 * never on the axis where this is asked (the fold needs rho > the most
 * the medium moves: dem_mesh.c). */
static inline double mesh_cyl_s(const struct mesh_cyl *y, const double p[3],
                                double n[3])
{
    double d[3] = {p[0] - y->c[0], p[1] - y->c[1], p[2] - y->c[2]};
    const double ax = vdot(d, y->a);
    for (int k = 0; k < 3; k++)
        d[k] -= ax * y->a[k];
    const double rho = sqrt(vdot(d, d));
    if (n)
        for (int k = 0; k < 3; k++)
            n[k] = y->sgn * d[k] / rho;
    return y->sgn * (rho - y->R);
}

enum { CELL_OUT = 0, CELL_IN = 1, CELL_SURF = 2 };

/* Entries of a cell's list under one chunk box, and the most boxes a grid
 * keeps (24 bytes each). */
#define MESH_CHUNK     16
#define MESH_CHUNK_MAX (2L * 1024 * 1024)

/* Squared distance from p to chunk box b (6 floats: lo, hi): a lower
 * bound of the squared distance from p to every point the box holds. */
static inline double mesh_chunk_dist2(const float *b, const double p[3])
{
    double d2 = 0.0;
    for (int k = 0; k < 3; k++) {
        const double lo = b[k], hi = b[3 + k];
        const double e = p[k] < lo ? lo - p[k] : p[k] > hi ? p[k] - hi : 0.0;
        d2 += e * e;
    }
    return d2;
}

/* A block of a cell's list (mesh_block.c): the entries clist[b .. e) of
 * one plane or cylinder patch, none of them on the patch's border, and
 * the patch covers the part of its plane or cylinder within rho of the
 * cell's centre (so a medium in the cell whose fold needs no more than
 * that folds without its triangles being measured: dem_mesh_candidates;
 * rho < 0: not known to cover any, and a medium farther from the surface
 * than its cut only skips them). dev bounds how far the flat triangles of
 * the patch lie from that plane or cylinder. */
struct mesh_block {
    int b, e;
    int prim; /* >= 0: the cylinder g->cyl[prim]; -1: a plane patch */
    int root; /* the patch's number (its list entry is -1 - root) */
    double rho, dev;
};

struct mesh_grid {
    int nt;
    struct mtri *t;
    double lo[3], hi[3]; /* box of the triangles */
    double half[3];      /* max(|lo|, |hi|) per axis */
    double reach;
    double glo[3], h; /* grid origin, cell side */
    int nc[3];
    int *cstart, *clist; /* CSR: cell c lists clist[cstart[c] .. cstart[c+1]) */
    unsigned char *cls;  /* CELL_* */
    /* Chunk boxes (meshgrid.c chunk_boxes): cell c's list in runs of
     * MESH_CHUNK entries, run j (from cchunk[c]) with the box cbox[6 j ..
     * 6 j + 6) (lo, hi; floats rounded outward) holding every point of its
     * triangles within reach of the cell. NULL when the grid has more
     * runs than MESH_CHUNK_MAX or memory ran out, and until
     * mesh_block_build takes them (then no run is skipped). */
    int *cchunk;
    float *cbox;
    /* The side of a surface cell's far points (mesh_grid_inside_far):
     * points of one cell farther than far (half the cell's diagonal, with
     * a margin) from every triangle all lie on one side of a closed
     * surface, so cside[c] keeps the first answer: 0 not yet known, 1
     * outside, 2 inside. Relaxed atomics: every writer writes the same
     * value. NULL: none kept (out of memory). */
    atomic_uchar *cside;
    double far;
    int per_triangle; /* MS_MESH_PER_TRIANGLE */
    double bulge_max; /* largest t[].bulge (m; mesh_smooth_build) */
    int vshared; /* vertices whose corner normal is taken once (mesh_smooth.c)
                  */
    struct mesh_cyl *cyl; /* the cylinder patches (mesh_prim.c) */
    int ncyl;
    /* Each cell's block (mesh_block.c): cblk[c] indexes blk, -1 none.
     * NULL: no blocks (per-triangle counting, or out of memory). */
    int *cblk;
    struct mesh_block *blk;
    int nblk;
};

/* Jar-frame point of a file point v under chamber c (resolved). */
void mesh_to_jar(const struct ms_chamber *c, const double v[3], double o[3]);

/* Relative slack where a distance bound meets a test's limit: a bound
 * prunes only beyond it, so rounding never decides (meshgrid.c,
 * mesh_list.c). */
#define MESH_GAP_SLACK 1e-9

/* A lower bound of the distance from p to triangle t: sqrt(s^2 + e^2),
 * s the distance to the plane and e the largest distance outside an edge
 * line in the plane (the triangle lies behind each edge line, so the
 * point of the plane nearest p, p's foot, is e or more from it, and
 * Pythagoras adds the two; the larger of s and e alone, the bound this
 * replaced, left a lid fan's slivers round a medium all at the bound s).
 * *inside is set when p projects into the face (then the bound is the
 * distance). */
static inline double mesh_tri_bound(const struct mtri *t, const double p[3],
                                    int *inside)
{
    double s = vdot(t->n, p) - t->off, em = 0.0;
    int in = 1;
    for (int k = 0; k < 3; k++) {
        double e = vdot(t->m[k], p) - t->eo[k];
        if (e > 0.0) {
            in = 0;
            em = e > em ? e : em;
        }
    }
    *inside = in;
    return in ? fabs(s) : sqrt(s * s + em * em);
}

/*
 * The cell lists of grid g (cstart, clist; mesh_list.c) for its ncell
 * cells, its triangles, reach and cells set. 0; -1 out of memory; -2 with
 * msg when they would need more than its limit of entries.
 */
int mesh_list_fill(struct mesh_grid *g, size_t ncell, char *msg, size_t msglen);

/*
 * The grid of the mesh of a resolved chamber c for spheres of radius up
 * to reach (m). NULL with msg on failure (out of memory, or a grid beyond
 * its limits: MS_EINVAL via *err).
 */
struct mesh_grid *mesh_grid_new(const struct ms_chamber *c, double reach,
                                ms_err *err, char *msg, size_t msglen);
void mesh_grid_free(struct mesh_grid *g); /* NULL-safe */

/*
 * The smooth surface of grid g's triangles (struct mtri's vn, smooth,
 * bulge) for media of radius r (m); m is the mesh g was built from (its
 * vertex numbers give the triangles round each vertex). Until it is
 * called every triangle is flat. 0, or -1 out of memory (g unchanged
 * but for some corner normals: free it).
 */
int mesh_smooth_build(struct mesh_grid *g, const struct ms_mesh *m, double r);

/*
 * Every corner normal of grid g (mesh m, media radius r) as its corner
 * alone computes it, with none shared between the corners of a vertex:
 * vn[9 i + 3 k ..] is triangle i's corner k (not per-triangle counting).
 * The reference mesh_smooth_build's shared normals equal bit for bit
 * (tests/core/test_mesh_refine.c). 0, or -1 out of memory.
 */
int mesh_smooth_corners(const struct mesh_grid *g, const struct ms_mesh *m,
                        double r, double *vn);

/*
 * A Lipschitz constant (1/m) over smooth triangle t (its vn, n and ih
 * set) of g(q) = nt / (n . nt), nt = sum lambda_i N_i: struct mtri's lip,
 * which mesh_smooth_build sets. Infinite when a corner normal is 90
 * degrees or more from n.
 */
double mesh_smooth_lip(const struct mtri *t);

/*
 * The plane patches of grid g (struct mtri's patch, pedge; mesh_patch.c),
 * from the edges of mesh m, once the smooth surface is known (a smooth
 * triangle is no part of one). 0, or -1 out of memory (then no triangle
 * is in a patch: the results are the same, only dearer).
 */
int mesh_patch_build(struct mesh_grid *g, const struct ms_mesh *m);

/*
 * The cylinder patches of grid g (struct mtri's prim and pedge, g->cyl;
 * mesh_prim.c), from the edges of mesh m and the smooth surface for media
 * of radius r, once the plane patches are known. 0, or -1 out of memory
 * (then no triangle is in one: the results are the smooth surface's,
 * only dearer).
 */
int mesh_prim_build(struct mesh_grid *g, const struct ms_mesh *m, double r);

/*
 * The blocks of grid g's cell lists (struct mesh_block; mesh_block.c),
 * once its plane and cylinder patches are known: each cell's list is
 * reordered so that a patch's entries are one run where its first was;
 * then the chunk boxes are taken, once, on the lists' final order
 * (mesh_grid_new leaves none; per-triangle contacts: no block, but the
 * boxes). Out of memory: no block (the same triangles listed, only
 * dearer to take).
 */
void mesh_block_build(struct mesh_grid *g);

/* g's blocks forgotten (the lists stay as they are): before building
 * them again once the patches changed (the tests forget the cylinders). */
void mesh_block_free(struct mesh_grid *g);

/* The chunk boxes of g's cell lists (struct mesh_grid's cchunk, cbox;
 * meshgrid.c), taken (again) for the lists' present order. */
void mesh_grid_chunk_boxes(struct mesh_grid *g);

/* The patch triangle t is in: a plane patch's number, a cylinder patch's
 * root (both the lowest triangle index of the patch), or -1. */
static inline int mtri_patch(const struct mesh_grid *g, const struct mtri *t)
{
    return t->patch >= 0 ? t->patch : t->prim >= 0 ? g->cyl[t->prim].root : -1;
}

/* The edges of a mesh (mesh_patch.c): vertex numbers lo < hi, the
 * triangle and its edge k (ab, bc, ca). */
struct mesh_edge {
    int lo, hi;
    int tri, k;
};

/* The 3 nt edges of m's triangles sorted by (lo, hi, tri), malloc'd;
 * NULL out of memory. */
struct mesh_edge *mesh_edges(const struct ms_mesh *m, int nt);

/* Are e[a] and e[a + 1] (of n) the two triangles of a manifold edge (an
 * edge of exactly two triangles)? */
int mesh_edge_pair(const struct mesh_edge *e, size_t n, size_t a);

/* Union-find root of i (path halving). */
int mesh_uf_root(int *up, int i);

/* mesh_grid_new calls since the process started: the count
 * tests/core/test_prepare.c checks (a mesh job builds one grid). */
long mesh_grid_builds(void);

/* Cell of a jar-frame point, -1 outside the grid. */
static inline int mesh_grid_cell(const struct mesh_grid *g, const double p[3])
{
    int q[3];
    for (int k = 0; k < 3; k++) {
        double f = floor((p[k] - g->glo[k]) / g->h);
        if (!(f >= 0.0 && f < (double)g->nc[k]))
            return -1;
        q[k] = (int)f;
    }
    return (q[2] * g->nc[1] + q[1]) * g->nc[0] + q[0];
}

/* Centre of cell c (jar frame). */
static inline void mesh_cell_centre(const struct mesh_grid *g, size_t c,
                                    double cc[3])
{
    const size_t nx = (size_t)g->nc[0], ny = (size_t)g->nc[1];
    const size_t xyz[3] = {c % nx, c / nx % ny, c / (nx * ny)};
    for (int k = 0; k < 3; k++)
        cc[k] = g->glo[k] + ((double)xyz[k] + 0.5) * g->h;
}

/* Closest-point regions of a triangle. */
enum { MT_FACE = 0, MT_EDGE = 1, MT_VERTEX = 2 };

/*
 * Closest point q on triangle t to p and its region (face interior, an
 * edge, a vertex): the Voronoi-region test of Ericson, Real-Time Collision
 * Detection (2005), §5.1.5 ("ClosestPtPointTriangle").
 */
static inline int mtri_closest(const struct mtri *t, const double p[3],
                               double q[3])
{
    double ab[3], ac[3], ap[3], bp[3], cp[3];
    for (int k = 0; k < 3; k++) {
        ab[k] = t->b[k] - t->a[k];
        ac[k] = t->c[k] - t->a[k];
        ap[k] = p[k] - t->a[k];
    }
    double d1 = vdot(ab, ap), d2 = vdot(ac, ap);
    if (d1 <= 0.0 && d2 <= 0.0) {
        for (int k = 0; k < 3; k++)
            q[k] = t->a[k];
        return MT_VERTEX;
    }
    for (int k = 0; k < 3; k++)
        bp[k] = p[k] - t->b[k];
    double d3 = vdot(ab, bp), d4 = vdot(ac, bp);
    if (d3 >= 0.0 && d4 <= d3) {
        for (int k = 0; k < 3; k++)
            q[k] = t->b[k];
        return MT_VERTEX;
    }
    double vc = d1 * d4 - d3 * d2;
    if (vc <= 0.0 && d1 >= 0.0 && d3 <= 0.0) {
        double v = d1 / (d1 - d3);
        for (int k = 0; k < 3; k++)
            q[k] = t->a[k] + v * ab[k];
        return MT_EDGE;
    }
    for (int k = 0; k < 3; k++)
        cp[k] = p[k] - t->c[k];
    double d5 = vdot(ab, cp), d6 = vdot(ac, cp);
    if (d6 >= 0.0 && d5 <= d6) {
        for (int k = 0; k < 3; k++)
            q[k] = t->c[k];
        return MT_VERTEX;
    }
    double vb = d5 * d2 - d1 * d6;
    if (vb <= 0.0 && d2 >= 0.0 && d6 <= 0.0) {
        double w = d2 / (d2 - d6);
        for (int k = 0; k < 3; k++)
            q[k] = t->a[k] + w * ac[k];
        return MT_EDGE;
    }
    double va = d3 * d6 - d5 * d4;
    if (va <= 0.0 && (d4 - d3) >= 0.0 && (d5 - d6) >= 0.0) {
        double w = (d4 - d3) / ((d4 - d3) + (d5 - d6));
        for (int k = 0; k < 3; k++)
            q[k] = t->b[k] + w * (t->c[k] - t->b[k]);
        return MT_EDGE;
    }
    double den = 1.0 / (va + vb + vc);
    double v = vb * den, w = vc * den;
    for (int k = 0; k < 3; k++)
        q[k] = t->a[k] + ab[k] * v + ac[k] * w;
    return MT_FACE;
}

/* The barycentric coordinates lam (at a, b, c) of the point of t's plane
 * nearest q. Each is affine in q and 0 on the edge opposite its corner,
 * 1 at the corner: lam_b = (eo[2] - m[2] . q) / h_b, lam_c = (eo[0] -
 * m[0] . q) / h_c (the distances inside the edge lines ca and ab over the
 * corners' heights: struct mtri's ih), lam_a = 1 - lam_b - lam_c. This is
 * the gradient form lam = g . (q - a) of the usual Gram-matrix solution
 * (Ericson 2005, §3.4, "Barycentric"), with g = -m[2] / h_b and -m[0] /
 * h_c, the same coordinates to rounding (tests/core/test_mesh_refine.c:
 * test_smooth_eval) without a division. */
static inline void mtri_lam(const struct mtri *t, const double q[3],
                            double lam[3])
{
    lam[1] = (t->eo[2] - vdot(t->m[2], q)) * t->ih[0];
    lam[2] = (t->eo[0] - vdot(t->m[0], q)) * t->ih[1];
    lam[0] = 1.0 - lam[1] - lam[2];
}

/* The interpolated normal sum lambda_i N_i of the corner normals at
 * barycentric lam, not normalised (Phong tessellation's normal, Boubekeur
 * & Alexa 2008, before its normalisation): a direction is all the foot
 * point's fixed point needs (dem_mesh_walls.c smooth_hit). */
static inline void mtri_smooth_dir(const struct mtri *t, const double lam[3],
                                   double nt[3])
{
    for (int k = 0; k < 3; k++)
        nt[k] =
            lam[0] * t->vn[0][k] + lam[1] * t->vn[1][k] + lam[2] * t->vn[2][k];
}

/* The smooth surface at point q of triangle t (t->smooth), q's
 * barycentric coordinates lam (mtri_lam): its unit normal ns = the
 * normalised sum lambda_i N_i of the corner normals (one square root, one
 * reciprocal and three multiplies), and the displacement dq of Phong
 * tessellation (Boubekeur & Alexa 2008, Eq. 2): q + dq, dq = alpha sum
 * lambda_i ((v_i - q) . N_i) N_i, lies on the smooth surface (alpha = 1/2:
 * on the circle through the corners, to second order). */
static inline void mtri_smooth_eval(const struct mtri *t, const double q[3],
                                    const double lam[3], double ns[3],
                                    double dq[3])
{
    const double *corner[3] = {t->a, t->b, t->c};
    double h[3];
    for (int i = 0; i < 3; i++) {
        double vq[3];
        for (int k = 0; k < 3; k++)
            vq[k] = corner[i][k] - q[k];
        h[i] = MESH_PHONG_ALPHA * lam[i] * vdot(vq, t->vn[i]);
    }
    mtri_smooth_dir(t, lam, ns);
    for (int k = 0; k < 3; k++)
        dq[k] = h[0] * t->vn[0][k] + h[1] * t->vn[1][k] + h[2] * t->vn[2][k];
    const double il = 1.0 / sqrt(vdot(ns, ns));
    for (int k = 0; k < 3; k++)
        ns[k] *= il;
}

/* mtri_smooth_eval at q, its coordinates from mtri_lam. */
static inline void mtri_smooth_at(const struct mtri *t, const double q[3],
                                  double ns[3], double dq[3])
{
    double lam[3];
    mtri_lam(t, q, lam);
    mtri_smooth_eval(t, q, lam, ns, dq);
}

/* Fixed-point steps to the smooth surface's foot point (mtri_smooth_foot)
 * at most, ... */
#define MESH_SMOOTH_STEPS 4
/* ... or fewer, once the point is provably within this times r of the
 * foot point: the gap is stationary at the foot point, so a foot point
 * off by e changes it by about e^2 / R (R the surface's curvature
 * radius), 1e-8 r for R >= r, and turns the normal by about e / R,
 * 1e-4 rad. */
#define MESH_SMOOTH_TOL 1e-4

/* How mtri_smooth_foot ended. */
enum { FOOT_TOL = 0, FOOT_EDGE = 1, FOOT_STEPS = 2 };

/*
 * The foot point on smooth triangle t of p (signed plane distance s,
 * media radius r): the point q of the face whose interpolated normal
 * passes through p, by fixed-point steps q1 = F(q) = p - s g(q), g = nt /
 * (n . nt) (q on the plane along the normal at q from p; nt = sum
 * lambda_i N_i, whose length does not matter: mtri_smooth_dir), from q
 * (in: the projection p - s n, or any point of the face), while q stays
 * in the face. q's barycentric coordinates are its distances inside two
 * of the edge lines that the in-face test computes anyway (mtri_lam), so
 * a step has one division. The same steps as with the unit normal at
 * each point (the first code's), to rounding.
 *
 * When to stop: F is Lipschitz with kappa = |s| t->lip over the face
 * (mesh_smooth.c mesh_smooth_lip), so for kappa < 1 and the foot point q* in
 * the face a step q1 = F(q) of length d leaves |q - q*| <= d + kappa
 * |q - q*|, i.e. |q1 - q*| <= kappa |q - q*| <= kappa d / (1 - kappa)
 * (the a posteriori bound of a contraction, Banach's fixed-point
 * theorem). Once that is below MESH_SMOOTH_TOL r the steps stop
 * (FOOT_TOL): the foot point to MESH_SMOOTH_TOL r, in one step where the
 * facets are fine (kappa ~ |s| / R, 0.2 for 10 mm media in a 52 mm jar,
 * whose first step moves q ~3e-4 r at 4096 segments; the first code
 * stopped once a step moved it by less than MESH_SMOOTH_TOL r, 1.6 steps
 * on average there against 1.0). A step that would leave the face keeps
 * the last q (FOOT_EDGE: the neighbour holds the foot point); after
 * MESH_SMOOTH_STEPS, FOOT_STEPS. lam: the coordinates of the q returned.
 */
static inline int mtri_smooth_foot(const struct mtri *t, const double p[3],
                                   double s, double r, double q[3],
                                   double lam[3])
{
    mtri_lam(t, q, lam);
    const double kappa = fabs(s) * t->lip;
    /* kappa^2 d^2 < (1 - kappa)^2 (tol r)^2; never for kappa >= 1 */
    const double tol2 = kappa < 1.0
                            ? (1.0 - kappa) * (1.0 - kappa) * MESH_SMOOTH_TOL *
                                  MESH_SMOOTH_TOL * r * r
                            : -1.0;
    const double k2 = kappa * kappa;
    for (int it = 0; it < MESH_SMOOTH_STEPS; it++) {
        double nt[3], q1[3], e[3];
        mtri_smooth_dir(t, lam, nt);
        const double f = s / vdot(t->n, nt);
        for (int k = 0; k < 3; k++)
            q1[k] = p[k] - f * nt[k];
        for (int k = 0; k < 3; k++)
            e[k] = vdot(t->m[k], q1) - t->eo[k];
        if (e[0] > 0.0 || e[1] > 0.0 || e[2] > 0.0)
            return FOOT_EDGE;
        double d2 = 0.0;
        for (int k = 0; k < 3; k++) {
            d2 += (q1[k] - q[k]) * (q1[k] - q[k]);
            q[k] = q1[k];
        }
        lam[1] = -e[2] * t->ih[0]; /* mtri_lam's, from the same dots */
        lam[2] = -e[0] * t->ih[1];
        lam[0] = 1.0 - lam[1] - lam[2];
        if (k2 * d2 < tol2)
            return FOOT_TOL;
    }
    return FOOT_STEPS;
}

/* The lower bounds of the distance from p to triangle t: the plane, then
 * the three edge planes, then the two together (s^2 + e^2, Pythagoras:
 * mesh_tri_bound; with a slack far above rounding, so it drops only
 * what the closest point would). 0 when t lies farther than dist; else 1
 * with *s the signed plane distance. */
static inline int mtri_bounds_pass(const struct mtri *t, const double p[3],
                                   double dist, double *s_out)
{
    double s = vdot(t->n, p) - t->off, em = 0.0;
    if (s <= -dist || s >= dist)
        return 0;
    for (int k = 0; k < 3; k++) {
        double e = vdot(t->m[k], p) - t->eo[k];
        if (e >= dist)
            return 0;
        em = e > em ? e : em;
    }
    *s_out = s;
    return s * s + em * em <= dist * dist * (1.0 + 1e-9);
}

/* Is triangle t within dist of p? Its bounds (mtri_bounds_pass), then the
 * closest point. */
static inline int mtri_within(const struct mtri *t, const double p[3],
                              double dist)
{
    double s;
    if (!mtri_bounds_pass(t, p, dist, &s))
        return 0;
    double q[3], dx[3];
    mtri_closest(t, p, q);
    for (int k = 0; k < 3; k++)
        dx[k] = q[k] - p[k];
    return vdot(dx, dx) < dist * dist;
}

/*
 * Signed gap from p to the jar wall: the distance to the nearest triangle,
 * positive inside the jar, negative outside; a point farther than reach
 * from every triangle gets +-reach (so it is a lower bound of the
 * clearance: all that placement asks). The escape check asks the same
 * question of the same nearest triangle (dem_mesh.c: mesh_escaped), from
 * the candidates' pass.
 */
double mesh_grid_gap(const struct mesh_grid *g, const double p[3]);

/*
 * Is p inside the jar? The sign of mesh_grid_gap where its nearest point
 * is on an edge or a vertex: the parity of a grid-axis ray's crossings up
 * to the first empty cell (meshgrid.c). 0 outside the grid. Exact but for
 * points within about 1e-7 cell sides of the surface.
 */
int mesh_grid_inside(const struct mesh_grid *g, const double p[3]);

/*
 * mesh_grid_inside for a point p of cell c (mesh_grid_cell) that lies
 * farther than g->far from every triangle, answered from the cell's first
 * such point. Two points of one cell on either side of the closed surface
 * have it between them, so one of them is within half their distance of
 * it, at most half the cell's diagonal: points farther than that are on
 * one side (the escape check's media beyond the candidates' cut,
 * dem_mesh.c). The ray is exact for them (they are far from the surface),
 * so the answer is mesh_grid_inside's for every such p.
 */
int mesh_grid_inside_far(const struct mesh_grid *g, int c, const double p[3]);

#endif /* MILLSIM_MESHGRID_H */
