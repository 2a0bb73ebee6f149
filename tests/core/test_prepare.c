/*
 * test_prepare.c — a spec is prepared once (issue 17): ms_spec_resolve()
 * builds nothing, ms_prepare() builds a mesh chamber's grid once and walks
 * the placement lattice once, and ms_run() of the setup builds and walks
 * nothing, however often it runs (and runs the same steps each time). The
 * counts are the core's own (mesh_grid_builds, place_walks).
 */
#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "check.h"
#include "meshgrid.h"
#include "millsim/dem/mesh.h"
#include "millsim/dem/millsim.h"
#include "millsim/dem/surface.h"
#include "place.h"

static char msg[512];

/* A closed 64-segment cylinder, 50 mm x 64 mm, in metres. */
static int cylinder_mesh(struct ms_mesh *m)
{
    struct ms_spec s;
    struct ms_surface sf;
    int rc = -1;
    double *soup = NULL;
    if (ms_spec_defaults(&s, "planetary", msg, sizeof msg) != MS_OK)
        return -1;
    s.speed_rpm = 400;
    s.media_diameter_mm = 5;
    s.filling_ratio = 0.3;
    s.chamber.diameter_mm = 50;
    s.chamber.length_mm = 64;
    if (ms_chamber_surface(&s, 64, &sf, msg, sizeof msg) != MS_OK)
        return -1;
    soup = malloc(9 * (size_t)sf.nt * sizeof *soup);
    if (soup) {
        for (int t = 0; t < sf.nt; t++)
            for (int c = 0; c < 3; c++)
                memcpy(&soup[9 * t + 3 * c], &sf.xyz[3 * sf.tri[3 * t + c]],
                       3 * sizeof(double));
        rc = ms_mesh_build(soup, sf.nt, m, msg, sizeof msg) == MS_OK ? 0 : -1;
    }
    free(soup);
    ms_surface_free(&sf);
    memset(m->sha256, 'c', 64);
    m->sha256[64] = '\0';
    return rc;
}

/* A short emax job in the mesh chamber. */
static struct ms_spec mesh_job(const struct ms_mesh *m, int media)
{
    struct ms_spec s;
    CHECK(ms_spec_defaults(&s, "emax", msg, sizeof msg) == MS_OK);
    s.speed_rpm = 800;
    s.media_diameter_mm = 5;
    s.media_count = media;
    s.chamber.shape = MS_SHAPE_MESH;
    s.chamber.width_mm = s.chamber.length_mm = s.chamber.depth_mm = NAN;
    s.chamber.volume_ml = NAN;
    memcpy(s.chamber.mesh_sha256, m->sha256, 65);
    s.chamber.mesh_scale = 1.0;
    s.chamber.mesh = m;
    s.time.settle_s = 0.01;
    s.time.warmup_s = 0.005;
    s.time.measure_s = 0.01;
    return s;
}

static int same(const struct ms_result *a, const struct ms_result *b)
{
    return a->collision_frequency_hz == b->collision_frequency_hz &&
           a->power_drive_w == b->power_drive_w &&
           a->power_total_w == b->power_total_w &&
           a->energy_balance.kinetic_change_j ==
               b->energy_balance.kinetic_change_j &&
           a->performance.steps == b->performance.steps;
}

static int count_frame(void *ctx, const struct ms_frame *fr)
{
    (void)fr;
    ++*(long *)ctx;
    return 0;
}

static void test_mesh_job_prepares_once(void)
{
    struct ms_mesh m;
    CHECK(cylinder_mesh(&m) == 0);
    struct ms_spec s = mesh_job(&m, 40);
    long g0 = mesh_grid_builds(), w0 = place_walks();
    CHECK(ms_spec_resolve(&s, msg, sizeof msg) == MS_OK);
    /* resolving is validation and defaults: no grid, no walk */
    CHECK(mesh_grid_builds() == g0 && place_walks() == w0);
    ms_err err;
    struct ms_setup *su = ms_prepare(&s, &err, msg, sizeof msg);
    CHECK(su != NULL);
    if (!su) {
        fprintf(stderr, "  ms_prepare: %s\n", msg);
        ms_mesh_free(&m);
        return;
    }
    CHECK(mesh_grid_builds() == g0 + 1);
    CHECK(place_walks() == w0 + 1);
    /* two runs of the one setup, the second with frames: no grid, no
     * walk, and the same steps */
    struct ms_result r1, r2;
    long frames = 0;
    const struct ms_sink sink = {.frame = count_frame, .ctx = &frames};
    struct ms_run_opts o1 = {.threads = 1};
    struct ms_run_opts o2 = {
        .threads = 1, .sinks = &sink, .n_sinks = 1, .frame_every_s = 0.005};
    CHECK(ms_run(su, &o1, &r1, msg, sizeof msg) == MS_OK);
    CHECK(ms_run(su, &o2, &r2, msg, sizeof msg) == MS_OK);
    CHECK(mesh_grid_builds() == g0 + 1);
    CHECK(place_walks() == w0 + 1);
    CHECK(same(&r1, &r2));
    CHECK(r1.collision_frequency_hz > 0.0);
    CHECK(frames == ms_spec_frame_count(ms_setup_spec(su), 0.005));
    CHECK(ms_setup_spec(su)->media_count == 40);
    ms_setup_free(su);
    ms_mesh_free(&m);
}

/* The charge that resolves but does not fit the lattice is ms_prepare's
 * to refuse, naming the field. */
static void test_prepare_refuses_overfull(void)
{
    struct ms_spec s;
    CHECK(ms_spec_defaults(&s, "planetary", msg, sizeof msg) == MS_OK);
    s.speed_rpm = 400;
    s.media_diameter_mm = 10;
    s.media_count = 85; /* Eq. 3: filling 0.94 < 1, but at most 51 fit */
    CHECK(ms_spec_resolve(&s, msg, sizeof msg) == MS_OK);
    ms_err err = MS_OK;
    msg[0] = '\0';
    struct ms_setup *su = ms_prepare(&s, &err, msg, sizeof msg);
    CHECK(su == NULL && err == MS_EINVAL);
    CHECK(strncmp(msg, "media_count: ", 13) == 0);
    CHECK(strstr(msg, "do not fit") != NULL);
    ms_setup_free(su);
    ms_setup_free(NULL); /* NULL-safe */
    /* and an unresolved spec is not prepared */
    CHECK(ms_spec_defaults(&s, "emax", msg, sizeof msg) == MS_OK);
    CHECK(ms_prepare(&s, &err, msg, sizeof msg) == NULL && err == MS_EINVAL);
}

int main(void)
{
    RUN(test_mesh_job_prepares_once);
    RUN(test_prepare_refuses_overfull);
    return check_report();
}
