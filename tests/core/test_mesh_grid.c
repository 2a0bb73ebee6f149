/*
 * test_mesh_grid.c — the grid's cell lists (core/dem/mesh_list.c) are
 * the ones its listing rule makes, cell by cell.
 *
 * The rule (mesh_list.c, tri_near_cell): triangle i is listed in cell c
 * when its closest point to c's centre is within reach + h sqrt(3)/2 (the
 * ball round the centre that holds every point within reach of the cell).
 * The listing walks each triangle's box in rows and accepts the cells
 * between a row's first and last accepted ones untested (the points
 * within a distance of a convex triangle are convex), and rejects a row
 * whole by its plane and edge bounds; here every cell of every triangle's
 * box is measured by the closest point alone and must be listed exactly
 * when the rule says so. Cells within 1e-9 of the rule's distance are
 * left out (the listing's bounds keep that slack, MESH_GAP_SLACK), and
 * counted: they must be a tiny part.
 *
 * Grids: the Emax stadium at 4096 segments for 10 mm media (its side's
 * long strips and the lids' fans of slivers), a 64-segment cylinder for
 * 5 mm media, and soups of random triangles of every shape and size from
 * slivers to the cell's size and beyond. The lists as mesh_grid_new
 * leaves them (before the blocks reorder them) are in ascending triangle
 * order.
 */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "check.h"
#include "mesh_fixture.h"
#include "meshgrid.h"
#include "place.h"

static char msg[256];

/* xorshift64*: a fixed sequence, so the test is the same every run */
static unsigned long long rng = 0x2545f4914f6cdd1dULL;
static double uniform(void)
{
    rng ^= rng >> 12;
    rng ^= rng << 25;
    rng ^= rng >> 27;
    return (double)((rng * 2685821657736338717ULL) >> 11) * 0x1p-53;
}

/* Is i in cell c's list (ascending)? */
static int listed(const struct mesh_grid *g, int c, int i)
{
    int lo = g->cstart[c], hi = g->cstart[c + 1];
    while (lo < hi) {
        const int mid = lo + (hi - lo) / 2;
        if (g->clist[mid] < i)
            lo = mid + 1;
        else
            hi = mid;
    }
    return lo < g->cstart[c + 1] && g->clist[lo] == i;
}

/* Every cell of every triangle's box of grid g against the rule; the
 * ties left out are at most 1e-4 of the cells measured. */
static void check_lists(const char *what, const struct mesh_grid *g)
{
    const size_t ncell = (size_t)g->nc[0] * (size_t)g->nc[1] * (size_t)g->nc[2];
    int sorted = 1;
    for (size_t c = 0; c < ncell; c++)
        for (int e = g->cstart[c] + 1; e < g->cstart[c + 1]; e++)
            sorted &= g->clist[e - 1] < g->clist[e];
    CHECK(sorted);
    const double lim = g->reach + 0.8660254037844387 * g->h;
    long measured = 0, ties = 0, wrong = 0, expected = 0;
    for (int i = 0; i < g->nt; i++) {
        const struct mtri *t = &g->t[i];
        int c0[3], c1[3];
        for (int k = 0; k < 3; k++) { /* the box plus reach, in cells */
            const double lo = fmin(t->a[k], fmin(t->b[k], t->c[k])) - g->reach,
                         hi = fmax(t->a[k], fmax(t->b[k], t->c[k])) + g->reach;
            c0[k] = (int)floor((lo - g->glo[k]) / g->h);
            c1[k] = (int)floor((hi - g->glo[k]) / g->h);
            c0[k] = c0[k] < 0 ? 0 : c0[k];
            c1[k] = c1[k] >= g->nc[k] ? g->nc[k] - 1 : c1[k];
        }
        for (int z = c0[2]; z <= c1[2]; z++)
            for (int y = c0[1]; y <= c1[1]; y++)
                for (int x = c0[0]; x <= c1[0]; x++) {
                    const double p[3] = {g->glo[0] + (x + 0.5) * g->h,
                                         g->glo[1] + (y + 0.5) * g->h,
                                         g->glo[2] + (z + 0.5) * g->h};
                    double q[3];
                    mtri_closest(t, p, q);
                    const double d = sqrt((q[0] - p[0]) * (q[0] - p[0]) +
                                          (q[1] - p[1]) * (q[1] - p[1]) +
                                          (q[2] - p[2]) * (q[2] - p[2]));
                    measured++;
                    if (fabs(d - lim) <= 1e-9 * lim) {
                        ties++;
                        continue;
                    }
                    const int c = (z * g->nc[1] + y) * g->nc[0] + x;
                    expected += d < lim;
                    wrong += (d < lim) != listed(g, c, i);
                }
    }
    printf("  %s: %d triangles, %ld cells measured, %ld listed by the "
           "rule, %ld unlike, %ld ties\n",
           what, g->nt, measured, expected, wrong, ties);
    CHECK(expected > 0);
    CHECK(wrong == 0);
    CHECK(ties <= measured / 10000);
    /* nothing listed beyond the boxes: the entries are the rule's */
    CHECK(g->cstart[ncell] >= expected && g->cstart[ncell] <= expected + ties);
}

static struct mesh_grid *grid_of(struct ms_mesh *m, double reach)
{
    struct ms_chamber ch = fixture_chamber(m);
    ms_err err;
    struct mesh_grid *g = mesh_grid_new(&ch, reach, &err, msg, sizeof msg);
    if (!g)
        fprintf(stderr, "  %s\n", msg);
    CHECK(g != NULL);
    return g;
}

static void test_jars(void)
{
    struct ms_mesh m;
    fixture_emax_stadium(4096, &m);
    struct mesh_grid *g = grid_of(&m, MESH_REACH * 5e-3);
    if (g)
        check_lists("Emax stadium, 4096 segments, 10 mm media", g);
    mesh_grid_free(g);
    ms_mesh_free(&m);

    fixture_cylinder(52, 52, 64, &m);
    g = grid_of(&m, MESH_REACH * 2.5e-3);
    if (g)
        check_lists("cylinder 52 x 52 mm, 64 segments, 5 mm media", g);
    mesh_grid_free(g);
    ms_mesh_free(&m);
}

/* Soups of nt random triangles in a 40 mm box: each a random point and
 * two edge vectors of random lengths 1e-5 to 4e-2 m and directions, so
 * slivers, needles, and triangles larger than many cells. */
static void test_soups(void)
{
    for (int round = 0; round < 4; round++) {
        const int nt = 400;
        double *soup = malloc(9 * (size_t)nt * sizeof *soup);
        for (int t = 0; t < nt; t++) {
            double o[3], e[2][3];
            for (int k = 0; k < 3; k++)
                o[k] = 0.04 * (uniform() - 0.5);
            for (int j = 0; j < 2; j++) {
                const double len = 1e-5 * pow(4000.0, uniform());
                double l2 = 0.0;
                for (int k = 0; k < 3; k++) {
                    e[j][k] = uniform() - 0.5;
                    l2 += e[j][k] * e[j][k];
                }
                for (int k = 0; k < 3; k++)
                    e[j][k] *= len / sqrt(l2);
            }
            for (int k = 0; k < 3; k++) {
                soup[9 * t + k] = o[k];
                soup[9 * t + 3 + k] = o[k] + e[0][k];
                soup[9 * t + 6 + k] = o[k] + e[1][k];
            }
        }
        struct ms_mesh m;
        CHECK(ms_mesh_build(soup, nt, &m, msg, sizeof msg) == MS_OK);
        free(soup);
        /* media of 2 to 10 mm */
        struct mesh_grid *g =
            grid_of(&m, MESH_REACH * (1e-3 + 4e-3 * round / 3));
        char what[64];
        snprintf(what, sizeof what, "random soup %d", round);
        if (g)
            check_lists(what, g);
        mesh_grid_free(g);
        ms_mesh_free(&m);
    }
}

int main(void)
{
    RUN(test_jars);
    RUN(test_soups);
    return check_report();
}
