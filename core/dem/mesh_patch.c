/*
 * mesh_patch.c — the plane patches of a mesh (core/dem/meshgrid.h, struct
 * mtri's patch and pedge; docs/meshes.md#speed): the flat
 * triangles joined edge to edge in one plane, such as the fan of slivers
 * that is a lid of the test meshes, or a CAD export's flat face.
 *
 * Why. A medium resting on a lid's fan is within r of hundreds of its
 * slivers at once; each is a hit that merging then drops (dem_mesh.c),
 * since the face the medium projects into carries the contact and every
 * other triangle of the plane is at least as far, in a direction within a
 * few degrees of the plane's normal. A medium whose projection lies inside
 * the patch, farther from its border than it can move before its lists
 * are taken again, can only ever touch the patch in its face: dem_mesh.c
 * then lists the patch once, as its plane.
 *
 * Invariant: a patch holds only flat triangles (mesh_smooth_build has
 * decided), only with merged counting, only triangles whose normals are
 * parallel to 1e-12 and that share an edge of the welded mesh with
 * another of the patch; patch is the lowest triangle index of the patch
 * (so the plane a patch is tested by is fixed by the data); a triangle
 * alone in its plane has patch -1. Geometry only, once per run.
 */
#include "meshgrid.h"

#include <math.h>
#include <stdlib.h>

/* Two triangles' normals parallel within this (sine): one plane. The
 * normals of the slivers of one fan, made from different corners, differ
 * by rounding (1e-16); smooth_pair (mesh_smooth.c) takes the same bound
 * as "no bend". */
#define PATCH_SINE 1e-12

static int edge_cmp(const void *x, const void *y)
{
    const struct mesh_edge *a = x, *b = y;
    if (a->lo != b->lo)
        return a->lo < b->lo ? -1 : 1;
    if (a->hi != b->hi)
        return a->hi < b->hi ? -1 : 1;
    return a->tri < b->tri ? -1 : a->tri > b->tri;
}

struct mesh_edge *mesh_edges(const struct ms_mesh *m, int nt)
{
    struct mesh_edge *e = malloc(3 * (size_t)nt * sizeof *e);
    if (!e)
        return NULL;
    for (int i = 0; i < nt; i++)
        for (int k = 0; k < 3; k++) {
            int v0 = m->tri[3 * i + k], v1 = m->tri[3 * i + (k + 1) % 3];
            struct mesh_edge *x = &e[3 * i + k];
            x->lo = v0 < v1 ? v0 : v1;
            x->hi = v0 < v1 ? v1 : v0;
            x->tri = i;
            x->k = k;
        }
    qsort(e, 3 * (size_t)nt, sizeof *e, edge_cmp);
    return e;
}

int mesh_edge_pair(const struct mesh_edge *e, size_t n, size_t a)
{
    if (a + 1 >= n)
        return 0;
    const struct mesh_edge *x = &e[a], *y = &e[a + 1];
    if (x->lo != y->lo || x->hi != y->hi)
        return 0;
    if (a + 2 < n && e[a + 2].lo == x->lo && e[a + 2].hi == x->hi)
        return 0; /* three or more */
    return !(a > 0 && e[a - 1].lo == x->lo && e[a - 1].hi == x->hi);
}

int mesh_uf_root(int *up, int i)
{
    while (up[i] != i) {
        up[i] = up[up[i]];
        i = up[i];
    }
    return i;
}

/* Can triangles t and u be one plane patch? Both flat, normals parallel
 * and alike (sharing an edge, they are then in one plane). */
static int coplanar(const struct mtri *t, const struct mtri *u)
{
    if (t->smooth || u->smooth || vdot(t->n, u->n) <= 0.0)
        return 0;
    double c[3];
    vcross(t->n, u->n, c);
    return vdot(c, c) < PATCH_SINE * PATCH_SINE;
}

int mesh_patch_build(struct mesh_grid *g, const struct ms_mesh *m)
{
    const int nt = g->nt;
    const size_t ne = 3 * (size_t)nt;
    int rc = -1;
    struct mesh_edge *e = NULL;
    int *up = malloc((size_t)nt * sizeof *up);
    int *size = calloc((size_t)nt, sizeof *size);
    for (int i = 0; i < nt; i++) {
        g->t[i].patch = -1;
        g->t[i].pedge = 7;
    }
    if (!up || !size)
        goto out;
    rc = 0;
    if (g->per_triangle)
        goto out; /* every triangle is its own contact */
    e = mesh_edges(m, nt);
    if (!e) {
        rc = -1;
        goto out;
    }
    for (int i = 0; i < nt; i++)
        up[i] = i;
    /* an edge of exactly two triangles (a manifold edge) joins them when
     * they are one plane; the union keeps the lower index as the root */
    for (size_t a = 0; a + 1 < ne; a++) {
        if (!mesh_edge_pair(e, ne, a))
            continue;
        const struct mesh_edge *x = &e[a], *y = &e[a + 1];
        if (!coplanar(&g->t[x->tri], &g->t[y->tri]))
            continue;
        int rx = mesh_uf_root(up, x->tri), ry = mesh_uf_root(up, y->tri);
        if (rx == ry)
            continue;
        if (rx < ry)
            up[ry] = rx;
        else
            up[rx] = ry;
    }
    for (int i = 0; i < nt; i++)
        size[mesh_uf_root(up, i)]++;
    for (int i = 0; i < nt; i++) {
        int r = mesh_uf_root(up, i);
        g->t[i].patch = size[r] > 1 ? r : -1;
    }
    /* an edge is inside its patch when the triangle across it is of the
     * same patch (a manifold edge, checked as above) */
    for (size_t a = 0; a + 1 < ne; a++) {
        if (!mesh_edge_pair(e, ne, a))
            continue;
        const struct mesh_edge *x = &e[a], *y = &e[a + 1];
        struct mtri *t = &g->t[x->tri], *u = &g->t[y->tri];
        if (t->patch < 0 || t->patch != u->patch)
            continue;
        t->pedge &= (unsigned char)~(1u << x->k);
        u->pedge &= (unsigned char)~(1u << y->k);
    }
out:
    free(e);
    free(up);
    free(size);
    return rc;
}
