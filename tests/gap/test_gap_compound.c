/*
 * test_gap_compound.c — the gap diagnosis of issue 14 on the synthetic
 * simulator (synth.h): two hidden effects named with their parameters, an
 * effect that cannot be seen left out with its reason, the single-cause
 * option; the next experiments of a set whose damping power cannot show,
 * measured by the virtual lab until damping is named; new conditions and
 * their DEM runs; the noise floor against noise alone; the planetary
 * mill's design. Fast (no DEM).
 */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "check.h"
#include "gap_int.h"
#include "gapt.h"
#include "millsim/gap/gap.h"
#include "synth.h"

/* Virtual-lab set of a truth of one or several effects on design *set
 * (made by the caller), noise drawn with noise_seed. */
static void fill_truth(const struct gap_truth *t, uint64_t seed,
                       uint64_t noise_seed, struct gap_set *set)
{
    char msg[256] = "";
    struct gap_plan plan;
    struct gap_vlab_noise nz;

    CHECK(gap_vlab_plan_truth(set, t, seed, NULL, &plan, msg, sizeof msg) ==
          MS_OK);
    struct ms_result *res = calloc(plan.n_runs, sizeof *res);
    for (size_t r = 0; r < plan.n_runs; r++)
        synth_run(&plan.runs[r].spec, &res[r]);
    gap_vlab_noise_defaults(&nz);
    CHECK(gap_vlab_fill_truth(set, t, &plan, res, &nz, noise_seed, msg,
                              sizeof msg) == MS_OK);
    if (msg[0])
        fprintf(stderr, "vlab: %s\n", msg);
    free(res);
    gap_plan_cleanup(&plan);
}

/* A truth of effects e[0..n) at their nominal strengths. */
static struct gap_truth nominal_truth(int n, const enum gap_effect *e)
{
    struct gap_truth t = {.n = n};
    for (int j = 0; j < n; j++) {
        t.effect[j] = e[j];
        gap_effect_nominal(e[j], t.params[j]);
    }
    return t;
}

static const struct gap_cause *cause_of(const struct gap_report *r,
                                        enum gap_effect e)
{
    for (int j = 0; j < r->n_causes; j++)
        if (r->causes[j].effect == e)
            return &r->causes[j];
    return NULL;
}

/* Every parameter of the truth's effects within 3 standard errors of the
 * compound cause's (3 sigma: a test that must not fail by chance). */
static void check_params(const struct gap_report *r, const struct gap_truth *t)
{
    for (int j = 0; j < t->n; j++) {
        const struct gap_cause *c = cause_of(r, t->effect[j]);
        CHECK(c != NULL);
        for (int q = 0; c && q < c->n_params; q++) {
            double z = (c->params[q] - t->params[j][q]) / c->param_stderr[q];
            fprintf(stderr, "    %s.%s: %.4g +- %.2g, truth %.4g (z %.1f)\n",
                    gap_effect_name(c->effect),
                    gap_effect_param_name(c->effect, q), c->params[q],
                    c->param_stderr[q], t->params[j][q], z);
            CHECK(fabs(z) <= 3.0);
        }
    }
}

/* Two effects at once, identifiable from power and temperature series:
 * both named, in the held-out order of their gains, with their
 * parameters; the shrink is the combination's. */
static void check_pair(enum gap_effect e0, enum gap_effect e1, unsigned mask)
{
    enum gap_effect e[2] = {e0, e1};
    struct gap_truth t = nominal_truth(2, e);
    struct gap_set set;
    struct gap_report rep;
    char msg[256];

    CHECK(gap_vlab_design(&set, mask, &short_time, msg, sizeof msg) == MS_OK);
    fill_truth(&t, 7, 7, &set);
    CHECK(diagnose(&set, &rep, NULL) == 0);
    fprintf(stderr, "  %s + %s:\n", gap_effect_name(e0), gap_effect_name(e1));
    print_report("pair", &rep);
    CHECK(rep.significant);
    CHECK(rep.n_causes == 2);
    CHECK(cause_of(&rep, e0) != NULL && cause_of(&rep, e1) != NULL);
    CHECK(rep.cause == (int)rep.causes[0].effect);
    CHECK(rep.causes[1].holdout_gain >= rep.causes[1].margin);
    CHECK(rep.shrink >= 0.7);
    check_params(&rep, &t);
    int between = 0;
    for (int j = 0; j < rep.n_corr; j++) {
        CHECK(fabs(rep.corr[j].r) <= 1.0);
        between |= rep.corr[j].effect_a != rep.corr[j].effect_b;
    }
    CHECK(between);
    gap_report_cleanup(&rep);
    gap_set_cleanup(&set);
}

static void test_pair_drive_heat(void)
{
    check_pair(GAP_EFFECT_DRIVE_LOSSES, GAP_EFFECT_HEAT_LOSS,
               (1u << GAP_OBS_POWER) | (1u << GAP_OBS_TEMPERATURE));
}

static void test_pair_drive_pump(void)
{
    check_pair(GAP_EFFECT_DRIVE_LOSSES, GAP_EFFECT_PUMP_HEAT,
               (1u << GAP_OBS_POWER) | (1u << GAP_OBS_TEMPERATURE));
}

static void test_pair_friction_heat(void)
{
    check_pair(GAP_EFFECT_FRICTION, GAP_EFFECT_HEAT_LOSS,
               (1u << GAP_OBS_POWER) | (1u << GAP_OBS_TEMPERATURE));
}

/* Drive losses and damping seen through power alone: only the drive
 * losses are named, and the damping's exclusion says why. */
static void test_pair_unidentifiable(void)
{
    enum gap_effect e[2] = {GAP_EFFECT_DRIVE_LOSSES, GAP_EFFECT_DAMPING};
    struct gap_truth t = nominal_truth(2, e);
    struct gap_set set;
    struct gap_report rep;
    char msg[256];

    CHECK(gap_vlab_design(&set, 1u << GAP_OBS_POWER, &short_time, msg,
                          sizeof msg) == MS_OK);
    fill_truth(&t, 7, 7, &set);
    CHECK(diagnose(&set, &rep, NULL) == 0);
    print_report("drive + damping, power only", &rep);
    CHECK(rep.cause == GAP_EFFECT_DRIVE_LOSSES);
    CHECK(rep.n_causes == 1);
    int said = 0;
    for (int j = 0; j < rep.n_excluded; j++)
        if (rep.excluded[j].effect == GAP_EFFECT_DAMPING)
            said = strstr(rep.excluded[j].reason, "Not identifiable") &&
                   strstr(rep.excluded[j].reason, "collision_frequency_hz");
    CHECK(said);
    gap_report_cleanup(&rep);
    gap_set_cleanup(&set);
}

/* max_causes 1 is the single-cause diagnosis. */
static void test_max_causes_one(void)
{
    enum gap_effect e[2] = {GAP_EFFECT_DRIVE_LOSSES, GAP_EFFECT_HEAT_LOSS};
    struct gap_truth t = nominal_truth(2, e);
    struct gap_set set;
    struct gap_report rep;
    struct gap_opts o;
    char msg[256];

    CHECK(gap_vlab_design(&set,
                          (1u << GAP_OBS_POWER) | (1u << GAP_OBS_TEMPERATURE),
                          &short_time, msg, sizeof msg) == MS_OK);
    fill_truth(&t, 7, 7, &set);
    gap_opts_defaults(&o);
    o.max_causes = 1;
    CHECK(diagnose_opts(&set, &o, &rep, NULL) == 0);
    CHECK(rep.n_causes == 1 && (int)rep.causes[0].effect == rep.cause);
    const struct gap_candidate *c = cand(&rep, (enum gap_effect)rep.cause);
    CHECK(c && rep.rms_after == c->holdout_rms_log);
    gap_report_cleanup(&rep);
    gap_set_cleanup(&set);
}

/* "Measure" the items of a next-experiments list with the virtual lab
 * (the same reality seed, another noise seed) and append them to *set. */
static void measure_next(const struct gap_next *nx, const struct gap_truth *t,
                         uint64_t seed, struct gap_set *set)
{
    struct gap_set design, both;
    char msg[256];

    CHECK(gap_vlab_design_next(nx, &design, msg, sizeof msg) == MS_OK);
    fill_truth(t, seed, seed + 100, &design);
    CHECK(gap_set_concat(set, &design, &both, msg, sizeof msg) == MS_OK);
    CHECK(gap_set_validate(&both, msg, sizeof msg) == MS_OK);
    gap_set_cleanup(&design);
    gap_set_cleanup(set);
    *set = both;
}

/*
 * The loop of issue 14 on the synthetic simulator: damping seen through
 * power alone is not identifiable; next_experiments must name a
 * measurement that settles it (collision frequency); the virtual lab
 * measures the list, and the diagnosis then names damping and places it
 * inside the chamber.
 */
static void test_next_damping_loop(void)
{
    enum gap_effect e[1] = {GAP_EFFECT_DAMPING};
    struct gap_truth t = nominal_truth(1, e);
    struct gap_set set;
    struct gap_report rep;
    char msg[256];

    CHECK(gap_vlab_design(&set, 1u << GAP_OBS_POWER, &short_time, msg,
                          sizeof msg) == MS_OK);
    fill_truth(&t, 7, 7, &set);
    CHECK(diagnose(&set, &rep, NULL) == 0);
    print_report("damping, power only, before", &rep);
    int q = -1, cf = 0;
    for (int k = 0; k < rep.next.n_questions; k++)
        if (rep.next.q[k].kind == GAP_Q_IDENTIFY &&
            rep.next.q[k].a.e[0] == GAP_EFFECT_DAMPING)
            q = k;
    CHECK(q >= 0);
    for (int k = 0; q >= 0 && k < rep.next.n; k++)
        cf += rep.next.item[k].question == q &&
              rep.next.item[k].observable == GAP_OBS_COLLISION_FREQ;
    CHECK(cf >= 1);
    CHECK(q >= 0 && rep.next.q[q].after >= rep.next.q[q].threshold);
    struct gap_next nx = rep.next;
    memset(&rep.next, 0, sizeof rep.next);
    gap_report_cleanup(&rep);
    measure_next(&nx, &t, 7, &set);
    gap_next_cleanup(&nx);
    CHECK(diagnose(&set, &rep, NULL) == 0);
    print_report("damping, power + next experiments", &rep);
    const struct gap_candidate *c = cand(&rep, GAP_EFFECT_DAMPING);
    CHECK(c && c->identifiable);
    CHECK(rep.cause == GAP_EFFECT_DAMPING);
    CHECK(rep.location == GAP_LOC_INSIDE);
    gap_report_cleanup(&rep);
    gap_set_cleanup(&set);
}

/* The index of the first item of nx that serves a question of weight
 * below wmax (observable o, or any with o < 0); nx->n when none. */
static int first_item(const struct gap_next *nx, int o, double wmax)
{
    for (int k = 0; k < nx->n; k++)
        if ((o < 0 || (int)nx->item[k].observable == o) &&
            nx->q[nx->item[k].question].weight < wmax)
            return k;
    return nx->n;
}

/* The identify question of effect e in nx, or -1. */
static int identify_q(const struct gap_next *nx, enum gap_effect e)
{
    for (int k = 0; k < nx->n_questions; k++)
        if (nx->q[k].kind == GAP_Q_IDENTIFY && nx->q[k].a.e[0] == e)
            return k;
    return -1;
}

/*
 * Next experiments that follow the evidence (issue 22, part 6). Damping
 * seen through power alone: no effect is named (the gap is not
 * significant), and powder_damping, calorimetry_heat_loss and
 * coolant_pump_heat are all not identifiable. The two heat effects act on
 * no measured observable (their fits gain nothing on the raw DEM: weight
 * 1/2, even odds); damping's fit explains the power gap (weight near 1);
 * all three questions stay in next_questions, and the list begins with
 * collision frequency for damping, before any heat measurement. Noise
 * alone: the fits gain nothing on the raw DEM beyond chance, so no
 * question's weight is far above even odds (< 0.9, D < 4.4).
 */
static void test_next_follows_evidence(void)
{
    enum gap_effect e[1] = {GAP_EFFECT_DAMPING};
    struct gap_truth t = nominal_truth(1, e);
    struct gap_set set;
    struct gap_report rep;
    char msg[256];

    CHECK(gap_vlab_design(&set, 1u << GAP_OBS_POWER, &short_time, msg,
                          sizeof msg) == MS_OK);
    fill_truth(&t, 7, 7, &set);
    CHECK(diagnose(&set, &rep, NULL) == 0);
    print_report("damping, power only: evidence-weighted", &rep);
    const struct gap_next *nx = &rep.next;
    int qd = identify_q(nx, GAP_EFFECT_DAMPING);
    int qc = identify_q(nx, GAP_EFFECT_HEAT_LOSS);
    int qp = identify_q(nx, GAP_EFFECT_PUMP_HEAT);
    CHECK(rep.cause < 0);
    CHECK(qd >= 0 && qc >= 0 && qp >= 0);
    if (qd >= 0 && qc >= 0 && qp >= 0) {
        fprintf(stderr, "  weights: damping %.3f calorimetry %.3f pump %.3f\n",
                nx->q[qd].weight, nx->q[qc].weight, nx->q[qp].weight);
        CHECK(fabs(nx->q[qc].weight - 0.5) < 0.05 &&
              fabs(nx->q[qp].weight - 0.5) < 0.05);
        CHECK(nx->q[qd].weight > 0.95);
    }
    int first_cf = first_item(nx, GAP_OBS_COLLISION_FREQ, INFINITY);
    int first_heat = nx->n;
    for (int k = 0; k < nx->n; k++)
        if (first_heat == nx->n &&
            (nx->item[k].observable == GAP_OBS_POWER_HEAT ||
             nx->item[k].observable == GAP_OBS_TEMPERATURE))
            first_heat = k;
    fprintf(stderr, "  first CF item %d, first heat item %d\n", first_cf,
            first_heat);
    CHECK(first_cf == 0);
    CHECK(qd >= 0 && nx->n > 0 && nx->item[0].question == qd);
    CHECK(first_cf < first_heat);
    gap_report_cleanup(&rep);
    gap_set_cleanup(&set);

    for (uint64_t seed = 21; seed < 25; seed++) {
        double one[GAP_PARAM_MAX] = {1.0, 0.0};
        double wmax = 0.0;
        make_set(GAP_EFFECT_SCALE_FACTOR, one, 1u << GAP_OBS_POWER, seed, &set);
        CHECK(diagnose(&set, &rep, NULL) == 0);
        for (int k = 0; k < rep.next.n_questions; k++)
            wmax = fmax(wmax, rep.next.q[k].weight);
        fprintf(stderr,
                "  noise alone, seed %d: %d questions, %d items, "
                "largest weight %.3f\n",
                (int)seed, rep.next.n_questions, rep.next.n, wmax);
        CHECK(rep.cause < 0);
        CHECK(wmax < 0.9);
        gap_report_cleanup(&rep);
        gap_set_cleanup(&set);
    }
}

/*
 * New conditions: a set whose impact sensor is noisy (10 %) and read at
 * two conditions only needs many more readings than its conditions give;
 * the list then uses conditions without DEM runs, marks their DEM as
 * interpolated, and lists exactly the runs a diagnosis of the extended set
 * plans for them. Measured, the extended set is diagnosed.
 */
static void test_next_new_conditions(void)
{
    enum gap_effect e[1] = {GAP_EFFECT_DAMPING};
    struct gap_truth t = nominal_truth(1, e);
    struct gap_set set;
    struct gap_opts o;
    struct gap_plan plan, plan2;
    struct gap_next nx;
    struct gap_report rep;
    char msg[256];
    size_t k = 0;

    CHECK(gap_vlab_design(
              &set, (1u << GAP_OBS_POWER) | (1u << GAP_OBS_COLLISION_FREQ),
              &short_time, msg, sizeof msg) == MS_OK);
    fill_truth(&t, 7, 7, &set);
    size_t w = 0; /* keep two CF readings, stated at 10 % */
    for (size_t i = 0; i < set.n; i++) {
        struct gap_measurement m = set.m[i];
        if (m.observable == GAP_OBS_COLLISION_FREQ) {
            if (k++ >= 2)
                continue;
            m.sigma = 0.10 * m.value;
        }
        set.m[w++] = m;
    }
    set.n = w;
    gap_opts_defaults(&o);
    o.next_budget = GAP_NEXT_MAX;
    o.next_new_conditions = 2;
    CHECK(gap_plan_make(&set, &o, &plan, msg, sizeof msg) == MS_OK);
    struct ms_result *res = calloc(plan.n_runs, sizeof *res);
    for (size_t r = 0; r < plan.n_runs; r++)
        synth_run(&plan.runs[r].spec, &res[r]);
    CHECK(gap_next_plan(&set, &o, &plan, res, &nx, msg, sizeof msg) == MS_OK);
    print_next(&nx);
    int nnew = 0;
    for (int j = 0; j < nx.n; j++) {
        CHECK((nx.item[j].condition < 0) == nx.item[j].dem_interpolated);
        nnew += nx.item[j].condition < 0;
    }
    CHECK(nnew >= 1);
    CHECK(nx.runs.n_conditions >= 1 && nx.runs.n_conditions <= 2);
    measure_next(&nx, &t, 7, &set);
    CHECK(gap_plan_make(&set, &o, &plan2, msg, sizeof msg) == MS_OK);
    /* every listed run is one the extended set's plan makes */
    for (size_t r = 0; r < nx.runs.n_runs; r++) {
        int found = 0;
        for (size_t u = 0; u < plan2.n_runs && !found; u++)
            found = gap_spec_equal(&nx.runs.runs[r].spec, &plan2.runs[u].spec);
        CHECK(found);
    }
    CHECK(plan2.n_runs == plan.n_runs + nx.runs.n_runs);
    struct ms_result *res2 = calloc(plan2.n_runs, sizeof *res2);
    for (size_t r = 0; r < plan2.n_runs; r++)
        synth_run(&plan2.runs[r].spec, &res2[r]);
    CHECK(gap_diagnose(&set, &o, &plan2, res2, &rep, msg, sizeof msg) == MS_OK);
    print_report("noisy CF + next experiments at new conditions", &rep);
    gap_report_cleanup(&rep);
    gap_next_cleanup(&nx);
    gap_plan_cleanup(&plan);
    gap_plan_cleanup(&plan2);
    free(res);
    free(res2);
    gap_set_cleanup(&set);
}

/*
 * The noise floor: on sets whose only gap is noise, the raw DEM's
 * held-out mean square must be what the stated uncertainties say it is,
 * E[rms_before^2] = floor^2: over 12 noise seeds their ratio is 1 within
 * 0.35 (about 2.7 standard errors of a mean of 288 correlated squares).
 */
static void test_noise_floor(void)
{
    double sum = 0.0;
    int n = 12;

    for (uint64_t seed = 21; seed < 21 + (uint64_t)n; seed++) {
        struct gap_set set;
        struct gap_report rep;
        double one[GAP_PARAM_MAX] = {1.0, 0.0};
        make_set(GAP_EFFECT_SCALE_FACTOR, one, 0, seed, &set);
        CHECK(diagnose(&set, &rep, NULL) == 0);
        sum += rep.rms_before * rep.rms_before /
               (rep.noise_floor * rep.noise_floor);
        CHECK(rep.noise_floor > 0.0);
        gap_report_cleanup(&rep);
        gap_set_cleanup(&set);
    }
    fprintf(stderr, "  noise alone: mean (rms before / floor)^2 = %.3f\n",
            sum / n);
    CHECK(fabs(sum / n - 1.0) <= 0.35);
}

/*
 * The planetary mill as a mill of the diagnosis: its virtual-lab design
 * (8 conditions, speed ratio -2 and -2.5, one and two chambers) with drive
 * losses is diagnosed like the Emax one; the report has the planetary
 * axes, and a loss per mill shows as a negative slope on the chamber
 * count.
 */
static void test_planetary(void)
{
    enum gap_effect e[1] = {GAP_EFFECT_DRIVE_LOSSES};
    struct gap_truth t = nominal_truth(1, e);
    struct gap_set set;
    struct gap_report rep;
    char msg[256];

    CHECK(gap_vlab_design_mill(&set, "planetary", 1u << GAP_OBS_POWER,
                               &short_time, msg, sizeof msg) == MS_OK);
    CHECK(set.n == 8);
    CHECK(strcmp(set.m[0].spec.mill, "planetary") == 0);
    fill_truth(&t, 7, 7, &set);
    CHECK(diagnose(&set, &rep, NULL) == 0);
    print_report("planetary drive losses", &rep);
    CHECK(rep.planetary);
    CHECK(rep.cause == GAP_EFFECT_DRIVE_LOSSES);
    CHECK(rep.location == GAP_LOC_OUTSIDE);
    const struct gap_slope *ch = &rep.dep[GAP_DEP_CHAMBERS];
    fprintf(stderr, "  chamber slope %.3f +- %.3f, speed ratio %.3g +- %.2g\n",
            ch->slope, ch->stderr_, rep.dep[GAP_DEP_SPEED_RATIO].slope,
            rep.dep[GAP_DEP_SPEED_RATIO].stderr_);
    CHECK(ch->slope < -3.0 * ch->stderr_);
    CHECK(isfinite(rep.dep[GAP_DEP_SPEED_RATIO].slope));
    CHECK(isnan(rep.dep[GAP_DEP_SUN_RADIUS].slope)); /* one sun radius */
    gap_report_cleanup(&rep);
    gap_set_cleanup(&set);
    CHECK(gap_vlab_design_mill(&set, "ballmill", 1u, &short_time, msg,
                               sizeof msg) == MS_EINVAL);
}

int main(void)
{
    RUN(test_pair_drive_heat);
    RUN(test_pair_drive_pump);
    RUN(test_pair_friction_heat);
    RUN(test_pair_unidentifiable);
    RUN(test_max_causes_one);
    RUN(test_next_damping_loop);
    RUN(test_next_follows_evidence);
    RUN(test_next_new_conditions);
    RUN(test_noise_floor);
    RUN(test_planetary);
    return check_report();
}
