/*
 * gap_shape.c — the shape error of a DEM spectrum from its own counting
 * statistics (docs/gap.md#size-distributions): the modes 1..GAP_BANDS of
 * a condition's size rows that gap_white.c whitens beside the level.
 *
 * A result's per-bin collision rates over a measured window of T seconds
 * are counts N_k = rate_k T; another seed's counts scatter about them at
 * least by Poisson, sd sqrt(N_k) (Cowan, Statistical Data Analysis, 1998,
 * §2.4), independently between bins. The kinetics read the spectrum only
 * through a few broad features, so the bins are grouped into GAP_BANDS
 * bands, and band b's rates move together by its relative counting error
 * 1 / sqrt(N_b), N_b = sum over its bins and contact classes of the
 * counts. The rule of the bands (stated, not tuned): consecutive bins in
 * energy, split at equal shares of the collision energy sum_k N_k E_k
 * (E_k the geometric centre of bin k), the quantity the selection
 * function integrates (S_i linear in SE per event above threshold,
 * docs/grinding.md); a bin belongs to the band of the middle of its
 * share. Equal shares of the count instead would put every breaking
 * event into the top band.
 *
 * Collisions are not independent events (a medium's contacts cluster in
 * cascades), so the seeds scatter more than Poisson: the level's
 * calibrated relative error e_L (batch means, gap_conds_load) against
 * Poisson's 1 / sqrt(N) of the whole spectrum gives the dispersion
 * kappa = max(1, e_L sqrt(N)) (the index of dispersion of an
 * overdispersed count, Cox and Lewis, The Statistical Analysis of Series
 * of Events, Methuen, 1966), taken to hold in every band: band b's relative
 * error is kappa / sqrt(N_b). On the 0.1 s windows of the doors tests
 * kappa is about 4.
 *
 * Invariants: band copies differ from the mill only in their own bins'
 * rates; a mill without counts (or t_s <= 0) has no bands.
 */
#include "gap_int.h"

#include <math.h>

/* The energy that stands for bin k: the geometric centre of its edges
 * (the upper edge when the lower is 0). */
static double bin_energy(const struct grind_mill *m, int k)
{
    double lo = m->bin_edges_j[k], hi = m->bin_edges_j[k + 1];

    return lo > 0.0 && hi > 0.0 ? sqrt(lo * hi) : hi;
}

int gap_shape_bands(const struct grind_mill *m, double t_s, double level_rel,
                    struct grind_mill out[GAP_BANDS], double rel[GAP_BANDS])
{
    double n[MS_SPECTRUM_BINS], w[MS_SPECTRUM_BINS], nb[GAP_BANDS] = {0.0};
    double wsum = 0.0, acc = 0.0, ntot = 0.0, kappa;
    int band[MS_SPECTRUM_BINS], nbands = 0;

    for (int b = 0; b < GAP_BANDS; b++)
        rel[b] = 0.0;
    if (!(t_s > 0.0))
        return 0;
    for (int k = 0; k < MS_SPECTRUM_BINS; k++) {
        n[k] = 0.0;
        for (int q = 0; q < GRIND_NCONTACT; q++)
            n[k] += m->collisions_per_s[q][k] * t_s;
        w[k] = n[k] * bin_energy(m, k);
        wsum += w[k];
        ntot += n[k];
    }
    kappa = level_rel > 0.0 ? fmax(1.0, level_rel * sqrt(ntot)) : 1.0;
    if (!(wsum > 0.0))
        return 0;
    for (int k = 0; k < MS_SPECTRUM_BINS; k++) {
        int b = (int)floor((double)GAP_BANDS * (acc + 0.5 * w[k]) / wsum);
        acc += w[k];
        band[k] = b < 0 ? 0 : b >= GAP_BANDS ? GAP_BANDS - 1 : b;
        nb[band[k]] += n[k];
    }
    for (int b = 0; b < GAP_BANDS; b++) {
        if (!(nb[b] > 0.0))
            continue;
        rel[b] = kappa / sqrt(nb[b]);
        out[b] = *m;
        for (int k = 0; k < MS_SPECTRUM_BINS; k++)
            for (int q = 0; q < GRIND_NCONTACT && band[k] == b; q++)
                out[b].collisions_per_s[q][k] *= 1.0 + rel[b];
        nbands++;
    }
    return nbands;
}
