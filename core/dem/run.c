/*
 * run.c — ms_run(): one job from its setup (ms_prepare, setup.c) to its
 * result. A run reads only the setup: the plan, the engine's constants,
 * the chamber with its mesh grid, the lattice sites and the mill's motion
 * were all made once, before it.
 *
 * Phases: media placed on random lattice sites (place.c) settle under
 * gravity with the jar at rest (time.settle_s), the mill starts and runs a
 * warm-up (time.warmup_s), then the measurement window (time.measure_s),
 * cut into batches whose means give the standard errors. ms_run() is those
 * named steps in order: build the engine, settle, warm up, measure, reduce
 * to the result. The step counts come from one plan (plan.c), which
 * ms_spec_particle_steps() uses too, so the estimate of a job's cost is
 * exactly what the run does.
 *
 * Quantities (Emax paper, §2.6;
 * docs/physics.md#what-a-simulation-measures):
 *   CF          = contact events begun in the window / window length
 *   SE_normal   = m1 m2 / (2 (m1 + m2)) v_rel,n^2 (1 - e^2) per event (Eq. 4)
 *   P_normal    = CF * mean SE_normal (Eq. 5)
 *   P_total     = energy dissipated in all contacts / window (damping,
 *                 sliding, rolling) — the torque route of Eq. 7 gives the
 *                 same at steady state, and P_drive below is that route
 *   SE_total    = P_total / CF (Eq. 8)
 *   P_drive     = work of the moving walls on the media / window
 *   balance     : drive = dissipated + dE_kin + dE_pot + dE_elastic
 *
 * Outputs are sinks (struct ms_sink, ms_run_opts.sinks): begin before the
 * placement, frames and events between steps, end with the outcome.
 *
 * Frames (a sink's frame member): the stepper cuts its slices so that a
 * frame falls between two dem_step() calls, never inside the force loop;
 * cutting a run into different slices runs the same steps, so frames
 * never change the result. Without a frame member the only cost is one
 * test per slice (see SLICE_S below).
 *
 * Collisions (a sink's events member, docs/collisions.md): the engine logs
 * each contact it counts in the window (dem_params.log_events) and the
 * stepper hands the finished ones out after every slice; when the window
 * closes, the contacts still open are handed out too, as ended = 0. The
 * log is the tally's events one by one, so it adds up to the result.
 */
#include "millsim/dem/millsim.h"

#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include "dem.h"
#include "dem_simd.h"
#include "dem_team.h"
#include "place.h"
#include "plan.h"
#include "setup.h"
#include "vec.h"

double ms_mono_s(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (double)ts.tv_sec + 1e-9 * (double)ts.tv_nsec;
}

/* Standard error of the mean of x[0..n): s / sqrt(n) with the sample
 * variance s^2 = sum (x - mean)^2 / (n - 1) (batch means; e.g. Allen &
 * Tildesley, Computer Simulation of Liquids, §6.4). NAN for n < 2. */
static double sem(const double *x, int n)
{
    if (n < 2)
        return NAN;
    double m = 0.0, s = 0.0;
    for (int i = 0; i < n; i++)
        m += x[i];
    m /= n;
    for (int i = 0; i < n; i++)
        s += (x[i] - m) * (x[i] - m);
    return sqrt(s / (n - 1) / n);
}

/* ---------------------------------------------------------- the engine */

/* Place the charge on the setup's lattice sites (jar frame), move it to
 * the lab at rest (x = c + Q p at the rest pose) and make the engine. */
static ms_err build_engine(const struct ms_setup *su, int threads, int simd,
                           int track_ids, int log_events, struct dem **out,
                           char *msg, size_t msglen)
{
    const struct ms_spec *spec = &su->spec;
    const int n = spec->media_count;
    double *xyz = malloc(3 * (size_t)n * sizeof *xyz);
    if (!xyz)
        return MS_ENOMEM;
    ms_err err = place_media(su->sites, su->nsites, spec->media_diameter_mm, n,
                             spec->seed, xyz);
    if (err != MS_OK) {
        free(xyz);
        snprintf(msg, msglen, "media_count: %d media could not be placed", n);
        return err;
    }
    for (int i = 0; i < n; i++) {
        double q[3];
        vrot(su->rest.rot, &xyz[3 * i], q);
        for (int k = 0; k < 3; k++)
            xyz[3 * i + k] = su->rest.c[k] + q[k];
    }
    struct dem_params p = su->params;
    p.threads = threads;
    p.simd = simd;
    p.track_ids = track_ids;
    p.log_events = log_events;
    struct dem *d = dem_new(&p, n, xyz);
    free(xyz);
    if (!d)
        return MS_ENOMEM;
    dem_set_motion_start(d, (double)su->plan.settle * su->plan.dt);
    *out = d;
    return MS_OK;
}

/* Whether any sink has that member. */
static int sinks_frame(const struct ms_run_opts *o)
{
    for (size_t k = 0; o && k < o->n_sinks; k++)
        if (o->sinks[k].frame)
            return 1;
    return 0;
}

static int sinks_events(const struct ms_run_opts *o)
{
    for (size_t k = 0; o && k < o->n_sinks; k++)
        if (o->sinks[k].events)
            return 1;
    return 0;
}

/* ---------------------------------------------------------- stepping */

/*
 * Stepping in slices of wall-clock time, not of steps: a slice lasts
 * about SLICE_S (one step at least, SLICE_MAX at most), and after each
 * one the progress callback is due if its interval has passed. A cancel
 * is so seen within the interval plus one slice (or one step) however
 * large the job. The slicing changes no result: dem_step(d, a) then
 * dem_step(d, b) is dem_step(d, a + b) bit for bit (dem.h).
 */
#define SLICE_S   0.01
#define SLICE_MAX 256

struct stepper {
    struct dem *d;
    const struct ms_run_opts *opts;
    long done, total;
    int n;      /* media */
    long slice; /* steps in the next slice, 1..SLICE_MAX */
    double next_report, interval;
    /* frames: fk = 0 without a frame callback */
    long fk;         /* steps between regular frames */
    long bnd[3];     /* first steps of warm-up and window, last step */
    long next_frame; /* step of the next frame */
    long nframes;    /* frames made */
    double motion_t; /* simulated time at which the mill starts */
    double *radius;  /* n radii for the frames */
    int events;      /* a sink takes the collision log */
};

/* The step of the first frame after step s: the next multiple of fk or
 * phase boundary, whichever comes first. */
static long frame_next(const long bnd[3], long fk, long s)
{
    long m = (s / fk + 1) * fk;
    for (int b = 0; b < 3; b++)
        if (bnd[b] > s && bnd[b] < m)
            m = bnd[b];
    return m;
}

/* Phase that runs from step s on (docs: enum ms_phase). */
static enum ms_phase phase_of(const struct stepper *st, long s)
{
    if (s >= st->bnd[2])
        return MS_PHASE_END;
    if (s >= st->bnd[1])
        return MS_PHASE_MEASURE;
    return s >= st->bnd[0] ? MS_PHASE_WARMUP : MS_PHASE_SETTLE;
}

/* Hand the current state to the frame member of each sink. */
static ms_err emit_frame(struct stepper *st)
{
    const struct dem *d = st->d;
    struct ms_frame fr = {
        .index = st->nframes,
        .step = st->done,
        .t_s = dem_time(d),
        .mill_t_s = dem_time(d) - st->motion_t,
        .phase = phase_of(st, st->done),
        .n = st->n,
        .id = dem_ids(d),
        .radius_m = st->radius,
        .x = dem_positions(d),
        .v = dem_velocities(d),
        .w = dem_spins(d),
        .f = dem_forces(d),
        .jar = *dem_pose(d),
    };
    st->nframes++;
    st->next_frame = frame_next(st->bnd, st->fk, st->done);
    for (size_t k = 0; k < st->opts->n_sinks; k++) {
        const struct ms_sink *sk = &st->opts->sinks[k];
        if (sk->frame && sk->frame(sk->ctx, &fr) != 0)
            return MS_ECANCELLED;
    }
    return MS_OK;
}

/* Call the progress callback if it is due at time t (or t < 0: now, as
 * between the phases of setup); nonzero: cancel. */
static int poll_cancel(struct stepper *st, double t)
{
    if (t < 0.0)
        t = ms_mono_s();
    else if (t < st->next_report)
        return 0;
    if (!st->opts || !st->opts->progress)
        return 0;
    st->next_report = t + st->interval;
    return st->opts->progress(st->opts->progress_ctx,
                              (double)st->done / (double)st->total) != 0;
}

/* Advance n steps in slices, reporting progress and honouring cancel; a
 * slice ends where a frame is due. */
static ms_err advance(struct stepper *st, long n)
{
    while (n > 0) {
        long k = n < st->slice ? n : st->slice;
        double t0 = ms_mono_s(), t;
        if (st->fk > 0 && st->next_frame - st->done < k)
            k = st->next_frame - st->done;
        ms_err err = dem_step(st->d, k);
        if (err == MS_OK && st->events)
            err = dem_events_drain(st->d, st->opts->sinks, st->opts->n_sinks);
        if (err != MS_OK)
            return err;
        n -= k;
        st->done += k;
        /* the slice adapts to the stepping alone, not to the frame's
         * output */
        t = ms_mono_s();
        if (t - t0 < 0.5 * SLICE_S && st->slice < SLICE_MAX)
            st->slice *= 2;
        else if (t - t0 > SLICE_S && st->slice > 1)
            st->slice /= 2;
        if (st->fk > 0 && st->done == st->next_frame) {
            err = emit_frame(st);
            if (err != MS_OK)
                return err;
        }
        if (poll_cancel(st, t))
            return MS_ECANCELLED;
    }
    return MS_OK;
}

/* Frame schedule and the radii array; MS_EINVAL for a bad interval. */
static ms_err frames_setup(struct stepper *st, const struct plan *pl,
                           const struct ms_spec *spec, double every_s,
                           char *msg, size_t msglen)
{
    if (!(isfinite(every_s) && every_s > 0.0)) {
        snprintf(msg, msglen,
                 "frame_every_s: must be a finite number > 0 (seconds of "
                 "simulated time)");
        return MS_EINVAL;
    }
    st->radius = malloc((size_t)st->n * sizeof *st->radius);
    if (!st->radius) {
        snprintf(msg, msglen, "out of memory");
        return MS_ENOMEM;
    }
    for (int i = 0; i < st->n; i++)
        st->radius[i] = 0.5e-3 * spec->media_diameter_mm;
    st->fk = plan_frame_stride(pl, every_s);
    plan_frame_bounds(pl, st->bnd);
    st->motion_t = (double)pl->settle * pl->dt;
    return MS_OK;
}

/* What the measurement window collects. */
struct window {
    struct dem_tally sum;
    double cf_b[N_BATCHES], sen_b[N_BATCHES], pt_b[N_BATCHES], pn_b[N_BATCHES],
        pd_b[N_BATCHES];  /* batch rates */
    double ke0, pe0, el0; /* energies at the window's start */
};

/* Settle under gravity with the jar at rest (the mill clock starts at the
 * end of settling: dem_set_motion_start). */
static ms_err settle(struct stepper *st, const struct plan *pl)
{
    ms_err err = dem_prime(st->d);
    if (err == MS_OK && st->fk > 0)
        err = emit_frame(st); /* step 0 */
    if (err == MS_OK && poll_cancel(st, -1.0))
        err = MS_ECANCELLED; /* priming a large charge takes a while */
    return err == MS_OK ? advance(st, pl->settle) : err;
}

/* Run the window batch by batch: per batch CF = events / t_b, mean
 * SE_normal = sum SE / events (Eq. 4), P_total = dissipated / t_b,
 * P_normal = sum SE / t_b (Eq. 5), P_drive = drive work / t_b. */
static ms_err measure(struct stepper *st, const struct plan *pl,
                      struct window *w)
{
    struct dem *d = st->d;
    struct dem_tally tally;
    w->ke0 = dem_kinetic(d);
    w->pe0 = dem_potential(d);
    w->el0 = dem_elastic(d);
    memset(&w->sum, 0, sizeof w->sum);
    dem_take_tally(d, &tally); /* discard anything before the window */
    dem_set_measuring(d, 1);
    long done = 0;
    for (int b = 0; b <= pl->nb; b++) {
        long k = pl->bend[b] - done;
        if (k <= 0)
            continue;
        ms_err err = advance(st, k);
        if (err != MS_OK)
            return err;
        done = pl->bend[b];
        dem_take_tally(d, &tally);
        if (b < pl->nb) {
            double tb = (double)k * pl->dt;
            uint64_t ev = tally.events[0] + tally.events[1];
            double se = tally.se_sum[0] + tally.se_sum[1];
            w->cf_b[b] = (double)ev / tb;
            w->sen_b[b] = ev ? se / (double)ev : 0.0;
            w->pt_b[b] = tally.dissipated_j / tb;
            w->pn_b[b] = se / tb;
            w->pd_b[b] = tally.drive_j / tb;
        }
        dem_tally_add(&w->sum, &tally);
    }
    if (!st->events)
        return MS_OK;
    dem_events_close_open(d);
    return dem_events_drain(d, st->opts->sinks, st->opts->n_sinks);
}

/* The result of the window (the quantities of the file-top comment). */
static void reduce(const struct plan *pl, const struct window *w,
                   const struct dem *d, int n, struct ms_result *out)
{
    const struct dem_tally *sum = &w->sum;
    memset(out, 0, sizeof *out);
    double T = (double)pl->meas * pl->dt;
    uint64_t ev = sum->events[0] + sum->events[1];
    double se = sum->se_sum[0] + sum->se_sum[1];
    out->media_count = n;
    out->timestep_s = pl->dt;
    out->measured_s = T;
    out->batches = pl->nb;
    out->collision_frequency_hz = (double)ev / T;
    out->se_normal_mean_j = ev ? se / (double)ev : 0.0;
    out->power_normal_w = se / T; /* = CF * mean SE_normal, Eq. 5 */
    out->power_total_w = sum->dissipated_j / T;
    out->power_drive_w = sum->drive_j / T;
    out->se_total_mean_j =
        ev ? out->power_total_w / out->collision_frequency_hz : 0.0; /* Eq. 8 */
    out->event_dissipated_mean_j =
        sum->completed ? sum->completed_diss_j / (double)sum->completed : 0.0;
    out->stderr_.collision_frequency_hz = sem(w->cf_b, pl->nb);
    out->stderr_.normal_mean = sem(w->sen_b, pl->nb);
    out->stderr_.power_total = sem(w->pt_b, pl->nb);
    out->stderr_.power_normal = sem(w->pn_b, pl->nb);
    out->stderr_.power_drive = sem(w->pd_b, pl->nb);
    struct ms_by_contact *bc[2] = {&out->media_media, &out->media_wall};
    for (int c = 0; c < 2; c++) {
        bc[c]->collision_frequency_hz = (double)sum->events[c] / T;
        bc[c]->normal_mean_j =
            sum->events[c] ? sum->se_sum[c] / (double)sum->events[c] : 0.0;
        bc[c]->power_normal_w = sum->se_sum[c] / T; /* Eq. 5 by type */
    }
    for (int k = 0; k <= MS_SPECTRUM_BINS; k++)
        out->bin_edges_j[k] = dem_spectrum_edge(k);
    for (int k = 0; k < MS_SPECTRUM_BINS; k++) {
        uint64_t mm = sum->hist[0][k], mw = sum->hist[1][k];
        out->collisions_per_s[k] = (double)(mm + mw) / T;
        out->media_media.collisions_per_s[k] = (double)mm / T;
        out->media_wall.collisions_per_s[k] = (double)mw / T;
    }
    /* Energy balance: W_drive = D + dE_kin + dE_pot + dE_el; the residual
     * is |W - D - dE_kin - dE_pot - dE_el| / |W|. */
    out->energy_balance.drive_j = sum->drive_j;
    out->energy_balance.dissipated_j = sum->dissipated_j;
    out->energy_balance.kinetic_change_j = dem_kinetic(d) - w->ke0;
    out->energy_balance.potential_change_j = dem_potential(d) - w->pe0;
    out->energy_balance.elastic_change_j = dem_elastic(d) - w->el0;
    double resid = sum->drive_j - sum->dissipated_j -
                   out->energy_balance.kinetic_change_j -
                   out->energy_balance.potential_change_j -
                   out->energy_balance.elastic_change_j;
    out->energy_balance.residual_rel =
        sum->drive_j != 0.0 ? fabs(resid) / fabs(sum->drive_j) : NAN;
}

/* Call begin on the sinks in order; *begun: how many were called (the
 * ones end is owed to). Nonzero: a sink stopped the run. */
static int sinks_begin(const struct ms_run_opts *o, const struct ms_spec *spec,
                       size_t *begun)
{
    *begun = 0;
    for (size_t k = 0; o && k < o->n_sinks; k++) {
        const struct ms_sink *sk = &o->sinks[k];
        *begun = k + 1;
        if (sk->begin && sk->begin(sk->ctx, spec) != 0)
            return 1;
    }
    return 0;
}

static void sinks_end(const struct ms_run_opts *o, size_t begun, ms_err rc)
{
    for (size_t k = 0; k < begun; k++)
        if (o->sinks[k].end)
            o->sinks[k].end(o->sinks[k].ctx, rc);
}

/* The result's performance block and warnings after a finished window. */
static void finish(const struct ms_setup *su, const struct stepper *st,
                   const struct window *w, double wall, int threads, int idle,
                   struct ms_result *out)
{
    reduce(&su->plan, w, st->d, su->spec.media_count, out);
    out->performance.wall_s = wall;
    out->performance.steps = (uint64_t)st->total;
    out->performance.particle_steps_per_s =
        wall > 0.0 ? (double)st->total * su->spec.media_count / wall : 0.0;
    out->performance.threads = threads;
    out->performance.simd = dem_simd_path(st->d);
    ms_quality_check(&su->spec, out); /* core/dem/quality.c */
    if (threads > 1 && threads > idle && out->n_warnings < MS_WARNINGS_MAX) {
        struct ms_warning *wn = &out->warnings[out->n_warnings++];
        long full, all;
        dem_team_steps(st->d, &full, &all);
        snprintf(wn->code, sizeof wn->code, "threads_oversubscribed");
        snprintf(wn->detail, sizeof wn->detail,
                 "%d threads, %d of %d cores idle at the start; %.0f %% of "
                 "the steps ran on %d threads, the rest on one",
                 threads, idle, dem_cores(),
                 all > 0 ? 100.0 * (double)full / (double)all : 0.0, threads);
    }
}

int ms_threads_auto(int media_count)
{
    int cores = dem_cores(), t;
    if (media_count < MS_THREADS_MIN_MEDIA)
        return 1;
    t = media_count / (MS_THREADS_MIN_MEDIA / 2);
    return t < cores ? t : cores;
}

int ms_simd_available(int simd)
{
    int path = -1;
    char why[128];
    return (simd == MS_SIMD_SCALAR || simd == MS_SIMD_AVX2) &&
           dem_simd_resolve(simd, &path, why, sizeof why) == 0 && path == simd;
}

int ms_simd_from_name(const char *name)
{
    return dem_simd_from_name(name);
}

const char *ms_simd_name(int simd)
{
    static const char *const names[] = {"auto", "scalar", "avx2"};

    return simd >= 0 && simd < 3 ? names[simd] : NULL;
}

ms_err ms_run(const struct ms_setup *su, const struct ms_run_opts *opts,
              struct ms_result *out, char *msg, size_t msglen)
{
    const struct plan *pl = &su->plan;
    const int asked = opts ? opts->threads : 1;
    const int threads = asked > 0 ? asked
                        : asked == MS_THREADS_AUTO
                            ? ms_threads_auto(su->spec.media_count)
                            : 1;
    int simd = MS_SIMD_SCALAR;
    if (dem_simd_resolve(opts ? opts->simd : MS_SIMD_AUTO, &simd, msg,
                         msglen) != 0)
        return MS_EINVAL; /* before any sink has begun */
    /* idle cores at the start, before any thread of this run exists */
    const int idle = threads > 1 ? dem_idle_cores() : 1;
    struct stepper st = {
        .opts = opts,
        .done = 0,
        .total = pl->settle + pl->warm + pl->meas,
        .slice = 1,
        .interval = opts && opts->progress_interval_s > 0.0
                        ? opts->progress_interval_s
                        : 0.05,
        .n = su->spec.media_count,
        .events = sinks_events(opts),
    };
    struct window w;
    double t0 = 0.0;
    size_t begun = 0;
    ms_err err = MS_OK;

    if (sinks_frame(opts)) {
        err =
            frames_setup(&st, pl, &su->spec, opts->frame_every_s, msg, msglen);
        if (err != MS_OK)
            return err;
    }
    if (sinks_begin(opts, &su->spec, &begun))
        err = MS_ECANCELLED;
    /* Setup (placement, the engine, priming) is seconds for a large
     * charge: a cancel is polled between its phases too. */
    if (err == MS_OK)
        err = poll_cancel(&st, -1.0)
                  ? MS_ECANCELLED
                  : build_engine(su, threads, simd, st.fk > 0, st.events, &st.d,
                                 msg, msglen);
    if (err == MS_EPLACE)
        goto out; /* build_engine named the field */
    if (err == MS_OK && poll_cancel(&st, -1.0))
        err = MS_ECANCELLED;
    if (err == MS_OK) {
        t0 = ms_mono_s();
        st.next_report = t0;
        err = settle(&st, pl);
    }
    if (err == MS_OK)
        err = advance(&st, pl->warm); /* warm-up: the mill runs, no tally */
    if (err == MS_OK)
        err = measure(&st, pl, &w);
    if (err == MS_OK) {
        finish(su, &st, &w, ms_mono_s() - t0, threads, idle, out);
    } else if (err == MS_EUNSTABLE) {
        snprintf(msg, msglen,
                 "time.timestep_fraction: the simulation became unstable "
                 "(media left the chamber); use a smaller time step");
    } else if (err == MS_ECANCELLED) {
        snprintf(msg, msglen, "cancelled");
    } else if (err == MS_ENOMEM) {
        snprintf(msg, msglen, "out of memory");
    }
out:
    sinks_end(opts, begun, err);
    dem_free(st.d);
    free(st.radius);
    return err;
}

ms_err ms_run_spec(const struct ms_spec *spec_in,
                   const struct ms_run_opts *opts, struct ms_result *out,
                   char *msg, size_t msglen)
{
    struct ms_spec spec = *spec_in;
    ms_err err = ms_spec_resolve(&spec, msg, msglen);
    if (err != MS_OK)
        return err;
    struct ms_setup *su = ms_prepare(&spec, &err, msg, msglen);
    if (!su)
        return err;
    err = ms_run(su, opts, out, msg, msglen);
    ms_setup_free(su);
    return err;
}
