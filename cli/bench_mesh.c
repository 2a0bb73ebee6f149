/*
 * bench_mesh.c — the finely tessellated cylinder of `millsim bench
 * mesh-200k` (cli/bench_mesh.h), made in memory so the bench needs no file.
 *
 * Invariant: the soup is one closed shell, every triangle counter-clockwise
 * seen from outside, and every triangle of about the same size (the way a
 * CAD export tessellates a jar, unlike the lid fans of the test meshes of
 * core/dem/surface.c, whose slivers all meet at the lid's centre). A vertex
 * shared by two triangles is computed by the same expression for both, so
 * it is equal bit for bit and ms_mesh_build welds it.
 *
 * With K rings: the side is S = 6K segments around and 2K rows along the
 * axis (2 S 2K = 24 K^2 triangles); each lid is K rings, ring j (1..K) of
 * 6j points at radius a j / K, joined to ring j - 1 by the 6(2j - 1)
 * triangles of a zipper (6 K^2 per lid). Total 36 K^2; side and lid
 * triangles have the same area when the length equals the diameter.
 */
#include "bench_mesh.h"

#include <math.h>
#include <stdlib.h>
#include <string.h>

/* Point i of lid ring j (0: the centre) at height z. */
static void ring_pt(double a, int k_rings, int j, int i, double z,
                    double out[3])
{
    if (j == 0) {
        out[0] = out[1] = 0.0;
    } else {
        int n = 6 * j;
        double t = 2.0 * 3.14159265358979323846 * (double)(i % n) / (double)n;
        double rho = a * (double)j / (double)k_rings;
        out[0] = rho * cos(t);
        out[1] = rho * sin(t);
    }
    out[2] = z;
}

/* Append triangle (p, q, s) to soup at *nt; flip it when its normal's z
 * does not have the sign `up` asks (lids) — side triangles pass up = 0. */
static void put(double *soup, int *nt, const double p[3], const double q[3],
                const double s[3], int up)
{
    double *o = &soup[9 * (size_t)*nt];
    const double *v1 = q, *v2 = s;
    if (up != 0) {
        double cz =
            (q[0] - p[0]) * (s[1] - p[1]) - (q[1] - p[1]) * (s[0] - p[0]);
        if ((cz > 0.0) != (up > 0)) {
            v1 = s;
            v2 = q;
        }
    }
    memcpy(o, p, 3 * sizeof *o);
    memcpy(o + 3, v1, 3 * sizeof *o);
    memcpy(o + 6, v2, 3 * sizeof *o);
    (*nt)++;
}

/* The zipper between ring j - 1 and ring j of a lid at z, facing up (+1)
 * or down (-1): advance along whichever ring's next point comes first in
 * angle (exact in integers: i / (6(j-1)) against o / (6j)). */
static void lid_band(double a, int k, int j, double z, int up, double *soup,
                     int *nt)
{
    const int ni = 6 * (j - 1), no = 6 * j;
    int ia = 0, io = 0;
    double p[3], q[3], s[3];
    while (ia < ni || io < no) {
        /* next inner point at (ia + 1) / ni, next outer at (io + 1) / no */
        int inner = ni > 0 && ia < ni &&
                    (io >= no || (long)(ia + 1) * no <= (long)(io + 1) * ni);
        ring_pt(a, k, j - 1, ia, z, p);
        if (inner) {
            ring_pt(a, k, j - 1, ia + 1, z, q);
            ring_pt(a, k, j, io, z, s);
            ia++;
        } else {
            ring_pt(a, k, j, io + 1, z, q);
            ring_pt(a, k, j, io, z, s);
            io++;
        }
        put(soup, nt, p, q, s, up);
    }
}

int bench_mesh_cylinder(double diameter_m, double length_m, int k_rings,
                        double **soup_out, int *nt_out)
{
    if (k_rings < 1 || k_rings > 2000 || !(diameter_m > 0.0) ||
        !(length_m > 0.0))
        return -1;
    const int k = k_rings, seg = 6 * k, rows = 2 * k;
    const double a = 0.5 * diameter_m, hz = 0.5 * length_m;
    const int total = 36 * k * k;
    double *soup = malloc(9 * (size_t)total * sizeof *soup);
    if (!soup)
        return -1;
    int nt = 0;
    double p[3], q[3], s[3], u[3];
    for (int r = 0; r < rows; r++) {
        double z0 = r == 0 ? -hz : -hz + length_m * (double)r / rows;
        double z1 =
            r + 1 == rows ? hz : -hz + length_m * (double)(r + 1) / rows;
        for (int i = 0; i < seg; i++) {
            ring_pt(a, k, k, i, z0, p);
            ring_pt(a, k, k, i + 1, z0, q);
            ring_pt(a, k, k, i + 1, z1, s);
            ring_pt(a, k, k, i, z1, u);
            /* counter-clockwise from outside: along the turn, then up */
            put(soup, &nt, p, q, s, 0);
            put(soup, &nt, p, s, u, 0);
        }
    }
    for (int j = 1; j <= k; j++) {
        lid_band(a, k, j, hz, +1, soup, &nt);
        lid_band(a, k, j, -hz, -1, soup, &nt);
    }
    if (nt != total) {
        free(soup);
        return -1;
    }
    *soup_out = soup;
    *nt_out = nt;
    return 0;
}
