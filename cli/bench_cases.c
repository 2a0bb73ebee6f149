/*
 * bench_cases.c — the cases of `millsim bench` and their job specs,
 * shared by the in-process rows (cli/cmd_bench.c) and the --baseline
 * children (cli/bench_base.c). The case list is described at the top of
 * cli/cmd_bench.c.
 *
 * Invariant: a case is one spec; both doors of the bench build it here.
 */
#include "bench.h"

#include <stdlib.h>

#include "bench_mesh.h"

#include <stdio.h>
#include <string.h>

#include "millsim/codec/codec.h"
#include "millsim/dem/millsim.h"
#include "millsim/dem/surface.h"

const struct bench_case bench_cases[] = {
    {.name = "emax-5mm", .media_mm = 5.0},
    {.name = "emax-5mm", .media_mm = 5.0, .all_cores = 1},
    {.name = "emax-10mm", .media_mm = 10.0},
    {.name = "emax-10mm", .media_mm = 10.0, .all_cores = 1},
    {.name = "busy-5mm", .media_mm = 5.0, .busy = 1},
    {.name = "busy-5mm", .media_mm = 5.0, .all_cores = 1, .busy = 1},
    {.name = "busy-10mm", .media_mm = 10.0, .busy = 1},
    {.name = "busy-10mm", .media_mm = 10.0, .all_cores = 1, .busy = 1},
    {.name = "cyl-300",
     .media_mm = 5.0,
     .media_count = 300,
     .cylinder_mm = 52.0,
     .length_mm = 52.0},
    {.name = "cyl-300-m64",
     .media_mm = 5.0,
     .media_count = 300,
     .cylinder_mm = 52.0,
     .length_mm = 52.0,
     .mesh_segments = 64,
     .twin = "cyl-300",
     .goal = 1.3},
    {.name = "cyl-300-m16",
     .media_mm = 5.0,
     .media_count = 300,
     .cylinder_mm = 52.0,
     .length_mm = 52.0,
     .mesh_segments = 16,
     .twin = "cyl-300",
     .goal = 1.3},
    {.name = "mesh-cyl-1024",
     .media_mm = 5.0,
     .media_count = 300,
     .cylinder_mm = 52.0,
     .length_mm = 52.0,
     .mesh_segments = 1024,
     .twin = "cyl-300",
     .goal = 1.3},
    {.name = "mesh-cyl-4096",
     .media_mm = 5.0,
     .media_count = 300,
     .cylinder_mm = 52.0,
     .length_mm = 52.0,
     .mesh_segments = 4096,
     .twin = "cyl-300",
     .goal = 1.3},
    {.name = "mesh-200k",
     .media_mm = 5.0,
     .media_count = 300,
     .cylinder_mm = 52.0,
     .length_mm = 52.0,
     .mesh_rings = 74,
     .twin = "cyl-300",
     .goal = 1.5},
    {.name = "emax-10mm-1000", .media_mm = 10.0, .speed_rpm = 1000.0},
    {.name = "mesh-stadium-64",
     .media_mm = 10.0,
     .speed_rpm = 1000.0,
     .mesh_segments = 64,
     .twin = "emax-10mm-1000",
     .goal = 1.3},
    {.name = "mesh-stadium-1024",
     .media_mm = 10.0,
     .speed_rpm = 1000.0,
     .mesh_segments = 1024,
     .twin = "emax-10mm-1000",
     .goal = 1.3},
    {.name = "mesh-stadium-4096",
     .media_mm = 10.0,
     .speed_rpm = 1000.0,
     .mesh_segments = 4096,
     .twin = "emax-10mm-1000",
     .goal = 1.3},
    {.name = "cyl-3000",
     .media_mm = 5.0,
     .media_count = 3000,
     .cylinder_mm = 52.0,
     .length_mm = 520.0},
    {.name = "cyl-3000",
     .media_mm = 5.0,
     .media_count = 3000,
     .cylinder_mm = 52.0,
     .length_mm = 520.0,
     .all_cores = 1},
    {.name = "cyl-10000",
     .media_mm = 5.0,
     .media_count = 10000,
     .cylinder_mm = 52.0,
     .length_mm = 1733.3,
     .full_only = 1},
    {.name = "cyl-10000",
     .media_mm = 5.0,
     .media_count = 10000,
     .cylinder_mm = 52.0,
     .length_mm = 1733.3,
     .all_cores = 1,
     .full_only = 1},
};

const size_t bench_ncases = sizeof bench_cases / sizeof bench_cases[0];
_Static_assert(sizeof bench_cases / sizeof bench_cases[0] <= BENCH_MAX_CASES,
               "bench.h: raise BENCH_MAX_CASES");

json_t *bench_case_json(const struct bench_case *c, int quick)
{
    double settle = quick ? 0.02 : 0.05, measure = quick ? 0.03 : 0.1;
    json_t *o =
        json_pack("{s:s, s:f, s:f, s:{s:f, s:f, s:f}}", "mill", "emax",
                  "speed_rpm", c->speed_rpm > 0.0 ? c->speed_rpm : 800.0,
                  "media_diameter_mm", c->media_mm, "time", "settle_s", settle,
                  "warmup_s", settle, "measure_s", measure);
    if (o == NULL)
        return NULL;
    if (c->media_count > 0)
        json_object_set_new(o, "media_count", json_integer(c->media_count));
    else
        json_object_set_new(o, "filling_ratio", json_real(0.3));
    if (c->cylinder_mm > 0.0 && c->mesh_segments == 0 && c->mesh_rings == 0)
        json_object_set_new(o, "chamber",
                            json_pack("{s:s, s:f, s:f}", "shape", "cylinder",
                                      "diameter_mm", c->cylinder_mm,
                                      "length_mm", c->length_mm));
    return o;
}

int bench_case_spec(const struct bench_case *c, int quick, struct ms_spec *out,
                    struct codec_error *err)
{
    json_t *o = bench_case_json(c, quick);
    int rc = -1;

    if (o == NULL) {
        snprintf(err->field, sizeof err->field, "%s", "");
        snprintf(err->message, sizeof err->message, "out of memory");
        return -1;
    }
    if ((c->mesh_segments > 0 || c->mesh_rings > 0) && c->cylinder_mm > 0.0)
        json_object_set_new(o, "chamber",
                            json_pack("{s:s, s:f, s:f}", "shape", "cylinder",
                                      "diameter_mm", c->cylinder_mm,
                                      "length_mm", c->length_mm));
    rc = codec_spec_from_json(o, out, err);
    json_decref(o);
    return rc;
}

/* bench_mesh_cylinder's jar of case c as an OBJ at path: three vertices
 * per triangle (17 digits: the same doubles, welded again on reading). */
static int rings_obj(const struct bench_case *c, const char *path, char *msg,
                     size_t msglen)
{
    double *soup = NULL;
    int nt = 0;
    if (bench_mesh_cylinder(1e-3 * c->cylinder_mm, 1e-3 * c->length_mm,
                            c->mesh_rings, &soup, &nt) != 0) {
        snprintf(msg, msglen, "out of memory");
        return -1;
    }
    FILE *f = fopen(path, "w");
    int rc = f ? 0 : -1;
    for (int v = 0; rc == 0 && v < 3 * nt; v++)
        if (fprintf(f, "v %.17g %.17g %.17g\n", soup[3 * v], soup[3 * v + 1],
                    soup[3 * v + 2]) < 0)
            rc = -1;
    for (int t = 0; rc == 0 && t < nt; t++)
        if (fprintf(f, "f %d %d %d\n", 3 * t + 1, 3 * t + 2, 3 * t + 3) < 0)
            rc = -1;
    if (f != NULL && fclose(f) != 0)
        rc = -1;
    if (rc != 0)
        snprintf(msg, msglen, "%s: cannot write the mesh", path);
    free(soup);
    return rc;
}

int bench_case_obj(const struct bench_case *c, int quick, const char *path,
                   char *msg, size_t msglen)
{
    struct ms_spec spec;
    struct codec_error cerr;
    struct ms_surface sf;
    if (bench_case_spec(c, quick, &spec, &cerr) != 0) {
        snprintf(msg, msglen, "%s", cerr.message);
        return -1;
    }
    if (ms_spec_resolve(&spec, msg, msglen) != MS_OK)
        return -1;
    if (c->mesh_rings > 0)
        return rings_obj(c, path, msg, msglen);
    if (ms_chamber_surface(&spec, c->mesh_segments, &sf, msg, msglen) != MS_OK)
        return -1;
    FILE *f = fopen(path, "w");
    int rc = f ? 0 : -1;
    for (int v = 0; rc == 0 && v < sf.nv; v++)
        if (fprintf(f, "v %.17g %.17g %.17g\n", sf.xyz[3 * v],
                    sf.xyz[3 * v + 1], sf.xyz[3 * v + 2]) < 0)
            rc = -1;
    for (int t = 0; rc == 0 && t < sf.nt; t++)
        if (fprintf(f, "f %d %d %d\n", sf.tri[3 * t] + 1, sf.tri[3 * t + 1] + 1,
                    sf.tri[3 * t + 2] + 1) < 0)
            rc = -1;
    if (f != NULL && fclose(f) != 0)
        rc = -1;
    if (rc != 0)
        snprintf(msg, msglen, "%s: cannot write the mesh", path);
    ms_surface_free(&sf);
    return rc;
}
