/*
 * test_gap_method.c — the gap diagnosis on a synthetic simulator
 * (synth.h): every effect of the library is made by the virtual lab and
 * must be named, placed and shrunk; power alone must not name powder
 * damping; noise alone must give no significant gap; bad sets must be
 * refused with a message that names the field. Fast (no DEM).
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

static void check_effect(enum gap_effect e, enum gap_location loc)
{
    struct gap_set set;
    struct gap_report rep;

    make_set(e, NULL, 0, 7, &set);
    CHECK(set.n >= 12);
    if (diagnose(&set, &rep, NULL) != 0) {
        CHECK(0);
        gap_set_cleanup(&set);
        return;
    }
    print_report(gap_effect_name(e), &rep);
    CHECK(rep.significant);
    CHECK(rep.cause == (int)e);
    CHECK(rep.location == loc);
    CHECK(rep.shrink >= 0.7);
    /* one effect made the set: the compound cause is that one alone */
    CHECK(rep.n_causes == 1 && rep.causes[0].effect == e);
    CHECK(rep.shrink_explainable >= rep.shrink);
    gap_report_cleanup(&rep);
    gap_set_cleanup(&set);
}

static void test_drive_losses(void)
{
    check_effect(GAP_EFFECT_DRIVE_LOSSES, GAP_LOC_OUTSIDE);
}

static void test_heat_loss(void)
{
    check_effect(GAP_EFFECT_HEAT_LOSS, GAP_LOC_MEASUREMENT);
}

static void test_pump_heat(void)
{
    check_effect(GAP_EFFECT_PUMP_HEAT, GAP_LOC_MEASUREMENT);
}

static void test_friction(void)
{
    check_effect(GAP_EFFECT_FRICTION, GAP_LOC_INSIDE);
}

static void test_damping(void)
{
    check_effect(GAP_EFFECT_DAMPING, GAP_LOC_INSIDE);
}

static void test_damping_power_only(void)
{
    struct gap_set set;
    struct gap_report rep;

    make_set(GAP_EFFECT_DAMPING, NULL, 1u << GAP_OBS_POWER, 7, &set);
    CHECK(diagnose(&set, &rep, NULL) == 0);
    print_report("damping, power only", &rep);
    const struct gap_candidate *c = cand(&rep, GAP_EFFECT_DAMPING);
    CHECK(c != NULL && !c->identifiable);
    CHECK(c != NULL && strstr(c->note, "collision_frequency_hz") != NULL);
    CHECK(rep.cause == -1 || rep.cause == GAP_EFFECT_SCALE_FACTOR);
    gap_report_cleanup(&rep);
    gap_set_cleanup(&set);
}

static void test_noise_only(void)
{
    for (uint64_t seed = 1; seed <= 3; seed++) {
        struct gap_set set;
        struct gap_report rep;
        double one[GAP_PARAM_MAX] = {1.0, 0.0};
        make_set(GAP_EFFECT_SCALE_FACTOR, one, 0, seed, &set);
        CHECK(diagnose(&set, &rep, NULL) == 0);
        print_report("noise only", &rep);
        CHECK(!rep.significant);
        CHECK(rep.cause == -1);
        CHECK(rep.location == GAP_LOC_NONE);
        CHECK(rep.n_causes == 0);
        gap_report_cleanup(&rep);
        gap_set_cleanup(&set);
    }
}

static void test_scale_factor(void)
{
    struct gap_set set;
    struct gap_report rep;

    make_set(GAP_EFFECT_SCALE_FACTOR, NULL, 0, 5, &set);
    CHECK(diagnose(&set, &rep, NULL) == 0);
    print_report("scale factor", &rep);
    CHECK(rep.significant);
    CHECK(rep.cause == GAP_EFFECT_SCALE_FACTOR);
    CHECK(rep.shrink >= 0.7);
    const struct gap_candidate *c = cand(&rep, GAP_EFFECT_SCALE_FACTOR);
    CHECK(c && fabs(c->params[0] - 1.3) < 0.05);
    gap_report_cleanup(&rep);
    gap_set_cleanup(&set);
}

/* Runs: per distinct condition 3 baseline seeds, 2 friction re-runs, 2
 * restitution values x 2 seeds; replicates differ in the seed only. */
static void test_plan_size(void)
{
    struct gap_set set;
    struct gap_report rep;
    struct gap_opts o;
    struct gap_plan plan;
    char msg[256];
    size_t runs = 0;

    make_set(GAP_EFFECT_DAMPING, NULL, 0, 7, &set); /* 24 measurements */
    CHECK(set.n == 24);
    CHECK(diagnose(&set, &rep, &runs) == 0);
    CHECK(runs == 12 * (3 + 2 + 2 * 2));
    gap_report_cleanup(&rep);
    gap_opts_defaults(&o);
    CHECK(gap_plan_make(&set, &o, &plan, msg, sizeof msg) == MS_OK);
    for (size_t r = 0; r + 1 < plan.n_runs; r++) {
        const struct gap_run *a = &plan.runs[r], *b = &plan.runs[r + 1];
        if (a->condition != b->condition || a->kind != b->kind ||
            a->value != b->value)
            continue;
        struct ms_spec sb = b->spec;
        CHECK(b->replicate == a->replicate + 1);
        CHECK(sb.seed == a->spec.seed + 1);
        sb.seed = a->spec.seed;
        CHECK(memcmp(&sb, &a->spec, sizeof sb) == 0);
    }
    gap_plan_cleanup(&plan);
    o.replicates = 0;
    CHECK(gap_plan_make(&set, &o, &plan, msg, sizeof msg) == MS_EINVAL);
    CHECK(strstr(msg, "replicates") != NULL);
    gap_set_cleanup(&set);
}

/*
 * The seed-to-seed calibration: when the stated batch-means errors of
 * power are a third of the true scatter (2 %, stated 0.67 %, floored to
 * 1 %), the replicates must give a scale near 2; with honest errors,
 * near 1.
 */
static void test_replicate_calibration(void)
{
    struct gap_set set;
    struct gap_opts o;
    struct gap_plan plan;
    struct gap_report rep;
    char msg[256];

    make_set(GAP_EFFECT_DRIVE_LOSSES, NULL, 0, 3, &set);
    gap_opts_defaults(&o);
    o.replicates = 4;
    CHECK(gap_plan_make(&set, &o, &plan, msg, sizeof msg) == MS_OK);
    struct ms_result *res = calloc(plan.n_runs, sizeof *res);
    for (int pass = 0; pass < 2; pass++) {
        for (size_t r = 0; r < plan.n_runs; r++) {
            synth_run(&plan.runs[r].spec, &res[r]);
            if (pass == 1)
                res[r].stderr_.power_drive /= 3.0;
        }
        CHECK(gap_diagnose(&set, &o, &plan, res, &rep, msg, sizeof msg) ==
              MS_OK);
        fprintf(stderr,
                "  stated errors %s: seed scatter x%.2f (power), "
                "x%.2f (CF)\n",
                pass ? "/3" : "honest", rep.sim_se_scale[0],
                rep.sim_se_scale[1]);
        if (pass == 0)
            CHECK(rep.sim_se_scale[0] >= 1.0 && rep.sim_se_scale[0] < 1.3);
        else
            CHECK(rep.sim_se_scale[0] > 1.6 && rep.sim_se_scale[0] < 2.5);
        CHECK(rep.sim_se_scale[1] == 1.0); /* 0.5 % scatter, 1 % floor */
        gap_report_cleanup(&rep);
    }
    free(res);
    gap_plan_cleanup(&plan);
    gap_set_cleanup(&set);
}

/*
 * Where, beyond speed, media and filling: a drive loss is per mill, so on
 * a set run with one chamber and with two it is a larger share with one
 * (slope on ln chambers < 0); calorimetric heat loss bends the measured
 * rise below the simulated one as time goes on (slope in time < 0), pump
 * heat does not (a constant power: no slope).
 */
static void test_dependence_chambers_time(void)
{
    char msg[256];
    double p[GAP_PARAM_MAX];
    struct gap_set set;
    struct gap_plan plan;
    struct gap_vlab_noise nz;
    struct gap_report rep;

    gap_effect_nominal(GAP_EFFECT_DRIVE_LOSSES, p);
    CHECK(gap_vlab_design(&set, 1u << GAP_OBS_POWER, &short_time, msg,
                          sizeof msg) == MS_OK);
    for (size_t i = 0; i < set.n; i += 2)
        set.m[i].chambers = 1;
    CHECK(gap_vlab_plan(&set, GAP_EFFECT_DRIVE_LOSSES, p, 5, NULL, &plan, msg,
                        sizeof msg) == MS_OK);
    struct ms_result *res = calloc(plan.n_runs, sizeof *res);
    for (size_t r = 0; r < plan.n_runs; r++)
        synth_run(&plan.runs[r].spec, &res[r]);
    gap_vlab_noise_defaults(&nz);
    CHECK(gap_vlab_fill(&set, GAP_EFFECT_DRIVE_LOSSES, p, &plan, res, &nz, 5,
                        msg, sizeof msg) == MS_OK);
    free(res);
    gap_plan_cleanup(&plan);
    CHECK(diagnose(&set, &rep, NULL) == 0);
    const struct gap_slope *ch = &rep.dep[GAP_DEP_CHAMBERS];
    fprintf(stderr,
            "  drive losses, 1 and 2 chambers: slope on ln chambers "
            "%.3f +- %.3f, in time %g\n",
            ch->slope, ch->stderr_, rep.dep[GAP_DEP_TIME].slope);
    CHECK(ch->slope < -3.0 * ch->stderr_);
    CHECK(isnan(rep.dep[GAP_DEP_TIME].slope)); /* no series */
    CHECK(rep.cause == GAP_EFFECT_DRIVE_LOSSES);
    gap_report_cleanup(&rep);
    gap_set_cleanup(&set);

    make_set(GAP_EFFECT_HEAT_LOSS, NULL, 0, 7, &set);
    CHECK(diagnose(&set, &rep, NULL) == 0);
    const struct gap_slope *ti = &rep.dep[GAP_DEP_TIME];
    fprintf(stderr, "  heat loss: slope in time %.3g +- %.2g 1/s\n", ti->slope,
            ti->stderr_);
    CHECK(ti->slope < -3.0 * ti->stderr_);
    CHECK(isnan(rep.dep[GAP_DEP_CHAMBERS].slope)); /* all 2 chambers */
    gap_report_cleanup(&rep);
    gap_set_cleanup(&set);

    make_set(GAP_EFFECT_PUMP_HEAT, NULL, 0, 7, &set);
    CHECK(diagnose(&set, &rep, NULL) == 0);
    fprintf(stderr, "  pump heat: slope in time %.3g +- %.2g 1/s\n", ti->slope,
            ti->stderr_);
    CHECK(fabs(ti->slope) < 3.0 * ti->stderr_);
    gap_report_cleanup(&rep);
    gap_set_cleanup(&set);
}

/* Holdout flags: one fold, and the flagged ids are the held-out ones. */
static void test_given_holdout(void)
{
    struct gap_set set;
    struct gap_report rep;

    make_set(GAP_EFFECT_DRIVE_LOSSES, NULL, 0, 9, &set);
    for (size_t i = 0; i < set.n; i++)
        set.m[i].holdout = set.m[i].spec.speed_rpm == 1000.0 ||
                           (set.m[i].spec.media_diameter_mm == 7.0 &&
                            set.m[i].spec.speed_rpm == 600.0);
    CHECK(diagnose(&set, &rep, NULL) == 0);
    print_report("drive, given holdout", &rep);
    CHECK(rep.holdout_given == 1 && rep.n_folds == 1);
    for (size_t i = 0; i < set.n; i++)
        CHECK(rep.per[i].holdout == set.m[i].holdout);
    CHECK(rep.cause == GAP_EFFECT_DRIVE_LOSSES);
    CHECK(rep.shrink >= 0.7);
    gap_report_cleanup(&rep);
    gap_set_cleanup(&set);
}

/* The closed form of the Newton-cooled coolant against RK4. */
static void test_newton_closed_form(void)
{
    struct gap_set set;
    struct gap_state s;
    struct gap_dem d = {40.0, 0.0, 1e4, 0.0};
    double pred[GAP_SERIES_MAX], v;

    CHECK(gap_set_init(&set, 1) == MS_OK);
    struct gap_measurement *m = &set.m[0];
    CHECK(ms_spec_defaults(&m->spec, "emax", NULL, 0) == MS_OK);
    m->spec.speed_rpm = 900;
    m->observable = GAP_OBS_TEMPERATURE;
    m->chambers = 2;
    m->n_points = 11;
    m->ambient_c = 22.0;
    for (size_t i = 0; i < m->n_points; i++) {
        m->t_s[i] = 180.0 * (double)i;
        m->temperature_c[i] = 18.0;
    }
    gap_state_neutral(&s);
    s.h_w_k = 8.0;
    s.pump_w = 5.0;
    s.c1_w = 0.01;
    gap_predict(m, &d, &s, &v, pred, NULL);
    double c = 3.0 * 4182.0, p_in = 80.0 + 9.0 + 5.0, t = 18.0, dt = 1.0;
    CHECK_NEAR(v, p_in, 1e-12);
    for (size_t i = 1; i < m->n_points; i++) {
        for (int k = 0; k < 180; k++) { /* RK4 of C dT/dt = P - h(T - Ta) */
            double k1 = (p_in - 8.0 * (t - 22.0)) / c;
            double k2 = (p_in - 8.0 * (t + 0.5 * dt * k1 - 22.0)) / c;
            double k3 = (p_in - 8.0 * (t + 0.5 * dt * k2 - 22.0)) / c;
            double k4 = (p_in - 8.0 * (t + dt * k3 - 22.0)) / c;
            t += dt * (k1 + 2 * k2 + 2 * k3 + k4) / 6.0;
        }
        CHECK_NEAR(pred[i], t, 1e-9);
    }
    /* Eqs. 10-11 over the window of the same curve. */
    m->observable = GAP_OBS_POWER_HEAT;
    m->start_c = 18.0;
    m->window_s = 1800.0;
    gap_predict(m, &d, &s, &v, NULL, NULL);
    CHECK_NEAR(v, c * (t - 18.0) / 1800.0, 1e-9);
    gap_set_cleanup(&set);
}

static void expect_invalid(struct gap_set *set, const char *needle)
{
    char msg[256] = "";
    CHECK(gap_set_validate(set, msg, sizeof msg) == MS_EINVAL);
    if (strstr(msg, needle) == NULL)
        fprintf(stderr, "  message '%s' lacks '%s'\n", msg, needle);
    CHECK(strstr(msg, needle) != NULL);
}

static void test_malformed(void)
{
    struct gap_set set;

    make_set(GAP_EFFECT_HEAT_LOSS, NULL,
             (1u << GAP_OBS_TEMPERATURE) | (1u << GAP_OBS_POWER), 3, &set);
    {
        char msg[256];
        CHECK(gap_set_validate(&set, msg, sizeof msg) == MS_OK);
    }
    struct gap_measurement keep = set.m[1];
    memcpy(set.m[1].id, set.m[0].id, GAP_ID_MAX);
    expect_invalid(&set, "id: duplicate of measurements[0]");
    set.m[1] = keep;

    keep = set.m[0]; /* power_w of condition 1 */
    set.m[0].sigma = 0.0;
    expect_invalid(&set, "measurements[0] (p01-n600-d10-f0.3): sigma");
    set.m[0] = keep;
    set.m[0].chambers = 0;
    expect_invalid(&set, "conditions.chambers");
    set.m[0] = keep;
    set.m[0].spec.contact.restitution = 1.5;
    expect_invalid(&set, "conditions.contact.restitution");
    set.m[0] = keep;

    keep = set.m[1]; /* the series */
    set.m[1].t_s[4] = set.m[1].t_s[3];
    expect_invalid(&set, "series.t_s: times must increase (point 4)");
    set.m[1] = keep;
    for (size_t k = 0; k < set.m[1].n_points; k++)
        set.m[1].temperature_c[k] = 20.0;
    expect_invalid(&set, "fewer than 2 readings rise");
    set.m[1] = keep;
    set.m[1].coolant_mass_kg = -3.0;
    expect_invalid(&set, "coolant.mass_kg");
    set.m[1] = keep;
    set.m[1].n_points = 2;
    expect_invalid(&set, "series: needs 3");
    set.m[1] = keep;
    gap_set_cleanup(&set);

    char msg[256];
    double bad[GAP_PARAM_MAX] = {-1.0, 0.0};
    CHECK(gap_effect_check(GAP_EFFECT_PUMP_HEAT, bad, msg, sizeof msg) ==
          MS_EINVAL);
    CHECK(strstr(msg, "pump_w") != NULL);
}

static void test_names(void)
{
    for (int e = 0; e < GAP_EFFECT_COUNT; e++)
        CHECK(gap_effect_from_name(gap_effect_name((enum gap_effect)e)) == e);
    for (int o = 0; o < GAP_OBS_COUNT; o++)
        CHECK(gap_observable_from_name(
                  gap_observable_name((enum gap_observable)o)) == o);
    CHECK(gap_effect_from_name("nope") == -1);
    CHECK_STREQ(gap_effect_name(GAP_EFFECT_HEAT_LOSS), "calorimetry_heat_loss");
}

/*
 * The effect registry: every enum gap_effect has a complete entry whose
 * nominal strength is within its own limits and moves the state away
 * from neutral; a DEM effect's state sets the contact parameter of the
 * re-runs it interpolates in, and no other effect's does.
 */
static void test_registry(void)
{
    for (int e = 0; e < GAP_EFFECT_COUNT; e++) {
        const struct gap_effect_desc *f = gap_effect_get((enum gap_effect)e);
        double p[GAP_PARAM_MAX] = {0.0, 0.0};
        char msg[256];
        struct gap_state s, neutral;

        CHECK(f != NULL);
        if (f == NULL)
            continue;
        CHECK(f->name != NULL && f->hint != NULL);
        CHECK(f->state != NULL && f->bounds != NULL);
        CHECK(f->n_params >= 1 && f->n_params <= GAP_PARAM_MAX);
        for (int i = 0; i < f->n_params; i++)
            CHECK(f->param[i] != NULL &&
                  gap_effect_param_index((enum gap_effect)e, f->param[i]) == i);
        CHECK(f->observables != 0 && (f->observables >> GAP_OBS_COUNT) == 0);
        CHECK(f->rerun == GAP_RUN_BASE || f->rerun == GAP_RUN_FRICTION ||
              f->rerun == GAP_RUN_RESTITUTION);
        gap_effect_nominal((enum gap_effect)e, p);
        CHECK(gap_effect_check((enum gap_effect)e, p, msg, sizeof msg) ==
              MS_OK);
        gap_effect_state((enum gap_effect)e, p, &s);
        gap_state_neutral(&neutral);
        CHECK(s.scale != neutral.scale || s.c1_w != 0.0 || s.c3_w != 0.0 ||
              s.pump_w != 0.0 || s.h_w_k != 0.0 || isfinite(s.friction) ||
              isfinite(s.restitution) || s.size_factor != 1.0 ||
              s.active_factor != 1.0 || s.x_lim_um != 0.0 ||
              s.cushion_um != 0.0);
        CHECK(!!isfinite(s.friction) == (f->rerun == GAP_RUN_FRICTION));
        CHECK(!!isfinite(s.restitution) == (f->rerun == GAP_RUN_RESTITUTION));
    }
    CHECK(gap_effect_get(GAP_EFFECT_COUNT) == NULL);
}

/* gap_stop_fn: stop once it has been asked *ctx times (negative: never),
 * counting the calls in calls. */
struct stop_count {
    long after, calls;
};
static int stop_after(void *ctx)
{
    struct stop_count *sc = ctx;

    return sc->after >= 0 && sc->calls++ >= sc->after;
}
static int count_calls(void *ctx)
{
    ((struct stop_count *)ctx)->calls++;
    return 0;
}

/* gap_diagnose_until: a stop that never comes changes nothing; one that
 * comes at any of its checks answers MS_ECANCELLED ("stopped"), and one
 * asked later than the last check lets the report finish. */
static void test_stop(void)
{
    struct gap_set set;
    struct gap_opts o;
    struct gap_plan plan;
    struct gap_report ref, rep;
    struct stop_count sc = {-1, 0};
    char msg[256] = "";

    make_set(GAP_EFFECT_DRIVE_LOSSES, NULL, 0, 7, &set);
    gap_opts_defaults(&o);
    CHECK(gap_plan_make(&set, &o, &plan, msg, sizeof msg) == MS_OK);
    struct ms_result *res = calloc(plan.n_runs, sizeof *res);
    for (size_t r = 0; r < plan.n_runs; r++)
        synth_run(&plan.runs[r].spec, &res[r]);
    CHECK(gap_diagnose(&set, &o, &plan, res, &ref, msg, sizeof msg) == MS_OK);
    CHECK(gap_diagnose_until(&set, &o, &plan, res, count_calls, &sc, &rep, msg,
                             sizeof msg) == MS_OK);
    long n = sc.calls;
    printf("stop: %ld checks in one diagnosis\n", n);
    CHECK(n >= GAP_EFFECT_COUNT + 4); /* each effect, each step at least */
    CHECK(rep.cause == ref.cause && rep.n_causes == ref.n_causes &&
          rep.shrink == ref.shrink && rep.rms_after == ref.rms_after &&
          rep.next.n_questions == ref.next.n_questions);
    gap_report_cleanup(&rep);
    for (long k = 0; k < n; k++) { /* a stop seen at each check */
        struct stop_count st = {k, 0};
        msg[0] = '\0';
        CHECK(gap_diagnose_until(&set, &o, &plan, res, stop_after, &st, &rep,
                                 msg, sizeof msg) == MS_ECANCELLED);
        CHECK(strcmp(msg, "stopped") == 0);
        CHECK(st.calls == k + 1); /* no check after the stop was seen */
    }
    struct stop_count late = {n, 0};
    CHECK(gap_diagnose_until(&set, &o, &plan, res, stop_after, &late, &rep, msg,
                             sizeof msg) == MS_OK);
    CHECK(rep.cause == ref.cause && rep.shrink == ref.shrink);
    gap_report_cleanup(&rep);
    gap_report_cleanup(&ref);
    free(res);
    gap_plan_cleanup(&plan);
    gap_set_cleanup(&set);
}

int main(void)
{
    RUN(test_stop);
    RUN(test_names);
    RUN(test_registry);
    RUN(test_newton_closed_form);
    RUN(test_malformed);
    RUN(test_plan_size);
    RUN(test_replicate_calibration);
    RUN(test_drive_losses);
    RUN(test_heat_loss);
    RUN(test_pump_heat);
    RUN(test_friction);
    RUN(test_damping);
    RUN(test_damping_power_only);
    RUN(test_noise_only);
    RUN(test_scale_factor);
    RUN(test_given_holdout);
    RUN(test_dependence_chambers_time);
    return check_report();
}
