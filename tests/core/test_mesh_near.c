/*
 * test_mesh_near.c — the near lists of mesh contacts (core/dem/dem_mesh_near.c,
 * docs/meshes.md#speed) hold every triangle a step can hit.
 *
 * Media of 5 mm near the side, the lids, the rim and the lid's centre of
 * a 4096-segment cylinder (the fan's thousand slivers) take their rebuild
 * candidates (dem_mesh_candidates), then walk in small random steps, never
 * farther than skin/2 from where the candidates were taken (the neighbour
 * list's own rule). At every step the near list must contain every
 * triangle of the whole mesh within r of the medium (brute force over all
 * triangles), be in the candidates' order, and be refreshed as the medium
 * moves on; and at the side wall it must be under 3/4 of the candidate
 * list it comes from (its reason to exist). A lid's fan is one plane patch
 * (core/dem/mesh_patch.c): a triangle within r may be in the list as its
 * patch, and a listed patch must have the medium projecting inside it; at
 * the lid's centre, where every fan sliver is within r, the list holds
 * a few entries, not the thousand slivers.
 *
 * The grid's chunk boxes (core/dem/meshgrid.c) skip only runs of a cell's
 * list that hold no triangle within a medium's cut, so the candidates are
 * the ones taken without them.
 *
 * The escape check (dem_mesh_candidates: a medium outside the jar by more
 * than r/2 fails the run) and the parity ray under it (mesh_grid_inside)
 * against the truth, in a 50 mm cube jar whose centre is on an edge of
 * the cube, as in server_harden's off-centre job: there the jar frame's
 * lowest faces lie on cell boundaries, where a ray down through them once
 * lost its crossing; and against mesh_grid_gap in the 4096-segment
 * cylinder.
 */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "check.h"
#include "mesh_fixture.h"
#include "dem_int.h"
#include "meshgrid.h"
#include "millsim/dem/mesh.h"
#include "millsim/dem/surface.h"
#include "place.h"

static char msg[256];

/* xorshift64*: a fixed sequence, so the test is the same every run */
static unsigned long long rng = 0x9e3779b97f4a7c15ULL;
static double uniform(void)
{
    rng ^= rng >> 12;
    rng ^= rng << 25;
    rng ^= rng >> 27;
    return (double)((rng * 2685821657736338717ULL) >> 11) * 0x1.0p-53;
}

/* A start point near a wall of the cylinder of radius a, half length hz,
 * for media of radius r: kind 0 side, 1 lid, 2 rim, 3 lid's centre. */
static void start_point(int kind, double a, double hz, double r, double p[3])
{
    double t = 2.0 * MS_PI * uniform();
    double rho = a - r * (0.9 + 0.3 * uniform());
    double z = hz * (1.6 * uniform() - 0.8);
    if (kind == 1 || kind == 3) {
        rho = kind == 1 ? (a - 3.0 * r) * uniform() : 0.5 * r * uniform();
        z = hz - r * (0.9 + 0.3 * uniform());
    } else if (kind == 2) {
        z = hz - r * (0.9 + 0.3 * uniform());
    }
    p[0] = rho * cos(t);
    p[1] = rho * sin(t);
    p[2] = uniform() < 0.5 ? z : -z;
}

/* Is medium i's near list (cand, nn entries), just refreshed at its
 * position, the one a full pass over its candidates takes
 * (core/dem/dem_mesh_near.c: the same cut, the same tests)? */
static int relist_ok(const struct dem *d, int i, const int *cand, int nn)
{
    const struct mesh_grid *g = d->p.geom.mesh;
    const double *p = &d->xj[3 * i];
    const int b0 = d->mstart[i], b1 = d->mstart[i + 1];
    if (b1 - b0 <= MESH_NEAR_MIN)
        return 1; /* no near list: the candidates themselves */
    const double cut =
        (d->mcut - 0.5 * d->skin + 0.5 * MESH_NEAR_SKIN * d->skin) *
        (1.0 + MESH_NEAR_SLACK);
    int k = 0;
    for (int e = b0; e < b1; e++) {
        const int x = d->mlist[e];
        const struct mtri *u = &g->t[x < 0 ? -1 - x : x];
        const double sp = vdot(u->n, p) - u->off;
        if (x < 0 ? sp > -cut && sp < cut : mtri_within(u, p, cut))
            if (k >= nn || cand[k++] != x)
                return 0;
    }
    return k == nn;
}

/* Medium i's plane band at its position, against the plane test it stands
 * for: cnt[0] += the entries it passes, cnt[1] += those it leaves out,
 * cnt[2] += those left out though within the plane test's reach. */
static void band_count(const struct dem *d, int i, const int *cand, int nn,
                       long cnt[3])
{
    const int c0 = d->mstart[i];
    const double *p = &d->xj[3 * i];
    const double lim = d->r + d->p.geom.mesh->bulge_max;
    double lo, hi;
    if (nn < MESH_BAND_MIN || cand != &d->mnear[c0] ||
        !dem_mesh_near_band(d, i, &lo, &hi))
        return;
    for (int k = 0; k < nn; k++) {
        const double *pk = &d->mpl[4 * (c0 + k)];
        const double sp = vdot(pk, p) - pk[3], sr = d->msr[c0 + k];
        const int out = sr <= lo || sr >= hi;
        cnt[0] += !out;
        cnt[1] += out;
        cnt[2] += out && sp > -lim && sp < lim;
    }
}

/* The band for media rolling along the side wall (radius a, half length
 * hz), 1e-5 r into it (a contact's overlap): the case it is for (a step's
 * motion is along the wall, so u stays small). Counts as band_count. */
static void rolling_band(struct dem *d, double a, double hz, long cnt[3])
{
    const int n = d->n;
    const double r = d->r;
    for (int i = 0; i < n; i++) {
        const double t = 2.0 * MS_PI * i / n, rho = a - 0.99999 * r;
        d->xj[3 * i] = rho * cos(t);
        d->xj[3 * i + 1] = rho * sin(t);
        d->xj[3 * i + 2] = hz * (0.8 * uniform() - 0.4);
    }
    CHECK(dem_mesh_candidates(d) == MS_OK);
    for (int i = 0; i < n; i++) {
        double *p = &d->xj[3 * i];
        const double t = 2.0 * MS_PI * i / n, ds = d->skin / 400.0;
        for (int st = 0; st < 100; st++) {
            p[0] -= ds * sin(t);
            p[1] += ds * cos(t);
            const int *cand;
            int nn = dem_mesh_near(d, i, &cand);
            band_count(d, i, cand, nn, cnt);
        }
    }
}

/* The bench's cylinder, 52 x 52 mm, as a 4096-segment mesh in *m, and its
 * grid for media of radius r, with the smooth surface as a job has it. */
static struct mesh_grid *cylinder_grid(struct ms_mesh *m, double r)
{
    struct ms_spec s;
    CHECK(ms_spec_defaults(&s, "emax", msg, sizeof msg) == MS_OK);
    s.speed_rpm = 800;
    s.media_diameter_mm = 5;
    s.media_count = 300;
    s.chamber.shape = MS_SHAPE_CYLINDER;
    s.chamber.diameter_mm = 52;
    s.chamber.length_mm = 52;
    CHECK(ms_spec_resolve(&s, msg, sizeof msg) == MS_OK);
    fixture_surface(&s, 4096, 0, m);
    struct ms_chamber ch = s.chamber;
    ch.shape = MS_SHAPE_MESH;
    ch.mesh = m;
    ch.mesh_scale = 1.0;
    ch.mesh_axis = 2;
    for (int k = 0; k < 3; k++)
        ch.mesh_center[k] = 0.0;
    ms_err err;
    struct mesh_grid *g =
        mesh_grid_new(&ch, MESH_REACH * r, &err, msg, sizeof msg);
    CHECK(g != NULL);
    if (g)
        CHECK(mesh_smooth_build(g, m, r) == 0);
    return g;
}

/* The list entry of triangle t's patch (core/dem/dem_mesh.c: a plane
 * patch's number or a cylinder patch's root), -1 if it is in none. */
static int patch_root(const struct mesh_grid *g, int t)
{
    const struct mtri *u = &g->t[t];
    return u->patch >= 0 ? u->patch : u->prim >= 0 ? g->cyl[u->prim].root : -1;
}

/* Triangles on a cylinder patch. */
static int cyl_count(const struct mesh_grid *g)
{
    int n = 0;
    for (int t = 0; t < g->nt; t++)
        n += g->t[t].prim >= 0;
    return n;
}

/* What the walks of test_near_lists count. */
struct walk_tally {
    long missing, unordered, near_sum, cand_sum, hits;
    long refreshes, calls, folded, folded_cyl, outside, centre_sum;
    long band[3], relisted, relist_bad;
};

/* One step's checks of medium i's near list (cand, nn entries) at its
 * position, into *w: in the candidates' order, every triangle of the mesh
 * within r in it (itself or as its plane patch), a listed patch with the
 * medium projecting inside it, and the plane band's verdicts. */
static void near_step_check(const struct dem *d, int i, const int *cand, int nn,
                            struct walk_tally *w)
{
    const struct mesh_grid *g = d->p.geom.mesh;
    const double *p = &d->xj[3 * i];
    int c0 = d->mstart[i], nc = d->mstart[i + 1] - c0;
    if (i % 4 == 0) { /* the side wall: the fine direction */
        w->near_sum += nn;
        w->cand_sum += nc;
    }
    /* in the candidates' order: a subsequence of them */
    int e = 0;
    for (int k = 0; k < nn; k++) {
        while (e < nc && d->mlist[c0 + e] != cand[k])
            e++;
        if (e == nc)
            w->unordered++;
        e++;
    }
    if (i % 4 == 3)
        w->centre_sum += nn;
    /* the plane band: an entry it leaves out fails the step's plane test
     * here (find_hits in core/dem/dem_mesh_walls.c) */
    band_count(d, i, cand, nn, w->band);
    /* every triangle of the mesh within r is in it, itself or as its
     * plane or cylinder patch */
    for (int t = 0; t < g->nt; t++) {
        if (!mtri_within(&g->t[t], p, d->r))
            continue;
        w->hits++;
        const int root = patch_root(g, t);
        int in = 0;
        for (int k = 0; k < nn && !in; k++)
            in = cand[k] == t || (root >= 0 && cand[k] == -1 - root);
        w->missing += !in;
    }
    /* a listed plane patch: the medium projects into one of its triangles
     * (brute force), so it touches the patch only in its face, which is
     * what the step tests; a listed cylinder patch: its projection onto
     * the cylinder does, so it meets the patch where the cylinder is */
    for (int k = 0; k < nn; k++) {
        if (cand[k] >= 0)
            continue;
        const struct mtri *rt = &g->t[-1 - cand[k]];
        double x0[3];
        memcpy(x0, p, sizeof x0);
        if (rt->prim >= 0) {
            double n[3];
            const double s = mesh_cyl_s(&g->cyl[rt->prim], p, n);
            for (int j = 0; j < 3; j++)
                x0[j] = p[j] - s * n[j];
            w->folded_cyl++;
        } else {
            w->folded++;
        }
        int in = 0;
        for (int t = 0; t < g->nt && !in; t++) {
            const struct mtri *u = &g->t[t];
            in = patch_root(g, t) == -1 - cand[k] &&
                 vdot(u->m[0], x0) <= u->eo[0] &&
                 vdot(u->m[1], x0) <= u->eo[1] && vdot(u->m[2], x0) <= u->eo[2];
        }
        w->outside += !in;
    }
}

/* Medium i's random walk of steps small steps of stride, kept within
 * skin/2 of xb (where its candidates were taken), each checked by
 * near_step_check; a refresh must take the list a full pass takes. */
static void near_walk(struct dem *d, int i, const double xb[3], int steps,
                      double stride, struct walk_tally *w)
{
    double *p = &d->xj[3 * i];
    double prev[3] = {NAN, NAN, NAN};
    const double half = 0.5 * d->skin;
    for (int st = 0; st < steps; st++) {
        /* a random step, kept within skin/2 of the rebuild's point */
        double q[3];
        for (int k = 0; k < 3; k++)
            q[k] = p[k] + stride * (2.0 * uniform() - 1.0);
        double dd = 0.0;
        for (int k = 0; k < 3; k++)
            dd += (q[k] - xb[k]) * (q[k] - xb[k]);
        if (dd < 0.98 * half * half)
            memcpy(p, q, sizeof q);
        const int *cand;
        int nn = dem_mesh_near(d, i, &cand);
        w->calls++;
        if (memcmp(prev, &d->mref[3 * i], sizeof prev) != 0) {
            w->refreshes++;
            /* a refresh that skipped candidates by their distance bounds
             * (mlb) took the list a full pass would take */
            if (relist_ok(d, i, cand, nn))
                w->relisted++;
            else
                w->relist_bad++;
        }
        memcpy(prev, &d->mref[3 * i], sizeof prev);
        near_step_check(d, i, cand, nn, w);
    }
}

/* The chunk boxes of the grid (core/dem/meshgrid.c chunk_boxes) at the
 * media of d: a run whose box is beyond a medium's cut holds no triangle
 * within it (brute force over the run), some runs are so skipped, and the
 * candidate lists are the ones taken without the boxes. */
static void check_chunks(struct dem *d)
{
    struct mesh_grid *g = (struct mesh_grid *)d->p.geom.mesh;
    CHECK(g->cbox != NULL);
    if (!g->cbox)
        return;
    const double cut = d->mcut;
    long skipped = 0, runs = 0, wrong = 0;
    for (int i = 0; i < d->n; i++) {
        const double *p = &d->xj[3 * i];
        const int c = mesh_grid_cell(g, p);
        if (c < 0 || g->cls[c] != CELL_SURF)
            continue;
        const int e1 = g->cstart[c + 1];
        for (int b = g->cstart[c], j = g->cchunk[c]; b < e1;
             b += MESH_CHUNK, j++) {
            runs++;
            if (mesh_chunk_dist2(&g->cbox[6 * j], p) <= cut * cut)
                continue;
            skipped++;
            for (int e = b; e < e1 && e < b + MESH_CHUNK; e++)
                wrong += mtri_within(&g->t[g->clist[e]], p, cut);
        }
    }
    /* the candidates without the boxes */
    const int n = d->n, nm = d->mstart[n];
    int *start = malloc((size_t)(n + 1) * sizeof *start);
    int *list = malloc((size_t)(nm > 0 ? nm : 1) * sizeof *list);
    memcpy(start, d->mstart, (size_t)(n + 1) * sizeof *start);
    memcpy(list, d->mlist, (size_t)nm * sizeof *list);
    float *cb = g->cbox;
    g->cbox = NULL;
    CHECK(dem_mesh_candidates(d) == MS_OK);
    g->cbox = cb;
    int same = memcmp(start, d->mstart, (size_t)(n + 1) * sizeof *start) == 0 &&
               memcmp(list, d->mlist, (size_t)nm * sizeof *list) == 0;
    CHECK(dem_mesh_candidates(d) == MS_OK); /* the near lists as before */
    free(start);
    free(list);
    printf("  chunk boxes: %ld of %ld runs of the media's cells skipped, %ld "
           "of them holding a triangle within the cut; candidates %s without "
           "the boxes\n",
           skipped, runs, wrong, same ? "the same as" : "NOT the same as");
    CHECK(wrong == 0);
    CHECK(same);
    CHECK(skipped > runs / 8); /* 18 %: lids, rims and side */
}

/* Every medium of d walks from xb (its rebuild point) after a fresh
 * rebuild, into *w. */
static void walk_all(struct dem *d, const double *xb, struct walk_tally *w)
{
    memcpy(d->xj, xb, 3 * (size_t)d->n * sizeof *xb);
    CHECK(dem_mesh_candidates(d) == MS_OK);
    memset(w, 0, sizeof *w);
    for (int i = 0; i < d->n; i++)
        near_walk(d, i, &xb[3 * i], 120, d->skin / 40.0, w);
}

/* Blocks against none (core/dem/mesh_block.c): the candidates of d's
 * media at xb moved by up to jump per axis, rounds times, with g's blocks
 * and with them hidden, must be the same lists in the same order with
 * the same escape verdict; *listed counts the media whose list holds
 * their cell's block's patch, *skipped those beyond its reach. */
static void block_lists(struct dem *d, const double *xb, double jump,
                        int rounds, long *unlike, long *listed, long *skipped)
{
    struct mesh_grid *g = (struct mesh_grid *)d->p.geom.mesh;
    const size_t n3 = 3 * (size_t)d->n;
    int *keep = NULL;
    for (int rd = 0; rd < rounds; rd++) {
        for (size_t k = 0; k < n3; k++)
            d->xj[k] = xb[k] + jump * (2.0 * uniform() - 1.0);
        const ms_err e1 = dem_mesh_candidates(d);
        const int n1 = d->mstart[d->n];
        keep = realloc(keep, ((size_t)n1 + 1) * sizeof *keep);
        memcpy(keep, d->mlist, (size_t)n1 * sizeof *keep);
        int *starts = malloc(((size_t)d->n + 1) * sizeof *starts);
        memcpy(starts, d->mstart, ((size_t)d->n + 1) * sizeof *starts);
        for (int i = 0; i < d->n; i++) {
            const int c = mesh_grid_cell(g, &d->xj[3 * i]);
            const int b = c >= 0 && g->cblk ? g->cblk[c] : -1;
            if (b < 0)
                continue;
            const struct mesh_block *k = &g->blk[b];
            int has = 0;
            for (int e = starts[i]; e < starts[i + 1]; e++)
                has |= keep[e] == -1 - k->root;
            *listed += has;
            const struct mtri *t = &g->t[k->root];
            const double *p = &d->xj[3 * i];
            const double sd = k->prim >= 0
                                  ? mesh_cyl_s(&g->cyl[k->prim], p, NULL)
                                  : vdot(t->n, p) - t->off;
            *skipped += fabs(sd) - k->dev >= d->mcut;
        }
        int *cblk = g->cblk;
        g->cblk = NULL;
        const ms_err e0 = dem_mesh_candidates(d);
        g->cblk = cblk;
        int same = e0 == e1 && d->mstart[d->n] == n1;
        for (int i = 0; same && i <= d->n; i++)
            same = d->mstart[i] == starts[i];
        for (int e = 0; same && e < n1; e++)
            same = d->mlist[e] == keep[e];
        *unlike += !same;
        free(starts);
    }
    free(keep);
}

static void test_near_lists(void)
{
    const double r = 2.5e-3, a = 0.026, hz = 0.026;
    struct ms_mesh m;
    struct mesh_grid *g = cylinder_grid(&m, r);
    if (!g)
        return;

    enum { N = 48 };
    struct dem *d = calloc(1, sizeof *d);
    d->n = N;
    d->r = r;
    d->skin = SKIN_FRACTION * 2.0 * r;
    d->p.geom.mesh = g;
    d->xj = malloc(3 * N * sizeof *d->xj);
    d->mstart = calloc(N + 1, sizeof *d->mstart);
    double xb[3 * N];
    for (int i = 0; i < N; i++)
        start_point(i % 4, a, hz, r, &d->xj[3 * i]);
    memcpy(xb, d->xj, sizeof xb);
    CHECK(dem_mesh_candidates(d) == MS_OK);
    check_chunks(d);

    /* The side is one cylinder through the 4096 segments' vertices
     * (core/dem/mesh_prim.c). First the near lists where a mesh has none
     * (a CAD jar's fillets and the faces beside them): the cylinder
     * forgotten, the side is 8192 smooth strips. */
    CHECK(g->ncyl == 1);
    CHECK(cyl_count(g) == 2 * 4096);
    CHECK(g->ncyl == 1 && fabs(g->cyl[0].R - a) < 1e-12 &&
          fabs(fabs(g->cyl[0].a[2]) - 1.0) < 1e-12 && g->cyl[0].sgn == 1.0);
    printf("  the side: %d cylinder patch of R %.9f mm (%d triangles, "
           "vertices within %.2g m)\n",
           g->ncyl, g->ncyl ? 1e3 * g->cyl[0].R : 0.0, cyl_count(g),
           g->ncyl ? g->cyl[0].res : 0.0);
    /* The cells' blocks (core/dem/mesh_block.c) change how the lists are
     * taken, not what they hold: near the walls (up to 1.5 r off the
     * starts) and in the cells beside them. */
    CHECK(g->nblk > 0);
    long unlike = 0, listed = 0, skipped = 0;
    block_lists(d, xb, 1.5 * r, 200, &unlike, &listed, &skipped);
    printf("  blocks: %d; 200 rounds of %d media, %ld lists unlike the scan's "
           "(0 wanted), %ld media listing their cell's block, %ld beyond "
           "its reach\n",
           g->nblk, N, unlike, listed, skipped);
    CHECK(unlike == 0);
    CHECK(listed > 200 * N / 8);
    CHECK(skipped > 200 * N / 20);
    for (int t = 0; t < g->nt; t++)
        g->t[t].prim = -1;
    mesh_block_free(g); /* and the plane patches' alone */
    mesh_block_build(g);
    struct walk_tally w;
    walk_all(d, xb, &w);
    const long calls = w.calls;
    printf("  %ld steps: %ld triangles within r, %ld missing from the near "
           "list, %ld out of order; %ld refreshes; at the side wall the near "
           "list holds %.1f triangles on average, the rebuild's candidates "
           "%.1f\n",
           calls, w.hits, w.missing, w.unordered, w.refreshes,
           (double)w.near_sum / (calls / 4), (double)w.cand_sum / (calls / 4));
    printf("  %ld plane patches listed, %ld with the medium outside them; "
           "at the lid's centre the near list holds %.1f entries on "
           "average\n",
           w.folded, w.outside, (double)w.centre_sum / (calls / 4));
    long roll[3] = {0, 0, 0};
    rolling_band(d, a, hz, roll);
    printf("  the plane band: on random walks it passed %ld near-list "
           "entries and left out %ld; rolling along the side wall it passed "
           "%ld and left out %ld; %ld left out wrongly (within the plane "
           "test's reach)\n",
           w.band[0], w.band[1], roll[0], roll[1], w.band[2] + roll[2]);
    printf("  %ld refreshed near lists equal a full pass's, %ld do not\n",
           w.relisted, w.relist_bad);
    CHECK(w.relist_bad == 0);
    CHECK(w.band[2] + roll[2] == 0);
    CHECK(roll[0] > 0);          /* rolling, the facets it touches are tested */
    CHECK(roll[1] > roll[0]);    /* and most of the list is left out */
    CHECK(w.hits > 1000);        /* the walks did touch the walls */
    CHECK(w.folded > calls / 8); /* the lids' media fold their fan */
    CHECK(w.outside == 0);
    /* the fan's thousand slivers are one entry at its centre */
    CHECK(w.centre_sum < 4 * (calls / 4));
    CHECK(w.missing == 0);
    CHECK(w.unordered == 0);
    CHECK(w.refreshes > N && w.refreshes < calls); /* kept, and renewed */
    CHECK(4 * w.near_sum < 3 * w.cand_sum);

    /* Then with the cylinder: the side's media list it once (or, out of
     * its reach, not at all), with every triangle within r still in the
     * list as itself or its patch, and the medium over the patch. */
    CHECK(mesh_prim_build(g, &m, r) == 0);
    mesh_block_free(g);
    mesh_block_build(g);
    struct walk_tally wc;
    walk_all(d, xb, &wc);
    printf("  with the cylinder: %ld triangles within r, %ld missing, %ld "
           "out of order; %ld cylinder and %ld plane patches listed, %ld with "
           "the medium outside them; at the side wall the list holds %.2f "
           "entries on average\n",
           wc.hits, wc.missing, wc.unordered, wc.folded_cyl, wc.folded,
           wc.outside, (double)wc.cand_sum / (wc.calls / 4));
    CHECK(wc.hits > 1000);
    CHECK(wc.missing == 0);
    CHECK(wc.unordered == 0);
    CHECK(wc.outside == 0);
    CHECK(wc.relist_bad == 0);
    CHECK(wc.folded_cyl > calls / 8);
    CHECK(wc.cand_sum < wc.calls / 4); /* under one entry, from 32 */

    dem_free(d); /* the library's own: it frees every list the calls fill */
    mesh_grid_free(g);
    ms_mesh_free(&m);
}

/* Does dem_mesh_candidates call the one medium d holds, at p, escaped? */
static int cand_escaped(struct dem *d, const double p[3])
{
    memcpy(d->xj, p, 3 * sizeof *d->xj);
    ms_err err = dem_mesh_candidates(d);
    CHECK(err == MS_OK || err == MS_EUNSTABLE);
    return err == MS_EUNSTABLE;
}

/* A one-medium dem of radius r in grid g (free with dem_free). */
static struct dem *one_medium(struct mesh_grid *g, double r)
{
    struct dem *d = calloc(1, sizeof *d);
    d->n = 1;
    d->r = r;
    d->skin = SKIN_FRACTION * 2.0 * r;
    d->p.geom.mesh = g;
    d->xj = calloc(3, sizeof *d->xj);
    d->mstart = calloc(2, sizeof *d->mstart);
    return d;
}

/* Signed distance to the wall of the box [lo, hi] (> 0 inside). */
static double box_gap(const double lo[3], const double hi[3], const double p[3])
{
    double in = INFINITY, out2 = 0.0;
    for (int k = 0; k < 3; k++) {
        in = fmin(in, fmin(p[k] - lo[k], hi[k] - p[k]));
        double e = fmax(lo[k] - p[k], fmax(p[k] - hi[k], 0.0));
        out2 += e * e;
    }
    return in > 0.0 ? in : out2 > 0.0 ? -sqrt(out2) : in;
}

static void test_escape_cube(void)
{
    /* a 50 mm cube (mm), outward winding, its centre put on its edge */
    const double v[8][3] = {{0, 0, 0},  {50, 0, 0},  {50, 50, 0},  {0, 50, 0},
                            {0, 0, 50}, {50, 0, 50}, {50, 50, 50}, {0, 50, 50}};
    const int f[12][3] = {{0, 2, 1}, {0, 3, 2}, {4, 5, 6}, {4, 6, 7},
                          {0, 1, 5}, {0, 5, 4}, {1, 2, 6}, {1, 6, 5},
                          {2, 3, 7}, {2, 7, 6}, {3, 0, 4}, {3, 4, 7}};
    double soup[12 * 9];
    for (int t = 0; t < 12; t++)
        for (int c = 0; c < 3; c++)
            memcpy(&soup[9 * t + 3 * c], v[f[t][c]], sizeof v[0]);
    struct ms_mesh m;
    CHECK(ms_mesh_build(soup, 12, &m, msg, sizeof msg) == MS_OK);
    struct ms_chamber ch;
    memset(&ch, 0, sizeof ch);
    ch.shape = MS_SHAPE_MESH;
    ch.mesh = &m;
    ch.mesh_scale = 1e-3;
    ch.mesh_axis = 2;
    const double cen[3] = {0, 0, 25};
    memcpy(ch.mesh_center, cen, sizeof cen);
    const double r = 2.5e-3;
    ms_err err;
    struct mesh_grid *g =
        mesh_grid_new(&ch, MESH_REACH * r, &err, msg, sizeof msg);
    CHECK(g != NULL);
    if (!g) {
        ms_mesh_free(&m);
        return;
    }
    CHECK(mesh_smooth_build(g, &m, r) == 0);
    CHECK(mesh_patch_build(g, &m) == 0);
    const double lo[3] = {0, 0, -0.025}, hi[3] = {0.05, 0.05, 0.025};
    struct dem *d = one_medium(g, r);
    long n = 0, wrong_side = 0, wrong_escape = 0, wrong_gap = 0, escapes = 0;
    long near_low = 0, far_n = 0, wrong_far = 0;
    const double margin = 3.0 * g->reach;
    for (int it = 0; it < 20000; it++) {
        double p[3];
        for (int k = 0; k < 3; k++)
            p[k] = lo[k] - margin + (hi[k] - lo[k] + 2 * margin) * uniform();
        /* most points near a face, a third near a lowest one */
        int k = (int)(3.0 * uniform()), w = (int)(3.0 * uniform());
        if (w < 2)
            p[k] = (w == 0 ? lo[k] : hi[k]) + 3.0 * r * (2.0 * uniform() - 1.0);
        double sd = box_gap(lo, hi, p);
        if (fabs(sd) < 1e-9 || fabs(sd + 0.5 * r) < 1e-9)
            continue; /* on the wall or on the threshold: either answer */
        n++;
        near_low += w == 0 && fabs(sd) < g->reach;
        const int c = mesh_grid_cell(g, p);
        if (c >= 0)
            wrong_side += mesh_grid_inside(g, p) != (sd > 0.0);
        /* a surface cell's far points: one side per cell, memoized in the
         * order the points come */
        if (c >= 0 && g->cls[c] == CELL_SURF && fabs(sd) > g->far) {
            far_n++;
            wrong_far += mesh_grid_inside_far(g, c, p) != (sd > 0.0);
        }
        int esc = cand_escaped(d, p);
        escapes += esc;
        wrong_escape += esc != (sd < -0.5 * r);
        wrong_gap += esc != (mesh_grid_gap(g, p) < -0.5 * r);
    }
    printf("  cube centred on its edge: %ld points (%ld within reach of a "
           "lowest face), %ld escaped; %ld on the wrong side, %ld escape "
           "verdicts wrong, %ld unlike mesh_grid_gap's\n",
           n, near_low, escapes, wrong_side, wrong_escape, wrong_gap);
    CHECK(near_low > 2000);
    CHECK(escapes > n / 10 && escapes < n - n / 10);
    printf("  %ld points of surface cells beyond half a cell's diagonal "
           "from the wall, %ld on the wrong side by their cell's memo\n",
           far_n, wrong_far);
    CHECK(far_n > 1000);
    CHECK(wrong_far == 0);
    CHECK(wrong_side == 0);
    CHECK(wrong_escape == 0);
    CHECK(wrong_gap == 0);
    dem_free(d); /* the library's own: it frees every list the calls fill */
    mesh_grid_free(g);
    ms_mesh_free(&m);
}

int main(void)
{
    RUN(test_near_lists);
    RUN(test_escape_cube);
    return check_report();
}
