/*
 * test_frames.c — the frame callback of ms_run_spec() (docs/frames.md).
 *
 * - Frames never change the result: the same job with and without frames
 *   gives the same result struct bit for bit (performance apart), with one
 *   and with two threads.
 * - The schedule is what millsim.h promises: step 0, every k steps, the
 *   first step of each phase and the last step; ms_spec_frame_count()
 *   counts exactly those.
 * - The snapshot is the state at that step: ids are a permutation, the
 *   jar pose is the mill's pose at the frame's mill time, the kinetic and
 *   potential energies of the window's first and last frames differ by
 *   exactly what the result's energy balance reports, and with a frame at
 *   every step the positions, velocities and forces obey the velocity
 *   Verlet updates of core/dem/dem.c (Swope et al. 1982) to rounding:
 *     v_{n+1} - v_n = (F_n + F_{n+1}) dt / 2m
 *     x_{n+1} - x_n = (v_n + F_n dt / 2m) dt
 */
#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "check.h"
#include "result_cmp.h"
#include "mill.h"
#include "millsim/dem/millsim.h"
#include "vec.h"

static struct ms_spec job(double settle, double warm, double meas)
{
    struct ms_spec s;
    char msg[256];
    CHECK(ms_spec_defaults(&s, "emax", msg, sizeof msg) == MS_OK);
    s.speed_rpm = 800;
    s.media_diameter_mm = 10;
    s.filling_ratio = 0.3;
    s.time.settle_s = settle;
    s.time.warmup_s = warm;
    s.time.measure_s = meas;
    CHECK(ms_spec_resolve(&s, msg, sizeof msg) == MS_OK);
    return s;
}

/* Everything kept of a frame. */
struct rec {
    long index, step;
    double t, mill_t;
    enum ms_phase phase;
    struct ms_pose jar;
    double *x, *v, *w, *f; /* by id, 3n */
    double *radius;        /* by id */
    int ids_ok;            /* id is a permutation of 0..n-1 */
};

struct sink {
    struct rec *r;
    long n, cap;
    long stop_at; /* return 1 at this frame index (-1: never) */
};

static double *by_id(const double *a, const int *id, int n, int dim)
{
    double *o = malloc((size_t)n * (size_t)dim * sizeof *o);
    for (int i = 0; i < n; i++)
        memcpy(&o[dim * id[i]], &a[dim * i], (size_t)dim * sizeof *o);
    return o;
}

static int on_frame(void *ctx, const struct ms_frame *fr)
{
    struct sink *s = ctx;
    if (s->n == s->cap) {
        s->cap = s->cap ? 2 * s->cap : 64;
        s->r = realloc(s->r, (size_t)s->cap * sizeof *s->r);
    }
    struct rec *r = &s->r[s->n++];
    int *seen = calloc((size_t)fr->n, sizeof *seen);
    r->ids_ok = 1;
    for (int i = 0; i < fr->n; i++) {
        int k = fr->id[i];
        if (k < 0 || k >= fr->n || seen[k]++)
            r->ids_ok = 0;
    }
    free(seen);
    r->index = fr->index;
    r->step = fr->step;
    r->t = fr->t_s;
    r->mill_t = fr->mill_t_s;
    r->phase = fr->phase;
    r->jar = fr->jar;
    if (r->ids_ok) {
        r->x = by_id(fr->x, fr->id, fr->n, 3);
        r->v = by_id(fr->v, fr->id, fr->n, 3);
        r->w = by_id(fr->w, fr->id, fr->n, 3);
        r->f = by_id(fr->f, fr->id, fr->n, 3);
        r->radius = by_id(fr->radius_m, fr->id, fr->n, 1);
    } else {
        r->x = r->v = r->w = r->f = r->radius = NULL;
    }
    return s->stop_at >= 0 && fr->index == s->stop_at;
}

static void sink_free(struct sink *s)
{
    for (long k = 0; k < s->n; k++) {
        free(s->r[k].x);
        free(s->r[k].v);
        free(s->r[k].w);
        free(s->r[k].f);
        free(s->r[k].radius);
    }
    free(s->r);
    memset(s, 0, sizeof *s);
}

static int same_result(struct ms_result a, struct ms_result b)
{
    return result_cmp_same(a, b);
}

/* E_kin = sum 1/2 m v^2 + 1/2 I w^2, E_pot = -sum m g.x (as dem.c). */
static void energies(const struct ms_spec *s, const struct rec *r, int n,
                     double *ke, double *pe)
{
    double rad = 0.5e-3 * s->media_diameter_mm;
    double m = s->material.density_kg_m3 * 4.0 / 3.0 * MS_PI * rad * rad * rad;
    double in = 0.4 * m * rad * rad, kt = 0, kr = 0, p = 0;
    for (int i = 0; i < 3 * n; i++) {
        kt += r->v[i] * r->v[i];
        kr += r->w[i] * r->w[i];
        p -= s->gravity_m_s2[i % 3] * r->x[i];
    }
    *ke = 0.5 * m * kt + 0.5 * in * kr;
    *pe = m * p;
}

static void run_pair(int threads)
{
    char msg[256];
    struct ms_spec s = job(0.003, 0.002, 0.003);
    struct ms_result r0, r1;
    struct ms_run_opts o0 = {.threads = threads};
    CHECK(ms_run_spec(&s, &o0, &r0, msg, sizeof msg) == MS_OK);
    struct sink sk = {.stop_at = -1};
    const double every = 0.0007;
    struct ms_run_opts o1 = {
        .threads = threads,
        .sinks = &(struct ms_sink){.frame = on_frame, .ctx = &sk},
        .n_sinks = 1,
        .frame_every_s = every};
    CHECK(ms_run_spec(&s, &o1, &r1, msg, sizeof msg) == MS_OK);
    CHECK(same_result(r0, r1));
    const int n = r1.media_count;
    const double dt = r1.timestep_s;
    /* The schedule. */
    long k = lround(every / dt);
    long b0 = lround(s.time.settle_s / dt);
    long b1 = b0 + lround(s.time.warmup_s / dt);
    long end = (long)r1.performance.steps;
    CHECK(sk.n == ms_spec_frame_count(&s, every));
    CHECK(sk.n > 10);
    CHECK(sk.r[0].step == 0 && sk.r[0].phase == MS_PHASE_SETTLE);
    CHECK(sk.r[sk.n - 1].step == end && sk.r[sk.n - 1].phase == MS_PHASE_END);
    int on_grid = 1, order = 1, phases = 1, ids = 1, has_b0 = 0, has_b1 = 0;
    long measure0 = -1;
    for (long j = 0; j < sk.n; j++) {
        const struct rec *r = &sk.r[j];
        long st = r->step;
        if (st % k != 0 && st != b0 && st != b1 && st != end)
            on_grid = 0;
        if (j > 0 && !(st > sk.r[j - 1].step && st - sk.r[j - 1].step <= k))
            order = 0;
        if (r->index != j)
            order = 0;
        enum ms_phase want = st >= end  ? MS_PHASE_END
                             : st >= b1 ? MS_PHASE_MEASURE
                             : st >= b0 ? MS_PHASE_WARMUP
                                        : MS_PHASE_SETTLE;
        if (r->phase != want)
            phases = 0;
        has_b0 |= st == b0;
        has_b1 |= st == b1;
        if (st == b1)
            measure0 = j;
        ids &= r->ids_ok;
        CHECK_NEAR(r->t, (double)st * dt, 1e-9 * (double)end * dt);
        CHECK_NEAR(r->mill_t, r->t - (double)b0 * dt, 1e-12);
        /* the jar pose is the mill's at the frame's mill time */
        struct ms_pose p;
        struct mill_motion mo;
        mill_find(s.mill)->motion(&s, &mo);
        mill_find(s.mill)->pose(&mo, r->mill_t, &p);
        for (int c = 0; c < 3; c++) {
            CHECK(p.c[c] == r->jar.c[c]);
            CHECK(p.v[c] == r->jar.v[c]);
            CHECK(p.w[c] == r->jar.w[c]);
        }
        for (int c = 0; c < 9; c++)
            CHECK(p.rot[c] == r->jar.rot[c]);
    }
    CHECK(on_grid && order && phases && ids && has_b0 && has_b1);
    if (ids && measure0 >= 0) {
        double ke0, pe0, ke1, pe1;
        energies(&s, &sk.r[measure0], n, &ke0, &pe0);
        energies(&s, &sk.r[sk.n - 1], n, &ke1, &pe1);
        fprintf(stderr,
                "  %d thread(s), %ld frames: dKE %.12g (result %.12g), dPE "
                "%.12g (result %.12g)\n",
                threads, sk.n, ke1 - ke0, r1.energy_balance.kinetic_change_j,
                pe1 - pe0, r1.energy_balance.potential_change_j);
        /* same sums in another order: equal to rounding of the terms */
        CHECK_NEAR(ke1 - ke0, r1.energy_balance.kinetic_change_j,
                   1e-10 * (ke0 + ke1));
        CHECK_NEAR(pe1 - pe0, r1.energy_balance.potential_change_j,
                   1e-10 * (fabs(pe0) + fabs(pe1)));
        double rad = 0.5e-3 * s.media_diameter_mm;
        for (int i = 0; i < n; i++)
            CHECK(sk.r[measure0].radius[i] == rad);
    }
    sink_free(&sk);
}

static void test_frames_change_nothing(void)
{
    run_pair(1);
    run_pair(2);
}

/* A frame at every step, checked against the previous one as it comes
 * (the job is thousands of steps): the snapshots obey the integrator. */
struct verlet {
    int n;
    long frames;
    double dt, hm, rad;
    double *x, *v, *f; /* previous frame, by id */
    double worst_v, worst_x, fmax;
};

static int on_step(void *ctx, const struct ms_frame *fr)
{
    struct verlet *c = ctx;
    double *x = by_id(fr->x, fr->id, fr->n, 3);
    double *v = by_id(fr->v, fr->id, fr->n, 3);
    double *f = by_id(fr->f, fr->id, fr->n, 3);
    if (c->frames > 0)
        for (int i = 0; i < 3 * fr->n; i++) {
            double dv = (v[i] - c->v[i]) - (c->f[i] + f[i]) * c->hm;
            double dx = (x[i] - c->x[i]) - (c->v[i] + c->f[i] * c->hm) * c->dt;
            double sv = fabs(v[i]) + fabs(c->v[i]) + 1e-3;
            c->worst_v = fmax(c->worst_v, fabs(dv) / sv);
            c->worst_x = fmax(c->worst_x, fabs(dx) / (fabs(x[i]) + c->rad));
            c->fmax = fmax(c->fmax, fabs(f[i]));
        }
    free(c->x);
    free(c->v);
    free(c->f);
    c->x = x;
    c->v = v;
    c->f = f;
    c->frames++;
    return 0;
}

static void test_verlet_steps(void)
{
    char msg[256];
    /* the jar starts at once (short settle) and hits the media */
    struct ms_spec s = job(0.0002, 0.003, 0.003);
    struct ms_result res;
    char dmsg[256];
    struct ms_result probe;
    struct ms_run_opts o0 = {.threads = 1};
    CHECK(ms_run_spec(&s, &o0, &probe, dmsg, sizeof dmsg) == MS_OK);
    double rad = 0.5e-3 * s.media_diameter_mm;
    double m = s.material.density_kg_m3 * 4.0 / 3.0 * MS_PI * rad * rad * rad;
    struct verlet c = {
        .dt = probe.timestep_s, .hm = 0.5 * probe.timestep_s / m, .rad = rad};
    struct ms_run_opts o = {.threads = 1,
                            .sinks =
                                &(struct ms_sink){.frame = on_step, .ctx = &c},
                            .n_sinks = 1,
                            .frame_every_s = 1e-12};
    CHECK(ms_run_spec(&s, &o, &res, msg, sizeof msg) == MS_OK);
    CHECK(c.frames == (long)res.performance.steps + 1);
    fprintf(stderr,
            "  %ld frames: worst velocity-update residual %.2g (relative), "
            "position %.2g; largest force %.3g N (m g = %.3g N)\n",
            c.frames, c.worst_v, c.worst_x, c.fmax, m * 9.81);
    CHECK(c.worst_v < 1e-12);
    CHECK(c.worst_x < 1e-12);
    CHECK(c.fmax > 10.0 * m * 9.81); /* contacts, not only gravity */
    free(c.x);
    free(c.v);
    free(c.f);
}

static void test_stop_and_errors(void)
{
    char msg[256];
    struct ms_spec s = job(0.002, 0.001, 0.001);
    struct ms_result res;
    struct sink sk = {.stop_at = 3};
    struct ms_run_opts o = {
        .threads = 1,
        .sinks = &(struct ms_sink){.frame = on_frame, .ctx = &sk},
        .n_sinks = 1,
        .frame_every_s = 0.0002};
    CHECK(ms_run_spec(&s, &o, &res, msg, sizeof msg) == MS_ECANCELLED);
    CHECK(sk.n == 4);
    sink_free(&sk);
    const double bad[] = {0.0, -1.0, NAN, INFINITY};
    for (size_t k = 0; k < sizeof bad / sizeof bad[0]; k++) {
        o.frame_every_s = bad[k];
        msg[0] = '\0';
        CHECK(ms_run_spec(&s, &o, &res, msg, sizeof msg) == MS_EINVAL);
        CHECK(strstr(msg, "frame_every_s") != NULL);
        CHECK(ms_spec_frame_count(&s, bad[k]) == 0);
    }
    CHECK(sk.n == 0);
}

int main(void)
{
    RUN(test_frames_change_nothing);
    RUN(test_verlet_steps);
    RUN(test_stop_and_errors);
    return check_report();
}
