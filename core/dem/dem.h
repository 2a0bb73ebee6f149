/*
 * dem.h — the DEM engine (core-internal; also used by the physics tests).
 *
 * Monodisperse spheres in an analytic chamber whose walls move rigidly
 * with the mill (struct ms_pose, the one pose type). Everything is integrated
 * in the lab (inertial) frame; only the wall queries and the neighbour-list
 * bookkeeping use jar-frame coordinates. ms_run() in run.c drives this engine
 * through settling, warm-up and measurement.
 */
#ifndef MILLSIM_DEM_H
#define MILLSIM_DEM_H

#include <math.h>
#include <stdint.h>

#include "chamber.h"
#include "mill.h"
#include "millsim/dem/millsim.h"

enum { DEM_MEDIA_MEDIA = 0, DEM_MEDIA_WALL = 1 };

/* Everything the engine counts while measuring; kept per worker block and
 * summed in block order. */
struct dem_tally {
    uint64_t events[2];                 /* contact starts by type */
    double se_sum[2];                   /* sum of SE_normal (Eq. 4) by type */
    uint64_t hist[2][MS_SPECTRUM_BINS]; /* spectrum counts by type */
    double dissipated_j;                /* all contact dissipation */
    double drive_j;                     /* work of the walls on the media */
    uint64_t completed;                 /* contact events that ended */
    double completed_diss_j; /* energy dissipated over those events */
};

/* Pose callback: where the jar of motion mo is at mill time t (t <= 0: at
 * rest); a mill's pose function (mill.h) is one. */
typedef void (*dem_pose_fn)(const struct mill_motion *mo, double t,
                            struct ms_pose *out);

struct dem_params {
    double radius;      /* m */
    double density;     /* kg/m^3 */
    double e_star;      /* effective Young's modulus E* (Pa) */
    double g_star;      /* effective shear modulus G* (Pa) */
    double restitution; /* e */
    double mu_s;        /* static (sliding) friction */
    double mu_r;        /* rolling friction */
    double dt;          /* time step (s) */
    double gravity[3];  /* lab frame, m/s^2 */
    double wall_mass;   /* kg, for Eq. 4; 0 = infinite */
    struct chamber_geom geom;
    int walls;        /* 0: no chamber walls (free-space tests) */
    dem_pose_fn pose; /* NULL: walls at rest at the origin */
    const struct mill_motion *motion; /* pose's constants, borrowed */
    int threads;    /* worker blocks (and threads, dem_team.h); <= 0: 1 */
    int reorder;    /* renumber media in cell order at each list
                       rebuild (faster for large charges; indices
                       then change, so tests of single media keep
                       it off) */
    int track_ids;  /* keep each medium's original index (dem_ids);
                       costs one int copy per renumbering, so only
                       the frame output asks for it */
    int log_events; /* keep a collision log (dem_events_drain); implies
                       track_ids */
    int simd;       /* pair law path: 0 (DEM_SIMD_AUTO) the environment's
                       MILLSIM_SIMD, else AVX2 where the CPU has it;
                       DEM_SIMD_SCALAR; DEM_SIMD_AVX2 (dem_simd.h). dem_new fails on
                       a path dem_simd_resolve refuses; ms_run resolves
                       it first, to say why. */
};

struct dem;

/* Effective moduli of two equal materials
 * (docs/physics.md#effective-properties):
 * 1/E* = 2 (1 - nu^2)/E, 1/G* = 2 (2 - nu)/G, E = 2 G (1 + nu). */
void dem_moduli(double shear_modulus, double poisson, double *e_star,
                double *g_star);

/* New engine with n media at rest at lab positions xyz[3n]. NULL on OOM. */
struct dem *dem_new(const struct dem_params *p, int n, const double *xyz);
void dem_free(struct dem *d); /* NULL-safe */

/* Set the velocity / spin of media i (lab frame); call before dem_prime. */
void dem_set_velocity(struct dem *d, int i, const double v[3],
                      const double w[3]);

/* Compute the forces of the initial state (once, before stepping). */
MS_MUST_CHECK ms_err dem_prime(struct dem *d);

/* Advance n steps. The mill clock is t_sim - t_motion_start. Slicing
 * changes nothing: dem_step(d, a) then dem_step(d, b) leaves the state
 * dem_step(d, a + b) leaves, bit for bit (callers slice by wall time). */
MS_MUST_CHECK ms_err dem_step(struct dem *d, long n);

/* Steps dem_step ran so far with one thread per block (*full), and in all
 * (*all); with one block both stay 0. The rest ran on one thread
 * (dem_team.c: the team shrinks when a second thread does not pay). */
void dem_team_steps(const struct dem *d, long *full, long *all);

/* Run every later dem_step on m threads (m <= 0: chosen by timing, the
 * default); no-op with one block. For tests: no result depends on m. */
void dem_set_team(struct dem *d, int m);

/* Mill clock origin: the walls start moving at this simulated time. */
void dem_set_motion_start(struct dem *d, double t);

/* Counting on/off (events, dissipation and drive work go to the tally). */
void dem_set_measuring(struct dem *d, int on);

/* Move the tally (summed over the worker blocks, in block order) into
 * *out and clear it. */
void dem_take_tally(struct dem *d, struct dem_tally *out);

/* acc += t, field by field (the one place tallies are summed). */
void dem_tally_add(struct dem_tally *acc, const struct dem_tally *t);

/* Collision log (p.log_events; docs/collisions.md): hand the events
 * finished so far to the events member of each sink (block by block, the
 * sinks in order; none: they are dropped) and clear them. MS_ECANCELLED
 * if a sink returned nonzero, MS_ENOMEM if the log lost an event for want
 * of memory. MS_OK without a log. */
MS_MUST_CHECK ms_err dem_events_drain(struct dem *d,
                                      const struct ms_sink *sinks,
                                      size_t n_sinks);

/* Finish every logged contact still open (ended = 0, t_end = now), for
 * the end of the window; the next dem_events_drain() hands them out. */
void dem_events_close_open(struct dem *d);

/* Energies of the current state (after a full step). */
double dem_kinetic(const struct dem *d);   /* translation + rotation, lab */
double dem_potential(const struct dem *d); /* gravity, -sum m g.x */
double dem_elastic(const struct dem *d);   /* stored in contact springs
                                              at the last force pass */

double dem_time(const struct dem *d);
const double *dem_positions(const struct dem *d);  /* lab, 3n */
const double *dem_velocities(const struct dem *d); /* lab, 3n */
const double *dem_spins(const struct dem *d);      /* lab, 3n */
/* Total force on each medium (contacts + gravity) at the last force pass,
 * i.e. at the current positions after dem_prime or dem_step (lab, 3n). */
const double *dem_forces(const struct dem *d);
/* Original index (0..n-1, the order of dem_new's xyz) of the medium now at
 * index i, or NULL unless dem_params.track_ids was set. */
const int *dem_ids(const struct dem *d);
/* Pose of the jar at the current time. */
const struct ms_pose *dem_pose(const struct dem *d);
/* The pair law path in use: DEM_SIMD_SCALAR or DEM_SIMD_AVX2. */
int dem_simd_path(const struct dem *d);
/* Number of neighbour-list rebuilds so far (for the bench). */
long dem_rebuilds(const struct dem *d);

/* Spectrum bin of a stressing energy (5 bins per decade, 1e-12..1 J):
 * bin k covers [10^(-12 + k/5), 10^(-12 + (k+1)/5)) J. Inline: the force
 * loop counts every contact's bin (dem_wall.h), in dem.c and dem_mesh_walls.c.
 */
static inline int dem_spectrum_bin(double se)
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

/* Lower edge of bin k (dem_law.c). */
double dem_spectrum_edge(int k);

#endif /* MILLSIM_DEM_H */
