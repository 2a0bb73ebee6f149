/*
 * chamber.h — analytic chamber walls in the jar frame (core-internal).
 *
 * The jar frame has its origin at the chamber centre and the jar axis
 * along z; lids are the planes z = +-hz. Side walls:
 *   cylinder: radius a about the z axis (concave, curvature radius a);
 *   oval (stadium): flat flanks y = +-a for |x| <= sx, joined by half
 *   cylinders of radius a about (+-sx, 0) (concave, radius a).
 * For a sphere centre p the side wall query returns the gap between the
 * centre and the wall along the outward normal n (unit, jar frame) and the
 * wall's curvature radius (0 = flat), which enters 1/R* = 1/r - 1/R_wall
 * (a concave wall has negative curvature;
 * docs/physics.md#effective-properties).
 */
#ifndef MILLSIM_CHAMBER_H
#define MILLSIM_CHAMBER_H

#include <math.h>

struct mesh_grid; /* core/dem/meshgrid.h */
double mesh_grid_gap(const struct mesh_grid *g, const double p[3]);

struct chamber_geom {
    int oval;  /* 0 cylinder, 1 stadium */
    double a;  /* side radius (cylinder radius, or half width of the oval) */
    double sx; /* half length of the oval's straight flanks (0: cylinder) */
    double hz; /* half inner length along the axis */
    /* A mesh chamber (docs/meshes.md): its walls, and a, sx, hz unused.
     * NULL for the analytic shapes. Borrowed. */
    const struct mesh_grid *mesh;
};

/* Gap from the centre p to the side wall along n (n points outwards). */
static inline double chamber_side(const struct chamber_geom *g,
                                  const double p[3], double n[3],
                                  double *curv_radius)
{
    double cx = 0.0;
    if (g->oval) {
        if (p[0] > g->sx)
            cx = g->sx;
        else if (p[0] < -g->sx)
            cx = -g->sx;
        else {
            /* flat flank */
            n[0] = 0.0;
            n[1] = p[1] >= 0.0 ? 1.0 : -1.0;
            n[2] = 0.0;
            *curv_radius = 0.0;
            return g->a - fabs(p[1]);
        }
    }
    double dx = p[0] - cx, dy = p[1];
    double rho = sqrt(dx * dx + dy * dy);
    if (rho > 1e-300) {
        n[0] = dx / rho;
        n[1] = dy / rho;
    } else {
        n[0] = 1.0;
        n[1] = 0.0;
    }
    n[2] = 0.0;
    *curv_radius = g->a;
    return g->a - rho;
}

/* The gap of chamber_side alone, by the same operations (so the same
 * bits): what the force stage needs for a medium out of reach of the
 * side wall, without the normal's two divisions. */
static inline double chamber_side_gap(const struct chamber_geom *g,
                                      const double p[3])
{
    double cx = 0.0;
    if (g->oval) {
        if (p[0] > g->sx)
            cx = g->sx;
        else if (p[0] < -g->sx)
            cx = -g->sx;
        else
            return g->a - fabs(p[1]);
    }
    double dx = p[0] - cx, dy = p[1];
    return g->a - sqrt(dx * dx + dy * dy);
}

/* Smallest gap to any wall (for placement and the escape check); for a
 * mesh, at least its reach when farther (core/dem/meshgrid.h). */
static inline double chamber_min_gap(const struct chamber_geom *g,
                                     const double p[3])
{
    if (g->mesh)
        return mesh_grid_gap(g->mesh, p);
    double n[3], rc;
    double gs = chamber_side(g, p, n, &rc);
    double gl = g->hz - fabs(p[2]);
    return gs < gl ? gs : gl;
}

#endif /* MILLSIM_CHAMBER_H */
