/*
 * dem_int.h — internals shared by dem.c (forces and the stepper) and
 * dem_list.c (cell grid, neighbour list, renumbering).
 * Private to those two files; everything else goes through dem.h.
 *
 * Invariants the two files rely on (see the essay at the top of dem.c):
 * - the half list is CSR: row i is pairs[nstart[i] .. nstart[i+1]), entries
 *   j > i sorted by j, each owning its contact history;
 * - worker w owns media wlo[w] .. wlo[w+1]-1 (fixed by n and the thread
 *   count for the life of the engine);
 * - with several workers, block w's FORCES appends, in increasing entry
 *   order, one pair_out for each of its rows' contacts whose partner lies
 *   beyond its range (a cross-range contact) at po[nstart[wlo[w]] ..],
 *   nout_t[w * PAD] of them; nothing else is in po.
 */
#ifndef MILLSIM_DEM_INT_H
#define MILLSIM_DEM_INT_H

#include "dem.h"

#define SKIN_FRACTION 0.1 /* neighbour skin / diameter */

struct pair {
    int j;
    int active; /* 0: apart; 1: in contact; >= 2: in contact and logged,
                   the open record's handle (dem_events.h) */
    double xi[3];
    double ut;
    double diss;
};

/* What a cross-range pair contact does to its partner j: written by the
 * worker that owns i, gathered by the worker that owns j. */
struct pair_out {
    double f[3];
    double t[3];
    int j;
};

/* The results of up to four media–media contacts, lane l of each array
 * (struct of arrays, so that the four-lane law stores each with one
 * instruction; the scalar law fills lane 0): from the pair law (scalar:
 * dem.c's pair_law; AVX2: dem_simd.c) to its bookkeeping (dem.c's
 * pair_apply, in list order). */
struct pair_res4 {
    double f[3][4];  /* contact force on i */
    double tp[3][4]; /* torque on i: rc n x F_t + tau_roll */
    double tm[3][4]; /* torque on j: rc n x F_t - tau_roll */
    double fn[4];    /* normal force (positive = repulsive) */
    double diss[4];  /* energy dissipated this step */
    double uel[4];   /* energy stored in the springs */
    double vn[4];    /* ve . n: the impact speed when the contact begins */
    /* for the collision log only: */
    double n[3][4];   /* unit normal from i to j */
    double ve[3][4];  /* relative contact velocity */
    double arm[3][4]; /* rc n, centre of i to the contact point */
};

/* Constants of every media–media contact, computed once per pass. */
struct pair_k {
    double r, two_r;
    double rstar, mstar; /* equal spheres: 1/R* = 2/r, 1/m* = 2/m */
    double inv2;         /* 1/I_i + 1/I_j = 2/I */
};

/* Per-worker scalars, padded to their own cache lines (false sharing). */
#define PAD 8 /* doubles / ints per 64-byte line */

struct tally_slot {
    struct dem_tally t;
    char pad[64];
};

struct wslot {
    int active; /* as struct pair's */
    double xi[3];
    double ut;
    double diss;
};

enum { SLOT_SIDE = 0, SLOT_TOP = 1, SLOT_BOTTOM = 2, NSLOT = 3 };

/* A mesh wall contact's slot: the history and what identifies the contact
 * from one step to the next (its normal, merged counting; its triangle,
 * per-triangle counting). dem_mesh_walls.c. */
#define MSLOT 4
struct mslot {
    struct wslot w;
    double key[3];
    int tri;
};

struct dem {
    struct dem_params p;
    int n;
    double r, m, inertia;
    double cdamp;        /* -2 sqrt(5/6) beta (> 0) */
    double se_factor[2]; /* Eq. 4 without v^2, by contact type */
    double t, t_motion;
    struct ms_pose pose;
    int measuring;

    double *x, *v, *w, *f, *tq;
    double *ve, *we; /* full-step velocity estimates for the force stage */
    double *xj, *xb; /* jar-frame position now / at the last list build */
    struct wslot *ws;
    struct mslot *msl, *msl_tmp; /* mesh chambers: MSLOT per medium */
    int *mstart, *mlist;         /* mesh: each medium's candidate triangles
                                    (CSR, rebuilt with the list); an entry
                                    -1 - k is plane patch k (its plane:
                                    dem_mesh.c fold_patches) */
    long mcap;
    double mcut;      /* mesh: the distance of those candidates */
    int *mnear, *mnn; /* mesh: near lists (dem_mesh_near.c), stale if < 0 */
    double *mref;     /* mesh: where each near list was taken */
    double *mpl;      /* mesh: each near-list entry's plane n, off (4 each) */
    double *msr;      /* mesh: each near-list entry's plane offset at mref */
    double *mband;    /* mesh: each near list's reference normal, spread, least
                         and largest offset (6; dem_mesh_near.c) */
    double *mlb;      /* mesh: a lower bound of each candidate's distance
                         from mref (dem_mesh_near.c), beside mlist */
    unsigned char *mact; /* mesh: 1 where some slot of the medium's is active
                            (dem_mesh_walls below; dem_mesh_near.c) */
    long mncap;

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
    int *id, *id_tmp; /* original indices (p.track_ids), else NULL */
    double *scratch;
    struct wslot *ws_tmp;
    struct pair *pairs_tmp;
    long cap_tmp;

    /* workers (threads) */
    int threads;
    int *wlo;                 /* threads + 1: media range of each worker */
    int *need_t;              /* per worker: "rebuild needed", padded */
    struct pair_out *po;      /* cross-range contacts' shares, by block */
    long *nout_t;             /* per worker: its shares in po, padded */
    long cap_po;              /* entries po has room for */
    double *uel_t;            /* per worker: elastic energy, padded */
    struct tally_slot *tally; /* per worker */
    ms_err step_err;          /* a rebuild's error, seen by every worker */
    struct ev_log *ev;        /* collision log (p.log_events), else NULL */
    struct dem_team *team;    /* threads > 1: the workers (dem_team.h) */

    /* pair law path (dem_simd.h): DEM_SIMD_SCALAR or DEM_SIMD_AVX2; the
     * AVX2 path's contacts of the pass, npairs room (dem_simd_reserve) */
    int simd;
    struct pair_res4 *pres; /* npairs / 4 + threads + 1 blocks */
    int *pcand, *prow;      /* each contact's list entry and row (npairs) */
    int *pend;              /* the entries whose contact ends (npairs) */
    int *pej, *per;         /* each list entry's partner j and row i, as
                               the list was built (npairs) */
    long cap_pres;          /* entries pcand, prow, pend have room for */

    double elastic;
    double skin;
    long rebuilds;
};

static inline struct pair_k dem_pair_k(const struct dem *d)
{
    return (struct pair_k){.r = d->r,
                           .two_r = 2.0 * d->r,
                           .rstar = 0.5 * d->r,
                           .mstar = 0.5 * d->m,
                           .inv2 = 2.0 / d->inertia};
}

/* Size the cell grid over the jar (or, without walls, the start box of
 * xyz) and allocate it. MS_ENOMEM on allocation failure. */
MS_MUST_CHECK ms_err dem_list_grid(struct dem *d, const double *xyz);

/* Rebuild the neighbour list from the jar-frame positions xj, carrying
 * every contact history over; renumber the media first when p.reorder is
 * set; with several workers make room for the cross-range shares
 * (dem_int.h: po). MS_EUNSTABLE when a
 * medium has left the chamber or is not finite, MS_ENOMEM on OOM. */
MS_MUST_CHECK ms_err dem_list_rebuild(struct dem *d);

struct ev_buf; /* dem_events.h */

/* The wall contacts of medium i in a mesh chamber (dem_mesh_walls.c); eb: the
 * block's collision-log buffer, or NULL. dem_mesh_walls below calls it
 * only for a medium that has candidates or an active contact. */
void dem_mesh_walls_of(struct dem *d, int i, struct dem_tally *ta,
                       struct ev_buf *eb, double *uel);

/* The same, for every medium at every step: one away from the walls (no
 * candidate triangle since the last rebuild, no contact to end; most of
 * a charge) costs a test, not a call (docs/meshes.md#speed). Inline, as
 * dem_mesh_near below. */
static inline void dem_mesh_walls(struct dem *d, int i, struct dem_tally *ta,
                                  struct ev_buf *eb, double *uel)
{
    /* mact, one byte a medium, not the slots' own flags: those lie on
     * four cache lines of its 320 bytes of slots, which every medium's test at
     * every step fetched anew (most D1 misses of a mesh run's stepping) */
    if (d->mact[i] || d->mstart[i + 1] > d->mstart[i])
        dem_mesh_walls_of(d, i, ta, eb, uel);
}

/* Each medium's candidate triangles: those within r + skin/2 of it now
 * (jar frame), so, like the neighbour list, valid until the next rebuild
 * (dem_mesh.c; called by dem_list_rebuild after renumbering). Also the
 * mesh's escape check, from the same pass over the cells: MS_EUNSTABLE
 * when a medium is outside the jar by more than half its radius (the
 * lists are then complete but the run has blown up). */
MS_MUST_CHECK ms_err dem_mesh_candidates(struct dem *d);

/* Mark every near list stale after dem_mesh_candidates has rebuilt the
 * candidates (within mcut) and size their storage: MS_ENOMEM on OOM
 * (dem_mesh_near.c). */
MS_MUST_CHECK ms_err dem_mesh_near_reset(struct dem *d);

/* The near lists' own skin, as a fraction of the neighbour skin: smaller
 * refreshes more often (each a pass over the rebuild's list), larger keeps
 * more triangles per step. 0.02 to 0.1 cost about the same and 0.25
 * clearly more on the 1024-segment cylinder and the 4096-segment stadium
 * (the mesh functions' share of the samples against the pair forces',
 * perf record of millsim bench --quick --case ...; docs/meshes.md#speed). */
#define MESH_NEAR_SKIN 0.05

/* A medium with this few candidates uses them as they are: a near list
 * would save less than it costs (a coarse mesh: at 64 segments a medium
 * at the wall has two to four). */
#define MESH_NEAR_MIN 8

/* Relative slack on the near cut against rounding: a superset is harmless
 * (the step rejects what it cannot touch), a missing triangle is not. */
#define MESH_NEAR_SLACK 1e-9

/* The most entries a plane band passes on to the step's tests (more:
 * the whole list is tested, dem_mesh_walls.c band_select). */
#define MESH_BAND_CAP 64

/* A near list this long or longer has a plane band: a shorter one is
 * tested whole (the band's setup and bounds would cost more than the
 * plane tests they save: a coarse mesh's lists hold a few entries). */
#define MESH_BAND_MIN 12

/* The plane band of medium i's near list at the medium's position
 * (dem_mesh_near.c): every entry whose plane offset at mref, d->msr[e],
 * lies outside (*lo, *hi) fails a step's plane test there. 0 (no band:
 * test every entry) when the position is not finite; 2 when every entry's
 * offset lies outside (the band is empty), else 1. */
int dem_mesh_near_band(const struct dem *d, int i, double *lo, double *hi);

/* Take medium i's near list afresh from its candidates (dem_mesh_near.c):
 * its length, *cand pointing at it. */
int dem_mesh_near_refresh(struct dem *d, int i, const int **cand);

/* Medium i's near list: the candidates it can touch while it stays near
 * where the list was taken (taken afresh when it has moved on), in
 * candidate order; its length, *cand pointing at it (NULL when 0). Called
 * by the worker that owns i (dem_mesh_walls.c); inline, as it runs for every
 * medium at every step. */
static inline int dem_mesh_near(struct dem *d, int i, const int **cand)
{
    const int c0 = d->mstart[i], nc = d->mstart[i + 1] - c0;
    *cand = NULL;
    if (nc == 0)
        return 0;
    *cand = &d->mlist[c0];
    if (nc <= MESH_NEAR_MIN || !d->mnn)
        return nc;
    const double half = 0.5 * MESH_NEAR_SKIN * d->skin;
    const double *p = &d->xj[3 * i], *ref = &d->mref[3 * i];
    double a = p[0] - ref[0], b = p[1] - ref[1], c = p[2] - ref[2];
    if (d->mnn[i] >= 0 && a * a + b * b + c * c < half * half) {
        *cand = &d->mnear[c0];
        return d->mnn[i];
    }
    return dem_mesh_near_refresh(d, i, cand);
}

#endif /* MILLSIM_DEM_INT_H */
