/*
 * mesh_fixture.h — the meshes the mesh tests build in memory: the
 * analytic chambers as core/dem/surface.c triangulates them (the
 * triangulation scripts/mesh_gen.py writes), welded by ms_mesh_build, and
 * the resolved chamber that holds one in the jar frame (metres, axis z).
 * Test-only; each test includes it once.
 */
#ifndef MILLSIM_TESTS_MESH_FIXTURE_H
#define MILLSIM_TESTS_MESH_FIXTURE_H

#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "check.h"
#include "millsim/dem/mesh.h"
#include "millsim/dem/millsim.h"
#include "millsim/dem/surface.h"

/* A resolved chamber holding mesh m (jar frame = file frame, metres),
 * merged counting. */
static inline struct ms_chamber fixture_chamber(struct ms_mesh *m)
{
    struct ms_chamber c;
    memset(&c, 0, sizeof c);
    c.shape = MS_SHAPE_MESH;
    c.mesh_scale = 1.0;
    c.mesh_axis = 2;
    c.mesh_contacts = MS_MESH_MERGED;
    c.mesh = m;
    return c;
}

/* The chamber of resolved spec s as a mesh of `segments` pieces per turn;
 * with f32 its coordinates rounded to float first, as a binary STL holds
 * them (the welding then joins the rounded vertices). */
static inline void fixture_surface(const struct ms_spec *s, int segments,
                                   int f32, struct ms_mesh *m)
{
    char msg[256];
    struct ms_surface sf;
    CHECK(ms_chamber_surface(s, segments, &sf, msg, sizeof msg) == MS_OK);
    double *soup = malloc(9 * (size_t)sf.nt * sizeof *soup);
    for (int t = 0; t < sf.nt; t++)
        for (int c = 0; c < 3; c++)
            for (int k = 0; k < 3; k++) {
                const double x = sf.xyz[3 * sf.tri[3 * t + c] + k];
                soup[9 * t + 3 * c + k] = f32 ? (double)(float)x : x;
            }
    CHECK(ms_mesh_build(soup, sf.nt, m, msg, sizeof msg) == MS_OK);
    free(soup);
    ms_surface_free(&sf);
}

/* The analytic cylinder (diameter, length in mm) as a mesh of `segments`
 * pieces per turn. */
static inline void fixture_cylinder(double dmm, double lmm, int segments,
                                    struct ms_mesh *m)
{
    char msg[256];
    struct ms_spec s;
    CHECK(ms_spec_defaults(&s, "planetary", msg, sizeof msg) == MS_OK);
    s.speed_rpm = 400;
    s.media_diameter_mm = 5;
    s.media_count = 1;
    s.chamber.diameter_mm = dmm;
    s.chamber.length_mm = lmm;
    const ms_err err = ms_spec_resolve(&s, msg, sizeof msg);
    if (err != MS_OK)
        fprintf(stderr, "  %s\n", msg);
    CHECK(err == MS_OK);
    fixture_surface(&s, segments, 0, m);
}

/* The Emax jar (its stadium, the bench's mesh-stadium charge: 10 mm media,
 * 0.3 filling, 1000 rpm) as a mesh of `segments` pieces per turn. */
static inline void fixture_emax_stadium(int segments, struct ms_mesh *m)
{
    char msg[256];
    struct ms_spec s;
    CHECK(ms_spec_defaults(&s, "emax", msg, sizeof msg) == MS_OK);
    s.speed_rpm = 1000;
    s.media_diameter_mm = 10;
    s.filling_ratio = 0.3;
    CHECK(ms_spec_resolve(&s, msg, sizeof msg) == MS_OK);
    fixture_surface(&s, segments, 0, m);
}

#endif /* MILLSIM_TESTS_MESH_FIXTURE_H */
