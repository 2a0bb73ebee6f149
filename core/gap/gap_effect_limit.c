/*
 * gap_effect_limit.c — the effect grinding_limit (material): below a size
 * x_lim breakage stops, by agglomeration or the material's grinding limit
 * (Knieke, Sommer and Peukert, Powder Technol. 195 (2009) 25: fine
 * particles deform plastically instead of breaking, and fragments
 * re-agglomerate, so the product approaches a limit size).
 *
 * Form: S_i -> S_i g(x_i / x_lim), g(u) = u^4 / (1 + u^4). g is smooth in
 * ln x, 1/2 at x_lim, -> 1 above (the kinetics unchanged for coarse
 * classes) and falls as (x / x_lim)^4 below. It is the mirror image of
 * Austin's fall-off of S_i at coarse sizes, S_i = a x^alpha / (1 + (x /
 * mu)^Lambda) (Austin, Klimpel and Luckie, Process Engineering of Size
 * Reduction, 1984, Eq. 5.6), with the exponent fixed at 4 (Lambda is
 * typically 1-6 there) so that the effect has one parameter. The factor
 * reaches core/grind through struct grind_adjust (gap_size.c).
 *
 * Invariant: the one place of its physics is this entry and
 * gap_size.c's limit_factor; it acts on size observables only.
 */
#include "gap_int.h"

#include <math.h>

static void limit_state(const double *p, struct gap_state *s)
{
    s->x_lim_um = p[0];
}

/* From a third of the finest measured size to the coarsest (data-driven);
 * empty without size data. */
static void limit_bounds(const struct gap_scales *sc, struct gap_bounds *b)
{
    if (sc->n_size == 0)
        return;
    b->lo[0] = sc->size_min_um / 3.0;
    b->hi[0] = sc->size_max_um;
    b->logscale[0] = 1;
}

const struct gap_effect_desc gap_effect_grinding_limit = {
    .name = "grinding_limit",
    .location = GAP_LOC_MATERIAL,
    .n_params = 1,
    .param = {"x_lim_um"},
    .hi = {INFINITY},
    .lo_open = 1,
    .nominal = {5.0},
    .hint = "size distributions at a long grinding time, whose fines stop "
            "growing, would show it",
    .observables = 1u << GAP_OBS_PSD,
    .rerun = GAP_RUN_BASE,
    .needs = (1u << GAP_OBS_X50) | (1u << GAP_OBS_PSD),
    .state = limit_state,
    .bounds = limit_bounds};
