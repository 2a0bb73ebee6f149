/*
 * test_threads.c — the thread count of a run (issue 23; millsim.h
 * MS_THREADS_AUTO, core/dem/dem_team.c):
 * - the automatic count is one thread below MS_THREADS_MIN_MEDIA media
 *   and never more than the cores, and a run with it is the one-thread
 *   run bit for bit;
 * - how many threads share an engine's blocks changes no bit of the
 *   state: two (three) blocks stepped by one thread, by one thread each
 *   and by every count in between leave the same positions, velocities
 *   and spins (on each pair law path: core.test_threads.scalar);
 * - a count above the idle cores (more than the machine has: whatever
 *   its load) adds the warning threads_oversubscribed, and the physics of
 *   two such runs is the same bit for bit.
 * No timing is asserted: speed targets are `millsim bench`'s (busy-5mm,
 * busy-10mm).
 */
#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "check.h"
#include "dem.h"
#include "dem_team.h"
#include "millsim/dem/millsim.h"
#include "place.h"

static struct ms_spec job(void)
{
    struct ms_spec s;
    char msg[256];
    CHECK(ms_spec_defaults(&s, "emax", msg, sizeof msg) == MS_OK);
    s.speed_rpm = 800;
    s.media_diameter_mm = 10;
    s.filling_ratio = 0.3;
    s.time.settle_s = 0.02;
    s.time.warmup_s = 0.01;
    s.time.measure_s = 0.02;
    CHECK(ms_spec_resolve(&s, msg, sizeof msg) == MS_OK);
    return s;
}

/* The physics of two results: everything but performance and warnings. */
static int same_physics(struct ms_result a, struct ms_result b)
{
    memset(&a.performance, 0, sizeof a.performance);
    memset(&b.performance, 0, sizeof b.performance);
    a.n_warnings = b.n_warnings = 0;
    memset(a.warnings, 0, sizeof a.warnings);
    memset(b.warnings, 0, sizeof b.warnings);
    return memcmp(&a, &b, sizeof a) == 0;
}

static const struct ms_warning *find_warning(const struct ms_result *r,
                                             const char *code)
{
    for (int i = 0; i < r->n_warnings; i++)
        if (strcmp(r->warnings[i].code, code) == 0)
            return &r->warnings[i];
    return NULL;
}

static void test_auto_count(void)
{
    int cores = dem_cores();
    CHECK(cores >= 1);
    CHECK(ms_threads_auto(1) == 1);
    CHECK(ms_threads_auto(MS_THREADS_MIN_MEDIA - 1) == 1);
    CHECK(ms_threads_auto(MS_THREADS_MIN_MEDIA) == (cores < 2 ? cores : 2));
    CHECK(ms_threads_auto(1000000) == cores);
    for (int n = 1; n < 100000; n = n * 3 / 2 + 1) {
        int t = ms_threads_auto(n);
        CHECK(t >= 1 && t <= cores);
        CHECK(t <= ms_threads_auto(n * 2)); /* never fewer for more media */
    }
}

static void test_auto_run(void)
{
    struct ms_spec s = job();
    struct ms_result r1, ra;
    char msg[256];
    struct ms_run_opts o1 = {.threads = 1}, oa = {.threads = MS_THREADS_AUTO};
    CHECK(s.media_count < MS_THREADS_MIN_MEDIA);
    CHECK(ms_run_spec(&s, &o1, &r1, msg, sizeof msg) == MS_OK);
    CHECK(ms_run_spec(&s, &oa, &ra, msg, sizeof msg) == MS_OK);
    CHECK(ra.performance.threads == 1);
    CHECK(find_warning(&ra, "threads_oversubscribed") == NULL);
    CHECK(same_physics(r1, ra));
}

#define N      120
#define RADIUS 2.5e-3

static struct dem *engine(const double *xyz, int blocks, int team)
{
    double e_star, g_star;
    dem_moduli(8e10, 0.3, &e_star, &g_star);
    const struct dem_params p = {
        .radius = RADIUS,
        .density = 5900,
        .e_star = e_star,
        .g_star = g_star,
        .restitution = 0.47,
        .mu_s = 0.58,
        .mu_r = 0.05,
        .dt = 0.2 * ms_rayleigh_step(RADIUS, 5900, 8e10, 0.3),
        .gravity = {0.0, -300.0, 0.0},
        .geom = {.a = 0.025, .hz = 0.02},
        .walls = 1,
        .threads = blocks,
        .reorder = 1,
    };
    struct dem *d = dem_new(&p, N, xyz);
    CHECK(d != NULL);
    for (int i = 0; i < N; i++) {
        double v[3] = {1.5 * sin(1.7 * i + 0.3), 1.5 * cos(2.3 * i),
                       0.8 * sin(0.9 * i + 2.0)};
        double w[3] = {200 * cos(1.1 * i), 150 * sin(0.5 * i), 100.0};
        dem_set_velocity(d, i, v, w);
    }
    CHECK(dem_prime(d) == MS_OK);
    dem_set_team(d, team);
    return d;
}

/* nb blocks on one thread, on nb and switching between every count. */
static void team_invariance(int nb)
{
    struct ms_spec s;
    char msg[256];
    double xyz[3 * N];
    CHECK(ms_spec_defaults(&s, "planetary", msg, sizeof msg) == MS_OK);
    s.speed_rpm = 100;
    s.media_diameter_mm = 2e3 * RADIUS;
    s.media_count = N;
    s.chamber.diameter_mm = 50;
    s.chamber.length_mm = 40;
    CHECK(ms_spec_resolve(&s, msg, sizeof msg) == MS_OK);
    {
        struct chamber_geom pg;
        double *sites = NULL;
        place_geom(&s, &pg);
        long cap = place_sites(&s, &pg, &sites);
        CHECK(place_media(sites, cap, s.media_diameter_mm, N, 3, xyz) == MS_OK);
        free(sites);
    }
    /* one thread for all blocks, a thread per block, switching between
     * timing's choice (0) and each count 1 .. nb (with 3 blocks on 2
     * threads one thread runs two blocks) */
    struct dem *d[3] = {engine(xyz, nb, 1), engine(xyz, nb, nb),
                        engine(xyz, nb, 0)};
    for (long k = 0; k < 6000; k += 300)
        for (int e = 0; e < 3; e++) {
            if (e == 2)
                dem_set_team(d[e], (int)(k / 300) % (nb + 1));
            CHECK(dem_step(d[e], 300) == MS_OK);
        }
    CHECK(dem_rebuilds(d[0]) >= 3);
    for (int e = 1; e < 3; e++) {
        CHECK(memcmp(dem_positions(d[0]), dem_positions(d[e]),
                     3 * N * sizeof(double)) == 0);
        CHECK(memcmp(dem_velocities(d[0]), dem_velocities(d[e]),
                     3 * N * sizeof(double)) == 0);
        CHECK(memcmp(dem_spins(d[0]), dem_spins(d[e]),
                     3 * N * sizeof(double)) == 0);
        CHECK(dem_rebuilds(d[0]) == dem_rebuilds(d[e]));
    }
    long full, all;
    dem_team_steps(d[0], &full, &all);
    CHECK(all == 6000 && full == 0);
    dem_team_steps(d[1], &full, &all);
    CHECK(all == 6000 && full == 6000);
    for (int e = 0; e < 3; e++)
        dem_free(d[e]);
}

static void test_team_invariance(void)
{
    team_invariance(2);
    team_invariance(3);
}

static void test_oversubscribed(void)
{
    struct ms_spec s = job();
    struct ms_result a, b;
    char msg[256];
    struct ms_run_opts o = {.threads = dem_cores() + 1};
    CHECK(ms_run_spec(&s, &o, &a, msg, sizeof msg) == MS_OK);
    CHECK(ms_run_spec(&s, &o, &b, msg, sizeof msg) == MS_OK);
    CHECK(a.performance.threads == o.threads);
    const struct ms_warning *w = find_warning(&a, "threads_oversubscribed");
    CHECK(w != NULL);
    if (w != NULL) {
        fprintf(stderr, "  %s: %s\n", w->code, w->detail);
        CHECK(strstr(w->detail, "cores idle") != NULL);
    }
    CHECK(find_warning(&b, "threads_oversubscribed") != NULL);
    CHECK(same_physics(a, b));
}

int main(void)
{
    RUN(test_auto_count);
    RUN(test_auto_run);
    RUN(test_team_invariance);
    RUN(test_oversubscribed);
    return check_report();
}
