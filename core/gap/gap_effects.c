/*
 * gap_effects.c — the effect library of the gap diagnosis: the registry of
 * effects (what each unmodelled effect does to a gap_state, its
 * parameters, their physical ranges, a nominal strength, its search box
 * and the sentence that names the observable which would show it) and
 * the forward model gap_predict() that turns a state and the DEM
 * quantities of a condition into every observable.
 *
 * Every effect is a few-parameter physical model with a signature:
 *
 *   drive_losses           P_loss(n) = c1 n + c3 n^3, the no-load power
 *                          of the drive (bearings and seals ~ n, windage
 *                          and gears ~ n^3), what a run with empty jars
 *                          measures (net power = loaded - empty: Iasonna
 *                          and Magini, Acta Mater. 44 (1996) 1109).
 *                          Outside the chamber: speed only, no media.
 *                          Adds to mechanical power and (as heat) to the
 *                          coolant; not to collisions.
 *   calorimetry_heat_loss  Newton cooling of the coolant, a lumped
 *                          capacitance (Incropera and DeWitt, Fundamentals
 *                          of Heat and Mass Transfer, §5.1):
 *                          C dT/dt = P_in - h (T - T_amb), C = m_f c_p.
 *                          Flattens T(t) towards the plateau
 *                          T_amb + P_in/h (Emax paper §3.1, Fig. 2);
 *                          Eqs. 10-11 then underestimate P_in, in watts
 *                          more the higher the power. Only heat
 *                          observables.
 *   coolant_pump_heat      constant P_pump into the coolant (pump work and
 *                          circuit): a temperature rise with the mill at
 *                          rest, independent of speed and media.
 *   friction_mismatch      static friction off from calibration: the DEM
 *                          re-run at other mu_s (gap_model.c interpolates);
 *                          the signature depends on filling (issue 5).
 *   powder_damping         restitution lower than calibrated (powder layer):
 *                          DEM re-run at other e; power moves 1-5 %, the
 *                          collision frequency ~10 % (issue 5).
 *   scale_factor           the null model: P and CF times one constant.
 *
 * The closed form for a coolant with constant input P_in and heat-exchange
 * coefficient h, starting at T_0 with ambient T_amb, integrates the ODE
 * above exactly:
 *
 *   T(t) - T_0 = (P_in - h (T_0 - T_amb)) (t / C) f(h t / C),
 *   f(x) = (1 - e^-x) / x   (f -> 1 as h -> 0: the adiabatic line)
 *
 * and Eqs. 10-11 of the Emax paper (with the sign of Eq. 10 corrected,
 * Q = c_p m_f (T_end - T_0), docs/gap.md#the-effect-library) turn a
 * window Delta t of it into
 * P_Q = C (T(Delta t) - T_0) / Delta t = (P_in - h (T_0 - T_amb)) f(h Dt/C).
 *
 * Invariants: the registry has one complete entry per enum gap_effect, in
 * enum order (checked at compile time for the count, by test_gap_method
 * for the content); an effect acts only through the gap_state it writes,
 * so the diagnosis and the virtual lab see the same physics.
 */
#include "gap_int.h"

#include <math.h>
#include <stdio.h>
#include <string.h>

static const char *const obs_names[GAP_OBS_COUNT] = {
    "power_w", "power_heat_w", "temperature_series", "collision_frequency_hz",
    "x50_um",  "psd"};

int gap_observable_is_size(enum gap_observable obs)
{
    return obs == GAP_OBS_X50 || obs == GAP_OBS_PSD;
}

const char *gap_observable_name(enum gap_observable obs)
{
    return (unsigned)obs < GAP_OBS_COUNT ? obs_names[obs] : NULL;
}

int gap_observable_from_name(const char *name)
{
    for (int i = 0; name && i < GAP_OBS_COUNT; i++)
        if (strcmp(name, obs_names[i]) == 0)
            return i;
    return -1;
}

/* ------------------------------------------------------------ registry */

/*
 * Every effect is an entry of the registry below: its names, limits, nominal
 * strength, hint and default observables, the function that maps its
 * parameters onto a gap_state (which gap_predict and the DEM lookups turn
 * into observables) and the function that makes its search box from the
 * set's scales. A new effect is a new enum gap_effect name (gap.h) plus
 * one file gap_effect_<name>.c defining its entry (declared in gap_int.h)
 * and one line in registry[]; the diagnosis and the virtual lab need no
 * change. The effects of issue 5 keep their entries in builtin[] here.
 *
 * Nominal strengths: drive losses of 10 W + 10 W at 1000 rpm (of the order
 * of the net power of one chamber: a no-load power comparable to the net
 * grinding power, assumed, not measured); h = 6 W/K, a time constant
 * C/h of 35 min for 3 kg of water, the flattening within 30 min of Fig. 2;
 * a 15 W pump; friction 0.30 and restitution 0.25 near the ranges of the
 * issue's measurements (0.58 -> 0.25, 0.47 -> 0.30).
 *
 * Search boxes (data-driven, never the truth): up to 3 x the largest
 * measured power in drive losses at 1000 rpm (each term) and in pump
 * heat; h up to 20 C / (duration of the heat measurement), a time
 * constant of 1/20 of the span; friction and restitution within the range
 * every condition's re-runs cover (the DEM is only interpolated); the
 * factor of the null model in [0.02, 50] on a log scale.
 */

static void drive_losses_state(const double *p, struct gap_state *s)
{
    s->c1_w = p[0];
    s->c3_w = p[1];
}

static void drive_losses_bounds(const struct gap_scales *sc,
                                struct gap_bounds *b)
{
    b->hi[0] = 3.0 * sc->p_ref / GAP_N_REF_RPM;
    b->hi[1] =
        3.0 * sc->p_ref / (GAP_N_REF_RPM * GAP_N_REF_RPM * GAP_N_REF_RPM);
}

static void heat_loss_state(const double *p, struct gap_state *s)
{
    s->h_w_k = p[0];
}

static void heat_loss_bounds(const struct gap_scales *sc, struct gap_bounds *b)
{
    b->hi[0] = 20.0 * sc->c_over_t; /* time constant >= 1/20 of the span */
}

static void pump_heat_state(const double *p, struct gap_state *s)
{
    s->pump_w = p[0];
}

static void pump_heat_bounds(const struct gap_scales *sc, struct gap_bounds *b)
{
    b->hi[0] = 3.0 * sc->p_ref;
}

static void friction_state(const double *p, struct gap_state *s)
{
    s->friction = p[0];
}

static void damping_state(const double *p, struct gap_state *s)
{
    s->restitution = p[0];
}

/* DEM effects: the range every condition's re-runs cover. */
static void rerun_bounds(const struct gap_scales *sc, struct gap_bounds *b)
{
    b->lo[0] = sc->rerun_lo;
    b->hi[0] = sc->rerun_hi > sc->rerun_lo ? sc->rerun_hi : sc->rerun_lo;
}

static void scale_factor_state(const double *p, struct gap_state *s)
{
    s->scale = p[0];
}

static void scale_factor_bounds(const struct gap_scales *sc,
                                struct gap_bounds *b)
{
    (void)sc;
    b->lo[0] = 0.02;
    b->hi[0] = 50.0;
    b->logscale[0] = 1;
}

static const struct gap_effect_desc builtin[] = {
    [GAP_EFFECT_DRIVE_LOSSES] =
        {.name = "drive_losses",
         .location = GAP_LOC_OUTSIDE,
         .n_params = 2,
         .param = {"c1_w_per_rpm", "c3_w_per_rpm3"},
         .lo = {0.0, 0.0},
         .hi = {INFINITY, INFINITY},
         .nominal = {0.01, 1e-8},
         .hint = "mechanical or heat-derived power over several speeds and "
                 "fillings would show it (a run with empty jars shows it "
                 "directly)",
         .observables = 1u << GAP_OBS_POWER,
         .rerun = GAP_RUN_BASE,
         .state = drive_losses_state,
         .bounds = drive_losses_bounds},
    [GAP_EFFECT_HEAT_LOSS] =
        {.name = "calorimetry_heat_loss",
         .location = GAP_LOC_MEASUREMENT,
         .n_params = 1,
         .param = {"h_w_per_k"},
         .hi = {INFINITY},
         .nominal = {6.0},
         .hint = "a temperature_series long enough to bend towards its "
                 "plateau would show it",
         .observables = 1u << GAP_OBS_TEMPERATURE,
         .rerun = GAP_RUN_BASE,
         .state = heat_loss_state,
         .bounds = heat_loss_bounds},
    [GAP_EFFECT_PUMP_HEAT] =
        {.name = "coolant_pump_heat",
         .location = GAP_LOC_MEASUREMENT,
         .n_params = 1,
         .param = {"pump_w"},
         .hi = {INFINITY},
         .nominal = {15.0},
         .hint = "a temperature_series or power_heat_w over several speeds "
                 "(or with the mill at rest) would show it",
         .observables = 1u << GAP_OBS_TEMPERATURE,
         .rerun = GAP_RUN_BASE,
         .state = pump_heat_state,
         .bounds = pump_heat_bounds},
    [GAP_EFFECT_FRICTION] =
        {.name = "friction_mismatch",
         .location = GAP_LOC_INSIDE,
         .n_params = 1,
         .param = {"static_friction"},
         .hi = {10.0},
         .lo_open = 1,
         .nominal = {0.30},
         .hint = "power at low filling (0.1-0.2) and collision_frequency_hz "
                 "would show it",
         .observables = 1u << GAP_OBS_POWER,
         .rerun = GAP_RUN_FRICTION,
         .state = friction_state,
         .bounds = rerun_bounds},
    [GAP_EFFECT_DAMPING] =
        {.name = "powder_damping",
         .location = GAP_LOC_INSIDE,
         .n_params = 1,
         .param = {"restitution"},
         .lo = {0.01},
         .hi = {1.0},
         .nominal = {0.25},
         .hint = "collision_frequency_hz (an impact or acoustic sensor) "
                 "would show it; power barely moves",
         .observables = (1u << GAP_OBS_POWER) | (1u << GAP_OBS_COLLISION_FREQ),
         .rerun = GAP_RUN_RESTITUTION,
         .state = damping_state,
         .bounds = rerun_bounds},
    [GAP_EFFECT_SCALE_FACTOR] = {.name = "scale_factor",
                                 .location = GAP_LOC_NONE,
                                 .n_params = 1,
                                 .param = {"factor"},
                                 .hi = {INFINITY},
                                 .lo_open = 1,
                                 .nominal = {1.3},
                                 .hint = "it is the null model",
                                 .observables = 1u << GAP_OBS_POWER,
                                 .rerun = GAP_RUN_BASE,
                                 .state = scale_factor_state,
                                 .bounds = scale_factor_bounds},
};

/* The registry: one line per effect, in enum order. An effect in a file
 * of its own (gap_effect_*.c) is its entry there plus its line here. */
static const struct gap_effect_desc *const registry[] = {
    [GAP_EFFECT_DRIVE_LOSSES] = &builtin[GAP_EFFECT_DRIVE_LOSSES],
    [GAP_EFFECT_HEAT_LOSS] = &builtin[GAP_EFFECT_HEAT_LOSS],
    [GAP_EFFECT_PUMP_HEAT] = &builtin[GAP_EFFECT_PUMP_HEAT],
    [GAP_EFFECT_FRICTION] = &builtin[GAP_EFFECT_FRICTION],
    [GAP_EFFECT_DAMPING] = &builtin[GAP_EFFECT_DAMPING],
    [GAP_EFFECT_SCALE_FACTOR] = &builtin[GAP_EFFECT_SCALE_FACTOR],
    [GAP_EFFECT_GRINDING_LIMIT] = &gap_effect_grinding_limit,
    [GAP_EFFECT_SIZING_OFFSET] = &gap_effect_sizing_offset,
    [GAP_EFFECT_CAPTURE_MISMATCH] = &gap_effect_capture_mismatch,
    [GAP_EFFECT_LAYER_CUSHIONING] = &gap_effect_layer_cushioning,
};

_Static_assert(sizeof registry / sizeof registry[0] == GAP_EFFECT_COUNT,
               "one registry entry per enum gap_effect");

#define effects(e) (*registry[e])

const struct gap_effect_desc *gap_effect_get(enum gap_effect e)
{
    return (unsigned)e < GAP_EFFECT_COUNT ? registry[e] : NULL;
}

int gap_effect_applies(const struct gap_set *set, enum gap_effect e)
{
    unsigned have = 0;

    if ((unsigned)e >= GAP_EFFECT_COUNT)
        return 0;
    if (registry[e]->needs == 0)
        return 1;
    for (size_t i = 0; i < set->n; i++)
        have |= 1u << set->m[i].observable;
    return (have & registry[e]->needs) != 0;
}

static const char *const loc_names[] = {
    "none", "outside_chamber", "inside_chamber", "measurement", "material"};

const char *gap_effect_name(enum gap_effect e)
{
    return (unsigned)e < GAP_EFFECT_COUNT ? effects(e).name : NULL;
}

int gap_effect_from_name(const char *name)
{
    for (int i = 0; name && i < GAP_EFFECT_COUNT; i++)
        if (strcmp(name, effects(i).name) == 0)
            return i;
    return -1;
}

const char *gap_location_name(enum gap_location loc)
{
    return (unsigned)loc <= GAP_LOC_MATERIAL ? loc_names[loc] : NULL;
}

enum gap_location gap_effect_location(enum gap_effect e)
{
    return effects(e).location;
}

int gap_effect_n_params(enum gap_effect e)
{
    return effects(e).n_params;
}

const char *gap_effect_param_name(enum gap_effect e, int i)
{
    return i >= 0 && i < effects(e).n_params ? effects(e).param[i] : NULL;
}

int gap_effect_param_index(enum gap_effect e, const char *name)
{
    for (int i = 0; name && i < effects(e).n_params; i++)
        if (strcmp(name, effects(e).param[i]) == 0)
            return i;
    return -1;
}

void gap_effect_nominal(enum gap_effect e, double *params)
{
    for (int i = 0; i < effects(e).n_params; i++)
        params[i] = effects(e).nominal[i];
}

ms_err gap_effect_check(enum gap_effect e, const double *params, char *msg,
                        size_t msglen)
{
    const struct gap_effect_desc *f = registry[e];

    for (int i = 0; i < f->n_params; i++) {
        double x = params[i];
        if (!isfinite(x) || x < f->lo[i] || x > f->hi[i] ||
            (f->lo_open && x <= f->lo[i])) {
            snprintf(msg, msglen, "%s: %s must be in %s%g, %g]", f->name,
                     f->param[i], f->lo_open ? "(" : "[", f->lo[i], f->hi[i]);
            return MS_EINVAL;
        }
    }
    return MS_OK;
}

void gap_state_neutral(struct gap_state *s)
{
    *s = (struct gap_state){.scale = 1.0,
                            .c1_w = 0.0,
                            .c3_w = 0.0,
                            .pump_w = 0.0,
                            .h_w_k = 0.0,
                            .friction = NAN,
                            .restitution = NAN,
                            .size_factor = 1.0,
                            .active_factor = 1.0,
                            .x_lim_um = 0.0,
                            .cushion_um = 0.0};
}

void gap_effect_state(enum gap_effect e, const double *p, struct gap_state *s)
{
    gap_state_neutral(s);
    if ((unsigned)e < GAP_EFFECT_COUNT)
        effects(e).state(p, s);
}

double gap_coolant_heat_capacity(const struct gap_measurement *m)
{
    return m->coolant_mass_kg * m->coolant_cp_j_kg_k;
}

double gap_ambient_c(const struct gap_measurement *m)
{
    if (isfinite(m->ambient_c))
        return m->ambient_c;
    if (m->observable == GAP_OBS_TEMPERATURE && m->n_points > 0)
        return m->temperature_c[0];
    return isfinite(m->start_c) ? m->start_c : 20.0;
}

/* f(x) = (1 - e^-x) / x, accurate near 0 (expm1). */
static double flatten(double x)
{
    return x > 1e-12 ? -expm1(-x) / x : 1.0 - 0.5 * x;
}

void gap_predict(const struct gap_measurement *m, const struct gap_dem *d,
                 const struct gap_state *s, double *out_value,
                 double *out_series, double *out_sim_share)
{
    double n = m->spec.speed_rpm;
    double chamber = s->scale * (double)m->chambers * d->p_drive;
    double loss = s->c1_w * n + s->c3_w * n * n * n; /* drive losses */
    double v = 0.0, share = 1.0;

    switch (m->observable) {
    case GAP_OBS_POWER:
        v = chamber + loss;
        share = chamber / v;
        break;
    case GAP_OBS_COLLISION_FREQ:
        v = s->scale * d->cf;
        break;
    case GAP_OBS_POWER_HEAT: {
        /* Eqs. 10-11 applied to the Newton-cooled coolant (file top). */
        double c = gap_coolant_heat_capacity(m);
        double p_in = chamber + loss + s->pump_w;
        double t0 = isfinite(m->start_c) ? m->start_c : gap_ambient_c(m);
        double drive = p_in - s->h_w_k * (t0 - gap_ambient_c(m));
        v = drive * flatten(s->h_w_k * m->window_s / c);
        share = chamber / p_in;
        break;
    }
    case GAP_OBS_TEMPERATURE: {
        double c = gap_coolant_heat_capacity(m);
        double p_in = chamber + loss + s->pump_w;
        double t_first = m->temperature_c[0];
        double drive = p_in - s->h_w_k * (t_first - gap_ambient_c(m));
        for (size_t i = 0; i < m->n_points; i++) {
            double dt = m->t_s[i] - m->t_s[0];
            out_series[i] =
                t_first + drive * dt / c * flatten(s->h_w_k * dt / c);
        }
        v = p_in;
        share = chamber / p_in;
        break;
    }
    case GAP_OBS_X50:
    case GAP_OBS_PSD: /* the kinetics: gap_size.c */
    case GAP_OBS_COUNT:
        break;
    }
    *out_value = v;
    if (out_sim_share)
        *out_sim_share = isfinite(share) ? share : 1.0;
}

int gap_series_point_used(const struct gap_measurement *m, size_t i)
{
    double rise = m->temperature_c[i] - m->temperature_c[0];
    return i > 0 && rise >= GAP_RISE_MIN_SIGMA * sqrt(2.0) * m->sigma_c;
}

/* SplitMix64 (Steele, Lea, Flood 2014): a full-period 64-bit stream. */
void gap_rng_seed(struct gap_rng *r, uint64_t seed)
{
    r->s = seed ^ 0x6a09e667f3bcc909ULL;
}

static uint64_t rng_next(struct gap_rng *r)
{
    uint64_t z = (r->s += 0x9e3779b97f4a7c15ULL);
    z = (z ^ (z >> 30)) * 0xbf58476d1ce4e5b9ULL;
    z = (z ^ (z >> 27)) * 0x94d049bb133111ebULL;
    return z ^ (z >> 31);
}

double gap_rng_uniform(struct gap_rng *r)
{
    return ((double)(rng_next(r) >> 11) + 0.5) * 0x1.0p-53;
}

double gap_rng_normal(struct gap_rng *r)
{
    double u1 = gap_rng_uniform(r), u2 = gap_rng_uniform(r);
    return sqrt(-2.0 * log(u1)) * cos(2.0 * 3.14159265358979323846 * u2);
}

static int same(double a, double b)
{
    return (isnan(a) && isnan(b)) || a == b;
}

int gap_spec_equal(const struct ms_spec *a, const struct ms_spec *b)
{
    return strcmp(a->mill, b->mill) == 0 && same(a->speed_rpm, b->speed_rpm) &&
           same(a->media_diameter_mm, b->media_diameter_mm) &&
           same(a->filling_ratio, b->filling_ratio) &&
           a->media_count == b->media_count &&
           same(a->speed_ratio, b->speed_ratio) &&
           same(a->sun_radius_mm, b->sun_radius_mm) &&
           a->chamber.shape == b->chamber.shape &&
           same(a->chamber.volume_ml, b->chamber.volume_ml) &&
           same(a->chamber.diameter_mm, b->chamber.diameter_mm) &&
           same(a->chamber.length_mm, b->chamber.length_mm) &&
           same(a->chamber.width_mm, b->chamber.width_mm) &&
           same(a->chamber.depth_mm, b->chamber.depth_mm) &&
           same(a->chamber.mass_kg, b->chamber.mass_kg) &&
           same(a->gravity_m_s2[0], b->gravity_m_s2[0]) &&
           same(a->gravity_m_s2[1], b->gravity_m_s2[1]) &&
           same(a->gravity_m_s2[2], b->gravity_m_s2[2]) &&
           same(a->material.density_kg_m3, b->material.density_kg_m3) &&
           same(a->material.shear_modulus_pa, b->material.shear_modulus_pa) &&
           same(a->material.poisson_ratio, b->material.poisson_ratio) &&
           same(a->contact.restitution, b->contact.restitution) &&
           same(a->contact.static_friction, b->contact.static_friction) &&
           same(a->contact.rolling_friction, b->contact.rolling_friction) &&
           same(a->time.settle_s, b->time.settle_s) &&
           same(a->time.warmup_s, b->time.warmup_s) &&
           same(a->time.measure_s, b->time.measure_s) &&
           same(a->time.timestep_fraction, b->time.timestep_fraction) &&
           a->seed == b->seed;
}
