/*
 * gap_shape.c — the shape error of a condition's DEM spectra from the
 * spread of its baseline replicates
 * (docs/gap.md#size-effects-through-both-doors): the modes 1..R of a
 * condition's size rows that gap_white.c whitens beside the level.
 *
 * The model of a condition's size rows is the neutral kinetics of the
 * mean of its R baseline spectra. Each replicate's own spectrum gives its
 * own prediction v_r of every row (passing at each size, ln x50, each
 * grinding time); their spread is the seed's error on the prediction, in
 * shape as well as in level. The sample covariance of the R predictions
 * is S = sum_r d_r d_r^T / (R - 1), d_r = v_r - mean; the mean of R
 * independent draws has covariance S / R (the standard error of a mean,
 * e.g. Cowan, Statistical Data Analysis, 1998, §5.2; GUM, JCGM 100:2008,
 * §4.2.3). So u_r = d_r / sqrt(R (R - 1)) gives sum_r u_r u_r^T = S / R:
 * R modes of rank R - 1 (they sum to 0), each N(0, 1) a priori in the
 * innovation form of gap_white.c, which needs no full rank.
 *
 * The mean of the replicates' predictions stands for the prediction of the
 * mean spectrum: the kinetics are smooth in the rates, and the difference
 * is second order in the spread. With R = 1 there are no shape modes and
 * a condition's rows are whitened by its level mode alone.
 *
 * Invariants: sum_r u[j][r] = 0 for every row j; a row with a non-finite
 * value in any replicate has no shape modes.
 */
#include "gap_int.h"

#include <math.h>

void gap_shape_modes(size_t n, int R, const double *v, double *u)
{
    double scale = R >= 2 ? 1.0 / sqrt((double)R * (double)(R - 1)) : 0.0;

    for (size_t j = 0; j < n; j++) {
        double mean = 0.0;
        int ok = R >= 2;
        for (int r = 0; r < R; r++) {
            ok = ok && isfinite(v[(size_t)r * n + j]);
            mean += v[(size_t)r * n + j];
        }
        mean /= R > 0 ? (double)R : 1.0;
        for (int r = 0; r < GAP_REPLICATES_MAX; r++)
            u[j * GAP_REPLICATES_MAX + r] =
                ok && r < R ? (v[(size_t)r * n + j] - mean) * scale : 0.0;
    }
}
