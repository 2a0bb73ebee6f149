/*
 * dem_list.c — the DEM engine's neighbour bookkeeping: the cell grid in
 * jar coordinates, the half neighbour list with its carried-over contact
 * history, the renumbering of media in cell order, and the room for the
 * cross-range partner shares that the workers of dem.c gather.
 *
 * Invariants (dem_int.h): rows sorted by partner, j > i; a rebuild keeps
 * the history of every pair still in range (merge of two sorted rows), so
 * a contact never loses its spring and an event is never counted twice;
 * the order of everything built here depends only on the positions,
 * never on timing.
 * Geometry only: no physical formula lives in this file.
 */
#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "dem_int.h"
#include "dem_simd.h"
#include "meshgrid.h"

ms_err dem_list_grid(struct dem *d, const double *xyz)
{
    const struct dem_params *p = &d->p;
    const int n = d->n;
    /* Cell grid over the jar's bounding box plus a margin. The grid is
     * coarsened for huge jars so it never needs more than ~8 cells per
     * medium (correct either way; only the cost changes). */
    double cut = 2.0 * p->radius + d->skin;
    double half[3];
    if (p->geom.mesh) {
        for (int k = 0; k < 3; k++)
            half[k] = p->geom.mesh->half[k];
    } else if (p->walls) {
        half[0] = p->geom.a + p->geom.sx;
        half[1] = p->geom.a;
        half[2] = p->geom.hz;
    } else {
        half[0] = half[1] = half[2] = 0.0;
        for (int i = 0; i < n; i++)
            for (int k = 0; k < 3; k++)
                half[k] = fmax(half[k], fabs(xyz[3 * i + k]));
        for (int k = 0; k < 3; k++)
            half[k] += 1.0; /* free space: 1 m around the start box */
    }
    double cell = cut;
    for (;;) {
        double cells = 1.0;
        for (int k = 0; k < 3; k++)
            cells *= ceil((2.0 * (half[k] + cut)) / cell);
        if (cells <= 8.0 * n + 4096.0)
            break;
        cell *= 1.25;
    }
    d->cell = cell;
    size_t ncell = 1;
    for (int k = 0; k < 3; k++) {
        d->lo[k] = -half[k] - cut;
        d->nc[k] = (int)ceil((2.0 * (half[k] + cut)) / cell);
        if (d->nc[k] < 1)
            d->nc[k] = 1;
        ncell *= (size_t)d->nc[k];
    }
    d->cell_start = calloc(ncell, sizeof(int));
    return d->cell_start ? MS_OK : MS_ENOMEM;
}

static int cell_index(const struct dem *d, const double p[3])
{
    int c[3];
    for (int k = 0; k < 3; k++) {
        int q = (int)floor((p[k] - d->lo[k]) / d->cell);
        c[k] = q < 0 ? 0 : (q >= d->nc[k] ? d->nc[k] - 1 : q);
    }
    return (c[2] * d->nc[1] + c[1]) * d->nc[0] + c[0];
}

static int grow_new(struct dem *d, long need)
{
    if (need <= d->cap_new)
        return 0;
    long cap = d->cap_new ? d->cap_new : 1024;
    while (cap < need)
        cap *= 2;
    struct pair *np = realloc(d->pairs_new, (size_t)cap * sizeof *np);
    if (!np)
        return -1;
    d->pairs_new = np;
    d->cap_new = cap;
    return 0;
}

/* Is any medium outside the chamber by more than half its radius, or not
 * finite? Then the run has blown up. (A mesh chamber's media are checked
 * by dem_mesh_candidates, in its pass over their cells' triangles.) */
static int escaped(const struct dem *d)
{
    for (int i = 0; i < d->n; i++) {
        const double *p = &d->xj[3 * i];
        if (!isfinite(p[0]) || !isfinite(p[1]) || !isfinite(p[2]))
            return 1;
        if (d->p.walls && !d->p.geom.mesh &&
            chamber_min_gap(&d->p.geom, p) < -0.5 * d->r)
            return 1;
    }
    return 0;
}

/* Sort a row of the list by partner index (insertion sort: rows are
 * short, and mostly sorted already). */
static void sort_row(struct pair *row, long len)
{
    for (long a = 1; a < len; a++) {
        struct pair t = row[a];
        long b = a - 1;
        while (b >= 0 && row[b].j > t.j) {
            row[b + 1] = row[b];
            b--;
        }
        row[b + 1] = t;
    }
}

/* Make (pairs, nstart, cap) the list held in the other buffers. */
static void swap_list(struct dem *d, struct pair **pairs, int **nstart,
                      long *cap)
{
    struct pair *tp = d->pairs;
    d->pairs = *pairs;
    *pairs = tp;
    long tc = d->cap;
    d->cap = *cap;
    *cap = tc;
    int *ts = d->nstart;
    d->nstart = *nstart;
    *nstart = ts;
}

/* The old list in the new numbering (inv: old -> new): a counting sort
 * on the new lower index; an entry whose ends swap order moves to the
 * other row and its spring, defined from i to j, changes sign. */
static ms_err renumber_list(struct dem *d)
{
    const int n = d->n;
    if (d->npairs > d->cap_tmp) {
        struct pair *np = realloc(d->pairs_tmp, (size_t)d->npairs * sizeof *np);
        if (!np)
            return MS_ENOMEM;
        d->pairs_tmp = np;
        d->cap_tmp = d->npairs;
    }
    int *cnt = d->nstart_tmp;
    memset(cnt, 0, ((size_t)n + 1) * sizeof *cnt);
    for (int i = 0; i < n; i++)
        for (int e = d->nstart[i]; e < d->nstart[i + 1]; e++) {
            int a = d->inv[i], b = d->inv[d->pairs[e].j];
            cnt[(a < b ? a : b) + 1]++;
        }
    for (int i = 0; i < n; i++)
        cnt[i + 1] += cnt[i];
    /* cnt[r] is now the start of row r; fill with a moving cursor kept in
     * perm (free again: inv holds the mapping). */
    for (int r = 0; r < n; r++)
        d->perm[r] = cnt[r];
    for (int i = 0; i < n; i++)
        for (int e = d->nstart[i]; e < d->nstart[i + 1]; e++) {
            struct pair q = d->pairs[e];
            int a = d->inv[i], b = d->inv[q.j];
            if (a > b) {
                int t = a;
                a = b;
                b = t;
                for (int c = 0; c < 3; c++)
                    q.xi[c] = -q.xi[c];
            }
            q.j = b;
            d->pairs_tmp[d->perm[a]++] = q;
        }
    for (int r = 0; r < n; r++)
        sort_row(&d->pairs_tmp[cnt[r]], cnt[r + 1] - cnt[r]);
    swap_list(d, &d->pairs_tmp, &d->nstart_tmp, &d->cap_tmp);
    return MS_OK;
}

/* The original indices in the new numbering (dem_params.track_ids). Kept
 * out of line: without frames the renumbering runs the same code as
 * before but for one test. */
static __attribute__((noinline)) void permute_ids(struct dem *d)
{
    for (int k = 0; k < d->n; k++)
        d->id_tmp[k] = d->id[d->perm[k]];
    int *t = d->id;
    d->id = d->id_tmp;
    d->id_tmp = t;
}

/*
 * Renumber the media in cell order (the chains of the cell grid), so that
 * neighbours sit close in memory: the force loop then walks the arrays
 * nearly in order and the cost per particle-step stays flat up to large
 * charges. Every per-medium array and wall slot is permuted, and the old
 * neighbour list is renumbered (an entry whose ends swap order moves to the
 * other row and its spring, defined from i to j, changes sign), so the
 * history merge that follows sees the new numbering. Deterministic: the
 * order depends only on the positions.
 */
static ms_err reorder(struct dem *d, size_t ncell)
{
    const int n = d->n;
    int k = 0;
    for (size_t c = 0; c < ncell; c++)
        for (int i = d->cell_start[c]; i >= 0; i = d->cell_next[i])
            d->perm[k++] = i; /* new k <- old i */
    int identity = 1;
    for (k = 0; k < n; k++) {
        d->inv[d->perm[k]] = k;
        if (d->perm[k] != k)
            identity = 0;
    }
    if (identity)
        return MS_OK;
    /* f and tq are not carried: the force stage that follows every
     * rebuild starts them from zero. */
    double **arrays[] = {&d->x, &d->v, &d->w, &d->ve, &d->we, &d->xj};
    for (size_t a = 0; a < sizeof arrays / sizeof arrays[0]; a++) {
        double *src = *arrays[a], *dst = d->scratch;
        for (k = 0; k < n; k++)
            memcpy(&dst[3 * k], &src[3 * d->perm[k]], 3 * sizeof(double));
        *arrays[a] = dst;
        d->scratch = src;
    }
    for (k = 0; k < n; k++)
        memcpy(&d->ws_tmp[NSLOT * k], &d->ws[NSLOT * d->perm[k]],
               NSLOT * sizeof *d->ws);
    struct wslot *tw = d->ws;
    d->ws = d->ws_tmp;
    d->ws_tmp = tw;
    if (d->msl) {
        for (k = 0; k < n; k++)
            memcpy(&d->msl_tmp[MSLOT * k], &d->msl[MSLOT * d->perm[k]],
                   MSLOT * sizeof *d->msl);
        struct mslot *tm = d->msl;
        d->msl = d->msl_tmp;
        d->msl_tmp = tm;
    }
    if (d->id)
        permute_ids(d);
    /* Cell chains in the new numbering. */
    for (size_t c = 0; c < ncell; c++)
        d->cell_start[c] = -1;
    for (int i = n - 1; i >= 0; i--) {
        int c = cell_index(d, &d->xj[3 * i]);
        d->cell_of[i] = c;
        d->cell_next[i] = d->cell_start[c];
        d->cell_start[c] = i;
    }
    return d->pairs ? renumber_list(d) : MS_OK;
}

/*
 * Several workers: room for one pair_out per list entry, so that block
 * w's cross-range shares fit at po[nstart[wlo[w]] ..] (at most one per
 * entry of its rows). An entry of row i is cross-range when its partner
 * j lies beyond the end of the range of i's worker (j > i always, so it
 * then belongs to a later worker); a partner inside the range is summed
 * directly by the force stage and never appears there.
 */
static ms_err reserve_out(struct dem *d)
{
    const long np = d->npairs;
    if (np > d->cap_po) {
        long cap = d->cap_po ? d->cap_po : 1024;
        while (cap < np)
            cap *= 2;
        struct pair_out *po = realloc(d->po, (size_t)cap * sizeof *po);
        if (!po)
            return MS_ENOMEM;
        d->po = po;
        d->cap_po = cap;
    }
    return MS_OK;
}

/*
 * Row i of the new list, appended at pairs_new[*np]: every j > i within
 * the cut-off in the 27 cells around i's, sorted by j, with the contact
 * history of the old row carried over (a merge of two sorted rows).
 */
static ms_err build_row(struct dem *d, int i, double cut2, long *np_io)
{
    long np = *np_io;
    const long start = np;
    int c = d->cell_of[i];
    int cx = c % d->nc[0], cy = (c / d->nc[0]) % d->nc[1],
        cz = c / (d->nc[0] * d->nc[1]);
    const double *xi = &d->xj[3 * i];
    for (int dz = -1; dz <= 1; dz++) {
        int z = cz + dz;
        if (z < 0 || z >= d->nc[2])
            continue;
        for (int dy = -1; dy <= 1; dy++) {
            int y = cy + dy;
            if (y < 0 || y >= d->nc[1])
                continue;
            for (int dx = -1; dx <= 1; dx++) {
                int xx = cx + dx;
                if (xx < 0 || xx >= d->nc[0])
                    continue;
                int cc = (z * d->nc[1] + y) * d->nc[0] + xx;
                for (int j = d->cell_start[cc]; j >= 0; j = d->cell_next[j]) {
                    if (j <= i)
                        continue;
                    const double *xk = &d->xj[3 * j];
                    double a = xk[0] - xi[0], b = xk[1] - xi[1],
                           e = xk[2] - xi[2];
                    if (a * a + b * b + e * e >= cut2)
                        continue;
                    if (grow_new(d, np + 1) != 0)
                        return MS_ENOMEM;
                    struct pair *q = &d->pairs_new[np++];
                    memset(q, 0, sizeof *q);
                    q->j = j;
                }
            }
        }
    }
    struct pair *row = &d->pairs_new[start];
    long len = np - start;
    sort_row(row, len);
    if (d->pairs) {
        long o = d->nstart[i], oe = d->nstart[i + 1], k = 0;
        while (o < oe && k < len) {
            if (d->pairs[o].j < row[k].j) {
                o++;
            } else if (d->pairs[o].j > row[k].j) {
                k++;
            } else {
                row[k] = d->pairs[o];
                o++;
                k++;
            }
        }
    }
    *np_io = np;
    return MS_OK;
}

ms_err dem_list_rebuild(struct dem *d)
{
    const int n = d->n;
    const double cut = 2.0 * d->r + d->skin, cut2 = cut * cut;
    size_t ncell = (size_t)d->nc[0] * (size_t)d->nc[1] * (size_t)d->nc[2];

    if (escaped(d))
        return MS_EUNSTABLE;
    d->rebuilds++;
    for (size_t c = 0; c < ncell; c++)
        d->cell_start[c] = -1;
    /* Insert in reverse so each cell's chain runs in increasing index. */
    for (int i = n - 1; i >= 0; i--) {
        int c = cell_index(d, &d->xj[3 * i]);
        d->cell_of[i] = c;
        d->cell_next[i] = d->cell_start[c];
        d->cell_start[c] = i;
    }
    if (d->p.reorder) {
        ms_err err = reorder(d, ncell);
        if (err != MS_OK)
            return err;
    }
    long np = 0;
    for (int i = 0; i < n; i++) {
        d->nstart_new[i] = (int)np;
        ms_err err = build_row(d, i, cut2, &np);
        if (err != MS_OK)
            return err;
    }
    d->nstart_new[n] = (int)np;
    swap_list(d, &d->pairs_new, &d->nstart_new, &d->cap_new);
    d->npairs = np;
    memcpy(d->xb, d->xj, 3 * (size_t)n * sizeof(double));
    if (d->p.geom.mesh) {
        ms_err err = dem_mesh_candidates(d);
        if (err != MS_OK)
            return err;
    }
    if (d->simd == DEM_SIMD_AVX2 && dem_simd_reserve(d) != 0)
        return MS_ENOMEM;
    if (d->threads > 1)
        return reserve_out(d);
    return MS_OK;
}
