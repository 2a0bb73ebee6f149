/*
 * gap_plan.c — the experiment set of the gap diagnosis and the plan of the
 * DEM runs it needs (gap.h: gap_set_*, gap_opts_defaults, gap_plan_*).
 *
 * The set: measurements of a real mill, each with its conditions and one
 * observable; gap_set_validate checks what the JSON layer cannot and
 * names the field of the first problem.
 *
 * The plan: every distinct condition of the set (a resolved ms_spec with
 * the plan's windows) is one baseline point, run `replicates` times with
 * seeds seed, seed + 1, ...; and, for the DEM effects, one re-run point per
 * value of the static-friction and restitution grids (the condition's own
 * value is not run twice), run friction_replicates and
 * restitution_replicates times. Measurements of the same condition share
 * its runs (plan->meas_condition). The windows get floors in revolutions
 * and media-seconds (gap_opts): a sparse charge needs a longer warm-up
 * and window than a dense one.
 *
 * Invariants: a plan depends on the set's conditions and the options only
 * (never on measured values or a virtual lab's truth); its runs are
 * grouped by condition, baseline first, replicates adjacent and differing
 * in the seed alone; every spec in it is resolved.
 */
#include "gap_int.h"

#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

/* --------------------------------------------------------------- set */

ms_err gap_set_init(struct gap_set *set, size_t n)
{
    memset(set, 0, sizeof *set);
    if (n == 0 || n > GAP_MEAS_MAX)
        return MS_EINVAL;
    set->m = calloc(n, sizeof *set->m);
    if (set->m == NULL)
        return MS_ENOMEM;
    set->n = n;
    for (size_t i = 0; i < n; i++)
        set->m[i] = (struct gap_measurement){
            .chambers = 1,
            .holdout = GAP_HOLDOUT_UNSET,
            .value = NAN,
            .sigma = NAN,
            .sigma_c = NAN,
            /* Emax paper §2.3: 3 L of water, c_p = 4182 J/(kg K), 20 min. */
            .coolant_mass_kg = 3.0,
            .coolant_cp_j_kg_k = 4182.0,
            .ambient_c = NAN,
            .start_c = NAN,
            .window_s = 1200.0,
            .t_grind_s = NAN,
        };
    return MS_OK;
}

void gap_set_cleanup(struct gap_set *set)
{
    if (set == NULL)
        return;
    free(set->m);
    set->m = NULL;
    set->n = 0;
}

ms_err gap_set_concat(const struct gap_set *a, const struct gap_set *b,
                      struct gap_set *out, char *msg, size_t msglen)
{
    struct gap_set s;

    for (size_t j = 0; j < b->n; j++)
        for (size_t i = 0; i < a->n; i++)
            if (strcmp(a->m[i].id, b->m[j].id) == 0) {
                snprintf(msg, msglen,
                         "measurements[%zu] (%s): id: duplicate of "
                         "measurements[%zu]",
                         a->n + j, b->m[j].id, i);
                return MS_EINVAL;
            }
    if (gap_set_init(&s, a->n + b->n) != MS_OK) {
        snprintf(msg, msglen, "measurements: 1 to %d (got %zu)", GAP_MEAS_MAX,
                 a->n + b->n);
        return a->n + b->n > GAP_MEAS_MAX ? MS_EINVAL : MS_ENOMEM;
    }
    snprintf(s.name, sizeof s.name, "%s", a->name);
    s.has_powder = a->has_powder;
    s.powder = a->powder;
    memcpy(s.m, a->m, a->n * sizeof *s.m);
    memcpy(s.m + a->n, b->m, b->n * sizeof *s.m);
    *out = s;
    return MS_OK;
}

#define BAD(...)                                                               \
    do {                                                                       \
        int k_ = snprintf(msg, msglen, "measurements[%zu] (%s): ", i, m->id);  \
        if (k_ > 0 && (size_t)k_ < msglen)                                     \
            snprintf(msg + k_, msglen - (size_t)k_, __VA_ARGS__);              \
        return MS_EINVAL;                                                      \
    } while (0)

ms_err gap_set_validate(const struct gap_set *set, char *msg, size_t msglen)
{
    char sub[256];

    if (set->n < 2) {
        snprintf(msg, msglen, "measurements: need at least 2 (got %zu)",
                 set->n);
        return MS_EINVAL;
    }
    for (size_t i = 0; i < set->n; i++) {
        const struct gap_measurement *m = &set->m[i];
        struct ms_spec tmp = m->spec;

        if (m->id[0] == '\0')
            BAD("id: must be a non-empty string");
        for (size_t j = 0; j < i; j++)
            if (strcmp(set->m[j].id, m->id) == 0)
                BAD("id: duplicate of measurements[%zu]", j);
        if (ms_spec_resolve(&tmp, sub, sizeof sub) != MS_OK)
            BAD("conditions.%s", sub);
        if (m->chambers < 1 || m->chambers > 16)
            BAD("conditions.chambers: must be an integer in [1, 16]");
        if ((unsigned)m->observable >= GAP_OBS_COUNT)
            BAD("observable: unknown");
        if (m->observable == GAP_OBS_TEMPERATURE) {
            if (m->n_points < 3 || m->n_points > GAP_SERIES_MAX)
                BAD("series: needs 3 to %d points (got %zu)", GAP_SERIES_MAX,
                    m->n_points);
            for (size_t k = 0; k < m->n_points; k++) {
                if (!isfinite(m->t_s[k]) || !isfinite(m->temperature_c[k]))
                    BAD("series: point %zu is not a finite number", k);
                if (k > 0 && !(m->t_s[k] > m->t_s[k - 1]))
                    BAD("series.t_s: times must increase (point %zu)", k);
            }
            if (!(m->sigma_c > 0.0) || !isfinite(m->sigma_c))
                BAD("sigma_c: must be a number > 0 (K)");
            if (!(m->sigma_level_rel >= 0.0 && m->sigma_level_rel < 1.0))
                BAD("sigma_level_rel: must be a number in [0, 1)");
            size_t used = 0;
            for (size_t k = 0; k < m->n_points; k++)
                used += (size_t)gap_series_point_used(m, k);
            if (used < 2)
                BAD("series: fewer than 2 readings rise %.0f sigma_c above "
                    "the first; the curve carries no power",
                    GAP_RISE_MIN_SIGMA * sqrt(2.0));
        } else if (m->observable == GAP_OBS_PSD) {
            if (!(m->t_grind_s >= 0.0) || !isfinite(m->t_grind_s))
                BAD("t_s: must be a grinding time >= 0 (s)");
            if (m->n_sizes < 2 || m->n_sizes > GAP_PSD_MAX)
                BAD("sizes_um: needs 2 to %d sizes (got %zu)", GAP_PSD_MAX,
                    m->n_sizes);
            for (size_t k = 0; k < m->n_sizes; k++) {
                if (!(m->sizes_um[k] > 0.0) || !isfinite(m->sizes_um[k]))
                    BAD("sizes_um[%zu]: must be a size > 0 (µm)", k);
                if (k > 0 && !(m->sizes_um[k] > m->sizes_um[k - 1]))
                    BAD("sizes_um[%zu]: sizes must increase", k);
                if (!(m->passing[k] >= 0.0 && m->passing[k] <= 1.0))
                    BAD("passing[%zu]: must be a fraction in [0, 1]", k);
                if (!(m->sigma_passing[k] > 0.0 && m->sigma_passing[k] < 1.0))
                    BAD("sigma[%zu]: must be a fraction in (0, 1)", k);
            }
            if (!set->has_powder)
                BAD("observable: psd needs the set's powder");
        } else {
            if (m->sigma_level_rel != 0.0)
                BAD("sigma_level_rel: only for a temperature_series");
            if (m->observable == GAP_OBS_X50 &&
                (!(m->t_grind_s >= 0.0) || !isfinite(m->t_grind_s)))
                BAD("t_s: must be a grinding time >= 0 (s)");
            if (m->observable == GAP_OBS_X50 && !set->has_powder)
                BAD("observable: x50_um needs the set's powder");
            if (!(m->value > 0.0) || !isfinite(m->value))
                BAD("value: must be a number > 0");
            if (!(m->sigma > 0.0) || !isfinite(m->sigma))
                BAD("sigma: must be a number > 0");
        }
        if (m->observable == GAP_OBS_TEMPERATURE ||
            m->observable == GAP_OBS_POWER_HEAT) {
            if (!(m->coolant_mass_kg > 0.0) || !isfinite(m->coolant_mass_kg))
                BAD("coolant.mass_kg: must be a number > 0");
            if (!(m->coolant_cp_j_kg_k > 0.0) ||
                !isfinite(m->coolant_cp_j_kg_k))
                BAD("coolant.cp_j_kg_k: must be a number > 0");
            if (!(m->window_s > 0.0) || !isfinite(m->window_s))
                BAD("window_s: must be a number > 0");
        }
    }
    return MS_OK;
}

#undef BAD

/* -------------------------------------------------------------- plan */

void gap_opts_defaults(struct gap_opts *o)
{
    *o = (struct gap_opts){
        .friction_grid = {0.25, 0.40},
        .n_friction = 2,
        .restitution_grid = {0.20, 0.33},
        .n_restitution = 2,
        .settle_s = NAN,
        .warmup_s = NAN,
        .measure_s = NAN,
        /* Measured on the Emax DEM (README.md, gap diagnosis, "Windows"):
         * at filling 0.1 and 600 rpm a window that starts one revolution
         * after start-up sees a collision frequency 40 % below the steady
         * value, which the window reaches after 5 revolutions of warm-up;
         * at fillings of 0.2 to 0.3 the start-up transient is over within
         * 1-3 revolutions, and no drift follows (14 media at 800 rpm: the
         * same mean CF after 0.4 or 4 s of warm-up, within 2 %). The
         * scatter from seed to seed is what is left: 14 media over 1.7 s
         * (23 revolutions) still scatter 4-5 % in collision frequency, 41
         * media over 6 revolutions up to 10 %, 56-123 media over 0.4 s 1-2
         * %: a sparse charge's collisions come in long-lived clusters.
         * Hence 48 media-seconds and 20 revolutions at filling 0.1 (20 x
         * 0.1 / filling above). */
        .warmup_rev = 5.0,
        .measure_media_s = 48.0,
        .measure_rev = 20.0,
        .sim_rel_floor = 0.01,
        /* Seeds per point (README.md, gap diagnosis, "Replicates"): three
         * for every baseline, since the baseline enters every candidate and
         * the calibration of the errors; two for the restitution re-runs,
         * whose signature (10-30 % in collision frequency, 1-5 % in power)
         * is of the order of one run's scatter; one for friction's (up to a
         * factor 2.6). */
        .replicates = 3,
        .friction_replicates = 1,
        .restitution_replicates = 2,
        /* The compound cause: up to three effects (gap_select.c); a list
         * of up to four next measurements, two of them at new conditions
         * (each costs that condition's DEM runs, 9 with these replicates;
         * gap_next.c). */
        .max_causes = 3,
        .next_budget = 4,
        .next_new_conditions = 2,
    };
}

void gap_plan_cleanup(struct gap_plan *p)
{
    if (p == NULL)
        return;
    free(p->runs);
    free(p->meas_condition);
    memset(p, 0, sizeof *p);
}

/* The spec of a measurement's condition as the plan runs it. */
static ms_err condition_spec(const struct gap_measurement *m,
                             const struct gap_opts *o, struct ms_spec *out,
                             char *msg, size_t msglen)
{
    *out = m->spec;
    if (isfinite(o->settle_s))
        out->time.settle_s = o->settle_s;
    if (isfinite(o->warmup_s))
        out->time.warmup_s = o->warmup_s;
    if (isfinite(o->measure_s))
        out->time.measure_s = o->measure_s;
    ms_err err = ms_spec_resolve(out, msg, msglen); /* media_count */
    if (err != MS_OK)
        return err;
    if (o->warmup_rev > 0.0 && out->speed_rpm > 0.0) {
        double rev = o->warmup_rev;
        if (isfinite(out->filling_ratio) && out->filling_ratio > 0.1)
            rev *= 0.1 / out->filling_ratio;
        out->time.warmup_s =
            fmax(out->time.warmup_s, rev * 60.0 / out->speed_rpm);
    }
    if (o->measure_media_s > 0.0 && out->media_count > 0)
        out->time.measure_s =
            fmax(out->time.measure_s, o->measure_media_s / out->media_count);
    if (o->measure_rev > 0.0 && out->speed_rpm > 0.0) {
        double rev = o->measure_rev;
        if (isfinite(out->filling_ratio) && out->filling_ratio > 0.1)
            rev *= 0.1 / out->filling_ratio;
        out->time.measure_s =
            fmax(out->time.measure_s, rev * 60.0 / out->speed_rpm);
    }
    return ms_spec_resolve(out, msg, msglen);
}

/* Append the n replicates of one planned point to p (capacity reserved
 * by the caller): replicate k runs seed + k (seed - k where that would
 * leave the spec's range [0, 2^53], spec.c). */
static void plan_add(struct gap_plan *p, const struct ms_spec *s, size_t cond,
                     enum gap_run_kind kind, double value, int n)
{
    for (int k = 0; k < n; k++) {
        struct gap_run *r = &p->runs[p->n_runs++];
        uint64_t dk = (uint64_t)k;
        *r = (struct gap_run){.spec = *s,
                              .condition = cond,
                              .kind = kind,
                              .value = value,
                              .replicate = k};
        r->spec.seed =
            s->seed + dk <= (UINT64_C(1) << 53) ? s->seed + dk : s->seed - dk;
    }
}

ms_err gap_plan_make(const struct gap_set *set, const struct gap_opts *o,
                     struct gap_plan *out, char *msg, size_t msglen)
{
    struct gap_plan p = {0};
    size_t cap =
        set->n *
        (size_t)(o->replicates + o->n_friction * o->friction_replicates +
                 o->n_restitution * o->restitution_replicates);
    ms_err err = MS_ENOMEM;

    if (o->n_friction < 0 || o->n_friction > GAP_GRID_MAX ||
        o->n_restitution < 0 || o->n_restitution > GAP_GRID_MAX) {
        snprintf(msg, msglen, "opts: at most %d grid values", GAP_GRID_MAX);
        return MS_EINVAL;
    }
    if (o->replicates < 1 || o->replicates > GAP_REPLICATES_MAX ||
        o->friction_replicates < 1 ||
        o->friction_replicates > GAP_REPLICATES_MAX ||
        o->restitution_replicates < 1 ||
        o->restitution_replicates > GAP_REPLICATES_MAX) {
        snprintf(msg, msglen, "opts: replicates must be 1 to %d",
                 GAP_REPLICATES_MAX);
        return MS_EINVAL;
    }
    p.runs = calloc(cap, sizeof *p.runs);
    p.meas_condition = calloc(set->n, sizeof *p.meas_condition);
    if (p.runs == NULL || p.meas_condition == NULL)
        goto out;
    p.n_meas = set->n;
    for (size_t i = 0; i < set->n; i++) {
        struct ms_spec s;
        size_t c;

        err = condition_spec(&set->m[i], o, &s, msg, msglen);
        if (err != MS_OK)
            goto out;
        for (c = 0; c < p.n_runs; c++)
            if (p.runs[c].kind == GAP_RUN_BASE && p.runs[c].replicate == 0 &&
                gap_spec_equal(&p.runs[c].spec, &s))
                break;
        if (c < p.n_runs) {
            p.meas_condition[i] = p.runs[c].condition;
            continue;
        }
        size_t cond = p.n_conditions++;
        p.meas_condition[i] = cond;
        plan_add(&p, &s, cond, GAP_RUN_BASE, s.contact.static_friction,
                 o->replicates);
        for (int axis = 0; axis < 2; axis++) {
            const double *grid = axis ? o->restitution_grid : o->friction_grid;
            int ng = axis ? o->n_restitution : o->n_friction;
            for (int k = 0; k < ng; k++) {
                struct ms_spec v = s;
                double *param =
                    axis ? &v.contact.restitution : &v.contact.static_friction;
                if (fabs(grid[k] - *param) < 1e-9)
                    continue; /* the baseline's own value */
                *param = grid[k];
                err = ms_spec_resolve(&v, msg, msglen);
                if (err != MS_OK)
                    goto out;
                plan_add(&p, &v, cond,
                         axis ? GAP_RUN_RESTITUTION : GAP_RUN_FRICTION, grid[k],
                         axis ? o->restitution_replicates
                              : o->friction_replicates);
            }
        }
    }
    *out = p;
    return MS_OK;
out:
    if (err == MS_ENOMEM)
        snprintf(msg, msglen, "out of memory");
    gap_plan_cleanup(&p);
    return err;
}
