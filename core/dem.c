/*
 * dem.c — the DEM engine: contact forces, integration, neighbour lists.
 *
 * Contacts and determinism
 * ------------------------
 * Media–media contacts live in a half neighbour list (CSR, entries i < j
 * sorted by j) built from a cell grid in jar coordinates with a skin; the
 * list is rebuilt when any medium has moved more than half the skin
 * relative to the jar (distances are frame-invariant, so jar-frame
 * displacement bounds every pair's approach). Each list entry owns its
 * contact history: whether the pair touched at the last force pass, the
 * tangential spring xi (lab frame) and its stored energy, and the energy
 * dissipated since the contact began. A rebuild carries the history of
 * every pair still in range over to the new list by a merge of the two
 * sorted rows, so a contact never loses its spring and an event is never
 * counted twice. Media–wall contacts have three fixed slots per medium
 * (side, top lid, bottom lid) with the same history.
 *
 * Each entry and slot is visited by exactly one loop iteration, so with
 * OpenMP the only shared writes are force/torque accumulations, which go
 * to per-thread buffers summed afterwards in thread order, and tallies,
 * kept per thread and summed in thread order. With one thread there are
 * no buffers and no reduction: the result is bit-for-bit reproducible for
 * a seed. With T threads it is reproducible for that T (static schedule).
 *
 * Time integration (velocity Verlet): half kick, drift, forces, half kick.
 * Forces see positions at t_n and the velocity estimate
 * v_n ~ v_{n-1/2} + F_{n-1} dt / 2m (second order), which is also the
 * velocity every work term uses: under velocity Verlet the work of F_n on
 * the kinetic energy is F_n . v_n dt, so dissipation, drive work and
 * dE_kin balance to second order in dt. The tangential spring grows by
 * the actual relative displacement of the contact points, v_{n-1/2} dt.
 *
 * Contact model (DESIGN.md §2; Hertz 1882, Mindlin 1949, as in EDEM's
 * "Hertz–Mindlin (no slip)" and LIGGGHTS' hertz/history):
 *   F_n = 4/3 E* sqrt(R*) d^(3/2) + g_n v_n,   S_n = 2 E* sqrt(R* d)
 *   S_t = 8 G* sqrt(R* d),  F_t = -S_t xi - g_t v_t,  |F_t| <= mu_s F_n
 *   g_{n,t} = -2 sqrt(5/6) beta sqrt(S_{n,t} m*),
 *   beta = ln e / sqrt(ln^2 e + pi^2)
 * The normal force is NOT clamped at zero: the damped force may turn
 * slightly attractive just before separation. That is what makes the
 * restitution coefficient come out as e at every impact speed; clamping it
 * ends the contact early and turns e = 0.47 into ~0.53 (DESIGN.md §2).
 * Rolling friction: EDEM type A, a constant directional torque
 *   tau = -mu_r F_n R_c w_rel / |w_rel|,
 * R_c the distance from the centre to the contact point (EDEM's choice;
 * LIGGGHTS uses R*, half of it for equal spheres), limited so that it
 * cannot reverse w_rel within one step.
 */
#include "dem.h"

#include <float.h>
#include <math.h>
#include <stdlib.h>
#include <string.h>

#ifdef MS_HAVE_OPENMP
#include <omp.h>
#endif

#include "vec.h"

#define SKIN_FRACTION 0.1 /* neighbour skin / diameter */

struct pair {
    int j;
    int active;
    double xi[3];
    double ut;
    double diss;
};

/* What a pair contact does to its partner j, written by the thread that
 * owns i and gathered by the thread that owns j (parallel runs only). */
struct pair_out {
    double f[3];
    double t[3];
};

/* Per-thread scalars, padded to their own cache lines (false sharing). */
#define PAD 8 /* doubles / ints per 64-byte line */

struct tally_slot {
    struct dem_tally t;
    char pad[64];
};

struct wslot {
    int active;
    double xi[3];
    double ut;
    double diss;
};

enum { SLOT_SIDE = 0, SLOT_TOP = 1, SLOT_BOTTOM = 2, NSLOT = 3 };

struct dem {
    struct dem_params p;
    int n;
    double r, m, inertia;
    double cdamp;        /* -2 sqrt(5/6) beta (> 0) */
    double se_factor[2]; /* Eq. 4 without v^2, by contact type */
    double t, t_motion;
    struct mill_pose pose;
    int measuring;

    double *x, *v, *w, *f, *tq, *fo, *tqo;
    double *ve, *we; /* full-step velocity estimates for the force pass */
    double *xj, *xb; /* jar-frame position now / at the last list build */
    struct wslot *ws;

    int *nstart; /* n + 1 */
    struct pair *pairs;
    long npairs, cap;
    struct pair *pairs_new;
    long cap_new;
    int *nstart_new;

    /* cell grid in the jar frame */
    double cell, lo[3];
    int nc[3];
    int *cell_start, *cell_next, *cell_of;

    /* spatial reordering (dem_params.reorder) */
    int *perm, *inv, *nstart_tmp;
    double *scratch;
    struct wslot *ws_tmp;
    struct pair *pairs_tmp;
    long cap_tmp;

    int threads;
    int *need_t;         /* per-thread "rebuild needed" flags */
    struct pair_out *po; /* parallel: per-entry partner forces, cap_po */
    long cap_po;
    int *rstart, *rlist;      /* parallel: entries whose partner is j */
    long cap_rlist;           /* per-thread force + torque buffers, 6 n each */
    double *uel_t;            /* per-thread elastic energy */
    struct tally_slot *tally; /* per thread */
    double elastic;
    double skin;
    long rebuilds;
};

void dem_moduli(double G, double nu, double *e_star, double *g_star)
{
    double E = 2.0 * G * (1.0 + nu);
    *e_star = 1.0 / (2.0 * (1.0 - nu * nu) / E);
    *g_star = 1.0 / (2.0 * (2.0 - nu) / G);
}

int dem_spectrum_bin(double se)
{
    if (!(se > 1e-12))
        return 0;
    int k = (int)floor(5.0 * (log10(se) + 12.0));
    if (k < 0)
        k = 0;
    if (k >= MS_SPECTRUM_BINS)
        k = MS_SPECTRUM_BINS - 1;
    return k;
}

double dem_spectrum_edge(int k)
{
    return pow(10.0, -12.0 + k / 5.0);
}

static void *xcalloc(size_t n, size_t sz)
{
    return calloc(n ? n : 1, sz);
}

void dem_free(struct dem *d)
{
    if (!d)
        return;
    free(d->x);
    free(d->v);
    free(d->w);
    free(d->f);
    free(d->tq);
    free(d->fo);
    free(d->tqo);
    free(d->ve);
    free(d->we);
    free(d->xj);
    free(d->xb);
    free(d->ws);
    free(d->nstart);
    free(d->pairs);
    free(d->pairs_new);
    free(d->nstart_new);
    free(d->cell_start);
    free(d->cell_next);
    free(d->cell_of);
    free(d->po);
    free(d->rstart);
    free(d->rlist);
    free(d->uel_t);
    free(d->need_t);
    free(d->perm);
    free(d->inv);
    free(d->nstart_tmp);
    free(d->scratch);
    free(d->ws_tmp);
    free(d->pairs_tmp);
    free(d->tally);
    free(d);
}

static void update_pose(struct dem *d)
{
    if (d->p.pose)
        d->p.pose(d->p.pose_ctx, d->t - d->t_motion, &d->pose);
    else
        mill_pose_rest(&d->pose);
}

static void jar_coords(const struct dem *d, const double x[3], double o[3])
{
    double q[3] = {x[0] - d->pose.c[0], x[1] - d->pose.c[1],
                   x[2] - d->pose.c[2]};
    vrot_t(d->pose.rot, q, o);
}

struct dem *dem_new(const struct dem_params *p, int n, const double *xyz)
{
    struct dem *d = calloc(1, sizeof *d);
    if (!d)
        return NULL;
    d->p = *p;
    d->n = n;
    d->r = p->radius;
    d->m = p->density * 4.0 / 3.0 * MS_PI * p->radius * p->radius * p->radius;
    d->inertia = 0.4 * d->m * p->radius * p->radius;
    double le = log(p->restitution);
    double beta = le / sqrt(le * le + MS_PI * MS_PI);
    d->cdamp = -2.0 * sqrt(5.0 / 6.0) * beta;
    double one_e2 = 1.0 - p->restitution * p->restitution;
    /* Eq. 4: SE = m1 m2 / (2 (m1 + m2)) v^2 (1 - e^2) */
    d->se_factor[DEM_MEDIA_MEDIA] = 0.25 * d->m * one_e2;
    d->se_factor[DEM_MEDIA_WALL] =
        p->wall_mass > 0.0
            ? d->m * p->wall_mass / (2.0 * (d->m + p->wall_mass)) * one_e2
            : 0.5 * d->m * one_e2;
    d->skin = SKIN_FRACTION * 2.0 * p->radius;
    d->threads = p->threads > 0 ? p->threads : 1;
#ifndef MS_HAVE_OPENMP
    d->threads = 1;
#endif
    size_t n3 = 3 * (size_t)n;
    d->x = xcalloc(n3, sizeof(double));
    d->v = xcalloc(n3, sizeof(double));
    d->w = xcalloc(n3, sizeof(double));
    d->f = xcalloc(n3, sizeof(double));
    d->tq = xcalloc(n3, sizeof(double));
    d->fo = xcalloc(n3, sizeof(double));
    d->tqo = xcalloc(n3, sizeof(double));
    d->ve = xcalloc(n3, sizeof(double));
    d->we = xcalloc(n3, sizeof(double));
    d->xj = xcalloc(n3, sizeof(double));
    d->xb = xcalloc(n3, sizeof(double));
    d->ws = xcalloc((size_t)n * NSLOT, sizeof *d->ws);
    d->nstart = xcalloc((size_t)n + 1, sizeof(int));
    d->nstart_new = xcalloc((size_t)n + 1, sizeof(int));
    d->cell_next = xcalloc((size_t)n, sizeof(int));
    d->cell_of = xcalloc((size_t)n, sizeof(int));
    d->tally = xcalloc((size_t)d->threads, sizeof *d->tally);
    d->uel_t = xcalloc((size_t)d->threads * PAD, sizeof(double));
    d->need_t = xcalloc((size_t)d->threads * PAD, sizeof(int));
    if (p->reorder) {
        d->perm = xcalloc((size_t)n, sizeof(int));
        d->inv = xcalloc((size_t)n, sizeof(int));
        d->nstart_tmp = xcalloc((size_t)n + 1, sizeof(int));
        d->scratch = xcalloc(n3, sizeof(double));
        d->ws_tmp = xcalloc((size_t)n * NSLOT, sizeof *d->ws_tmp);
        if (!d->perm || !d->inv || !d->nstart_tmp || !d->scratch ||
            !d->ws_tmp) {
            dem_free(d);
            return NULL;
        }
    }
    if (d->threads > 1)
        d->rstart = xcalloc((size_t)n + 1, sizeof(int));
    if (!d->x || !d->v || !d->w || !d->f || !d->tq || !d->fo || !d->tqo ||
        !d->ve || !d->we || !d->xj || !d->xb || !d->ws || !d->nstart ||
        !d->nstart_new || !d->cell_next || !d->cell_of || !d->tally ||
        !d->uel_t || !d->need_t || (d->threads > 1 && !d->rstart)) {
        dem_free(d);
        return NULL;
    }
    memcpy(d->x, xyz, n3 * sizeof(double));

    /* Cell grid over the jar's bounding box plus a margin. The grid is
     * coarsened for huge jars so it never needs more than ~8 cells per
     * medium (correct either way; only the cost changes). */
    double cut = 2.0 * p->radius + d->skin;
    double half[3];
    if (p->walls) {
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
    d->cell_start = xcalloc(ncell, sizeof(int));
    if (!d->cell_start) {
        dem_free(d);
        return NULL;
    }
    d->t = 0.0;
    d->t_motion = 0.0;
    update_pose(d);
    return d;
}

void dem_set_velocity(struct dem *d, int i, const double v[3],
                      const double w[3])
{
    for (int k = 0; k < 3; k++) {
        d->v[3 * i + k] = v[k];
        d->w[3 * i + k] = w[k];
    }
}

void dem_set_motion_start(struct dem *d, double t)
{
    d->t_motion = t;
}

void dem_set_measuring(struct dem *d, int on)
{
    d->measuring = on;
}

void dem_take_tally(struct dem *d, struct dem_tally *out)
{
    memset(out, 0, sizeof *out);
    for (int t = 0; t < d->threads; t++) {
        struct dem_tally *s = &d->tally[t].t;
        for (int k = 0; k < 2; k++) {
            out->events[k] += s->events[k];
            out->se_sum[k] += s->se_sum[k];
        }
        for (int k = 0; k < MS_SPECTRUM_BINS; k++)
            out->hist[k] += s->hist[k];
        out->dissipated_j += s->dissipated_j;
        out->drive_j += s->drive_j;
        out->completed += s->completed;
        out->completed_diss_j += s->completed_diss_j;
        memset(s, 0, sizeof *s);
    }
}

double dem_time(const struct dem *d)
{
    return d->t;
}

int dem_count(const struct dem *d)
{
    return d->n;
}

const double *dem_positions(const struct dem *d)
{
    return d->x;
}

const double *dem_velocities(const struct dem *d)
{
    return d->v;
}

const double *dem_spins(const struct dem *d)
{
    return d->w;
}

double dem_media_mass(const struct dem *d)
{
    return d->m;
}

long dem_rebuilds(const struct dem *d)
{
    return d->rebuilds;
}

double dem_kinetic(const struct dem *d)
{
    double kt = 0.0, kr = 0.0;
    for (size_t k = 0; k < 3 * (size_t)d->n; k++) {
        kt += d->v[k] * d->v[k];
        kr += d->w[k] * d->w[k];
    }
    return 0.5 * d->m * kt + 0.5 * d->inertia * kr;
}

double dem_potential(const struct dem *d)
{
    double s = 0.0;
    for (int i = 0; i < d->n; i++)
        s -= vdot(d->p.gravity, &d->x[3 * i]);
    return d->m * s;
}

double dem_elastic(const struct dem *d)
{
    return d->elastic;
}

/* ------------------------------------------------------ neighbour list */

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
 * finite? Then the run has blown up. */
static int escaped(const struct dem *d)
{
    for (int i = 0; i < d->n; i++) {
        const double *p = &d->xj[3 * i];
        if (!isfinite(p[0]) || !isfinite(p[1]) || !isfinite(p[2]))
            return 1;
        if (d->p.walls && chamber_min_gap(&d->p.geom, p) < -0.5 * d->r)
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
    double **arrays[] = {&d->x,  &d->v,   &d->w,  &d->f,  &d->tq,
                         &d->fo, &d->tqo, &d->ve, &d->we, &d->xj};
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
    /* Cell chains in the new numbering. */
    for (size_t c = 0; c < ncell; c++)
        d->cell_start[c] = -1;
    for (int i = n - 1; i >= 0; i--) {
        int c = cell_index(d, &d->xj[3 * i]);
        d->cell_of[i] = c;
        d->cell_next[i] = d->cell_start[c];
        d->cell_start[c] = i;
    }
    if (!d->pairs)
        return MS_OK;
    /* Renumber the old list: counting sort on the new lower index. */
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

/* Parallel runs: for every medium j the list entries whose partner it is
 * (CSR, in entry order), and room for one pair_out per entry. */
static ms_err build_reverse(struct dem *d)
{
    const int n = d->n;
    const long np = d->npairs;
    if (np > d->cap_po) {
        long cap = d->cap_po ? d->cap_po : 1024;
        while (cap < np)
            cap *= 2;
        struct pair_out *po = realloc(d->po, (size_t)cap * sizeof *po);
        int *rl = realloc(d->rlist, (size_t)cap * sizeof *rl);
        if (po)
            d->po = po;
        if (rl)
            d->rlist = rl;
        if (!po || !rl)
            return MS_ENOMEM;
        d->cap_po = cap;
    }
    int *rs = d->rstart;
    memset(rs, 0, ((size_t)n + 1) * sizeof *rs);
    for (long e = 0; e < np; e++)
        rs[d->pairs[e].j + 1]++;
    for (int j = 0; j < n; j++)
        rs[j + 1] += rs[j];
    /* fill with a cursor per row: perm is free scratch only with reorder,
     * so use the cell_next array (rebuilt at every rebuild anyway) */
    int *cur = d->cell_next;
    for (int j = 0; j < n; j++)
        cur[j] = rs[j];
    for (long e = 0; e < np; e++)
        d->rlist[cur[d->pairs[e].j]++] = (int)e;
    return MS_OK;
}

static ms_err rebuild(struct dem *d)
{
    const int n = d->n;
    const double cut = 2.0 * d->r + d->skin, cut2 = cut * cut;
    size_t ncell = (size_t)d->nc[0] * d->nc[1] * d->nc[2];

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
                    for (int j = d->cell_start[cc]; j >= 0;
                         j = d->cell_next[j]) {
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
        struct pair *row = &d->pairs_new[d->nstart_new[i]];
        long len = np - d->nstart_new[i];
        sort_row(row, len);
        /* Carry the contact history of the old row over (both sorted). */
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
    }
    d->nstart_new[n] = (int)np;
    swap_list(d, &d->pairs_new, &d->nstart_new, &d->cap_new);
    d->npairs = np;
    memcpy(d->xb, d->xj, 3 * (size_t)n * sizeof(double));
    if (d->threads > 1)
        return build_reverse(d);
    return MS_OK;
}

/* ------------------------------------------------------- contact force */

struct contact_out {
    double f[3];     /* force on medium i */
    double troll[3]; /* rolling torque on medium i */
    double fn;       /* normal force (positive = repulsive) */
    double diss;     /* energy dissipated this step */
    double uel;      /* energy stored in the springs */
};

/*
 * One contact (DESIGN.md §2). n: unit normal from the centre of i towards
 * the partner; delta: overlap > 0; rc: centre-to-contact distance of i;
 * vh / ve: relative velocity of the contact points (i minus partner) at
 * the half step / estimated at the full step; wr: relative spin (estimate);
 * inv_i: sum of inverse moments of inertia (rolling-torque limiter).
 */
static inline void contact_force(const struct dem *d, const double n[3],
                                 double delta, double rstar, double mstar,
                                 double rc, const double vh[3],
                                 const double ve[3], const double wr[3],
                                 double inv_i, double xi[3], double *ut,
                                 struct contact_out *o)
{
    const double dt = d->p.dt;
    const double sq = sqrt(rstar * delta);
    const double sn = 2.0 * d->p.e_star * sq;                  /* S_n */
    const double fel = (4.0 / 3.0) * d->p.e_star * sq * delta; /* Hertz */
    const double gn = d->cdamp * sqrt(sn * mstar);
    const double vn = vdot(ve, n); /* > 0: approaching */
    const double fn = fel + gn * vn;

    /* Tangential spring: rotate the history into the current tangent
     * plane (keeping its length), then add this step's displacement. */
    double xn = vdot(xi, n);
    double l0 = vdot(xi, xi);
    for (int k = 0; k < 3; k++)
        xi[k] -= xn * n[k];
    double l1 = vdot(xi, xi);
    if (l1 > 0.0 && l0 > l1) {
        double s = sqrt(l0 / l1);
        for (int k = 0; k < 3; k++)
            xi[k] *= s;
    }
    double vhn = vdot(vh, n);
    double vte[3];
    for (int k = 0; k < 3; k++) {
        xi[k] += (vh[k] - vhn * n[k]) * dt;
        vte[k] = ve[k] - vn * n[k];
    }
    const double st = 8.0 * d->p.g_star * sq; /* S_t */
    const double gt = d->cdamp * sqrt(st * mstar);
    double ft[3];
    for (int k = 0; k < 3; k++)
        ft[k] = -st * xi[k] - gt * vte[k];
    double cap = d->p.mu_s * (fn > 0.0 ? fn : 0.0);
    double ft2 = vdot(ft, ft);
    if (ft2 > cap * cap) {
        /* Coulomb: sliding. The force is capped and the spring keeps only
         * the elastic stretch that carries it (no damping while sliding),
         * so the spring's stored energy stays physical. */
        double s = ft2 > 0.0 ? cap / sqrt(ft2) : 0.0;
        for (int k = 0; k < 3; k++) {
            ft[k] *= s;
            xi[k] = -ft[k] / st;
        }
    }
    double ut_new = 0.5 * st * vdot(xi, xi);
    double diss = gn * vn * vn * dt                      /* normal damping */
                  - vdot(ft, vte) * dt - (ut_new - *ut); /* tangential */
    *ut = ut_new;

    for (int k = 0; k < 3; k++) {
        o->f[k] = -fn * n[k] + ft[k];
        o->troll[k] = 0.0;
    }
    /* Rolling resistance (EDEM type A) with the no-reversal limit. */
    double wr2 = vdot(wr, wr);
    if (d->p.mu_r > 0.0 && wr2 > 0.0 && fn > 0.0) {
        double wm = sqrt(wr2);
        double tm = d->p.mu_r * fn * rc;
        double tmax = wm / (dt * inv_i);
        if (tm > tmax)
            tm = tmax;
        for (int k = 0; k < 3; k++)
            o->troll[k] = -tm * wr[k] / wm;
        diss += tm * wm * dt;
    }
    o->fn = fn;
    o->diss = diss;
    o->uel = 0.4 * fel * delta + ut_new; /* (8/15) E* sqrt(R*) d^(5/2) */
}

/* ----------------------------------------------------------- the loop */

static inline void add3(double *a, const double b[3])
{
    a[0] += b[0];
    a[1] += b[1];
    a[2] += b[2];
}

static inline void event_begin(const struct dem *d, struct dem_tally *ta,
                               int type, double vn)
{
    if (!d->measuring)
        return;
    double v = vn > 0.0 ? vn : 0.0;
    double se = d->se_factor[type] * v * v; /* Eq. 4 */
    ta->events[type]++;
    ta->se_sum[type] += se;
    ta->hist[dem_spectrum_bin(se)]++;
}

/* A contact ends: whatever its tangential spring still holds is lost to
 * the system (dissipated), then the history is cleared. */
static inline void event_end(const struct dem *d, struct dem_tally *ta,
                             int *active, double xi[3], double *ut,
                             double *diss)
{
    *diss += *ut;
    if (d->measuring) {
        ta->dissipated_j += *ut;
        ta->completed++;
        ta->completed_diss_j += *diss;
    }
    *active = 0;
    xi[0] = xi[1] = xi[2] = 0.0;
    *ut = 0.0;
    *diss = 0.0;
}

/* Wall contacts of medium i, slot s, with the gap along the outward jar
 * normal nj and wall curvature radius rw (0 = flat). */
static inline void wall_contact(const struct dem *d, int i, int s, double gap,
                                const double nj[3], double rw, double *f,
                                double *tq, struct dem_tally *ta, double *uel)
{
    struct wslot *w = &d->ws[NSLOT * i + s];
    double delta = d->r - gap;
    if (delta <= 0.0) {
        if (w->active)
            event_end(d, ta, &w->active, w->xi, &w->ut, &w->diss);
        return;
    }
    double n[3];
    vrot(d->pose.rot, nj, n);
    /* 1/R* = 1/r - 1/R_wall for a concave wall (DESIGN.md §2). */
    double rstar = rw > 0.0 ? d->r * rw / (rw - d->r) : d->r;
    double rc = d->r - delta;
    const double *x = &d->x[3 * i];
    double cp[3], rel[3], wv[3], vw[3];
    for (int k = 0; k < 3; k++) {
        cp[k] = x[k] + rc * n[k];
        rel[k] = cp[k] - d->pose.c[k];
    }
    vcross(d->pose.w, rel, wv);
    for (int k = 0; k < 3; k++)
        vw[k] = d->pose.v[k] + wv[k]; /* wall velocity at the contact */
    double arm[3] = {rc * n[0], rc * n[1], rc * n[2]};
    double a1[3], a2[3], vh[3], ve[3], wr[3];
    vcross(&d->w[3 * i], arm, a1);
    vcross(&d->we[3 * i], arm, a2);
    for (int k = 0; k < 3; k++) {
        vh[k] = d->v[3 * i + k] + a1[k] - vw[k];
        ve[k] = d->ve[3 * i + k] + a2[k] - vw[k];
        wr[k] = d->we[3 * i + k] - d->pose.w[k];
    }
    struct contact_out o;
    contact_force(d, n, delta, rstar, d->m, rc, vh, ve, wr, 1.0 / d->inertia,
                  w->xi, &w->ut, &o);
    if (!w->active) {
        w->active = 1;
        event_begin(d, ta, DEM_MEDIA_WALL, vdot(ve, n));
    }
    w->diss += o.diss;
    add3(&f[3 * i], o.f);
    double ft[3] = {o.f[0] + o.fn * n[0], o.f[1] + o.fn * n[1],
                    o.f[2] + o.fn * n[2]};
    double tc[3];
    vcross(arm, ft, tc);
    add3(&tq[3 * i], tc);
    add3(&tq[3 * i], o.troll);
    if (d->measuring) {
        ta->dissipated_j += o.diss;
        /* Power of the wall: F . v_wall(c) + tau_roll . w_wall. */
        ta->drive_j += (vdot(o.f, vw) + vdot(o.troll, d->pose.w)) * d->p.dt;
    }
    *uel += o.uel;
}

/*
 * Forces of media i0..i1-1: their wall contacts and their rows of the half
 * list. Forces on i go to f/tq. The partner j's share goes to f/tq too when
 * po is NULL (serial), or into po[entry] for j's owner to gather.
 */
static void force_range(struct dem *d, int i0, int i1, double *f, double *tq,
                        struct pair_out *po, struct dem_tally *ta,
                        double *uel_out)
{
    const double r = d->r, two_r = 2.0 * r, tr2 = two_r * two_r;
    const double rstar = 0.5 * r, mstar = 0.5 * d->m;
    const double inv2 = 2.0 / d->inertia;
    double uel = 0.0;
    for (int i = i0; i < i1; i++) {
        const double *xi = &d->x[3 * i];
        if (d->p.walls) {
            double nj[3], rw;
            const double *pj = &d->xj[3 * i];
            double gs = chamber_side(&d->p.geom, pj, nj, &rw);
            if (gs < r || d->ws[NSLOT * i + SLOT_SIDE].active)
                wall_contact(d, i, SLOT_SIDE, gs, nj, rw, f, tq, ta, &uel);
            static const double up[3] = {0, 0, 1}, dn[3] = {0, 0, -1};
            double gt = d->p.geom.hz - pj[2], gb = d->p.geom.hz + pj[2];
            if (gt < r || d->ws[NSLOT * i + SLOT_TOP].active)
                wall_contact(d, i, SLOT_TOP, gt, up, 0.0, f, tq, ta, &uel);
            if (gb < r || d->ws[NSLOT * i + SLOT_BOTTOM].active)
                wall_contact(d, i, SLOT_BOTTOM, gb, dn, 0.0, f, tq, ta, &uel);
        }
        for (int e = d->nstart[i]; e < d->nstart[i + 1]; e++) {
            struct pair *q = &d->pairs[e];
            const int j = q->j;
            const double *xk = &d->x[3 * j];
            double dx[3] = {xk[0] - xi[0], xk[1] - xi[1], xk[2] - xi[2]};
            double dist2 = vdot(dx, dx);
            if (dist2 >= tr2) {
                if (q->active)
                    event_end(d, ta, &q->active, q->xi, &q->ut, &q->diss);
                continue;
            }
            double dist = sqrt(dist2);
            double n[3] = {dx[0] / dist, dx[1] / dist, dx[2] / dist};
            double delta = two_r - dist;
            double rc = r - 0.5 * delta;
            double arm[3] = {rc * n[0], rc * n[1], rc * n[2]};
            double ws[3], wes[3], a1[3], a2[3], vh[3], ve[3], wr[3];
            for (int k = 0; k < 3; k++) {
                ws[k] = d->w[3 * i + k] + d->w[3 * j + k];
                wes[k] = d->we[3 * i + k] + d->we[3 * j + k];
            }
            vcross(ws, arm, a1);
            vcross(wes, arm, a2);
            for (int k = 0; k < 3; k++) {
                vh[k] = d->v[3 * i + k] - d->v[3 * j + k] + a1[k];
                ve[k] = d->ve[3 * i + k] - d->ve[3 * j + k] + a2[k];
                wr[k] = d->we[3 * i + k] - d->we[3 * j + k];
            }
            struct contact_out o;
            contact_force(d, n, delta, rstar, mstar, rc, vh, ve, wr, inv2,
                          q->xi, &q->ut, &o);
            if (!q->active) {
                q->active = 1;
                event_begin(d, ta, DEM_MEDIA_MEDIA, vdot(ve, n));
            }
            q->diss += o.diss;
            double ft[3] = {o.f[0] + o.fn * n[0], o.f[1] + o.fn * n[1],
                            o.f[2] + o.fn * n[2]};
            double tc[3];
            vcross(arm, ft, tc);
            double *fi = &f[3 * i], *ti = &tq[3 * i];
            for (int k = 0; k < 3; k++) {
                fi[k] += o.f[k];
                ti[k] += tc[k] + o.troll[k];
            }
            if (po) {
                for (int k = 0; k < 3; k++) {
                    po[e].f[k] = -o.f[k];
                    po[e].t[k] = tc[k] - o.troll[k];
                }
            } else {
                double *fj = &f[3 * j], *tj = &tq[3 * j];
                for (int k = 0; k < 3; k++) {
                    fj[k] -= o.f[k];
                    tj[k] += tc[k] - o.troll[k];
                }
            }
            if (d->measuring)
                ta->dissipated_j += o.diss;
            uel += o.uel;
        }
    }
    *uel_out = uel;
}

/* Forces and torques at the current positions. */
static void force_pass(struct dem *d)
{
    const int n = d->n;
    const size_t n3 = 3 * (size_t)n;
    const double h = 0.5 * d->p.dt;
    /* Keep last pass's forces for the velocity estimate. */
    double *t1 = d->fo;
    d->fo = d->f;
    d->f = t1;
    t1 = d->tqo;
    d->tqo = d->tq;
    d->tq = t1;
    const double hm = h / d->m, hi = h / d->inertia;
    for (size_t k = 0; k < n3; k++) {
        d->ve[k] = d->v[k] + d->fo[k] * hm;
        d->we[k] = d->w[k] + d->tqo[k] * hi;
    }
    /* Serial: the single-thread step loop, and the first pass of any run
     * (dem_prime); with T > 1 threads the passes of step_parallel follow. */
    memset(d->f, 0, n3 * sizeof(double));
    memset(d->tq, 0, n3 * sizeof(double));
    for (int t = 0; t < d->threads; t++)
        d->uel_t[t * PAD] = 0.0;
    force_range(d, 0, n, d->f, d->tq, NULL, &d->tally[0].t, &d->uel_t[0]);
    double uel = 0.0;
    for (int t = 0; t < d->threads; t++)
        uel += d->uel_t[t * PAD];
    d->elastic = uel;
    const double mg[3] = {d->m * d->p.gravity[0], d->m * d->p.gravity[1],
                          d->m * d->p.gravity[2]};
    for (int i = 0; i < n; i++)
        add3(&d->f[3 * i], mg);
}

static ms_err update_jar_frame(struct dem *d)
{
    const double lim = 0.25 * d->skin * d->skin; /* (skin/2)^2 */
    int need = d->pairs == NULL;
    for (int i = 0; i < d->n; i++) {
        double *p = &d->xj[3 * i];
        jar_coords(d, &d->x[3 * i], p);
        const double *b = &d->xb[3 * i];
        double a = p[0] - b[0], c = p[1] - b[1], e = p[2] - b[2];
        if (!(a * a + c * c + e * e <= lim)) /* NaN rebuilds too */
            need = 1;
    }
    return need ? rebuild(d) : MS_OK;
}

ms_err dem_prime(struct dem *d)
{
    update_pose(d);
    ms_err err = update_jar_frame(d);
    if (err != MS_OK)
        return err;
    /* The velocity estimate uses the last forces: none yet. */
    memset(d->f, 0, 3 * (size_t)d->n * sizeof(double));
    memset(d->tq, 0, 3 * (size_t)d->n * sizeof(double));
    force_pass(d);
    return MS_OK;
}

#ifdef MS_HAVE_OPENMP
/*
 * The step loop with T > 1 threads, inside one parallel region so that a
 * step costs two barriers, not a fork and join. Each thread owns a fixed
 * contiguous range of media. A pair's force is computed once, by the owner
 * of i (the lower index); i's share is added at once, j's share is left in
 * the entry's pair_out and gathered by j's owner through the reverse list.
 * Nothing is reduced over per-thread buffers, so the only memory crossing
 * between cores is that of pairs straddling two ranges. The summation
 * order is fixed by the list, so a run is reproducible for a given T.
 *   B1: forces of own media (walls, own rows)                  -- barrier
 *   B2: gather partner forces of own media, gravity, kick, drift, jar
 *       frame and displacement of own media                     -- barrier
 *   rebuild by one thread if any medium moved too far
 */
static ms_err step_parallel(struct dem *d, long nsteps)
{
    const int n = d->n, nt = d->threads;
    const double dt = d->p.dt, h = 0.5 * dt;
    const double hm = h / d->m, hi = h / d->inertia;
    const double lim = 0.25 * d->skin * d->skin;
    const double mg[3] = {d->m * d->p.gravity[0], d->m * d->p.gravity[1],
                          d->m * d->p.gravity[2]};
    const double t0 = d->t;
    ms_err err = MS_OK;

#pragma omp parallel num_threads(nt)
    {
        const int tid = omp_get_thread_num();
        const int ia = (int)((long)n * tid / nt);
        const int ib = (int)((long)n * (tid + 1) / nt);
        const size_t a = 3 * (size_t)ia, b = 3 * (size_t)ib;
        struct mill_pose pose;
        for (long s = 0; s < nsteps; s++) {
            /* first half kick and drift of own media (forces of the last
             * step are complete for them) */
            double t = t0 + (double)(s + 1) * dt;
            if (d->p.pose)
                d->p.pose(d->p.pose_ctx, t - d->t_motion, &pose);
            else
                mill_pose_rest(&pose);
            int need = 0;
            for (size_t k = a; k < b; k++) {
                d->v[k] += d->f[k] * hm;
                d->w[k] += d->tq[k] * hi;
                d->x[k] += d->v[k] * dt;
                d->ve[k] = d->v[k] + d->f[k] * hm;
                d->we[k] = d->w[k] + d->tq[k] * hi;
            }
            for (size_t k = a; k < b; k += 3) {
                double q[3] = {d->x[k] - pose.c[0], d->x[k + 1] - pose.c[1],
                               d->x[k + 2] - pose.c[2]};
                double *p = &d->xj[k];
                vrot_t(pose.rot, q, p);
                double u = p[0] - d->xb[k], v = p[1] - d->xb[k + 1],
                       e = p[2] - d->xb[k + 2];
                if (!(u * u + v * v + e * e <= lim))
                    need = 1;
            }
            d->need_t[tid * PAD] = need;
            if (tid == 0) {
                d->t = t;
                d->pose = pose;
            }
#pragma omp barrier
            int any = 0;
            for (int q = 0; q < nt; q++)
                any |= d->need_t[q * PAD];
            if (any) {
#pragma omp single
                err = rebuild(d);
                /* implicit barrier: every thread sees err */
                if (err != MS_OK)
                    break;
            }
            /* B1 */
            memset(&d->f[a], 0, (b - a) * sizeof(double));
            memset(&d->tq[a], 0, (b - a) * sizeof(double));
            force_range(d, ia, ib, d->f, d->tq, d->po, &d->tally[tid].t,
                        &d->uel_t[tid * PAD]);
#pragma omp barrier
            /* B2: gather, gravity, second half kick */
            for (int j = ia; j < ib; j++) {
                double *fj = &d->f[3 * j], *tj = &d->tq[3 * j];
                for (int r = d->rstart[j]; r < d->rstart[j + 1]; r++) {
                    int e = d->rlist[r];
                    if (!d->pairs[e].active)
                        continue;
                    const struct pair_out *o = &d->po[e];
                    for (int k = 0; k < 3; k++) {
                        fj[k] += o->f[k];
                        tj[k] += o->t[k];
                    }
                }
                for (int k = 0; k < 3; k++) {
                    fj[k] += mg[k];
                    d->v[3 * j + k] += fj[k] * hm;
                    d->w[3 * j + k] += tj[k] * hi;
                }
            }
        }
    }
    if (err != MS_OK)
        return err;
    double uel = 0.0;
    for (int q = 0; q < nt; q++)
        uel += d->uel_t[q * PAD];
    d->elastic = uel;
    return MS_OK;
}
#endif

ms_err dem_step(struct dem *d, long nsteps)
{
#ifdef MS_HAVE_OPENMP
    if (d->threads > 1)
        return step_parallel(d, nsteps);
#endif
    const int n = d->n;
    const size_t n3 = 3 * (size_t)n;
    const double dt = d->p.dt, h = 0.5 * dt;
    const double hm = h / d->m, hi = h / d->inertia;
    for (long s = 0; s < nsteps; s++) {
        for (size_t k = 0; k < n3; k++) {
            d->v[k] += d->f[k] * hm;
            d->w[k] += d->tq[k] * hi;
            d->x[k] += d->v[k] * dt;
        }
        d->t += dt;
        update_pose(d);
        ms_err err = update_jar_frame(d);
        if (err != MS_OK)
            return err;
        force_pass(d);
        for (size_t k = 0; k < n3; k++) {
            d->v[k] += d->f[k] * hm;
            d->w[k] += d->tq[k] * hi;
        }
    }
    return MS_OK;
}
