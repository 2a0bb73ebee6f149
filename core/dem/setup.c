/*
 * setup.c — ms_prepare(): everything a run derives from its resolved spec,
 * built once (setup.h): the SI constants of the engine, the step plan, the
 * chamber geometry and for a mesh chamber its grid (one build), the lattice
 * sites of the placement (one walk), the mill's motion constants and its
 * rest pose. This is also where a charge is found to fit its chamber: the
 * count of lattice sites is the most media the placement can hold.
 *
 * Invariant: a setup is read-only once returned; ms_run() reads nothing
 * else.
 */
#include "setup.h"

#include <math.h>
#include <stdio.h>
#include <stdlib.h>

#include "place.h"

void ms_setup_free(struct ms_setup *su)
{
    if (!su)
        return;
    mesh_grid_free(su->grid);
    free(su->sites);
    free(su);
}

const struct ms_spec *ms_setup_spec(const struct ms_setup *su)
{
    return &su->spec;
}

/* The engine parameters of the spec (dem.h), but for the run's choices. */
static void setup_params(struct ms_setup *su)
{
    const struct ms_spec *spec = &su->spec;
    double e_star, g_star;
    dem_moduli(spec->material.shear_modulus_pa, spec->material.poisson_ratio,
               &e_star, &g_star);
    su->params = (struct dem_params){
        .radius = 0.5e-3 * spec->media_diameter_mm,
        .density = spec->material.density_kg_m3,
        .e_star = e_star,
        .g_star = g_star,
        .restitution = spec->contact.restitution,
        .mu_s = spec->contact.static_friction,
        .mu_r = spec->contact.rolling_friction,
        .dt = su->plan.dt,
        .gravity = {spec->gravity_m_s2[0], spec->gravity_m_s2[1],
                    spec->gravity_m_s2[2]},
        .wall_mass = spec->chamber.mass_kg,
        .walls = 1,
        .pose = su->mill->pose,
        .motion = &su->motion,
        .threads = 1,
        .reorder = 1,
    };
    place_geom(spec, &su->params.geom);
    su->params.geom.mesh = su->grid;
}

/* The chamber's grid (mesh) and lattice sites, and whether the charge
 * fits them. */
static ms_err setup_chamber(struct ms_setup *su, char *msg, size_t msglen)
{
    const struct ms_spec *s = &su->spec;
    ms_err err = MS_OK;
    if (s->chamber.shape == MS_SHAPE_MESH) {
        /* a mesh beyond the grid's limits is refused here, at submit
         * time, not at run time */
        su->grid = mesh_grid_new(&s->chamber,
                                 MESH_REACH * 0.5e-3 * s->media_diameter_mm,
                                 &err, msg, msglen);
        if (!su->grid)
            return err;
        if (mesh_smooth_build(su->grid, s->chamber.mesh,
                              0.5e-3 * s->media_diameter_mm) != 0) {
            snprintf(msg, msglen, "out of memory");
            return MS_ENOMEM;
        }
    }
    struct chamber_geom g;
    place_geom(s, &g);
    g.mesh = su->grid;
    su->nsites = place_sites(s, &g, &su->sites);
    if (su->nsites < 0) {
        snprintf(msg, msglen, "out of memory");
        return MS_ENOMEM;
    }
    if (s->media_count > su->nsites) {
        snprintf(msg, msglen,
                 "media_count: %d media of %.4g mm do not fit the chamber "
                 "(at most %ld; lower filling_ratio or media_count)",
                 s->media_count, s->media_diameter_mm, su->nsites);
        return MS_EINVAL;
    }
    return MS_OK;
}

struct ms_setup *ms_prepare(const struct ms_spec *spec, ms_err *err, char *msg,
                            size_t msglen)
{
    const struct mill *m = mill_find(spec->mill);
    struct ms_setup *su = NULL;
    *err = MS_EINVAL;
    if (!m || spec->media_count < 1 || !isfinite(spec->chamber.volume_ml)) {
        snprintf(msg, msglen,
                 "spec: not resolved (ms_prepare takes what ms_spec_resolve "
                 "made)");
        return NULL;
    }
    if (!(su = calloc(1, sizeof *su))) {
        *err = MS_ENOMEM;
        snprintf(msg, msglen, "out of memory");
        return NULL;
    }
    su->spec = *spec;
    su->mill = m;
    m->motion(&su->spec, &su->motion);
    m->pose(&su->motion, 0.0, &su->rest);
    plan_make(&su->spec, &su->plan);
    *err = setup_chamber(su, msg, msglen);
    if (*err != MS_OK) {
        ms_setup_free(su);
        return NULL;
    }
    setup_params(su);
    return su;
}
