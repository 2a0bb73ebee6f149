/*
 * gap_print.c — the readable report of `millsim diagnose` (gap_print.h):
 * the gap per measurement, where it lies, the candidates, the cause and
 * the compound cause, the held-out shrink with its noise floor, and what
 * to measure next. Every figure is a field of the JSON report.
 */
#include "gap_print.h"

#include <math.h>

static void print_gap(FILE *f, const struct gap_report *r)
{
    fprintf(f,
            "gap: rms %.3f, bias %+.3f (log), chi2 %.1f for %d dof, p = %.2g "
            "-> %s\n",
            r->rms_log, r->bias_log, r->chi2, r->dof, r->p_value,
            r->significant ? "significant" : "not significant");
    fprintf(f, "  %-26s %-22s %10s %10s %8s %7s\n", "id", "observable",
            "measured", "simulated", "ln ratio", "sigma");
    for (size_t i = 0; i < r->n; i++) {
        const struct gap_meas_report *m = &r->per[i];
        fprintf(f, "  %-26s %-22s %10.4g %10.4g %+8.3f %7.3f\n", m->id,
                gap_observable_name(m->observable), m->measured, m->simulated,
                m->log_ratio, m->sigma_log);
    }
}

static void print_where(FILE *f, const struct gap_report *r)
{
    const char *dn[GAP_DEP_N] = {"speed (per ln n)",   "media (per ln d)",
                                 "filling (per unit)", "chambers (per ln)",
                                 "speed ratio",        "sun radius (per ln)",
                                 "time (per s)"};

    fprintf(f, "\nwhere: %s\n", gap_location_name(r->location));
    for (int k = 0; k < GAP_DEP_N; k++) {
        if (!r->planetary &&
            (k == GAP_DEP_SPEED_RATIO || k == GAP_DEP_SUN_RADIUS))
            continue;
        fprintf(f, "  slope of the log gap on %-20s %+.3g +- %.2g\n", dn[k],
                r->dep[k].slope, r->dep[k].stderr_);
    }
    fprintf(f, "  %s\n", r->summary);
}

static void print_candidates(FILE *f, const struct gap_report *r)
{
    fprintf(f, "\ncandidates (best first):\n");
    for (int k = 0; k < r->n_candidates; k++) {
        const struct gap_candidate *c = &r->cand[k];
        fprintf(f, "  %-22s held-out %.4f  train %.4f  score %.4f  %s\n",
                gap_effect_name(c->effect), c->holdout_rms_log,
                c->train_rms_log, c->score,
                c->identifiable ? "identifiable" : "NOT identifiable");
        for (int j = 0; j < c->n_params; j++)
            fprintf(f, "      %s = %.4g +- %.2g\n",
                    gap_effect_param_name(c->effect, j), c->params[j],
                    c->param_stderr[j]);
        if (!c->identifiable)
            fprintf(f, "      %s\n", c->note);
    }
}

static void print_compound(FILE *f, const struct gap_report *r)
{
    if (r->n_causes == 0)
        return;
    fprintf(f, "compound cause:");
    for (int j = 0; j < r->n_causes; j++)
        fprintf(f, "%s %s", j ? " +" : "",
                gap_effect_name(r->causes[j].effect));
    fputc('\n', f);
    for (int j = 0; j < r->n_causes; j++) {
        const struct gap_cause *c = &r->causes[j];
        fprintf(f, "  %-22s adds shrink %.0f %%", gap_effect_name(c->effect),
                100.0 * c->shrink_added);
        if (isfinite(c->holdout_gain))
            fprintf(f, " (held-out chi2 %.1f per pass, margin %.1f)",
                    c->holdout_gain, c->margin);
        fputc('\n', f);
        for (int q = 0; q < c->n_params; q++)
            fprintf(f, "      %s = %.4g +- %.2g\n",
                    gap_effect_param_name(c->effect, q), c->params[q],
                    c->param_stderr[q]);
    }
    for (int j = 0; j < r->n_corr; j++)
        fprintf(f, "  correlation %s.%s / %s.%s: %+.2f\n",
                gap_effect_name(r->corr[j].effect_a),
                gap_effect_param_name(r->corr[j].effect_a, r->corr[j].param_a),
                gap_effect_name(r->corr[j].effect_b),
                gap_effect_param_name(r->corr[j].effect_b, r->corr[j].param_b),
                r->corr[j].r);
    for (int j = 0; j < r->n_excluded; j++)
        fprintf(f, "  left out %s: %s\n",
                gap_effect_name(r->excluded[j].effect), r->excluded[j].reason);
}

static void print_combo(FILE *f, const struct gap_combo *k)
{
    for (int j = 0; j < k->n; j++)
        fprintf(f, "%s%s", j ? "+" : "", gap_effect_name(k->e[j]));
}

static void print_next(FILE *f, const struct gap_next *nx)
{
    if (nx->n_questions == 0)
        return;
    fprintf(f, "\nopen questions:\n");
    for (int q = 0; q < nx->n_questions; q++) {
        const struct gap_question *g = &nx->q[q];
        fprintf(f, "  %d. %s: ", q,
                g->kind == GAP_Q_IDENTIFY ? "identify" : "tell apart");
        print_combo(f, &g->a);
        fprintf(f, " vs ");
        print_combo(f, &g->b);
        fprintf(f,
                ": chi2 separation %.1f now, %.1f with the list "
                "(settled at %.0f)\n",
                g->now, g->after, g->threshold);
    }
    fprintf(f, "next experiments:\n");
    for (int k = 0; k < nx->n; k++) {
        const struct gap_next_item *it = &nx->item[k];
        fprintf(f, "  %d. %s", k + 1, gap_observable_name(it->observable));
        if (it->observable == GAP_OBS_TEMPERATURE)
            fprintf(f, " over %.0f min", it->duration_s / 60.0);
        fprintf(f, " at %s %.0f rpm, %.3g mm, filling %.3g", it->spec.mill,
                it->spec.speed_rpm, it->spec.media_diameter_mm,
                it->spec.filling_ratio);
        if (isfinite(it->spec.speed_ratio))
            fprintf(f, ", speed ratio %.3g", it->spec.speed_ratio);
        fprintf(f,
                ", %d chamber%s: question %d, separation %.1f alone, "
                "%.1f with the list so far%s%s\n",
                it->chambers, it->chambers == 1 ? "" : "s", it->question,
                it->chi2_alone, it->chi2_cumulative,
                it->sigma_assumed ? " (sigma assumed)" : "",
                it->dem_interpolated ? " (new condition)" : "");
    }
    if (nx->runs.n_runs)
        fprintf(f, "  new DEM runs needed: %zu (for %zu condition%s)\n",
                nx->runs.n_runs, nx->runs.n_conditions,
                nx->runs.n_conditions == 1 ? "" : "s");
}

static void print_material(FILE *f, const struct gap_report *r)
{
    if (r->material == 1)
        fprintf(f,
                "material: given (f_mat %.4g kg/(J m), x W_min %.4g J m/kg)\n",
                r->f_mat_kg_per_j_m, r->x_wmin_j_m_per_kg);
    if (r->material != 2)
        return;
    fprintf(f,
            "material: fitted, f_mat %.4g +- %.2g kg/(J m), x W_min %.4g +- "
            "%.2g J m/kg; fit chi2 %.1f for %d dof, p = %.2g -> %s\n",
            r->f_mat_kg_per_j_m, r->f_mat_stderr, r->x_wmin_j_m_per_kg,
            r->x_wmin_stderr, r->material_chi2, r->material_dof, r->material_p,
            r->material_poor ? "poor" : "ok");
    if (r->material_poor)
        fprintf(f, "  The breakage form the diagnosis assumes (Vogel-Peukert) "
                   "does not fit the size data: the material may break "
                   "otherwise, or an effect is there; the size data's "
                   "causes rest on that form.\n");
}

void gap_print_report(FILE *f, const struct gap_set *set,
                      const struct gap_report *r)
{
    fprintf(f, "set: %s, %zu measurements\n\n", set->name, set->n);
    print_gap(f, r);
    print_where(f, r);
    print_candidates(f, r);
    fprintf(f, "\ncause: %s\n",
            r->cause >= 0 ? gap_effect_name((enum gap_effect)r->cause)
                          : "none");
    print_compound(f, r);
    print_material(f, r);
    fprintf(f, "held out (%s, %d folds): rms %.4f -> %.4f, shrink %.0f %%\n",
            r->holdout_given ? "given" : "leave-one-group-out", r->n_folds,
            r->rms_before, r->rms_after, 100.0 * r->shrink);
    fprintf(f,
            "  noise floor %.4f (the stated uncertainties alone): %.0f %% of "
            "the explainable gap removed\n",
            r->noise_floor, 100.0 * r->shrink_explainable);
    fprintf(f,
            "DEM errors: seed-to-seed scatter x%.2f (power), x%.2f (collision "
            "frequency) of the batch means\n",
            r->sim_se_scale[0], r->sim_se_scale[1]);
    print_next(f, &r->next);
}
