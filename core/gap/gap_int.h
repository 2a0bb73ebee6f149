/*
 * gap_int.h — internals of the gap diagnosis shared by its files (private
 * to core/, not installed):
 *
 *   gap_plan.c      the experiment set and the plan of DEM runs
 *   gap_effects.c   the effect registry: every effect's model, parameters,
 *                   limits, nominal strength and search box; the
 *                   observables' forward model (gap_predict)
 *   gap_model.c     the DEM counterparts of a plan's conditions, the
 *                   residuals of a measurement under an effect, the
 *                   smoothing of re-run signatures, the effect fits
 *   gap_diagnose.c  the method: gap, where, candidates on folds,
 *                   identifiability, cause, shrink, report
 *   gap_combo.c     combinations of effects: their state, search box,
 *                   joint fit, covariance and residual Jacobian
 *   gap_select.c    the compound cause: forward selection on held-out
 *                   chi^2, the parameters' correlations, the exclusions
 *   gap_next.c      next experiments: the open questions, their
 *                   separations, the greedy choice of measurements
 *   gap_next_cand.c the candidate measurements of gap_next.c and the DEM
 *                   trend at conditions the plan has no runs for
 *   gap_vlab.c      the virtual lab (sets made from DEM + effects)
 *   gap_size.c      the size observables (x50_um, psd): the DEM spectra
 *                   of a condition, the kinetics of core/grind under a
 *                   state, their residuals, the set's material
 *   gap_effect_*.c  one effect each (its registry entry), registered in
 *                   the table of gap_effects.c by one line
 *   stats.c         chi-square survival and quantile, weighted least
 *                   squares, small matrix inverse
 *
 * The one place where an effect's physics lives is its entry in the
 * registry (gap_effects.c) and gap_predict(): the diagnosis fits them,
 * the virtual lab uses them to make the hidden reality, so both sides
 * share the same equations. Nothing outside gap_effects.c switches over
 * the effects; the diagnosis names one effect only, the null model
 * (GAP_EFFECT_SCALE_FACTOR), which is a part of the method.
 *
 * The steps of a diagnosis share one working record (struct gap_work,
 * below): gap_diagnose.c fills it step by step, gap_select.c and
 * gap_next.c read what the steps before them wrote.
 */
#ifndef MILLSIM_GAP_INT_H
#define MILLSIM_GAP_INT_H

#include "millsim/gap/gap.h"

/* Reference speed of the drive-loss polynomial (rpm). */
#define GAP_N_REF_RPM 1000.0

/* Thresholds of the method (gap_diagnose.c, DESIGN 5-6), shared with the
 * next-experiment search, which asks when they would be reached. */
/* identifiable: a 4-sigma difference from the null model */
#define GAP_LAMBDA_MIN 16.0
/* held-out chi^2 an effect must gain */
#define GAP_CAUSE_DCHI2 9.0
/* score = held-out RMS x (1 + GAP_PENALTY x parameters) */
#define GAP_PENALTY 0.05

/* DEM quantities of one condition, one chamber. */
struct gap_dem {
    double p_drive;    /* W */
    double p_drive_se; /* W */
    double cf;         /* 1/s */
    double cf_se;      /* 1/s */
};

/*
 * What a candidate adds to the DEM. Neutral: scale 1, everything else 0.
 * friction / restitution are NAN unless the effect re-runs the DEM.
 */
struct gap_state {
    double scale;  /* null model: multiplies the DEM's power and CF */
    double c1_w;   /* drive losses, W per rpm */
    double c3_w;   /* drive losses, W per rpm^3 */
    double pump_w; /* heat put into the coolant by its circuit */
    double h_w_k;  /* Newton heat-exchange coefficient of the coolant */
    double friction;
    double restitution;
    /* size observables (gap_size.c); neutral 1, 1, 0 */
    double size_factor;   /* sizing_offset: sizes read = true x this */
    double active_factor; /* capture_mismatch: m_A x this */
    double x_lim_um;      /* grinding_limit: S_i cut off below it; 0 none */
    double cushion_um;    /* layer_cushioning: L_c of eta; 0 none */
};

void gap_state_neutral(struct gap_state *s);

/* Map an effect's parameters (gap.h units) onto a state: the neutral
 * state, then the effect's own fields (its registry entry). */
void gap_effect_state(enum gap_effect e, const double *params,
                      struct gap_state *s);

/* ------------------------------------------------------ effect registry */

/* Data-driven scales of a set from which an effect's search box is made
 * (gap_effect_bounds); never the truth. */
struct gap_scales {
    double p_ref;    /* W: largest heating or mechanical power, or 100 */
    double c_over_t; /* W/K: largest coolant C over a heat measurement's
                      * duration, or 1 */
    /* DEM effects: the range of their contact parameter that every
     * condition's re-runs cover (NAN for the others). */
    double rerun_lo, rerun_hi;
    int n_size; /* size measurements (x50_um, psd) in the set */
    double size_min_um, size_max_um; /* of the measured sizes and x50s */
};

/* A search box: parameter k in [lo[k], hi[k]], searched on a log scale
 * where logscale[k]. */
struct gap_bounds {
    int n;
    double lo[GAP_PARAM_MAX], hi[GAP_PARAM_MAX];
    int logscale[GAP_PARAM_MAX];
};

/*
 * One effect of the library. Adding an effect is one entry in the
 * registry of gap_effects.c (and its name in enum gap_effect): the
 * diagnosis and the virtual lab ask only this, the CLI, the codec and the
 * daemon only the public gap_effect_* functions that read it.
 */
struct gap_effect_desc {
    const char *name; /* JSON name */
    enum gap_location location;
    int n_params;                     /* 1 .. GAP_PARAM_MAX */
    const char *param[GAP_PARAM_MAX]; /* JSON keys, with units */
    /* Physical limits of the parameters (gap_effect_check): lo <= x <= hi,
     * lo < x when lo_open. */
    double lo[GAP_PARAM_MAX], hi[GAP_PARAM_MAX];
    int lo_open;
    /* A plausible strength: the virtual lab's default and the strength at
     * which identifiability is judged. */
    double nominal[GAP_PARAM_MAX];
    const char *hint;     /* the observable that would show it */
    unsigned observables; /* virtual lab's default, 1 << gap_observable */
    /* DEM effects: the re-runs of the plan they interpolate in
     * (GAP_RUN_FRICTION, GAP_RUN_RESTITUTION); GAP_RUN_BASE otherwise. */
    enum gap_run_kind rerun;
    /* Observables the set must have one of for the effect to be a
     * candidate at all (1 << gap_observable; 0: always). An effect that
     * does not apply leaves no trace in the report. */
    unsigned needs;
    /* The effect's fields of a state that arrives neutral. */
    void (*state)(const double *params, struct gap_state *s);
    /* The search box from the set's scales; b arrives zeroed with b->n
     * set. */
    void (*bounds)(const struct gap_scales *sc, struct gap_bounds *b);
};

/* The registry entry of e; NULL when out of range. */
const struct gap_effect_desc *gap_effect_get(enum gap_effect e);

/* 1 when e is a candidate for *set (its registry entry's needs). */
int gap_effect_applies(const struct gap_set *set, enum gap_effect e);

/* The effects that live in files of their own (gap_effect_*.c): each
 * file defines its entry, the registry in gap_effects.c lists it. */
extern const struct gap_effect_desc gap_effect_grinding_limit;
extern const struct gap_effect_desc gap_effect_sizing_offset;
extern const struct gap_effect_desc gap_effect_capture_mismatch;
extern const struct gap_effect_desc gap_effect_layer_cushioning;

/* ------------------------------------------------------ forward model */

/* Heat capacity of the coolant, J/K. */
double gap_coolant_heat_capacity(const struct gap_measurement *m);

/* Ambient of a series or heat-power measurement (first reading or start
 * temperature when not given). */
double gap_ambient_c(const struct gap_measurement *m);

/*
 * The observable that state *s predicts for measurement *m from the DEM
 * quantities *d of its condition. Scalar observables: *out_value. Series:
 * out_series[i] for every point (out_series[0] = the first reading);
 * *out_value then gets the heat input P_in. *out_sim_share gets the
 * fraction of the predicted value that comes from the DEM (for the
 * simulation's share of the uncertainty); may be NULL.
 */
void gap_predict(const struct gap_measurement *m, const struct gap_dem *d,
                 const struct gap_state *s, double *out_value,
                 double *out_series, double *out_sim_share);

/* Points of a series whose measured rise stands out of the noise (the
 * same selection for every candidate): rise >= GAP_RISE_MIN_SIGMA x the
 * noise of a difference of two readings. */
#define GAP_RISE_MIN_SIGMA 5.0
int gap_series_point_used(const struct gap_measurement *m, size_t i);

/* SplitMix64 stream for the virtual lab (deterministic across platforms). */
struct gap_rng {
    uint64_t s;
};
void gap_rng_seed(struct gap_rng *r, uint64_t seed);
double gap_rng_uniform(struct gap_rng *r); /* (0, 1) */
double gap_rng_normal(struct gap_rng *r);  /* N(0, 1), Box-Muller */

/* Field-by-field equality of two resolved specs (NAN == NAN). */
int gap_spec_equal(const struct ms_spec *a, const struct ms_spec *b);

/* ---------------------------------------------- conditions (gap_model.c) */

#define GAP_AXIS_MAX (GAP_GRID_MAX + 1)

/* One DEM parameter axis of a condition: values sorted, ln P, ln CF. */
struct gap_axis {
    int n;
    double x[GAP_AXIS_MAX], lp[GAP_AXIS_MAX], lcf[GAP_AXIS_MAX];
    double sp[GAP_AXIS_MAX], scf[GAP_AXIS_MAX]; /* relative standard errors */
    double lev[2]; /* smoothing leverage p / conditions (power, CF), or 1 */
};

/* The replicates of one planned point (baseline or re-run value). */
struct gap_pt {
    enum gap_run_kind kind;
    double value;
    int n;                 /* replicates */
    double sum_l[2];       /* sum of ln P, ln CF */
    double sum_s2[2];      /* sum of squared relative batch-means errors */
    double mean[2], se[2]; /* log mean, calibrated relative error */
};

#define GAP_PTS_MAX (1 + 2 * GAP_GRID_MAX)

/* The DEM side of one condition of the plan. */
struct gap_cond {
    double n_rpm, d_mm, phi;
    struct gap_dem base;
    double p_se_rel, cf_se_rel; /* of the baseline mean, calibrated */
    int n_pts;
    struct gap_pt pts[GAP_PTS_MAX];
    double base_mu, base_e; /* the baseline's friction, restitution */
    struct gap_axis fric, rest;
    /* Size observables: the baseline's per-class spectra (mean of its
     * replicates) as core/grind takes them; has_mill 0 when not loaded. */
    int has_mill;
    struct grind_mill mill;
    double mill_t_s; /* the summed measured windows of those replicates */
    /* The kinetics at the condition's grinding times for the last few
     * (active_factor, x_lim_um) asked (gap_size.c); NULL: none. Owned by
     * the diagnosis (gap_size_cache_free), shared by copies of the
     * condition. */
    struct gap_size_cache *size_cache;
};

/* Free the caches of conds[0..nc) (NULL-safe). */
void gap_size_cache_free(struct gap_cond *conds, size_t nc);

/*
 * Fill conds[plan->n_conditions] (zeroed by the caller) from the results
 * of the plan's runs: every point the geometric mean of its replicates,
 * the batch-means errors calibrated by the replicates' spread (kappa[2],
 * power and CF, >= 1). MS_EINVAL with a message for an unusable result.
 */
ms_err gap_conds_load(const struct gap_plan *plan, const struct ms_result *res,
                      const struct gap_opts *o, struct gap_cond *conds,
                      double *kappa, char *msg, size_t msglen);

/* Smooth the re-run signatures of the friction (which 0) or restitution
 * (which 1) axis across the conditions; 1 when some were smoothed. */
int gap_smooth_axis(struct gap_cond *conds, size_t nc, int which);

/* The axis of c that re-runs of kind k fill (NULL for GAP_RUN_BASE). */
const struct gap_axis *gap_cond_axis(const struct gap_cond *c,
                                     enum gap_run_kind k);

/* The DEM quantities of condition c under state s: the baseline, or ln P
 * and ln CF interpolated along the axis s re-runs. */
void gap_cond_dem(const struct gap_cond *c, const struct gap_state *s,
                  struct gap_dem *d);

/* --------------------------------------- size observables (gap_size.c) */

struct gap_mres; /* below */

/* 1 when the set has a size measurement. */
int gap_set_has_size(const struct gap_set *set);

/* The baseline spectra of every condition with a size measurement into
 * conds[].mill (mean over the baseline replicates). MS_EINVAL + message
 * when a result has no per-class spectrum. */
ms_err gap_size_conds(const struct gap_set *set, const struct gap_plan *plan,
                      const struct ms_result *res, struct gap_cond *conds,
                      char *msg, size_t msglen);

/*
 * The model of size measurement *m under state s with the set's powder
 * at condition *cd: passing at each of its sizes into q (psd; may be NULL)
 * and the x50 the instrument would read into *x50_um. 0, or -1 when the
 * kinetics fail (no mill, no breakage).
 */
int gap_size_model(const struct gap_set *set, const struct gap_cond *cd,
                   const struct gap_measurement *m, const struct gap_state *s,
                   double *q, double *x50_um);

/* The size measurements' curves of d->rep.per (gap.h): the raw DEM and
 * the compound cause of d->rep.causes; needs the size caches of d->conds
 * (gap_size_curves.c). */
struct gap_work;
void gap_size_curves(struct gap_work *d);

/* The DEM's error modes of a condition's size rows: [0] the level (all
 * rates 1 + delta), [1..R] the spread of its R baseline replicates'
 * kinetics (gap_shape.c; none with R = 1). */
#define GAP_MODES (1 + GAP_REPLICATES_MAX)

/*
 * The rows of size measurement *m under state s at *cd before whitening:
 * residual e[k] (measured - model), the measurement's variance d[k] and
 * the DEM's modes u[k GAP_MODES + j] (the model's change under mode j, 0
 * without it; gap_white.c whitens them per condition); *r its level
 * fields. Returns the number of rows (at most GAP_PSD_MAX).
 */
struct gap_mres;
size_t gap_size_rows(const struct gap_set *set, const struct gap_cond *cd,
                     const struct gap_measurement *m, const struct gap_state *s,
                     double *e, double *d, double *u, struct gap_mres *r);

/*
 * The shape modes of R >= 2 replicate predictions v[r n + j] of n rows
 * (gap_shape.c top): u[j GAP_REPLICATES_MAX + r] = (v_rj - mean_j) /
 * sqrt(R (R - 1)), so that sum_r u_r u_r^T is the sample covariance of
 * the mean prediction, S / R. Rows with a non-finite value get 0.
 */
void gap_shape_modes(size_t n, int R, const double *v, double *u);

/* *m made noise-free by state s at cd (keeping its sigmas). */
void gap_size_pseudo(const struct gap_set *set, const struct gap_cond *cd,
                     const struct gap_state *s, struct gap_measurement *m);

/*
 * The material of the set's powder: given (report material 1), or fitted
 * to the size measurements with mask[i] set on the raw DEM (grind_fit_run,
 * report material 2), written into set->powder.breakage. MS_EINVAL +
 * message when it cannot be fitted.
 */
ms_err gap_size_material(struct gap_set *set, const struct gap_cond *conds,
                         const size_t *mc, const unsigned char *mask,
                         struct gap_report *rep, char *msg, size_t msglen);

/*
 * Whether a fitted material absorbs state s: the chi^2 by which the
 * material refitted (grind_fit_run, neutral kinetics) to the size data
 * made noise-free under s misses them, with the set's sigmas (a
 * noncentrality like gap_separation's). INFINITY when the set has no
 * size data to refit, NAN on failure.
 */
struct gap_ctx;
double gap_size_material_absorbs(const struct gap_ctx *c,
                                 const struct gap_state *s);

/* -------------------------------------------- residuals (gap_model.c) */

/* What the residuals of a set are computed against. */
struct gap_ctx {
    const struct gap_set *set;
    const struct gap_cond *conds;
    const size_t *mc; /* condition of each measurement */
    double *pred;     /* series scratch, GAP_SERIES_MAX */
    double *z;        /* residual scratch, 2 GAP_SERIES_MAX + 2 */
    /* The size rows whitened together (gap_white.c): the measurements
     * with wmask[j] set (NULL: all), and a measurement at or above wcut
     * (0: none) only with those below it (an addition to the set alone). */
    const unsigned char *wmask;
    size_t wcut;
};

/* One measurement's gap under a state. floor2: the expected error_log^2
 * of a correct model, from the stated uncertainties alone (scalars
 * sigma_log^2; a series the mean of its readings' variances plus the
 * simulation's share). */
struct gap_mres {
    double level, sigma_log, error_log, simulated, measured;
    double floor2;
    size_t nz;
};

/*
 * Standardised residuals of measurement i under state s into z (level
 * first, then the shape of a series: z[1..] = (r_j - level) / sigma_j in
 * the order of the used readings). Returns the number written.
 */
size_t gap_meas_resid(const struct gap_ctx *c, size_t i,
                      const struct gap_state *s, double *z, struct gap_mres *r);

/* ------------------------------ the DEM's mode whitened (gap_white.c) */

/* The sequential whitening of rows of covariance D + U U^T (U n modes
 * wide): the mean and covariance of the modes' coefficients given the
 * rows so far. */
struct gap_white {
    int n;   /* modes a row may carry */
    int act; /* modes 0..act) some row so far has carried (the others are
              * still at mean 0, covariance I, and cost nothing) */
    double m[GAP_MODES], p[GAP_MODES][GAP_MODES];
};

/* Before the first row, n <= GAP_MODES modes: mean 0, covariance I. */
void gap_white_init(struct gap_white *w, int n);

/* Row of residual r, variance d and modes h[0..n): its whitened value
 * (the innovation over its sd), the state updated. */
double gap_white_step(struct gap_white *w, double r, double d, const double *h);

/* The symmetric whitening of n rows into z (Sherman-Morrison, gap_white.c
 * top); returns |z|^2 = r^T (D + u u^T)^-1 r. */
double gap_white_sym(size_t n, const double *r, const double *d,
                     const double *u, double *z);

/* gap_meas_resid of size measurement i: its rows whitened given the
 * earlier rows of its condition in c->wmask (gap_white.c top). */
size_t gap_white_resid(const struct gap_ctx *c, size_t i,
                       const struct gap_state *s, double *z,
                       struct gap_mres *r);

/* ------------------------------------------------- fits (gap_model.c) */

/* Data-driven search box of effect e on this set and its conditions. */
void gap_effect_bounds(const struct gap_set *set, const struct gap_cond *conds,
                       size_t nc, enum gap_effect e, struct gap_bounds *b);

/* 1 when some parameter's box is empty (no re-runs to interpolate in). */
int gap_bounds_empty(const struct gap_bounds *b);

struct gap_fit {
    double p[GAP_PARAM_MAX], se[GAP_PARAM_MAX]; /* se NAN: not determined */
    double chi2;
};

/* Fit effect e in box *b to the measurements with mask[i] set (least
 * chi^2; standard errors from the Jacobian). */
void gap_fit_effect(const struct gap_ctx *c, enum gap_effect e,
                    const struct gap_bounds *b, const unsigned char *mask,
                    struct gap_fit *out);

/* ------------------------------------ combinations (gap_combo.c) */

/* The joint search box of a combination: the members' boxes in order,
 * member k's parameters from off[k]. */
struct gap_cbounds {
    int n;
    double lo[GAP_COMBO_PARAMS], hi[GAP_COMBO_PARAMS];
    int logscale[GAP_COMBO_PARAMS];
    int off[GAP_COMBO_MAX];
};

/* Fit of a combination: parameters (gap.h units, concatenated), standard
 * errors (NAN: not determined), covariance (row-major n x n, NAN when
 * singular), chi^2 at the minimum. */
struct gap_cfit {
    double p[GAP_COMBO_PARAMS], se[GAP_COMBO_PARAMS];
    double cov[GAP_COMBO_PARAMS * GAP_COMBO_PARAMS];
    double chi2;
};

/* The neutral state, then every member's fields (they are disjoint). */
void gap_combo_state(const struct gap_combo *k, const double *p,
                     struct gap_state *s);

/* 1 when e may join k: not in it yet, and no second DEM effect (the plan
 * re-runs one contact parameter at a time, never two jointly). */
int gap_combo_compatible(const struct gap_combo *k, enum gap_effect e);

/* The joint box; returns 1 when some member's box is empty. */
int gap_combo_bounds(const struct gap_set *set, const struct gap_cond *conds,
                     size_t nc, const struct gap_combo *k,
                     struct gap_cbounds *b);

/*
 * Least chi^2 of k over the measurements with mask[i] set. A single
 * effect is gap_fit_effect() exactly; a combination starts at start[]
 * (NULL: the box centre), scans each parameter on a grid in turn, twice,
 * then refines with a compass search. Standard errors and covariance from
 * the Jacobian (gap_combo_cov).
 */
void gap_combo_fit(const struct gap_ctx *c, const struct gap_combo *k,
                   const struct gap_cbounds *b, const unsigned char *mask,
                   const double *start, struct gap_cfit *out);

/* Standardised residual rows of measurement i under k at p into z, and
 * their derivatives with respect to the parameters on the unit box
 * (central differences) into g (row-major, rows x b->n). Returns the
 * rows. */
size_t gap_combo_rows(const struct gap_ctx *c, const struct gap_combo *k,
                      const struct gap_cbounds *b, const double *p, size_t i,
                      double *z, double *g);

/* ------------------------------------------- the working record */

struct gap_fold {
    unsigned char *train, *test;
};

#define GAP_FOLDS_MAX (2 * GAP_MEAS_MAX)

/* One diagnosis as it is computed (gap_diagnose.c owns and fills it). */
struct gap_work {
    const struct gap_set *set;
    const struct gap_plan *plan;
    const struct gap_opts *opts;
    size_t n;               /* measurements */
    struct gap_cond *conds; /* plan->n_conditions */
    struct gap_ctx c;       /* residuals against conds */
    struct gap_state neutral;
    unsigned char *all;  /* mask: every measurement */
    double *raw_err;     /* error_log of the raw DEM, per measurement */
    double *hb;          /* sum over folds of raw_err^2 where held out */
    int *hcount;         /* folds that hold each measurement out */
    double *cand_after;  /* [effect * n + i]: held-out error_log^2, summed */
    double *cause_after; /* [i]: the same for the compound cause */
    struct gap_fold folds[GAP_FOLDS_MAX];
    int nf, given;
    double raw_hchi2;   /* held-out chi^2 of the raw DEM */
    double cause_hchi2; /* that of the compound cause (gap_select.c) */
    struct gap_report rep;
    gap_stop_fn stop; /* the caller's stop request (NULL: none) */
    void *stop_ctx;
    int stopped; /* stop answered nonzero: every step from then fails */
};

/* 1 once the caller asked to stop (latched): a step that sees it gives up
 * as if out of memory, and gap_diagnose_until answers MS_ECANCELLED. */
static inline int gap_work_stopped(struct gap_work *w)
{
    if (!w->stopped && w->stop != NULL && w->stop(w->stop_ctx))
        w->stopped = 1;
    return w->stopped;
}

/* ------------------------------------ pattern search (gap_pattern.c) */

/* Most parameters one search moves: a combination's. */
#define GAP_PATTERN_MAX GAP_COMBO_PARAMS

/* The objective at a point u of the unit box (n coordinates). */
typedef double (*gap_pattern_fn)(const double *u, void *ctx);

/*
 * Compass search from u (n <= GAP_PATTERN_MAX coordinates in [0, 1], where
 * f is best): try u +- step along each axis, keep a strictly better point,
 * halve step after a sweep without a move, stop once step <= min_step.
 * u ends at the best point found; returns f there.
 */
double gap_pattern_search(int n, double *u, double best, double step,
                          double min_step, gap_pattern_fn f, void *ctx);

/* The training mask of the all-data fit: the given fold's, else all.
 * Inline, so gap_select.c reads the record without calling back into
 * gap_diagnose.c, which calls it. */
static inline const unsigned char *gap_work_train(const struct gap_work *w)
{
    return w->given ? w->folds[0].train : w->all;
}

/* --------------------------------------- selection (gap_select.c) */

/*
 * The compound cause, from rep.cause and the candidates (still in effect
 * order): rep.causes, n_causes, corr, excluded, passes; cause_after[];
 * rep.rms_after for the combination. MS_ENOMEM or MS_OK.
 */
ms_err gap_select_causes(struct gap_work *w);

/* ------------------------------------------ next (gap_next*.c) */

/*
 * Separation of hypotheses: the chi^2 by which combination b, fitted to
 * noise-free pseudo-data made by combination a at parameters pa (with the
 * set's own relative uncertainties), misses them over the measurements of
 * *c, less the expected share of the DEM noise in a's re-run signature
 * when b does not re-run the same contact parameter. For a single effect
 * a at its nominal strength and b the null model this is lambda.
 * bfit (may be NULL) gets b's fit. NAN on no memory.
 */
double gap_separation(const struct gap_ctx *c, const struct gap_cond *conds,
                      size_t nc, const struct gap_combo *a, const double *pa,
                      const struct gap_combo *b, struct gap_cfit *bfit);

/* The open questions and the measurements that settle them into
 * rep.next (see gap.h). */
ms_err gap_next_search(struct gap_work *w, char *msg, size_t msglen);

/* One candidate measurement of the search (gap_next_cand.c). */
struct gap_xcand {
    enum gap_observable observable;
    double sigma_rel, sigma_abs; /* scalars: sigma = hypot(rel v, abs);
                                  * series: sigma_rel is sigma_c (K) */
    int sigma_assumed;           /* 1: an instrument default */
    double duration_s;           /* series; NAN otherwise */
    double t_s;                  /* size: the grinding time; NAN otherwise */
};

/*
 * The extended problem: the set's measurements followed by every
 * candidate's (values still empty), the plan's conditions followed by the
 * new ones (their DEM a trend across the plan's conditions), and which
 * condition each measurement belongs to.
 */
struct gap_xprob {
    struct gap_set set; /* n_set + n_cand measurements, owned */
    size_t n_set, n_cand;
    struct gap_cond *conds; /* nc_plan + new, owned */
    size_t nc, nc_plan;
    size_t *mc;             /* per measurement, owned */
    struct gap_xcand *cand; /* n_cand, owned */
};

/* Build the candidates of w's set (see gap_next_cand.c); MS_ENOMEM or
 * MS_OK. gap_xprob_free() in both cases. */
ms_err gap_xprob_make(const struct gap_work *w, struct gap_xprob *x);
void gap_xprob_free(struct gap_xprob *x);

/* ------------- the material as nuisance parameters (gap_next_mat.c) */

#define GAP_MAT_NP 2 /* ln f_mat, ln x W_m,min */

/* 1 when the separation of a and b refits the material: it was fitted
 * (report material 2) and a or b acts on size data. */
int gap_mat_active(const struct gap_work *w, const struct gap_combo *a,
                   const struct gap_combo *b);

/* Refit the material in ps->powder.breakage under state s to the rows of
 * measurements 0..n) of cx (whose set is ps), Gauss-Newton in ln; returns
 * the size rows' chi^2 at the end. */
double gap_mat_refit(const struct gap_ctx *cx, struct gap_set *ps,
                     const struct gap_state *s, size_t n);

/* The derivatives of the m rows of measurement i under s with respect to
 * (ln f_mat, ln x W_m,min) into gm (m x GAP_MAT_NP, row-major; zero for a
 * measurement that is not a size one). Returns m. */
size_t gap_mat_cols(const struct gap_ctx *cx, struct gap_set *ps,
                    const struct gap_state *s, size_t i, size_t m, double *gm);

/* ------------- one direction of a question (gap_next_dir.c) */

#define GAP_NEXT_DIR_NK (GAP_COMBO_PARAMS + GAP_MAT_NP)

/* B fitted to A's pseudo-data on the set, linearised for the candidates
 * (gap_next_dir.c, file top). */
struct gap_next_dir {
    int k;     /* columns: B's parameters, then km of the material */
    int km;    /* GAP_MAT_NP when the material is refitted, else 0 */
    double s0; /* exact separation over the set */
    double b0[GAP_NEXT_DIR_NK]; /* the set's G^T z (material's columns) */
    double info[GAP_NEXT_DIR_NK * GAP_NEXT_DIR_NK];
    double *a, *b, *h, *noise; /* per candidate: z^T z, G^T z, G^T G */
};

/* Fit B to A's (at pa) pseudo-data on x's set and linearise it for each of
 * x's candidates into *d. MS_ENOMEM or MS_OK; gap_next_dir_free() after
 * either. */
ms_err gap_next_dir_make(const struct gap_work *w, const struct gap_xprob *x,
                         const struct gap_combo *A, const double *pa,
                         const struct gap_combo *B, struct gap_next_dir *d);

/* The separation's gain dS when the candidates sel[0..n) are measured,
 * less their re-run noise share (0 for n = 0). */
double gap_next_dir_gain(const struct gap_next_dir *d, const int *sel, int n);

void gap_next_dir_free(struct gap_next_dir *d);

#endif /* MILLSIM_GAP_INT_H */
