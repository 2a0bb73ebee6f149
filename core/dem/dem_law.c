/*
 * dem_law.c — the pure functions of the contact law and the spectrum
 * (effective moduli, the spectrum's bin edges): a file of their own, so
 * that the engine (dem.c) and its mesh walls (dem_mesh_walls.c) never call each
 * other back. The bin of an energy (dem_spectrum_bin) is inline in dem.h:
 * it runs in the force loop at every counted contact.
 *
 * Invariant: no state; every function depends on its arguments only.
 */
#include <math.h>

#include "dem.h"

void dem_moduli(double G, double nu, double *e_star, double *g_star)
{
    /* Isotropic solid: E = 2 G (1 + nu). Two equal bodies: Hertz's
     * 1/E* = 2 (1 - nu^2) / E (Johnson, Contact Mechanics, 1985, §4.2) and
     * Mindlin's 1/G* = 2 (2 - nu) / G (Mindlin 1949, as in EDEM's
     * Hertz–Mindlin model). */
    double E = 2.0 * G * (1.0 + nu);
    *e_star = 1.0 / (2.0 * (1.0 - nu * nu) / E);
    *g_star = 1.0 / (2.0 * (2.0 - nu) / G);
}

double dem_spectrum_edge(int k)
{
    return pow(10.0, -12.0 + k / 5.0);
}
