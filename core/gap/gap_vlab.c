/*
 * gap_vlab.c — the virtual lab: experiment sets made from DEM plus hidden
 * effects (one or several at once) plus instrument noise
 * (docs/gap.md#virtual-lab).
 *
 * A set is made in three steps so that the DEM runs can be queued:
 * gap_vlab_design() lays out conditions and observables, gap_vlab_plan()
 * lists the runs of the hidden reality (another seed than the diagnosis'
 * runs, and the effect's friction or restitution when it is a DEM effect),
 * gap_vlab_fill() turns their results into measured values with the
 * effect's own model (gap_predict, shared with the diagnosis) and noise.
 *
 * Whatever depends on the effect comes from its registry entry
 * (gap_effects.c): the default observables, and through the effect's
 * gap_state the contact parameters of the reality's runs and the values.
 * Several effects act through one state (gap_combo_state: each writes its
 * own fields), so a truth of drive losses and heat loss is the forward
 * model with both terms.
 *
 * Designs: 12 Emax conditions (gap_vlab_design), 8 planetary ones
 * (gap_vlab_design_mill), or the measurements a next-experiments list
 * proposes (gap_vlab_design_next).
 *
 * Invariant: the truth (effect and parameters) stays with the caller:
 * nothing in the filled set depends on it except the numbers themselves.
 */
#include "gap_int.h"

#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

void gap_vlab_noise_defaults(struct gap_vlab_noise *nz)
{
    *nz = (struct gap_vlab_noise){
        /* A torque-based power reading of 2 % (+0.2 W offset drift), a
         * calibrated impact counter of 2 %, a Pt100 in the coolant tank of
         * 0.05 K. */
        .power_rel = 0.02,
        .power_abs_w = 0.2,
        .cf_rel = 0.02,
        .temperature_c = 0.05,
        /* Seed-to-seed scatter of the Emax DEM measured over 0.2-1 s
         * windows: power 0.3-2 %, collision frequency 1.5-4 % (README.md,
         * gap diagnosis). */
        .dem_rel_max = 0.03,
        /* The floor the diagnosis puts on its own runs' errors
         * (gap_opts.sim_rel_floor): batch means of short windows are
         * optimistic. For the level of a series. */
        .dem_rel_min = 0.01,
        /* Sieving or laser diffraction: 2 % of the passing (issue 22's
         * checks; 0.002 at least, a balance's floor), 2 % on a median. */
        .passing_rel = 0.02,
        .passing_abs = 0.002,
        .x50_rel = 0.02,
    };
}

/* The default grid: 12 Emax conditions, each speed three times, each
 * media size six times, 7 mm media at the lower fillings (cost). */
static const struct {
    double n, d, phi;
} grid[] = {
    {600, 10, 0.3},  {800, 10, 0.1},  {800, 10, 0.4}, {1000, 10, 0.2},
    {1200, 10, 0.3}, {1200, 10, 0.1}, {600, 7, 0.1},  {600, 7, 0.2},
    {800, 7, 0.3},   {1000, 7, 0.1},  {1000, 7, 0.2}, {1200, 7, 0.2},
};

#define NGRID         (sizeof grid / sizeof grid[0])
#define SERIES_POINTS 31 /* 30 min, one reading per minute */

/* The planetary grid: the sun disc at 400-800 rpm, media 8 and 10 mm
 * (four times each), filling 0.2-0.4, the speed ratio of the Pulverisette
 * 7 (-2) and -2.5, one or two chambers running; 80 mL jars on a 70 mm sun
 * radius (mill_planetary.c). Eight conditions: the fewest that leave two
 * degrees of freedom to the six slopes of where_dependence with one
 * observable; larger media than on the Emax, whose runs of few media cost
 * as much per media-second. No charge of fewer than 27 media (10 mm below
 * 0.3, 8 mm below 0.2), and -2.5 only at 0.3: with 9-18 media, and at
 * -2.5 with 0.2, the plan's low-friction re-runs had no collision in
 * their window (the charge slid round as one clump;
 * docs/gap.md#the-planetary-mill), and the diagnosis needs ln CF of every
 * run. */
static const struct {
    double n, d, phi, k;
    int chambers;
} pgrid[] = {
    {400, 10, 0.3, -2.0, 2}, {600, 10, 0.4, -2.0, 2}, {800, 10, 0.3, -2.5, 1},
    {800, 10, 0.4, -2.0, 1}, {400, 8, 0.2, -2.0, 1},  {600, 8, 0.3, -2.5, 2},
    {800, 8, 0.2, -2.0, 2},  {600, 8, 0.4, -2.0, 2},
};

#define NPGRID (sizeof pgrid / sizeof pgrid[0])

unsigned gap_vlab_default_observables(enum gap_effect e)
{
    const struct gap_effect_desc *f = gap_effect_get(e);
    return f ? f->observables : 1u << GAP_OBS_POWER;
}

/* One condition of a design grid. */
struct gridpt {
    double n, d, phi, k; /* k: speed ratio, NAN = the mill's own */
    int chambers;
};

/* Measurement k of a design: observable o at grid point g (index gi). */
static ms_err design_one(struct gap_measurement *m, const char *mill,
                         const struct gridpt *g, size_t gi, int o,
                         const struct ms_time *time, char *msg, size_t msglen)
{
    ms_err err = ms_spec_defaults(&m->spec, mill, msg, msglen);

    if (err != MS_OK)
        return err;
    m->spec.speed_rpm = g->n;
    m->spec.media_diameter_mm = g->d;
    m->spec.filling_ratio = g->phi;
    if (isfinite(g->k))
        m->spec.speed_ratio = g->k;
    if (time)
        m->spec.time = *time;
    err = ms_spec_resolve(&m->spec, msg, msglen);
    if (err != MS_OK)
        return err;
    if (isfinite(g->k))
        snprintf(m->id, sizeof m->id, "%c%02zu-n%.0f-d%.0f-f%.1f-k%.1f-c%d",
                 "pqtc"[o], gi + 1, g->n, g->d, g->phi, g->k, g->chambers);
    else
        snprintf(m->id, sizeof m->id, "%c%02zu-n%.0f-d%.0f-f%.1f", "pqtc"[o],
                 gi + 1, g->n, g->d, g->phi);
    m->chambers = g->chambers;
    m->observable = (enum gap_observable)o;
    if (o == GAP_OBS_TEMPERATURE) {
        m->n_points = SERIES_POINTS;
        for (size_t i = 0; i < SERIES_POINTS; i++) {
            m->t_s[i] = 60.0 * (double)i;
            m->temperature_c[i] = 20.0;
        }
        m->ambient_c = 20.0;
    }
    if (o == GAP_OBS_POWER_HEAT) {
        m->ambient_c = 20.0;
        m->start_c = 20.0;
    }
    return MS_OK;
}

static ms_err design_grid(struct gap_set *out, const char *mill,
                          const struct gridpt *pts, size_t npts, unsigned mask,
                          const struct ms_time *time, char *msg, size_t msglen)
{
    size_t per = 0, k = 0;
    ms_err err;

    for (int o = 0; o < GAP_OBS_COUNT; o++)
        per += (mask >> o) & 1u;
    if (per == 0 || (mask >> GAP_OBS_COUNT) != 0) {
        snprintf(msg, msglen,
                 "observables: choose at least one of "
                 "power_w, power_heat_w, temperature_series, "
                 "collision_frequency_hz");
        return MS_EINVAL;
    }
    if (mask & ((1u << GAP_OBS_X50) | (1u << GAP_OBS_PSD))) {
        snprintf(msg, msglen,
                 "observables: x50_um and psd need a powder, times and "
                 "sizes: design power first, then add them "
                 "(gap_vlab_add_psd)");
        return MS_EINVAL;
    }
    err = gap_set_init(out, npts * per);
    if (err != MS_OK) {
        snprintf(msg, msglen, "out of memory");
        return err;
    }
    snprintf(out->name, sizeof out->name, "virtual lab");
    for (size_t g = 0; g < npts; g++)
        for (int o = 0; o < GAP_OBS_COUNT; o++) {
            if (!((mask >> o) & 1u))
                continue;
            err = design_one(&out->m[k++], mill, &pts[g], g, o, time, msg,
                             msglen);
            if (err != MS_OK) {
                gap_set_cleanup(out);
                return err;
            }
        }
    return MS_OK;
}

ms_err gap_vlab_design(struct gap_set *out, unsigned mask,
                       const struct ms_time *time, char *msg, size_t msglen)
{
    struct gridpt pts[NGRID];

    for (size_t g = 0; g < NGRID; g++) /* the Emax runs two jars */
        pts[g] = (struct gridpt){grid[g].n, grid[g].d, grid[g].phi, NAN, 2};
    return design_grid(out, "emax", pts, NGRID, mask, time, msg, msglen);
}

ms_err gap_vlab_design_mill(struct gap_set *out, const char *mill,
                            unsigned mask, const struct ms_time *time,
                            char *msg, size_t msglen)
{
    struct gridpt pts[NPGRID];

    if (mill != NULL && strcmp(mill, "emax") == 0)
        return gap_vlab_design(out, mask, time, msg, msglen);
    if (mill == NULL || strcmp(mill, "planetary") != 0) {
        snprintf(msg, msglen,
                 "mill: the virtual lab has designs for emax "
                 "and planetary");
        return MS_EINVAL;
    }
    for (size_t g = 0; g < NPGRID; g++)
        pts[g] = (struct gridpt){pgrid[g].n, pgrid[g].d, pgrid[g].phi,
                                 pgrid[g].k, pgrid[g].chambers};
    return design_grid(out, "planetary", pts, NPGRID, mask, time, msg, msglen);
}

ms_err gap_truth_check(const struct gap_truth *t, char *msg, size_t msglen)
{
    if (t->n < 1 || t->n > GAP_COMBO_MAX) {
        snprintf(msg, msglen, "effect: one to %d effects", GAP_COMBO_MAX);
        return MS_EINVAL;
    }
    for (int j = 0; j < t->n; j++) {
        if ((unsigned)t->effect[j] >= GAP_EFFECT_COUNT) {
            snprintf(msg, msglen, "effect: unknown");
            return MS_EINVAL;
        }
        for (int k = 0; k < j; k++)
            if (t->effect[k] == t->effect[j]) {
                snprintf(msg, msglen, "effect: %s given twice",
                         gap_effect_name(t->effect[j]));
                return MS_EINVAL;
            }
        ms_err err = gap_effect_check(t->effect[j], t->params[j], msg, msglen);
        if (err != MS_OK)
            return err;
    }
    return MS_OK;
}

/* The state of the hidden reality: every effect's fields. */
static void truth_state(const struct gap_truth *t, struct gap_state *s)
{
    gap_state_neutral(s);
    for (int j = 0; j < t->n; j++)
        gap_effect_get(t->effect[j])->state(t->params[j], s);
}

ms_err gap_vlab_plan_truth(const struct gap_set *design,
                           const struct gap_truth *truth, uint64_t seed,
                           const struct gap_opts *floors, struct gap_plan *out,
                           char *msg, size_t msglen)
{
    struct gap_opts o;
    struct gap_state s;
    ms_err err = gap_truth_check(truth, msg, msglen);

    if (err != MS_OK)
        return err;
    gap_opts_defaults(&o);
    if (floors) {
        o.warmup_rev = floors->warmup_rev;
        o.measure_media_s = floors->measure_media_s;
        o.measure_rev = floors->measure_rev;
    }
    o.n_friction = 0;
    o.n_restitution = 0;
    o.replicates = 1;
    /* The reality is the lab, whose readings average over minutes: its
     * runs carry less sampling noise than the diagnosis' own (twice the
     * media-seconds; the design's windows should be longer too). */
    o.measure_media_s *= 2.0;
    err = gap_plan_make(design, &o, out, msg, msglen);
    if (err != MS_OK)
        return err;
    /* A DEM effect's state carries its contact parameter; the others
     * leave them NAN and run the design's own. */
    truth_state(truth, &s);
    for (size_t r = 0; r < out->n_runs; r++) {
        struct gap_run *run = &out->runs[r];
        /* Another realisation than the diagnosis' runs (seed 1 unless the
         * set says otherwise). */
        run->spec.seed = seed + 1000u;
        if (isfinite(s.friction))
            run->spec.contact.static_friction = s.friction;
        if (isfinite(s.restitution))
            run->spec.contact.restitution = s.restitution;
        run->kind = GAP_RUN_TRUTH;
        err = ms_spec_resolve(&run->spec, msg, msglen);
        if (err != MS_OK) {
            gap_plan_cleanup(out);
            return err;
        }
    }
    return MS_OK;
}

/* The truth of one effect with its parameters, for the single-effect
 * doors below. MS_EINVAL (and a message) for an unknown effect. */
static ms_err vlab_truth_one(enum gap_effect effect, const double *params,
                             struct gap_truth *t, char *msg, size_t msglen)
{
    if ((unsigned)effect >= GAP_EFFECT_COUNT) {
        snprintf(msg, msglen, "effect: unknown");
        return MS_EINVAL;
    }
    *t = (struct gap_truth){.n = 1, .effect = {effect}};
    memcpy(t->params[0], params,
           (size_t)gap_effect_n_params(effect) * sizeof *params);
    return MS_OK;
}

ms_err gap_vlab_plan(const struct gap_set *design, enum gap_effect effect,
                     const double *params, uint64_t seed,
                     const struct gap_opts *floors, struct gap_plan *out,
                     char *msg, size_t msglen)
{
    struct gap_truth t;

    if (vlab_truth_one(effect, params, &t, msg, msglen) != MS_OK)
        return MS_EINVAL;
    return gap_vlab_plan_truth(design, &t, seed, floors, out, msg, msglen);
}

/* A size measurement of the reality: the kinetics on the reality's own
 * spectra under the truth's state (gap_size.c), plus noise. */
static ms_err fill_size(const struct gap_set *set, struct gap_measurement *m,
                        const struct gap_run *run, const struct ms_result *x,
                        const struct gap_state *s,
                        const struct gap_vlab_noise *nz, struct gap_rng *rng,
                        char *msg, size_t msglen)
{
    static const struct gap_cond zero;
    struct gap_cond cd = zero;

    if (grind_mill_from_dem(&run->spec, x, &cd.mill, msg, msglen) != 0)
        return MS_EINVAL;
    cd.has_mill = 1;
    m->value = m->sigma = 1.0; /* x50: scaled to the model's below */
    for (size_t k = 0; k < m->n_sizes; k++)
        m->passing[k] = -1.0;
    gap_size_pseudo(set, &cd, s, m);
    if (m->observable == GAP_OBS_X50 && m->value == 1.0 && m->sigma == 1.0) {
        snprintf(msg, msglen, "%s: the kinetics give no x50", m->id);
        return MS_EINVAL;
    }
    if (m->n_sizes > 0 && m->passing[0] < 0.0) {
        snprintf(msg, msglen, "%s: the kinetics failed (powder, spectra)",
                 m->id);
        return MS_EINVAL;
    }
    /* The reality's own DEM error, stated in sigma as for power: the
     * products of rates 1 + delta x its own (the time t (1 + delta),
     * gap_size.c), delta its collision frequency's relative error capped
     * at dem_rel_max. */
    struct gap_measurement *m2 = malloc(sizeof *m2);
    double delta =
        fmin(nz->dem_rel_max,
             isfinite(x->stderr_.collision_frequency_hz) &&
                     x->collision_frequency_hz > 0.0
                 ? x->stderr_.collision_frequency_hz / x->collision_frequency_hz
                 : 0.0);
    if (m2 == NULL)
        return MS_ENOMEM;
    *m2 = *m;
    m2->t_grind_s = m->t_grind_s * (1.0 + delta);
    gap_size_pseudo(set, &cd, s, m2);
    if (m->observable == GAP_OBS_X50) {
        double v = m->value;
        m->sigma = hypot(nz->x50_rel * v, v * log(m2->value / v));
        m->value *= 1.0 + nz->x50_rel * gap_rng_normal(rng);
        free(m2);
        return MS_OK;
    }
    for (size_t k = 0; k < m->n_sizes; k++) {
        double sg = fmax(nz->passing_rel * m->passing[k], nz->passing_abs);
        double q = m->passing[k] + sg * gap_rng_normal(rng);
        double dem = m2->passing[k] - m->passing[k];
        m->passing[k] = fmin(1.0, fmax(0.0, q));
        m->sigma_passing[k] = hypot(sg, dem);
    }
    free(m2);
    return MS_OK;
}

ms_err gap_vlab_add_size(struct gap_set *set, const struct grind_powder *powder,
                         enum gap_observable obs, const double *times,
                         int ntimes, const double *sizes, int nsizes, int keep,
                         char *msg, size_t msglen)
{
    struct grind_powder p = *powder;
    struct gap_set add, out;
    size_t first[GAP_MEAS_MAX], nc = 0, k = 0;
    int psd = obs == GAP_OBS_PSD;
    ms_err err;

    if (!gap_observable_is_size(obs)) {
        snprintf(msg, msglen, "observable: psd or x50_um");
        return MS_EINVAL;
    }
    if (grind_powder_check(&p, 1, msg, msglen) != 0)
        return MS_EINVAL;
    if (ntimes < 1 || ntimes > 16 ||
        (psd && (nsizes < 2 || nsizes > GAP_PSD_MAX))) {
        snprintf(msg, msglen, "%s: 1 to 16 times and 2 to %d sizes",
                 psd ? "psd" : "x50_um", GAP_PSD_MAX);
        return MS_EINVAL;
    }
    for (int j = 0; psd && j < nsizes; j++)
        if (!(sizes[j] > 0.0 && isfinite(sizes[j])) ||
            (j > 0 && !(sizes[j] > sizes[j - 1]))) {
            snprintf(msg, msglen, "sizes_um[%d]: sizes > 0, increasing", j);
            return MS_EINVAL;
        }
    for (int t = 0; t < ntimes; t++)
        if (!(times[t] >= 0.0 && isfinite(times[t]))) {
            snprintf(msg, msglen, "times[%d]: a time >= 0 (s)", t);
            return MS_EINVAL;
        }
    for (size_t i = 0; i < set->n; i++) {
        size_t c = 0;
        while (c < nc &&
               !gap_spec_equal(&set->m[first[c]].spec, &set->m[i].spec))
            c++;
        if (c == nc)
            first[nc++] = i;
    }
    err = gap_set_init(&add, nc * (size_t)ntimes);
    if (err != MS_OK) {
        snprintf(msg, msglen, "%s: too many measurements",
                 psd ? "psd" : "x50_um");
        return err;
    }
    for (size_t c = 0; c < nc; c++)
        for (int t = 0; t < ntimes; t++, k++) {
            struct gap_measurement *m = &add.m[k];
            m->spec = set->m[first[c]].spec;
            m->chambers = set->m[first[c]].chambers;
            m->observable = obs;
            m->t_grind_s = times[t];
            m->n_sizes = psd ? (size_t)nsizes : 0;
            for (int j = 0; psd && j < nsizes; j++) {
                m->sizes_um[j] = sizes[j];
                m->sigma_passing[j] = 0.02;
            }
            snprintf(m->id, sizeof m->id, "%c%02zu-t%.0f", psd ? 's' : 'm',
                     c + 1, times[t]);
        }
    if (keep) {
        err = gap_set_concat(set, &add, &out, msg, msglen);
        gap_set_cleanup(&add);
        if (err != MS_OK)
            return err;
    } else {
        out = add;
        snprintf(out.name, sizeof out.name, "%s", set->name);
    }
    out.has_powder = 1;
    out.powder = p;
    gap_set_cleanup(set);
    *set = out;
    return MS_OK;
}

ms_err gap_vlab_add_psd(struct gap_set *set, const struct grind_powder *powder,
                        const double *times, int ntimes, const double *sizes,
                        int nsizes, int keep, char *msg, size_t msglen)
{
    return gap_vlab_add_size(set, powder, GAP_OBS_PSD, times, ntimes, sizes,
                             nsizes, keep, msg, msglen);
}

void gap_vlab_material_fitted(struct gap_set *set)
{
    /* The diagnosis' own form with its parameters unknown: gap_size.c
     * then fits f_mat and x W_m,min
     * (docs/gap.md#robustness-another-breakage-form), with Austin's default
     * breakage function. */
    set->powder.breakage = (struct grind_breakage){.model = GRIND_VOGEL_PEUKERT,
                                                   .f_mat_kg_per_j_m = NAN,
                                                   .x_wmin_j_m_per_kg = NAN,
                                                   .a = NAN,
                                                   .m = NAN,
                                                   .c_j_per_g = NAN};
    set->powder.bfun =
        (struct grind_bfun){GRIND_BFUN_PHI, GRIND_BFUN_GAMMA, GRIND_BFUN_BETA};
}

ms_err gap_vlab_fill_truth(struct gap_set *set, const struct gap_truth *truth,
                           const struct gap_plan *plan,
                           const struct ms_result *results,
                           const struct gap_vlab_noise *nz, uint64_t seed,
                           char *msg, size_t msglen)
{
    struct gap_state s;
    struct gap_rng rng;
    double series[GAP_SERIES_MAX];
    ms_err err = gap_truth_check(truth, msg, msglen);

    if (err != MS_OK)
        return err;
    if (plan->n_meas != set->n) {
        snprintf(msg, msglen, "plan: not made for this design");
        return MS_EINVAL;
    }
    truth_state(truth, &s);
    gap_rng_seed(&rng, seed);
    for (size_t i = 0; i < set->n; i++) {
        struct gap_measurement *m = &set->m[i];
        const struct ms_result *x = NULL;
        const struct gap_run *run = NULL;
        struct gap_dem d;
        double v, share;

        for (size_t r = 0; r < plan->n_runs; r++)
            if (plan->runs[r].condition == plan->meas_condition[i]) {
                x = &results[r];
                run = &plan->runs[r];
                break;
            }
        if (x == NULL || !(x->power_drive_w > 0.0) ||
            !(x->collision_frequency_hz > 0.0)) {
            snprintf(msg, msglen, "measurements[%zu]: no usable DEM result", i);
            return MS_EINVAL;
        }
        d = (struct gap_dem){
            .p_drive = x->power_drive_w,
            .p_drive_se =
                isfinite(x->stderr_.power_drive) ? x->stderr_.power_drive : 0.0,
            .cf = x->collision_frequency_hz,
            .cf_se = isfinite(x->stderr_.collision_frequency_hz)
                         ? x->stderr_.collision_frequency_hz
                         : 0.0,
        };
        d.p_drive_se = fmin(d.p_drive_se, nz->dem_rel_max * d.p_drive);
        d.cf_se = fmin(d.cf_se, nz->dem_rel_max * d.cf);
        gap_predict(m, &d, &s, &v, series, &share);
        switch (m->observable) {
        case GAP_OBS_POWER:
        case GAP_OBS_POWER_HEAT: {
            double instr = hypot(nz->power_rel * v, nz->power_abs_w);
            double dem = share * v * d.p_drive_se / d.p_drive;
            m->value = v + instr * gap_rng_normal(&rng);
            m->sigma = hypot(instr, dem);
            break;
        }
        case GAP_OBS_COLLISION_FREQ: {
            double instr = nz->cf_rel * v;
            m->value = v + instr * gap_rng_normal(&rng);
            m->sigma = hypot(instr, d.cf_se * s.scale);
            break;
        }
        case GAP_OBS_TEMPERATURE:
            for (size_t k = 0; k < m->n_points; k++)
                m->temperature_c[k] =
                    series[k] + nz->temperature_c * gap_rng_normal(&rng);
            m->sigma_c = nz->temperature_c;
            /* The reality's own DEM error is common to the whole curve
             * (one run per condition heats it): stated as its level
             * uncertainty, as the scalars state it in sigma, since a
             * fully correlated error does not average out over the
             * readings (GUM, JCGM 100:2008, §5.2). */
            m->sigma_level_rel =
                share * fmax(nz->dem_rel_min, d.p_drive_se / d.p_drive);
            break;
        case GAP_OBS_X50:
        case GAP_OBS_PSD:
            err = fill_size(set, m, run, x, &s, nz, &rng, msg, msglen);
            if (err != MS_OK)
                return err;
            break;
        case GAP_OBS_COUNT:
            break;
        }
        if (m->observable == GAP_OBS_PSD)
            continue;
        if (m->observable != GAP_OBS_TEMPERATURE && !(m->value > 0.0))
            m->value = 0.5 * v; /* a reading cannot go negative */
    }
    return MS_OK;
}

ms_err gap_vlab_fill(struct gap_set *set, enum gap_effect effect,
                     const double *params, const struct gap_plan *plan,
                     const struct ms_result *results,
                     const struct gap_vlab_noise *nz, uint64_t seed, char *msg,
                     size_t msglen)
{
    struct gap_truth t;

    if (vlab_truth_one(effect, params, &t, msg, msglen) != MS_OK)
        return MS_EINVAL;
    return gap_vlab_fill_truth(set, &t, plan, results, nz, seed, msg, msglen);
}

ms_err gap_vlab_design_next(const struct gap_next *next, struct gap_set *out,
                            char *msg, size_t msglen)
{
    ms_err err;

    if (next->n < 1) {
        snprintf(msg, msglen, "next_experiments: the list is empty");
        return MS_EINVAL;
    }
    err = gap_set_init(out, (size_t)next->n);
    if (err != MS_OK) {
        snprintf(msg, msglen, "out of memory");
        return err;
    }
    snprintf(out->name, sizeof out->name, "virtual lab, next experiments");
    for (int k = 0; k < next->n; k++) {
        const struct gap_next_item *it = &next->item[k];
        struct gap_measurement *m = &out->m[k];
        m->spec = it->spec;
        m->chambers = it->chambers;
        m->observable = it->observable;
        snprintf(m->id, sizeof m->id, "x%02d-%c-n%.0f-d%.0f-f%.2g", k + 1,
                 "pqtcxs"[it->observable], it -> spec.speed_rpm,
                 it->spec.media_diameter_mm, it->spec.filling_ratio);
        m->ambient_c = 20.0;
        m->start_c = 20.0;
        if (it->observable == GAP_OBS_TEMPERATURE) {
            size_t np = (size_t)floor(it->duration_s / 60.0 + 0.5) + 1;
            /* the duration in the id: a later round may propose a longer
             * series at the same rank and condition */
            snprintf(m->id, sizeof m->id, "x%02d-t-n%.0f-d%.0f-f%.2g-s%.0f",
                     k + 1, it->spec.speed_rpm, it->spec.media_diameter_mm,
                     it->spec.filling_ratio, it->duration_s);
            m->n_points = np > GAP_SERIES_MAX ? GAP_SERIES_MAX : np;
            for (size_t i = 0; i < m->n_points; i++) {
                m->t_s[i] = 60.0 * (double)i;
                m->temperature_c[i] = 20.0;
            }
        }
        if (gap_observable_is_size(it->observable)) {
            /* a size measurement after t_s (filled by gap_vlab_fill_truth) */
            m->t_grind_s = it->t_s;
            m->value = m->sigma = 1.0;
            m->n_sizes = it->n_sizes;
            for (size_t j = 0; j < it->n_sizes; j++) {
                m->sizes_um[j] = it->sizes_um[j];
                m->sigma_passing[j] = 0.02;
            }
            snprintf(m->id, sizeof m->id, "x%02d-%c-n%.0f-d%.0f-t%.0f", k + 1,
                     "pqtcxs"[it->observable], it -> spec.speed_rpm,
                     it->spec.media_diameter_mm, it->t_s);
        }
    }
    return MS_OK;
}
