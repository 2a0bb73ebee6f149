/*
 * test_paths.c — the one integrator computes the same physics in its three
 * configurations (one worker, one worker renumbering, two workers).
 *
 * The same frictional, spinning charge of 250 media of 5 mm, packed into a
 * bed by strong gravity so that contacts endure across list rebuilds, is
 * stepped by
 *   A: one thread, media in their original order (the reference),
 *   B: one thread, media renumbered in cell order at every list rebuild,
 *   C: two threads (partner forces gathered through the per-block share
 *      lists).
 * B and C sum forces in a different order, so they may differ from A by
 * rounding only. Across several list rebuilds (each renumbering media and
 * moving springs between rows, with a sign change when a pair's ends swap)
 * every medium must keep A's velocity and spin to 1e-6 and the tallies
 * must agree to 1e-6. A wrong sign of a carried-over spring or a lost
 * partner force shows up here as an O(1) difference (checked: dropping the
 * sign change gives 0.13). And stepping in slices of any length gives the
 * same state bit for bit (test_slicing).
 */
#include <math.h>
#include <stdlib.h>
#include <stdio.h>
#include <string.h>

#include "check.h"
#include "dem.h"
#include "place.h"

#define N      250
#define RADIUS 2.5e-3

static struct dem *make(int threads, int reorder, const double *xyz)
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
        .gravity = {0.0, -300.0, 0.0}, /* packs a bed quickly: enduring
                                          contacts */
        .geom = {.a = 0.025, .hz = 0.02},
        .walls = 1,
        .threads = threads,
        .reorder = reorder,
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
    dem_set_measuring(d, 1);
    return d;
}

/* Index in b of the medium nearest to a's medium i. */
static int match(const struct dem *a, int i, const struct dem *b)
{
    const double *xa = &dem_positions(a)[3 * i], *xb = dem_positions(b);
    int best = -1;
    double bd = INFINITY;
    for (int k = 0; k < N; k++) {
        double dx = xb[3 * k] - xa[0], dy = xb[3 * k + 1] - xa[1],
               dz = xb[3 * k + 2] - xa[2];
        double d2 = dx * dx + dy * dy + dz * dz;
        if (d2 < bd) {
            bd = d2;
            best = k;
        }
    }
    CHECK(bd < 1e-16); /* same place to 1e-8 m */
    return best;
}

static void compare(const struct dem *a, const struct dem *b, const char *what)
{
    double worst = 0.0;
    for (int i = 0; i < N; i++) {
        int k = match(a, i, b);
        const double *va = &dem_velocities(a)[3 * i],
                     *vb = &dem_velocities(b)[3 * k];
        const double *wa = &dem_spins(a)[3 * i], *wb = &dem_spins(b)[3 * k];
        for (int c = 0; c < 3; c++) {
            worst = fmax(worst, fabs(va[c] - vb[c]) / 1.0);   /* m/s */
            worst = fmax(worst, fabs(wa[c] - wb[c]) / 200.0); /* rad/s */
        }
    }
    fprintf(stderr, "  %s: worst relative velocity/spin difference %.2g\n",
            what, worst);
    CHECK(worst < 1e-6);
}

/* The charge every test starts from: N media placed in a planetary jar. */
static void charge(double *xyz)
{
    struct ms_spec s;
    char msg[256];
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
}

static void test_same_physics(void)
{
    double xyz[3 * N];
    charge(xyz);

    struct dem *a = make(1, 0, xyz), *b = make(1, 1, xyz), *c = make(2, 1, xyz);
    const long steps = 12000; /* 5.5 ms: many rebuilds and contacts */
    for (long k = 0; k < steps; k += 500) {
        CHECK(dem_step(a, 500) == MS_OK);
        CHECK(dem_step(b, 500) == MS_OK);
        CHECK(dem_step(c, 500) == MS_OK);
    }
    fprintf(stderr, "  list rebuilds: %ld (reference), %ld, %ld\n",
            dem_rebuilds(a), dem_rebuilds(b), dem_rebuilds(c));
    CHECK(dem_rebuilds(b) >= 3);
    compare(a, b, "renumbered, 1 thread");
    compare(a, c, "renumbered, 2 threads");

    struct dem_tally ta, tb, tc;
    dem_take_tally(a, &ta);
    dem_take_tally(b, &tb);
    dem_take_tally(c, &tc);
    fprintf(stderr, "  events %llu/%llu, dissipated %.6g J\n",
            (unsigned long long)ta.events[0], (unsigned long long)ta.events[1],
            ta.dissipated_j);
    CHECK(ta.events[0] > 500 && ta.events[1] > 100);
    CHECK(ta.events[0] == tb.events[0] && ta.events[0] == tc.events[0]);
    CHECK(ta.events[1] == tb.events[1] && ta.events[1] == tc.events[1]);
    CHECK_REL(tb.dissipated_j, ta.dissipated_j, 1e-6);
    CHECK_REL(tc.dissipated_j, ta.dissipated_j, 1e-6);
    CHECK_REL(tb.se_sum[0], ta.se_sum[0], 1e-6);
    CHECK_REL(tc.se_sum[1], ta.se_sum[1], 1e-6);
    dem_free(a);
    dem_free(b);
    dem_free(c);
}

/* ms_run slices its steps by wall-clock time (core/dem/run.c), so the slicing
 * must change nothing: 6000 steps in slices of 1 to 300 steps, renumbered
 * at every rebuild, two threads, leave the state of the same 6000 steps
 * in slices of 500, bit for bit. */
static void test_slicing(void)
{
    double xyz[3 * N];
    charge(xyz);
    struct dem *a = make(2, 1, xyz), *b = make(2, 1, xyz);
    const long steps = 6000;
    for (long k = 0; k < steps; k += 500)
        CHECK(dem_step(a, 500) == MS_OK);
    for (long k = 0, i = 0; k < steps; i++) {
        long n = 1 + (i * 37) % 300;
        n = n < steps - k ? n : steps - k;
        CHECK(dem_step(b, n) == MS_OK);
        k += n;
    }
    CHECK(dem_rebuilds(a) >= 2 && dem_rebuilds(a) == dem_rebuilds(b));
    const size_t bytes = 3 * (size_t)N * sizeof(double);
    CHECK(memcmp(dem_positions(a), dem_positions(b), bytes) == 0);
    CHECK(memcmp(dem_velocities(a), dem_velocities(b), bytes) == 0);
    CHECK(memcmp(dem_spins(a), dem_spins(b), bytes) == 0);
    struct dem_tally ta, tb;
    dem_take_tally(a, &ta);
    dem_take_tally(b, &tb);
    CHECK(ta.events[0] == tb.events[0] && ta.events[1] == tb.events[1]);
    CHECK(ta.dissipated_j == tb.dissipated_j && ta.drive_j == tb.drive_j);
    dem_free(a);
    dem_free(b);
}

int main(void)
{
    RUN(test_same_physics);
    RUN(test_slicing);
    return check_report();
}
