/*
 * gap_effect_capture.c — the effect capture_mismatch (inside the chamber):
 * the real active mass differs from the layer model's m_A = 8 pi rho_bulk
 * L^2 R* (docs/grinding.md#active-mass) by a constant factor c, the same
 * for every contact class: m_A -> c m_A. The stressing rate and the
 * specific energy per event SE / m_A both change (the latter makes it
 * more than a change of the time scale), reaching core/grind through
 * struct grind_adjust (gap_size.c).
 *
 * Invariant: its physics is this entry and gap_size_model's
 * active_factor; it acts on size observables only.
 */
#include "gap_int.h"

#include <math.h>

static void capture_state(const double *p, struct gap_state *s)
{
    s->active_factor = p[0];
}

/* A decade either way, on a log scale; empty without size data. */
static void capture_bounds(const struct gap_scales *sc, struct gap_bounds *b)
{
    if (sc->n_size == 0)
        return;
    b->lo[0] = 0.1;
    b->hi[0] = 10.0;
    b->logscale[0] = 1;
}

const struct gap_effect_desc gap_effect_capture_mismatch = {
    .name = "capture_mismatch",
    .location = GAP_LOC_INSIDE,
    .n_params = 1,
    .param = {"factor"},
    .hi = {INFINITY},
    .lo_open = 1,
    .nominal = {0.5},
    /* Far from saturation (P << 1 in grind's Vogel-Peukert form) the
     * captured mass cancels from the rate m_A P(SE / m_A), but for the
     * threshold term: only saturating conditions show c itself. */
    .hint = "size data where the breakage saturates (faster conditions or "
            "larger media), or with the material given, or with another "
            "media size, or power, would tell it from the material",
    .observables = 1u << GAP_OBS_PSD,
    .rerun = GAP_RUN_BASE,
    .needs = (1u << GAP_OBS_X50) | (1u << GAP_OBS_PSD),
    .state = capture_state,
    .bounds = capture_bounds};
