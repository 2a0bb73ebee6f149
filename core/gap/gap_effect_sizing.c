/*
 * gap_effect_sizing.c — the effect sizing_offset (measurement): the
 * instrument reads every size times a constant factor k, as laser
 * diffraction reads against sieving (a volume-equivalent sphere against
 * the second-smallest particle dimension passing a square mesh: ISO
 * 13320:2020, Introduction; ratios of 1.1-1.5 are common, Allen, Particle
 * Size Measurement, 5th ed., §9). The passing read at size x is the true
 * passing at x / k; the x50 read is k x50.
 *
 * Invariant: it changes no stressing and no kinetics; the one place of its
 * physics is this entry and gap_size_model's size_factor.
 */
#include "gap_int.h"

#include <math.h>

static void sizing_state(const double *p, struct gap_state *s)
{
    s->size_factor = p[0];
}

/* A factor of 2 either way, on a log scale; empty without size data. */
static void sizing_bounds(const struct gap_scales *sc, struct gap_bounds *b)
{
    if (sc->n_size == 0)
        return;
    b->lo[0] = 0.5;
    b->hi[0] = 2.0;
    b->logscale[0] = 1;
}

const struct gap_effect_desc gap_effect_sizing_offset = {
    .name = "sizing_offset",
    .location = GAP_LOC_MEASUREMENT,
    .n_params = 1,
    .param = {"factor"},
    .hi = {INFINITY},
    .lo_open = 1,
    .nominal = {1.25},
    .hint = "the feed measured by the same instrument, or size data at a "
            "second time or in a second mill, would show it",
    .observables = 1u << GAP_OBS_PSD,
    .rerun = GAP_RUN_BASE,
    .needs = (1u << GAP_OBS_X50) | (1u << GAP_OBS_PSD),
    .state = sizing_state,
    .bounds = sizing_bounds};
