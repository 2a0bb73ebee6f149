/*
 * gap_size_curves.c — the simulated size distributions a report carries
 * for its size measurements (docs/gap.md#size-distributions): what the
 * dashboard plots against the measured passing, per condition and time.
 *
 * For every x50_um and psd measurement the report gets its grinding time,
 * its sizes and the passing the model reads there (gap_size_model, the
 * kinetics of core/grind on the condition's baseline spectra with the
 * set's powder and material) twice: on the raw DEM (the neutral state)
 * and under the compound cause at the parameters the report states for
 * it (gap_combo_state of rep.causes, fitted jointly to the training
 * data), with that cause's x50. An effect that acts on no size (drive
 * losses, calorimetry, the DEM re-runs) leaves the curve as it is.
 *
 * Invariants: nothing is computed here that the diagnosis did not
 * compute with the same model; the report's other fields are untouched;
 * a failing kinetics leaves NAN, never a guess.
 */
#include "gap_int.h"

#include <math.h>
#include <string.h>

/* The curve of measurement m at cd under s into q (n_sizes) and *x50;
 * NAN throughout when the kinetics fail. */
static int curve_of(const struct gap_set *set, const struct gap_cond *cd,
                    const struct gap_measurement *m, const struct gap_state *s,
                    double *q, double *x50)
{
    int psd = m->observable == GAP_OBS_PSD;

    *x50 = NAN;
    if (gap_size_model(set, cd, m, s, psd ? q : NULL, x50) == 0 &&
        isfinite(*x50))
        return 0;
    for (size_t j = 0; psd && j < m->n_sizes; j++)
        q[j] = NAN;
    *x50 = NAN;
    return -1;
}

void gap_size_curves(struct gap_work *d)
{
    struct gap_report *rep = &d->rep;
    struct gap_combo k = {0};
    struct gap_state cause;
    double p[GAP_COMBO_PARAMS];
    int off = 0;

    for (int j = 0; j < rep->n_causes && j < GAP_COMBO_MAX; j++) {
        const struct gap_cause *c = &rep->causes[j];
        if (off + c->n_params > GAP_COMBO_PARAMS)
            break;
        k.e[k.n++] = c->effect;
        memcpy(p + off, c->params, (size_t)c->n_params * sizeof *p);
        off += c->n_params;
    }
    if (k.n > 0)
        gap_combo_state(&k, p, &cause);
    for (size_t i = 0; i < d->n; i++) {
        const struct gap_measurement *m = &d->set->m[i];
        const struct gap_cond *cd = &d->conds[d->plan->meas_condition[i]];
        struct gap_meas_report *pm = &rep->per[i];
        double x50;

        pm->t_s = NAN;
        pm->n_sizes = 0;
        pm->cause_x50_um = NAN;
        pm->has_cause = 0;
        if (!gap_observable_is_size(m->observable))
            continue;
        pm->t_s = m->t_grind_s;
        if (m->observable == GAP_OBS_PSD) {
            pm->n_sizes = m->n_sizes;
            memcpy(pm->sizes_um, m->sizes_um, m->n_sizes * sizeof *m->sizes_um);
        }
        (void)curve_of(d->set, cd, m, &d->neutral, pm->sim_passing, &x50);
        if (k.n > 0 &&
            curve_of(d->set, cd, m, &cause, pm->cause_passing, &x50) == 0) {
            pm->cause_x50_um = x50;
            pm->has_cause = 1;
        }
    }
}
