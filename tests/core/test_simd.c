/*
 * test_simd.c — the AVX2 pair law (core/dem/dem_simd.c) gives the scalar
 * law's result bit for bit.
 *
 * A frictional, spinning charge of 250 media of 5 mm with rolling
 * friction, packed into a bed by strong gravity (so that contacts endure
 * across list rebuilds, their springs turn with the normal, slide under
 * Coulomb's cap and roll), with random velocities and spins, is stepped by
 * a scalar engine and an AVX2 engine side by side. After every slice the
 * two must hold the same positions, velocities, spins and forces bit for
 * bit (memcmp), and at the end the same tally per contact class
 * (media–media and media–wall: events, summed SE_normal, the spectrum) and
 * the same dissipation and stored elastic energy. One thread, two threads
 * (cross-block partner shares), and one thread with the collision log on
 * (pair_apply's log branch). A single ulp of difference anywhere in the
 * lane law shows up here. Exit 77 (ctest: skipped) on a CPU without AVX2,
 * where the AVX2 engine would silently be a second scalar one. First, on
 * any CPU: how a path is named, and that an unknown name is refused.
 */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "check.h"
#include "dem.h"
#include "dem_simd.h"
#include "place.h"

#define N      250
#define RADIUS 2.5e-3

static struct dem *make(int simd, int threads, int log, const double *xyz)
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
        .threads = threads,
        .reorder = 1,
        .log_events = log,
        .simd = simd,
    };
    struct dem *d = dem_new(&p, N, xyz);
    CHECK(d != NULL);
    srand(12345); /* the same random state for both engines */
    for (int i = 0; i < N; i++) {
        double v[3], w[3];
        for (int k = 0; k < 3; k++) {
            v[k] = 3.0 * (rand() / (double)RAND_MAX - 0.5);
            w[k] = 600.0 * (rand() / (double)RAND_MAX - 0.5);
        }
        dem_set_velocity(d, i, v, w);
    }
    CHECK(dem_prime(d) == MS_OK);
    dem_set_measuring(d, 1);
    return d;
}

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
    struct chamber_geom pg;
    double *sites = NULL;
    place_geom(&s, &pg);
    long cap = place_sites(&s, &pg, &sites);
    CHECK(place_media(sites, cap, s.media_diameter_mm, N, 3, xyz) == MS_OK);
    free(sites);
}

/* The state both engines must share, bit for bit. */
static int same_state(const struct dem *a, const struct dem *b)
{
    const size_t bytes = 3 * (size_t)N * sizeof(double);
    return memcmp(dem_positions(a), dem_positions(b), bytes) == 0 &&
           memcmp(dem_velocities(a), dem_velocities(b), bytes) == 0 &&
           memcmp(dem_spins(a), dem_spins(b), bytes) == 0 &&
           memcmp(dem_forces(a), dem_forces(b), bytes) == 0;
}

static void compare_paths(int threads, int log)
{
    double xyz[3 * N];
    charge(xyz);
    struct dem *s = make(DEM_SIMD_SCALAR, threads, log, xyz);
    struct dem *v = make(DEM_SIMD_AVX2, threads, log, xyz);
    CHECK(dem_simd_path(s) == DEM_SIMD_SCALAR);
    CHECK(dem_simd_path(v) == DEM_SIMD_AVX2);
    int same = same_state(s, v);
    for (long k = 0; k < 8000 && same; k += 500) {
        CHECK(dem_step(s, 500) == MS_OK);
        CHECK(dem_step(v, 500) == MS_OK);
        same = same_state(s, v);
        if (!same)
            fprintf(stderr, "  paths differ after %ld steps\n", k + 500);
    }
    CHECK(same);
    CHECK(dem_rebuilds(s) >= 3 && dem_rebuilds(s) == dem_rebuilds(v));
    struct dem_tally ts, tv;
    dem_take_tally(s, &ts);
    dem_take_tally(v, &tv);
    fprintf(stderr,
            "  %d thread%s%s: %ld rebuilds, events media-media %llu, "
            "media-wall %llu, dissipated %.6g J\n",
            threads, threads == 1 ? "" : "s", log ? ", log" : "",
            dem_rebuilds(s), (unsigned long long)ts.events[DEM_MEDIA_MEDIA],
            (unsigned long long)ts.events[DEM_MEDIA_WALL], ts.dissipated_j);
    /* Enough of both classes that the comparison means something. */
    CHECK(ts.events[DEM_MEDIA_MEDIA] > 300 && ts.events[DEM_MEDIA_WALL] > 50);
    for (int c = 0; c < 2; c++) {
        CHECK(ts.events[c] == tv.events[c]);
        CHECK(ts.se_sum[c] == tv.se_sum[c]);
        CHECK(memcmp(ts.hist[c], tv.hist[c], sizeof ts.hist[c]) == 0);
    }
    CHECK(ts.dissipated_j > 0.0 && ts.dissipated_j == tv.dissipated_j);
    CHECK(ts.completed == tv.completed &&
          ts.completed_diss_j == tv.completed_diss_j);
    CHECK(dem_elastic(s) > 0.0 && dem_elastic(s) == dem_elastic(v));
    if (log) {
        CHECK(dem_events_drain(s, NULL, 0) == MS_OK);
        CHECK(dem_events_drain(v, NULL, 0) == MS_OK);
    }
    dem_free(s);
    dem_free(v);
}

static void test_one_thread(void)
{
    compare_paths(1, 0);
}

static void test_two_threads(void)
{
    compare_paths(2, 0);
}

static void test_with_log(void)
{
    compare_paths(1, 1);
}

/* The path is named, never guessed: an unknown name, an unknown enum
 * value and an unknown MILLSIM_SIMD are refused with a message naming
 * the value; "auto" (or an unset or empty MILLSIM_SIMD) is AVX2 where the
 * CPU has it, else scalar, and "scalar" still chooses scalar; and
 * ms_run refuses such a run with MS_EINVAL before it starts. */
static void test_path_names(void)
{
    char msg[256];
    int path = -7;
    CHECK(ms_simd_from_name("auto") == MS_SIMD_AUTO);
    CHECK(ms_simd_from_name("scalar") == MS_SIMD_SCALAR);
    CHECK(ms_simd_from_name("avx2") == MS_SIMD_AVX2);
    CHECK(ms_simd_from_name("AVX2") == -1);
    CHECK(ms_simd_from_name("") == -1);
    CHECK(dem_simd_resolve(9, &path, msg, sizeof msg) != 0);
    CHECK(strstr(msg, "simd") != NULL && strstr(msg, "9") != NULL);
    CHECK(path == -7);
    CHECK(setenv("MILLSIM_SIMD", "sse9", 1) == 0);
    CHECK(dem_simd_resolve(DEM_SIMD_AUTO, &path, msg, sizeof msg) != 0);
    CHECK(strstr(msg, "MILLSIM_SIMD") != NULL && strstr(msg, "sse9") != NULL);
    /* an explicit path does not read the environment */
    CHECK(dem_simd_resolve(DEM_SIMD_SCALAR, &path, msg, sizeof msg) == 0);
    CHECK(path == DEM_SIMD_SCALAR);

    struct ms_spec s;
    struct ms_result r;
    struct ms_run_opts o = {.threads = 1, .simd = MS_SIMD_AUTO};
    CHECK(ms_spec_defaults(&s, "emax", msg, sizeof msg) == MS_OK);
    s.speed_rpm = 800;
    s.media_diameter_mm = 10;
    s.filling_ratio = 0.05;
    s.time.settle_s = 0.001;
    s.time.warmup_s = 0.001;
    s.time.measure_s = 0.002;
    msg[0] = '\0';
    CHECK(ms_run_spec(&s, &o, &r, msg, sizeof msg) == MS_EINVAL);
    fprintf(stderr, "  refused: %s\n", msg);
    CHECK(strstr(msg, "MILLSIM_SIMD") != NULL);
    o.simd = 5;
    CHECK(unsetenv("MILLSIM_SIMD") == 0);
    CHECK(ms_run_spec(&s, &o, &r, msg, sizeof msg) == MS_EINVAL);
    CHECK(strstr(msg, "simd") != NULL);
    o.simd = MS_SIMD_SCALAR; /* the spec itself runs */
    CHECK(ms_run_spec(&s, &o, &r, msg, sizeof msg) == MS_OK);
    CHECK(r.performance.simd == MS_SIMD_SCALAR);

    const int best =
        ms_simd_available(MS_SIMD_AVX2) ? DEM_SIMD_AVX2 : DEM_SIMD_SCALAR;
    for (int k = 0; k < 2; k++) {
        CHECK(setenv("MILLSIM_SIMD", k ? "auto" : "", 1) == 0);
        path = -7;
        CHECK(dem_simd_resolve(DEM_SIMD_AUTO, &path, msg, sizeof msg) == 0);
        CHECK(path == best);
    }
    CHECK(setenv("MILLSIM_SIMD", "scalar", 1) == 0);
    CHECK(dem_simd_resolve(DEM_SIMD_AUTO, &path, msg, sizeof msg) == 0);
    CHECK(path == DEM_SIMD_SCALAR);
    CHECK(unsetenv("MILLSIM_SIMD") == 0);
    CHECK(dem_simd_resolve(DEM_SIMD_AUTO, &path, msg, sizeof msg) == 0);
    CHECK(path == best);
    o.simd = MS_SIMD_AUTO; /* the default run takes the faster path */
    CHECK(ms_run_spec(&s, &o, &r, msg, sizeof msg) == MS_OK);
    CHECK(r.performance.simd == best);
}

int main(void)
{
    RUN(test_path_names);
    int path = DEM_SIMD_SCALAR;
    char why[128];
    if (dem_simd_resolve(DEM_SIMD_AVX2, &path, why, sizeof why) != 0 ||
        path != DEM_SIMD_AVX2) {
        fprintf(stderr, "test_simd: this CPU has no AVX2, the paths' "
                        "comparison skipped\n");
        return check_report() != 0 ? check_report() : 77;
    }
    RUN(test_one_thread);
    RUN(test_two_threads);
    RUN(test_with_log);
    return check_report();
}
