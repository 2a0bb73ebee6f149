/*
 * mesh_prim.c — the cylinder patches of a mesh (core/dem/meshgrid.h,
 * struct mesh_cyl and struct mtri's prim; docs/meshes.md#speed): the
 * connected smooth triangles whose vertices, corner normals and smooth
 * surface lie on one circular cylinder, such as the side of a jar that a
 * CAD program or scripts/mesh_gen.py wrote as thousands of strips.
 *
 * Why. A medium at a fine side wall is within reach of tens of its
 * strips, each of which a step screens and the one it faces is measured
 * to the smooth (Phong) surface by fixed-point steps (dem_mesh_walls.c).
 * Where the vertices lie on one cylinder (to MESH_PRIM_POS r) and that
 * surface is the cylinder to MESH_PRIM_SURF r, the jar the mesh stands
 * for is that cylinder there: a medium that stays over the patch, away
 * from its border, is measured to it (dem_mesh.c lists the patch once and
 * the step measures one distance, as on the analytic jar).
 *
 * How a cylinder is found (geometry only, once per run). From a seed
 * triangle, breadth first over the smooth triangles joined edge to edge
 * across edges that bend by at most WALK_FACTOR times the least bend of
 * the seed's own edges (the walk: a fine surface's facets bend alike, so
 * it stays on the side and does not turn into a fillet or a lid, whose
 * edges bend 10 to 100 times more), the first triangle whose normal turns
 * PARTNER_DEG from the seed's; the two normal lines cross near the axis,
 * along their normals' cross product: a coarse circle. The walk's
 * triangles whose vertices lie within COARSE of that circle give the
 * axis again, as the direction least along their corner normals (the
 * null vector of the normals' scatter: a cylinder's normals are all
 * perpendicular to it), and the circle, as the least-squares circle
 * through their vertices across the axis (Kasa, "A circle fitting
 * procedure and its error analysis", IEEE Trans. Instrum. Meas. 25(1),
 * 1976: linear in the centre and R^2 - |c|^2); again from the walk's
 * triangles within an eighth of the band of the last, down to the tight
 * tolerance. Then, breadth first from
 * the seed again, the triangles that pass the tight test (mtri_on_cyl)
 * are the patch. A seed that finds fewer than MESH_PRIM_MIN (a flat
 * face's smooth strip beside a side, a fillet round an arc: a torus) is
 * left alone, and so are the triangles near its coarse circle as seeds;
 * the seeds' searches visit at most VISIT_BUDGET nt triangles in all.
 *
 * Invariant: only smooth triangles (mesh_smooth_build has decided), only
 * with merged counting; a patch is connected, its root is its lowest
 * triangle index, and the seeds go in index order, so the patches are
 * fixed by the data.
 */
#include "meshgrid.h"

#include <math.h>
#include <stdlib.h>

/* The seed's partner: the first triangle, breadth first, whose normal
 * turns this far from the seed's (degrees); the normal lines of two
 * facets 30 degrees apart cross within 1e-4 R of the axis with a float32
 * mesh's normals (scatter 5e-5 rad); at least PARTNER_MIN. */
#define PARTNER_DEG 30.0
#define PARTNER_MIN 1.0

/* The coarse circle admits vertices within this fraction of its radius
 * (its centroids are inside the chords by the sagitta, 7.5e-5 R at 256
 * segments). */
#define COARSE 1e-3

/* The last band of the refits, times the tight tolerance (MESH_PRIM_POS
 * r). */
#define REFINE 1.0

/* The walk crosses an edge whose facets bend (the sine of the angle
 * between their normals) by at most WALK_FACTOR times the least bend of
 * the seed's edges above BEND_MIN (the strips of one column and the two
 * halves of a quad bend by less: 0, or a float32 mesh's scatter of its
 * normals, 5e-5). A CAD side's diagonal split bends half as much as its
 * columns; a fillet beside it, 50 times more. */
#define WALK_FACTOR 4.0
#define BEND_MIN    1e-4

/* The seeds' searches visit at most this many times nt triangles (a CAD
 * jar's fillets fail as seeds, each after a few dozen). */
#define VISIT_BUDGET 32

struct prim_work {
    struct mesh_grid *g;
    int *nbr;             /* triangle across edge k of t: nbr[3 t + k], or -1 */
    int *queue;           /* a breadth-first search's triangles */
    int *seen;            /* the search that last reached a triangle */
    int stamp;            /* the current search */
    double tol;           /* MESH_PRIM_POS r */
    double surf;          /* MESH_PRIM_SURF r */
    double walk;          /* the walk's largest bend (sine) */
    unsigned char *tried; /* no longer a seed */
    long visits;          /* triangles the searches reached */
};

/* The sine of the bend between t and u. */
static double bend(const struct mtri *t, const struct mtri *u)
{
    double b[3];
    vcross(t->n, u->n, b);
    return sqrt(vdot(b, b));
}

/* The triangles of a circle found so far: axis a, the basis e1, e2 across
 * it, a point o of the axis, radius R, side sgn. */
struct circle {
    double a[3], e1[3], e2[3], o[3], R, sgn;
};

/* e1, e2: a right-handed orthonormal basis across unit a. */
static void basis(struct circle *c)
{
    const double *a = c->a;
    double h[3] = {0, 0, 0};
    h[fabs(a[0]) < 0.6 ? 0 : fabs(a[1]) < 0.6 ? 1 : 2] = 1.0;
    vcross(a, h, c->e1);
    const double l = sqrt(vdot(c->e1, c->e1));
    for (int k = 0; k < 3; k++)
        c->e1[k] /= l;
    vcross(a, c->e1, c->e2);
}

/* The distance from the axis of circle c of point v, and with u non-NULL
 * the radial unit there. */
static double rho_of(const struct circle *c, const double v[3], double u[3])
{
    double d[3] = {v[0] - c->o[0], v[1] - c->o[1], v[2] - c->o[2]};
    const double ax = vdot(d, c->a);
    for (int k = 0; k < 3; k++)
        d[k] -= ax * c->a[k];
    const double rho = sqrt(vdot(d, d));
    if (u)
        for (int k = 0; k < 3; k++)
            u[k] = d[k] / rho;
    return rho;
}

/* Does triangle t lie on circle c's cylinder: its corners within tol of
 * it, its corner normals within MESH_PRIM_ANG of sgn times the radial
 * unit there, and its smooth surface at the edge midpoints and the
 * centroid within surf (the displacement is quadratic in the barycentric
 * coordinates: at a corner it is 0, and between the corners it is as
 * the midpoints say to the next order)? res: the largest corner |rho -
 * R| so far. */
static int mtri_on_cyl(const struct mtri *t, const struct circle *c, double tol,
                       double surf, double *res)
{
    const double *v[3] = {t->a, t->b, t->c};
    const double ang2 = MESH_PRIM_ANG * MESH_PRIM_ANG;
    double worst = 0.0;
    for (int i = 0; i < 3; i++) {
        double u[3], dn[3];
        const double e = fabs(rho_of(c, v[i], u) - c->R);
        if (!(e <= tol))
            return 0;
        worst = fmax(worst, e);
        for (int k = 0; k < 3; k++)
            dn[k] = t->vn[i][k] - c->sgn * u[k];
        if (!(vdot(dn, dn) <= ang2))
            return 0;
    }
    static const double w[4][3] = {{0.5, 0.5, 0.0},
                                   {0.0, 0.5, 0.5},
                                   {0.5, 0.0, 0.5},
                                   {1.0 / 3, 1.0 / 3, 1.0 / 3}};
    for (int j = 0; j < 4; j++) {
        double q[3], ns[3], dq[3];
        for (int k = 0; k < 3; k++)
            q[k] = w[j][0] * v[0][k] + w[j][1] * v[1][k] + w[j][2] * v[2][k];
        mtri_smooth_at(t, q, ns, dq);
        for (int k = 0; k < 3; k++)
            q[k] += dq[k];
        if (!(fabs(rho_of(c, q, NULL) - c->R) <= surf))
            return 0;
    }
    *res = fmax(*res, worst);
    return 1;
}

/* The smooth triangles joined edge to edge to seed s, breadth first, not
 * yet on a cylinder (prim < 0), that accept(t, arg) admits, into
 * w->queue: their number (0 when the seed fails it). walk: only across
 * the edges the walk crosses (w->walk). */
static int grow(struct prim_work *w, int s, int walk,
                int (*accept)(const struct mtri *, void *), void *arg)
{
    struct mesh_grid *g = w->g;
    w->stamp++;
    int head = 0, tail = 0;
    if (!accept(&g->t[s], arg))
        return 0;
    w->queue[tail++] = s;
    w->seen[s] = w->stamp;
    while (head < tail) {
        const int t = w->queue[head++];
        for (int k = 0; k < 3; k++) {
            const int u = w->nbr[3 * t + k];
            if (u < 0 || w->seen[u] == w->stamp || g->t[u].prim >= 0 ||
                (walk && bend(&g->t[t], &g->t[u]) > w->walk))
                continue;
            w->seen[u] = w->stamp;
            if (accept(&g->t[u], arg))
                w->queue[tail++] = u;
        }
    }
    w->visits += tail;
    return tail;
}

/* grow's test for a circle being refined: the corners within band of
 * it. */
struct coarse_arg {
    const struct circle *c;
    double band;
};

static int accept_coarse(const struct mtri *t, void *arg)
{
    const struct coarse_arg *x = arg;
    const double *v[3] = {t->a, t->b, t->c};
    if (!t->smooth)
        return 0;
    for (int i = 0; i < 3; i++)
        if (!(fabs(rho_of(x->c, v[i], NULL) - x->c->R) <= x->band))
            return 0;
    return 1;
}

/* grow's tight test (mtri_on_cyl). */
struct tight_arg {
    const struct circle *c;
    double tol, surf, res;
};

static int accept_tight(const struct mtri *t, void *arg)
{
    struct tight_arg *x = arg;
    return t->smooth && mtri_on_cyl(t, x->c, x->tol, x->surf, &x->res);
}

/* The coarse circle through seed s and partner j: the axis along their
 * normals' cross product, the centre where their normal lines through the
 * centroids cross. 0 when the normals are too close to tell. */
static int coarse_circle(const struct mtri *s, const struct mtri *j,
                         struct circle *c)
{
    vcross(s->n, j->n, c->a);
    const double sn = sqrt(vdot(c->a, c->a));
    if (!(sn >= sin(PARTNER_MIN * MS_PI / 180.0)))
        return 0;
    for (int k = 0; k < 3; k++)
        c->a[k] /= sn;
    basis(c);
    double ps[3], pj[3];
    for (int k = 0; k < 3; k++) {
        ps[k] = (s->a[k] + s->b[k] + s->c[k]) / 3.0;
        pj[k] = (j->a[k] + j->b[k] + j->c[k]) / 3.0;
    }
    /* ps + t1 ns = pj + t2 nj across the axis: 2 x 2, Cramer */
    const double d[2] = {vdot(pj, c->e1) - vdot(ps, c->e1),
                         vdot(pj, c->e2) - vdot(ps, c->e2)};
    const double n1[2] = {vdot(s->n, c->e1), vdot(s->n, c->e2)};
    const double n2[2] = {vdot(j->n, c->e1), vdot(j->n, c->e2)};
    const double det = -n1[0] * n2[1] + n1[1] * n2[0];
    if (det == 0.0)
        return 0;
    const double t1 = (-d[0] * n2[1] + d[1] * n2[0]) / det;
    for (int k = 0; k < 3; k++)
        c->o[k] = ps[k] + t1 * s->n[k];
    c->R = fabs(t1);
    c->sgn = t1 < 0.0 ? 1.0 : -1.0; /* the normal points away: concave */
    return c->R > 0.0;
}

/* The circle refitted to the triangles q[0 .. n): the axis least along
 * their normals, then Kasa's circle through their corners across
 * it (coordinates from the coarse centre, so the sums are of order R^2).
 * 0 when the fit is singular. */
static int refit(const struct mesh_grid *g, const int *q, int n,
                 struct circle *c)
{
    /* the facets' own normals: a chord triangle with an edge along the
     * axis (a generator's strips, a quad split either way) has its
     * normal exactly across it, where the corner normals next to a
     * fillet lean towards the fillet's facets */
    double S[3][3] = {{0}};
    for (int e = 0; e < n; e++)
        for (int a = 0; a < 3; a++)
            for (int b = 0; b < 3; b++)
                S[a][b] += g->t[q[e]].n[a] * g->t[q[e]].n[b];
    /* the null vector of a rank-2 scatter: the largest cross product of
     * two of its rows */
    double best[3] = {0, 0, 0}, bl = 0.0;
    for (int a = 0; a < 3; a++) {
        double x[3];
        vcross(S[a], S[(a + 1) % 3], x);
        const double l = vdot(x, x);
        if (l > bl) {
            bl = l;
            for (int k = 0; k < 3; k++)
                best[k] = x[k];
        }
    }
    if (!(bl > 0.0))
        return 0;
    const double sg = vdot(best, c->a) < 0.0 ? -1.0 : 1.0;
    for (int k = 0; k < 3; k++)
        c->a[k] = sg * best[k] / sqrt(bl);
    basis(c);
    /* Kasa: min sum (x^2 + y^2 + D x + E y + F)^2, the normal equations */
    double A[3][4] = {{0}};
    for (int e = 0; e < n; e++) {
        const struct mtri *t = &g->t[q[e]];
        const double *v[3] = {t->a, t->b, t->c};
        for (int i = 0; i < 3; i++) {
            double d[3];
            for (int k = 0; k < 3; k++)
                d[k] = v[i][k] - c->o[k];
            const double x = vdot(d, c->e1), y = vdot(d, c->e2);
            const double r[3] = {x, y, 1.0}, z = x * x + y * y;
            for (int a = 0; a < 3; a++) {
                for (int b = 0; b < 3; b++)
                    A[a][b] += r[a] * r[b];
                A[a][3] -= r[a] * z;
            }
        }
    }
    /* Gaussian elimination with partial pivoting */
    for (int col = 0; col < 3; col++) {
        int piv = col;
        for (int a = col + 1; a < 3; a++)
            if (fabs(A[a][col]) > fabs(A[piv][col]))
                piv = a;
        if (!(fabs(A[piv][col]) > 0.0))
            return 0;
        for (int b = 0; b < 4; b++) {
            const double x = A[col][b];
            A[col][b] = A[piv][b];
            A[piv][b] = x;
        }
        for (int a = 0; a < 3; a++) {
            if (a == col)
                continue;
            const double f = A[a][col] / A[col][col];
            for (int b = col; b < 4; b++)
                A[a][b] -= f * A[col][b];
        }
    }
    const double D = A[0][3] / A[0][0], E = A[1][3] / A[1][1],
                 F = A[2][3] / A[2][2];
    const double r2 = 0.25 * (D * D + E * E) - F;
    if (!(r2 > 0.0))
        return 0;
    for (int k = 0; k < 3; k++)
        c->o[k] += -0.5 * D * c->e1[k] - 0.5 * E * c->e2[k];
    c->R = sqrt(r2);
    return 1;
}

/* The triangle across each edge that joins two smooth triangles. */
static int join_smooth(struct prim_work *w, const struct ms_mesh *m)
{
    const size_t ne = 3 * (size_t)w->g->nt;
    struct mesh_edge *e = mesh_edges(m, w->g->nt);
    if (!e)
        return -1;
    for (size_t a = 0; a < ne; a++)
        w->nbr[a] = -1;
    for (size_t a = 0; a + 1 < ne; a++) {
        if (!mesh_edge_pair(e, ne, a))
            continue;
        const struct mesh_edge *x = &e[a], *y = &e[a + 1];
        if (!w->g->t[x->tri].smooth || !w->g->t[y->tri].smooth)
            continue;
        w->nbr[3 * x->tri + x->k] = y->tri;
        w->nbr[3 * y->tri + y->k] = x->tri;
    }
    free(e);
    return 0;
}

/* Seed s's partner: the walk's first triangle whose normal turns
 * PARTNER_DEG from s's, else the one turned most; -1 if none. */
static int find_partner(struct prim_work *w, int s)
{
    const struct mesh_grid *g = w->g;
    const double cp = cos(PARTNER_DEG * MS_PI / 180.0);
    double cbest = 1.0;
    int best = -1, head = 0, tail = 0;
    w->stamp++;
    w->queue[tail++] = s;
    w->seen[s] = w->stamp;
    while (head < tail) {
        const int t = w->queue[head++];
        const double cs = vdot(g->t[s].n, g->t[t].n);
        if (t != s && cs < cbest) {
            cbest = cs;
            best = t;
            if (cs <= cp)
                break;
        }
        for (int k = 0; k < 3; k++) {
            const int u = w->nbr[3 * t + k];
            if (u < 0 || w->seen[u] == w->stamp || g->t[u].prim >= 0 ||
                bend(&g->t[t], &g->t[u]) > w->walk)
                continue;
            w->seen[u] = w->stamp;
            w->queue[tail++] = u;
        }
    }
    w->visits += tail;
    return best;
}

/* From seed s by the walk w->walk, the cylinder patch, if one is there
 * (seed_patch). */
static int seed_axis(struct prim_work *w, int s);

static int seed_axis(struct prim_work *w, int s)
{
    struct mesh_grid *g = w->g;
    const int partner = find_partner(w, s);
    struct circle c;
    if (partner < 0 || partner == s ||
        !coarse_circle(&g->t[s], &g->t[partner], &c))
        return 0;
    /* The band narrows as the circle improves: the coarse set holds
     * triangles off the cylinder (a flank's strips near the tangent line,
     * within x^2 / 2R of the circle; a fillet's first facets) that pull
     * the refit by a fraction of the band, so each refit takes only what
     * lies within an eighth of the band before, down to REFINE tolerances
     * (25 um -> 3 um -> 0.4 um -> 0.05 um for 10 mm media). */
    struct coarse_arg ca = {&c, COARSE * c.R};
    int n = grow(w, s, 1, accept_coarse, &ca);
    /* near this circle: no seed of another (a fillet round an arc, a
     * torus, is tried once, not from each of its triangles) */
    for (int e = 0; e < n; e++)
        w->tried[w->queue[e]] = 1;
    for (;;) {
        if (n < MESH_PRIM_MIN || !refit(g, w->queue, n, &c))
            break;
        if (ca.band <= REFINE * w->tol)
            break;
        ca.band = fmax(REFINE * w->tol, ca.band / 8.0);
        n = grow(w, s, 1, accept_coarse, &ca);
    }
    if (n < MESH_PRIM_MIN)
        return 0;
    struct tight_arg ta = {&c, w->tol, w->surf, 0.0};
    n = grow(w, s, 0, accept_tight, &ta);
    if (n < MESH_PRIM_MIN)
        return 0;
    struct mesh_cyl *cy = realloc(g->cyl, ((size_t)g->ncyl + 1) * sizeof *cy);
    if (!cy)
        return -1;
    g->cyl = cy;
    struct mesh_cyl *y = &cy[g->ncyl];
    int root = s;
    y->sag = 0.0;
    for (int e = 0; e < n; e++) {
        g->t[w->queue[e]].prim = g->ncyl;
        root = w->queue[e] < root ? w->queue[e] : root;
        y->sag = fmax(y->sag, g->t[w->queue[e]].sag);
    }
    for (int k = 0; k < 3; k++) {
        y->c[k] = c.o[k];
        y->a[k] = c.a[k];
    }
    y->R = c.R;
    y->sgn = c.sgn;
    y->res = ta.res;
    y->root = root;
    g->ncyl++;
    return 1;
}

/* From seed s, the cylinder patch, if one is there, by the walk of its
 * least bend: its triangles' prim set to g->ncyl, which it then counts.
 * 0 none, 1 one, -1 out of memory. */
static int seed_patch(struct prim_work *w, int s)
{
    const struct mesh_grid *g = w->g;
    double least = INFINITY;
    for (int k = 0; k < 3; k++) {
        const int u = w->nbr[3 * s + k];
        if (u < 0)
            continue;
        const double b = bend(&g->t[s], &g->t[u]);
        if (b >= BEND_MIN)
            least = fmin(least, b);
    }
    if (!isfinite(least))
        return 0; /* no bend: no curvature to follow */
    w->walk = WALK_FACTOR * least;
    return seed_axis(w, s);
}

int mesh_prim_build(struct mesh_grid *g, const struct ms_mesh *m, double r)
{
    const int nt = g->nt;
    for (int i = 0; i < nt; i++)
        g->t[i].prim = -1;
    free(g->cyl);
    g->cyl = NULL;
    g->ncyl = 0;
    if (g->per_triangle)
        return 0; /* every triangle is its own contact */
    int nsmooth = 0;
    for (int i = 0; i < nt; i++)
        nsmooth += g->t[i].smooth != 0;
    if (nsmooth < MESH_PRIM_MIN)
        return 0;
    struct prim_work w = {.g = g,
                          .nbr = malloc(3 * (size_t)nt * sizeof(int)),
                          .queue = malloc((size_t)nt * sizeof(int)),
                          .seen = calloc((size_t)nt, sizeof(int)),
                          .tried = calloc((size_t)nt, 1),
                          .tol = MESH_PRIM_POS * r,
                          .surf = MESH_PRIM_SURF * r};
    int rc = -1;
    if (!w.nbr || !w.queue || !w.seen || !w.tried || join_smooth(&w, m) != 0)
        goto out;
    rc = 0;
    for (int s = 0; s < nt && w.visits < VISIT_BUDGET * (long)nt; s++) {
        if (!g->t[s].smooth || g->t[s].prim >= 0 || w.tried[s])
            continue;
        const int got = seed_patch(&w, s);
        if (got < 0) {
            rc = -1;
            break;
        }
    }
    if (rc != 0) { /* out of memory: no cylinder at all */
        for (int i = 0; i < nt; i++)
            g->t[i].prim = -1;
        free(g->cyl);
        g->cyl = NULL;
        g->ncyl = 0;
        goto out;
    }
    /* a patch's border: the edges with no triangle of it across */
    for (int i = 0; i < nt; i++) {
        struct mtri *t = &g->t[i];
        if (t->prim < 0)
            continue;
        for (int k = 0; k < 3; k++) {
            const int u = w.nbr[3 * i + k];
            if (u >= 0 && g->t[u].prim == t->prim)
                t->pedge &= (unsigned char)~(1u << k);
        }
    }
out:
    free(w.nbr);
    free(w.queue);
    free(w.seen);
    free(w.tried);
    return rc;
}
