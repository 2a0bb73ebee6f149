/*
 * dem.c — the DEM engine: contact forces and the time integrator (the
 * neighbour list is dem_list.c; the internals both share, dem_int.h).
 *
 * Contacts
 * --------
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
 * (side, top lid, bottom lid) with the same history; in a mesh chamber,
 * MSLOT slots per medium matched to the contacts of each step
 * (dem_mesh_walls.c), so a contact keeps its history across triangle edges.
 *
 * Workers, stages and determinism
 * -------------------------------
 * There is one integrator. The media are cut into T fixed contiguous
 * ranges, block b = [n b / T, n (b + 1) / T) (T = dem_params.threads;
 * indices are those after renumbering, the ranges never
 * move). Outside a rebuild, the worker that owns a block writes only its
 * media's positions, velocities, forces and wall slots, the list rows of
 * its media (row i holds the pairs (i, j > i)), its block's tally and its
 * block's part of the cross-range shares (below), so every pair and every
 * wall slot is visited by exactly one worker; a rebuild (list,
 * renumbering) is done by one worker while the others wait. A step is a fixed
 * sequence of stages, in the manner of the solver stages of Box2D v3
 * (b2SolverStage): each worker runs a stage on its own block, and a stage is
 * complete for every block before the next begins (the team's barrier,
 * dem_team_sync, with several workers; with one worker the same stage functions
 * simply run one after another, so the serial step is the parallel step with T
 * = 1, not a second path): DRIFT    first half kick, drift, velocity estimate,
 * jar frame and "moved more than half the skin?" of own media    -- barrier
 *   REBUILD  only if some block said so: one worker rebuilds   -- barrier
 *   FORCES   wall contacts and list rows of own media          -- barrier
 *   KICK     cross-range partner shares, gravity, second half kick
 * A pair's force is computed once, by the owner of i. i's share is added
 * to f_i at once; so is j's share to f_j when j lies in the same block
 * (j < the block's end). When j lies in a later block, j's share and j
 * are appended, in entry order, to the block's part of pair_out (only
 * contacts of this pass: a handful per step for a small charge), and in
 * the KICK stage j's owner walks the earlier blocks' parts in block order
 * and adds the shares of its media, so f_j receives them in increasing
 * entry order. No per-worker force buffers exist and no force is reduced
 * over workers: the only writes that cross blocks are those pair_out
 * records (reads of a neighbouring block's positions and velocities,
 * after the DRIFT barrier, are the other traffic). Tallies (events and
 * dissipation of a pair go to i's block) and the stored elastic energy are kept
 * per block and summed in block order.
 *
 * A thread runs consecutive blocks (thread k of m: blocks k T / m ..
 * (k + 1) T / m - 1), and a stage over such a span is one call: the
 * streaming loops of DRIFT and KICK are element-wise (dem_stream.c), the
 * AVX2 law is per contact (dem_simd.c), and the force loop switches the
 * tally, energy, log buffer and share part at each block end, so a span
 * gives what its blocks one by one give, bit for bit, and two blocks on
 * one thread cost little more than one (issue 23: 1.01 x the
 * instructions of one block for 42 media, docs/validation.md).
 *
 * The order of every sum is fixed by the data, never by timing: f_j
 * receives the shares of in-block rows i < j in increasing i, then its
 * wall contacts, then its own row, then the cross-block shares in entry
 * order, then gravity. Hence:
 * - one worker: no pair crosses a block, so there are no pair_out writes,
 *   and every force is summed in the order of a plain
 *   serial loop over i; a run is bit-for-bit reproducible for a seed;
 * - T workers: same blocks, same lists, same order, so a run is
 *   reproducible for that T, whatever number m of threads shares the
 *   blocks (a thread takes a span of them, above). dem_team.c chooses
 *   m per dem_step call, 1 or T, by timing, so a second thread that does
 *   not pay (a small charge, a busy machine) is dropped without changing
 *   a bit of the result. It differs from T = 1 by rounding only,
 *   as cross-block shares join f_j later (tests/core/test_paths.c).
 * Every worker advances its own copy of the mill clock by the same
 * additions (t += dt) and evaluates the pose itself; the owner of block 0
 * publishes clock and pose before the DRIFT barrier, and the FORCES stage
 * reads them. The first force pass (dem_prime) runs FORCES and the gravity
 * of KICK as one block over all media, whatever T.
 *
 * Time integration (velocity Verlet, Swope et al., J. Chem. Phys. 76,
 * 637 (1982)): half kick v_{n+1/2} = v_n + F_n dt / 2m, drift
 * x_{n+1} = x_n + v_{n+1/2} dt, forces, half kick v_{n+1} = v_{n+1/2} +
 * F_{n+1} dt / 2m (and the same for the spin with I = 2/5 m r^2).
 * Forces see positions at t_n and the velocity estimate
 * v_n ~ v_{n-1/2} + F_{n-1} dt / 2m (second order), which is also the
 * velocity every work term uses: under velocity Verlet the work of F_n on
 * the kinetic energy is F_n . v_n dt, so dissipation, drive work and
 * dE_kin balance to second order in dt. The tangential spring grows by
 * the actual relative displacement of the contact points, v_{n-1/2} dt.
 *
 * The contact law (Hertz–Mindlin with EDEM type A rolling friction) is
 * in dem_contact.h.
 */
#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "dem_contact.h"
#include "dem_events.h"
#include "dem_int.h"
#include "dem_simd.h"
#include "dem_stream.h"
#include "dem_team.h"
#include "dem_wall.h"
#include "vec.h"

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
    free(d->wlo);
    free(d->po);
    free(d->nout_t);
    free(d->uel_t);
    free(d->need_t);
    free(d->perm);
    free(d->inv);
    free(d->nstart_tmp);
    free(d->id);
    free(d->id_tmp);
    free(d->scratch);
    free(d->ws_tmp);
    free(d->msl);
    free(d->msl_tmp);
    free(d->mstart);
    free(d->mlist);
    free(d->mnear);
    free(d->mpl);
    free(d->msr);
    free(d->mlb);
    free(d->mband);
    free(d->mact);
    free(d->mnn);
    free(d->mref);
    free(d->pairs_tmp);
    free(d->tally);
    free(d->pres);
    free(d->pcand);
    free(d->prow);
    free(d->pend);
    free(d->pej);
    free(d->per);
    ev_log_free(d->ev, d->threads);
    dem_team_free(d->team);
    free(d);
}

static void update_pose(struct dem *d)
{
    if (d->p.pose)
        d->p.pose(d->p.motion, d->t - d->t_motion, &d->pose);
    else
        mill_pose_rest(&d->pose);
}

/* The per-medium, per-worker and renumbering arrays. 0 or -1 (OOM). */
static int alloc_arrays(struct dem *d)
{
    const size_t n = (size_t)d->n, n3 = 3 * n, nt = (size_t)d->threads;
    /* One double more than 3n in every array the AVX2 law gathers from
     * (and in scratch, which renumbering swaps with them): its four-wide
     * masked load of the last medium then stays inside the allocation. */
    const size_t n3p = n3 + 1;
    d->x = xcalloc(n3p, sizeof(double));
    d->v = xcalloc(n3p, sizeof(double));
    d->w = xcalloc(n3p, sizeof(double));
    d->f = xcalloc(n3, sizeof(double));
    d->tq = xcalloc(n3, sizeof(double));
    d->ve = xcalloc(n3p, sizeof(double));
    d->we = xcalloc(n3p, sizeof(double));
    d->xj = xcalloc(n3p, sizeof(double));
    d->xb = xcalloc(n3, sizeof(double));
    d->ws = xcalloc(n * NSLOT, sizeof *d->ws);
    d->nstart = xcalloc(n + 1, sizeof(int));
    d->nstart_new = xcalloc(n + 1, sizeof(int));
    d->cell_next = xcalloc(n, sizeof(int));
    d->cell_of = xcalloc(n, sizeof(int));
    d->wlo = xcalloc(nt + 1, sizeof(int));
    d->tally = xcalloc(nt, sizeof *d->tally);
    d->uel_t = xcalloc(nt * PAD, sizeof(double));
    d->need_t = xcalloc(nt * PAD, sizeof(int));
    if (!d->x || !d->v || !d->w || !d->f || !d->tq || !d->ve || !d->we ||
        !d->xj || !d->xb || !d->ws || !d->nstart || !d->nstart_new ||
        !d->cell_next || !d->cell_of || !d->wlo || !d->tally || !d->uel_t ||
        !d->need_t)
        return -1;
    if (d->p.reorder) {
        d->perm = xcalloc(n, sizeof(int));
        d->inv = xcalloc(n, sizeof(int));
        d->nstart_tmp = xcalloc(n + 1, sizeof(int));
        d->scratch = xcalloc(n3p, sizeof(double));
        d->ws_tmp = xcalloc(n * NSLOT, sizeof *d->ws_tmp);
        if (!d->perm || !d->inv || !d->nstart_tmp || !d->scratch || !d->ws_tmp)
            return -1;
    }
    if (d->p.log_events) {
        d->p.track_ids = 1; /* records name media by their stable ids */
        if (!(d->ev = ev_log_new(d->threads)))
            return -1;
    }
    if (d->p.geom.mesh) {
        d->msl = xcalloc(n * MSLOT, sizeof *d->msl);
        d->msl_tmp = xcalloc(n * MSLOT, sizeof *d->msl_tmp);
        d->mstart = xcalloc(n + 1, sizeof *d->mstart);
        if (!d->msl || !d->msl_tmp || !d->mstart)
            return -1;
    }
    if (d->p.track_ids) {
        d->id = xcalloc(n, sizeof(int));
        d->id_tmp = xcalloc(n, sizeof(int));
        if (!d->id || !d->id_tmp)
            return -1;
        for (size_t i = 0; i < n; i++)
            d->id[i] = (int)i;
    }
    if (d->threads > 1) {
        d->nout_t = xcalloc(nt * PAD, sizeof(long));
        if (!d->nout_t)
            return -1;
    }
    return 0;
}

struct dem *dem_new(const struct dem_params *p, int n, const double *xyz)
{
    struct dem *d = calloc(1, sizeof *d);
    if (!d)
        return NULL;
    d->p = *p;
    d->n = n;
    d->r = p->radius;
    /* Solid sphere: m = 4/3 pi r^3 rho, I = 2/5 m r^2. */
    d->m = p->density * 4.0 / 3.0 * MS_PI * p->radius * p->radius * p->radius;
    d->inertia = 0.4 * d->m * p->radius * p->radius;
    /* Damping ratio of the Hertz–Mindlin model (Tsuji, Tanaka, Ishida,
     * Powder Technol. 71 (1992) 239; EDEM): beta = ln e / sqrt(ln^2 e +
     * pi^2), g = -2 sqrt(5/6) beta sqrt(S m*). */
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
    char why[128];
    if (dem_simd_resolve(p->simd, &d->simd, why, sizeof why) != 0 ||
        alloc_arrays(d) != 0 || dem_list_grid(d, xyz) != MS_OK ||
        (d->threads > 1 && !(d->team = dem_team_new(d->threads)))) {
        dem_free(d);
        return NULL;
    }
    for (int b = 0; b <= d->threads; b++)
        d->wlo[b] = (int)((long)n * b / d->threads);
    memcpy(d->x, xyz, 3 * (size_t)n * sizeof(double));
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

void dem_tally_add(struct dem_tally *acc, const struct dem_tally *t)
{
    for (int k = 0; k < 2; k++) {
        acc->events[k] += t->events[k];
        acc->se_sum[k] += t->se_sum[k];
    }
    for (int c = 0; c < 2; c++)
        for (int k = 0; k < MS_SPECTRUM_BINS; k++)
            acc->hist[c][k] += t->hist[c][k];
    acc->dissipated_j += t->dissipated_j;
    acc->drive_j += t->drive_j;
    acc->completed += t->completed;
    acc->completed_diss_j += t->completed_diss_j;
}

void dem_take_tally(struct dem *d, struct dem_tally *out)
{
    memset(out, 0, sizeof *out);
    for (int b = 0; b < d->threads; b++) {
        dem_tally_add(out, &d->tally[b].t);
        memset(&d->tally[b].t, 0, sizeof d->tally[b].t);
    }
}

double dem_time(const struct dem *d)
{
    return d->t;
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

const double *dem_forces(const struct dem *d)
{
    return d->f;
}

const int *dem_ids(const struct dem *d)
{
    return d->id;
}

const struct ms_pose *dem_pose(const struct dem *d)
{
    return &d->pose;
}

int dem_simd_path(const struct dem *d)
{
    return d->simd;
}

long dem_rebuilds(const struct dem *d)
{
    return d->rebuilds;
}

double dem_kinetic(const struct dem *d)
{
    /* E_kin = sum 1/2 m v^2 + 1/2 I w^2 */
    double kt = 0.0, kr = 0.0;
    for (size_t k = 0; k < 3 * (size_t)d->n; k++) {
        kt += d->v[k] * d->v[k];
        kr += d->w[k] * d->w[k];
    }
    return 0.5 * d->m * kt + 0.5 * d->inertia * kr;
}

double dem_potential(const struct dem *d)
{
    /* E_pot = -sum m g . x (uniform gravity, lab frame) */
    double s = 0.0;
    for (int i = 0; i < d->n; i++)
        s -= vdot(d->p.gravity, &d->x[3 * i]);
    return d->m * s;
}

double dem_elastic(const struct dem *d)
{
    return d->elastic;
}

/* ------------------------------------------------------------ stages */

/* The consecutive blocks b0 .. b1-1 that one call of a stage runs, block
 * b being media [lo[b], lo[b + 1]) with its own slots (tally, energy,
 * log buffer, rebuild flag); lo is d->wlo, or {0, n} for dem_prime's one
 * block. `gather`: the blocks are of several, so cross-range shares wait
 * in pair_out. A stage over a span is the stage over each of its blocks
 * in turn, bit for bit (the file-top comment): the streaming loops are
 * element-wise, and the force loop switches the slots at each block end. */
struct span {
    const int *lo;
    int b0, b1, gather;
};

/* Thread k of m: blocks [k nb / m, (k + 1) nb / m). */
static struct span span_of(const struct dem *d, int k, int m)
{
    const int nb = d->threads;
    return (struct span){.lo = d->wlo,
                         .b0 = (int)((long)k * nb / m),
                         .b1 = (int)((long)(k + 1) * nb / m),
                         .gather = nb > 1};
}

/* One thread's share of the step (a span) and its own copy of the mill
 * clock and pose. */
struct worker {
    struct span sp;
    double t;
    struct ms_pose pose;
};

/* The three wall slots of medium i (side, top lid, bottom lid); a slot is
 * visited while the medium is within reach or the slot's contact lasts. */
static inline __attribute__((always_inline)) void walls_of(struct dem *d, int i,
                                                           struct dem_tally *ta,
                                                           struct ev_buf *eb,
                                                           double *uel)
{
    static const double up[3] = {0, 0, 1}, dn[3] = {0, 0, -1};
    const double r = d->r;
    const double *pj = &d->xj[3 * i];
    struct wslot *ws = &d->ws[NSLOT * i];
    /* the side wall's normal only for a contact (chamber_side_gap) */
    if (chamber_side_gap(&d->p.geom, pj) < r || ws[SLOT_SIDE].active) {
        double nj[3], rw;
        double gs = chamber_side(&d->p.geom, pj, nj, &rw);
        wall_contact(d, i, &ws[SLOT_SIDE], MS_WALL_SIDE, gs, nj, rw, d->f,
                     d->tq, ta, eb, uel);
    }
    double gt = d->p.geom.hz - pj[2], gb = d->p.geom.hz + pj[2];
    if (gt < r || ws[SLOT_TOP].active)
        wall_contact(d, i, &ws[SLOT_TOP], MS_WALL_TOP, gt, up, 0.0, d->f, d->tq,
                     ta, eb, uel);
    if (gb < r || ws[SLOT_BOTTOM].active)
        wall_contact(d, i, &ws[SLOT_BOTTOM], MS_WALL_BOTTOM, gb, dn, 0.0, d->f,
                     d->tq, ta, eb, uel);
}

/*
 * The law of the contact of list entry e (row i, partner j) at centre
 * distance dist2^(1/2) < 2r along dx = x_j - x_i: updates the entry's
 * spring, fills *o. dem_simd.c evaluates the same operations, in the same
 * order, four contacts at a time (its file-top comment); a change here is
 * a change there.
 */
static inline __attribute__((always_inline)) void
pair_law(struct dem *d, const struct pair_k *pk, int e, int i,
         const double dx[3], double dist2, struct pair_res4 *o)
{
    struct pair *q = &d->pairs[e];
    const int j = q->j;
    /* Overlap delta = 2r - |x_j - x_i|, normal n from i to j, the contact
     * point at r - delta/2 from either centre. */
    double dist = sqrt(dist2);
    double n[3] = {dx[0] / dist, dx[1] / dist, dx[2] / dist};
    double delta = pk->two_r - dist;
    double rc = pk->r - 0.5 * delta;
    double arm[3] = {rc * n[0], rc * n[1], rc * n[2]};
    /* Relative velocity of the contact points, i minus j:
     * v_i - v_j + (w_i + w_j) x (rc n). */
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
    struct contact_out c;
    contact_force(d, n, delta, pk->rstar, pk->mstar, rc, vh, ve, wr, pk->inv2,
                  q->xi, &q->ut, &c);
    /* Torque of the contact force about each centre: the arm is rc n from
     * i and -rc n from j, the force F on i and -F on j, so both get
     * rc n x F_t; the rolling torque is opposite on the two. */
    double ft[3] = {c.f[0] + c.fn * n[0], c.f[1] + c.fn * n[1],
                    c.f[2] + c.fn * n[2]};
    double tc[3];
    vcross(arm, ft, tc);
    for (int k = 0; k < 3; k++) {
        o->f[k][0] = c.f[k];
        o->tp[k][0] = tc[k] + c.troll[k];
        o->tm[k][0] = tc[k] - c.troll[k];
        o->n[k][0] = n[k];
        o->ve[k][0] = ve[k];
        o->arm[k][0] = arm[k];
    }
    o->fn[0] = c.fn;
    o->diss[0] = c.diss;
    o->uel[0] = c.uel;
    o->vn[0] = vdot(ve, n);
}

/*
 * What the contact in lane l of o, list entry e (row i), does: its event
 * (start, log), its dissipation and energy, i's share to f/tq; so does j's when
 * j < i1 (same block), else it is appended at *out for j's owner. Both paths of
 * the pair law end here, in list order, so their sums are the same.
 */
static inline __attribute__((always_inline)) void
pair_apply(struct dem *d, int e, int i, int i1, const struct pair_res4 *o,
           int l, struct dem_tally *ta, struct ev_buf *eb, double *uel,
           struct pair_out **out)
{
    struct pair *q = &d->pairs[e];
    const int j = q->j;
    if (!q->active) {
        q->active = 1;
        double se = event_begin(d, ta, DEM_MEDIA_MEDIA, o->vn[l]);
        if (eb && d->measuring) {
            const double *x = &d->x[3 * i];
            double cp[3] = {x[0] + o->arm[0][l], x[1] + o->arm[1][l],
                            x[2] + o->arm[2][l]};
            double n[3] = {o->n[0][l], o->n[1][l], o->n[2][l]};
            double ve[3] = {o->ve[0][l], o->ve[1][l], o->ve[2][l]};
            q->active = ev_open_contact(d, i, j, se, n, ve, cp, o->fn[l]);
        }
    } else if (eb && q->active >= 2) {
        ev_peak(d->ev, q->active, o->fn[l]);
    }
    q->diss += o->diss[l];
    double *fi = &d->f[3 * i], *ti = &d->tq[3 * i];
    for (int k = 0; k < 3; k++) {
        fi[k] += o->f[k][l];
        ti[k] += o->tp[k][l];
    }
    if (j < i1) {
        double *fj = &d->f[3 * j], *tj = &d->tq[3 * j];
        for (int k = 0; k < 3; k++) {
            fj[k] -= o->f[k][l];
            tj[k] += o->tm[k][l];
        }
    } else {
        struct pair_out *po = (*out)++;
        po->j = j;
        for (int k = 0; k < 3; k++) {
            po->f[k] = -o->f[k][l];
            po->t[k] = o->tm[k][l];
        }
    }
    if (d->measuring)
        ta->dissipated_j += o->diss[l];
    *uel += o->uel[l];
}

/* FORCES of the blocks of sp: their wall contacts and their rows of the
 * half list (a pair out of reach ends its contact, if it had one), each
 * block's into its own tally, energy and log buffer, with the partner
 * shares beyond its own end appended to its part of po (dem_int.h).
 * eb: the log buffers (one per block), or NULL; `mesh`: the jar is a
 * triangle mesh; `simd`: the AVX2 law has computed the span's contacts
 * first (in list order, one call: the lane law is per contact;
 * dem_simd.c) and the loop only applies them. All three are
 * constants at each call site (stage_forces), so each copy of the loop
 * holds only its own code: without a log, the loop without the log's; in
 * an analytic jar, the loop without the mesh's. */
static inline __attribute__((always_inline)) void
forces_of(struct dem *d, const struct span *sp, struct ev_buf *eb,
          const int mesh, const int simd)
{
    const struct pair_k pk = dem_pair_k(d);
    const double tr2 = pk.two_r * pk.two_r;
    const long off = d->nstart[sp->lo[sp->b0]];
    const int *ce = simd ? &d->pcand[off] : NULL;
    const int *pe = simd ? &d->pend[off] : NULL;
    struct pair_res4 *res = simd ? &d->pres[off / 4 + sp->b0] : NULL;
    long nx = 0;
    const long nc = simd ? dem_pairs_avx2(d, &pk, sp->lo[sp->b0],
                                          sp->lo[sp->b1], off, res, &nx)
                         : 0;
    long c = 0, x = 0;
    /* f and tq of the blocks are zero here: DRIFT zeroed them (dem_prime
     * for the first pass). */
    for (int bl = sp->b0; bl < sp->b1; bl++) {
        const int i1 = sp->lo[bl + 1];
        struct dem_tally *ta = &d->tally[bl].t;
        struct ev_buf *ebl = eb ? &eb[bl] : NULL;
        struct pair_out *const out0 =
            sp->gather && d->po ? &d->po[d->nstart[sp->lo[bl]]] : NULL;
        struct pair_out *out = out0;
        double uel = 0.0;
        for (int i = sp->lo[bl]; i < i1; i++) {
            const double *xi = &d->x[3 * i];
            if (mesh)
                dem_mesh_walls(d, i, ta, ebl, &uel);
            else if (d->p.walls)
                walls_of(d, i, ta, ebl, &uel);
            if (simd) {
                /* The row's contacts and ending contacts, merged in list
                 * order: the order of the scalar loop below, without
                 * walking the entries that do neither. */
                const int e1 = d->nstart[i + 1];
                for (;;) {
                    const int a = c < nc && ce[c] < e1 ? ce[c] : e1;
                    const int b = x < nx && pe[x] < e1 ? pe[x] : e1;
                    if (a < b) {
                        pair_apply(d, a, i, i1, &res[c >> 2], (int)(c & 3), ta,
                                   ebl, &uel, &out);
                        c++;
                    } else if (b < e1) {
                        struct pair *q = &d->pairs[b];
                        event_end(d, ta, ebl, &q->active, q->xi, &q->ut,
                                  &q->diss);
                        x++;
                    } else {
                        break;
                    }
                }
                continue;
            }
            for (int e = d->nstart[i]; e < d->nstart[i + 1]; e++) {
                struct pair *q = &d->pairs[e];
                const double *xk = &d->x[3 * q->j];
                double dx[3] = {xk[0] - xi[0], xk[1] - xi[1], xk[2] - xi[2]};
                double dist2 = vdot(dx, dx);
                if (dist2 < tr2) {
                    struct pair_res4 o;
                    pair_law(d, &pk, e, i, dx, dist2, &o);
                    pair_apply(d, e, i, i1, &o, 0, ta, ebl, &uel, &out);
                } else if (q->active) {
                    event_end(d, ta, ebl, &q->active, q->xi, &q->ut, &q->diss);
                }
            }
        }
        d->uel_t[bl * PAD] = uel;
        if (out0)
            d->nout_t[bl * PAD] = out - out0;
    }
}

static void stage_forces(struct dem *d, const struct span *sp)
{
    struct ev_buf *eb = d->ev ? d->ev->buf : NULL;
    if (d->simd == DEM_SIMD_AVX2) {
        if (d->p.geom.mesh)
            forces_of(d, sp, eb, 1, 1);
        else
            forces_of(d, sp, eb, 0, 1);
    } else if (d->p.geom.mesh) {
        if (eb)
            forces_of(d, sp, eb, 1, 0);
        else
            forces_of(d, sp, NULL, 1, 0);
    } else {
        if (eb)
            forces_of(d, sp, eb, 0, 0);
        else
            forces_of(d, sp, NULL, 0, 0);
    }
}

/* DRIFT of the blocks of sp: half kick, drift and velocity estimate
 * (which also zeroes their forces for FORCES), then the jar frame and
 * the rebuild flag, all element-wise (dem_stream.c); the span's flag is
 * its first block's, the others' are cleared. */
static void stage_drift(struct dem *d, const struct span *sp,
                        const struct ms_pose *pose)
{
    const int i0 = sp->lo[sp->b0], i1 = sp->lo[sp->b1];
    dem_stream_kick_drift(d, i0, i1);
    d->need_t[sp->b0 * PAD] = dem_stream_jar_frame(d, i0, i1, pose);
    for (int b = sp->b0 + 1; b < sp->b1; b++)
        d->need_t[b * PAD] = 0;
}

/*
 * KICK of the blocks of sp: add the cross-range partner shares and
 * gravity m g, then (second) the second half kick v += F dt/2m. The
 * shares into the span's media are those of the earlier blocks' parts of
 * po, walked in block order and each part in its order: so every medium
 * j receives its shares in increasing list entry, whatever the span, and
 * each medium's sum is its own (shares, then gravity).
 */
static void stage_kick(struct dem *d, const struct span *sp, int second)
{
    const double mg[3] = {d->m * d->p.gravity[0], d->m * d->p.gravity[1],
                          d->m * d->p.gravity[2]};
    double *f = d->f, *tq = d->tq;
    const int i0 = sp->lo[sp->b0], i1 = sp->lo[sp->b1];
    if (sp->gather)
        for (int a = 0; a + 1 < sp->b1; a++) {
            const long no = d->nout_t[a * PAD];
            if (no == 0)
                continue;
            const struct pair_out *o = &d->po[d->nstart[d->wlo[a]]];
            for (long k = 0; k < no; k++) {
                const int j = o[k].j;
                if (j < i0 || j >= i1)
                    continue;
                for (int c = 0; c < 3; c++) {
                    f[3 * j + c] += o[k].f[c];
                    tq[3 * j + c] += o[k].t[c];
                }
            }
        }
    for (int j = i0; j < i1; j++)
        for (int k = 0; k < 3; k++)
            f[3 * j + k] += mg[k];
    if (second)
        dem_stream_kick(d, i0, i1);
}

/* Wait until every worker has finished the current stage. */
static inline void sync_workers(const struct dem *d)
{
    if (d->team)
        dem_team_sync(d->team);
}

static void elastic_sum(struct dem *d)
{
    double uel = 0.0;
    for (int b = 0; b < d->threads; b++)
        uel += d->uel_t[b * PAD];
    d->elastic = uel;
}

/*
 * nsteps steps as worker wk (every worker of the team runs this, the same
 * stages in the same order). A rebuild error stops every worker at the
 * same step and is left in d->step_err.
 */
static void worker_steps(struct dem *d, struct worker *wk, long nsteps)
{
    const int nb = d->threads;
    for (long s = 0; s < nsteps; s++) {
        wk->t += d->p.dt;
        if (d->p.pose)
            d->p.pose(d->p.motion, wk->t - d->t_motion, &wk->pose);
        else
            mill_pose_rest(&wk->pose);
        stage_drift(d, &wk->sp, &wk->pose);
        if (wk->sp.b0 == 0) {
            d->t = wk->t;
            d->pose = wk->pose;
        }
        sync_workers(d);
        int any = 0;
        for (int b = 0; b < nb; b++)
            any |= d->need_t[b * PAD];
        if (any) {
            if (wk->sp.b0 == 0)
                d->step_err = dem_list_rebuild(d);
            sync_workers(d);
            if (d->step_err != MS_OK)
                return;
        }
        stage_forces(d, &wk->sp);
        sync_workers(d);
        stage_kick(d, &wk->sp, 1);
    }
}

ms_err dem_prime(struct dem *d)
{
    /* One block over all media: every partner is in range. */
    const int lo[2] = {0, d->n};
    const struct span all = {.lo = lo, .b0 = 0, .b1 = 1, .gather = 0};
    const double hm = 0.5 * d->p.dt / d->m, hi = 0.5 * d->p.dt / d->inertia;
    update_pose(d);
    if (dem_stream_jar_frame(d, 0, d->n, &d->pose)) {
        ms_err err = dem_list_rebuild(d);
        if (err != MS_OK)
            return err;
    }
    /* The velocity estimate uses the last forces: none yet. */
    memset(d->f, 0, 3 * (size_t)d->n * sizeof(double));
    memset(d->tq, 0, 3 * (size_t)d->n * sizeof(double));
    for (size_t k = 0; k < 3 * (size_t)d->n; k++) {
        d->ve[k] = d->v[k] + d->f[k] * hm;
        d->we[k] = d->w[k] + d->tq[k] * hi;
    }
    for (int b = 0; b < d->threads; b++)
        d->uel_t[b * PAD] = 0.0;
    stage_forces(d, &all);
    stage_kick(d, &all, 0);
    elastic_sum(d);
    return MS_OK;
}

/* The arguments of one dem_step call, for its workers. */
struct step_call {
    struct dem *d;
    long nsteps;
    double t0;
};

static void step_worker(void *ctx, int k, int m)
{
    struct step_call *c = ctx;
    struct worker wk = {.sp = span_of(c->d, k, m), .t = c->t0};
    worker_steps(c->d, &wk, c->nsteps);
}

ms_err dem_step(struct dem *d, long nsteps)
{
    d->step_err = MS_OK;
    while (nsteps > 0 && d->step_err == MS_OK) {
        /* t0 read before any worker runs: worker 0 updates d->t */
        struct step_call c = {.d = d, .nsteps = nsteps, .t0 = d->t};
        if (d->team) {
            int m = dem_team_pick(d->team, &c.nsteps);
            dem_team_run(d->team, m, c.nsteps, step_worker, &c);
        } else {
            step_worker(&c, 0, 1);
        }
        nsteps -= c.nsteps;
    }
    elastic_sum(d);
    return d->step_err;
}

void dem_set_team(struct dem *d, int m)
{
    if (d->team)
        dem_team_force(d->team, m);
}

void dem_team_steps(const struct dem *d, long *full, long *all)
{
    *full = *all = 0;
    if (d->team)
        dem_team_counts(d->team, full, all);
}
