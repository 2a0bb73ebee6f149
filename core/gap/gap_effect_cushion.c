/*
 * gap_effect_cushion.c — the effect layer_cushioning (inside the chamber,
 * powder): the powder layer between two media damps the stress, so only a
 * fraction eta < 1 of the stressing energy SE of an event reaches the
 * particles that break, and the thicker the layer, the smaller eta.
 *
 * Form (our reasoning): eta = 1 / (1 + L / L_c), L the layer thickness of
 * the layer model (docs/grinding.md#active-mass: the powder's bulk volume
 * over the media's and the wall's surface), L_c a cushioning length of
 * the powder. A layer of L / L_c cushions in series, each taking an equal
 * share of the work of compaction before the stressed particles take
 * theirs, gives this form: eta -> 1 for a thin layer (the particles see
 * the whole SE, as the layer model assumes), eta ~ L_c / L for a thick
 * one. The idea that only part of SE is transferred to the product is
 * Kwade's stress-energy model of media mills (Kwade, Powder Technol. 105
 * (1999) 14: the stress energy of the media against what the product
 * receives); the dependence on L is ours, not a published fit. Unlike
 * capture_mismatch it changes SE per event, and through L it differs
 * between fillings and media sizes, which tells the two apart.
 *
 * Invariant: its physics is this entry and gap_size.c's cushion_factor,
 * reaching core/grind through struct grind_adjust; size observables only.
 */
#include "gap_int.h"

#include <math.h>

static void cushion_state(const double *p, struct gap_state *s)
{
    s->cushion_um = p[0];
}

/* L_c from 1 µm to 10 mm on a log scale (L itself is 10-1000 µm);
 * empty without size data. */
static void cushion_bounds(const struct gap_scales *sc, struct gap_bounds *b)
{
    if (sc->n_size == 0)
        return;
    b->lo[0] = 1.0;
    b->hi[0] = 1e4;
    b->logscale[0] = 1;
}

const struct gap_effect_desc gap_effect_layer_cushioning = {
    .name = "layer_cushioning",
    .location = GAP_LOC_INSIDE,
    .n_params = 1,
    .param = {"cushion_um"},
    .hi = {INFINITY},
    .lo_open = 1,
    .nominal = {100.0},
    .hint = "size data at several fillings or media sizes (another layer "
            "thickness) would show it",
    .observables = 1u << GAP_OBS_PSD,
    .rerun = GAP_RUN_BASE,
    .needs = (1u << GAP_OBS_X50) | (1u << GAP_OBS_PSD),
    .state = cushion_state,
    .bounds = cushion_bounds};
