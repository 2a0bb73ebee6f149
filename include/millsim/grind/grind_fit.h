/*
 * grind_fit.h — a material's Vogel–Peukert parameters (f_mat, x W_min),
 * and optionally any of φ, γ, β of Austin's breakage function, fitted to a
 * lab's size distributions (docs/grinding.md#the-fit).
 *
 * Each measurement is one size distribution after t_s seconds of grinding
 * a powder (its breakage ignored) under one of the conditions (a DEM job's
 * struct grind_mill). The fit minimises χ² = Σ ((Q_model − Q)/σ)² over
 * every measured point, in (ln f_mat, ln x W_min) and, for φ, γ, β, in
 * logits that keep them inside their bounds (0 < φ < 1, 0 < γ < β <
 * GRIND_FIT_EXP_MAX): a coarse grid of (f_mat, x W_min) for the start, the
 * others starting from the first measurement's powder, then
 * Levenberg–Marquardt. Standard errors and correlations come from
 * (JᵀJ)⁻¹ at the minimum (the σ are taken as known, so the covariance is
 * not rescaled by χ²/dof), carried to the natural parameters by the delta
 * method; a singular matrix or a correlation beyond GRIND_FIT_CORR_MAX
 * marks the fit not identifiable, naming the parameters. The held-out
 * error of each condition refits without that condition and predicts it.
 *
 * Pure and reentrant.
 */
#ifndef MILLSIM_GRIND_FIT_H
#define MILLSIM_GRIND_FIT_H

#include <stddef.h>

#include "millsim/grind/grind.h"

#define GRIND_FIT_MAX_POINTS     64 /* sizes of one measurement */
#define GRIND_FIT_MAX_MEAS       128
#define GRIND_FIT_MAX_CONDITIONS 16

/* The parameters, in the order every array below uses. */
enum grind_fit_param {
    GRIND_FIT_F_MAT = 0, /* "f_mat_kg_per_j_m", always fitted */
    GRIND_FIT_X_WMIN,    /* "x_wmin_j_m_per_kg", always fitted */
    GRIND_FIT_PHI,       /* "phi" */
    GRIND_FIT_GAMMA,     /* "gamma" */
    GRIND_FIT_BETA,      /* "beta" */
    GRIND_FIT_NPARAM
};

#define GRIND_FIT_EXP_MAX  20.0 /* γ, β below it: grind_powder_check's bound */
#define GRIND_FIT_CORR_MAX 0.999 /* |correlation| beyond: unidentifiable */

/* The parameter's JSON name; parse gives -1 for an unknown one. */
const char *grind_fit_param_name(enum grind_fit_param p);
int grind_fit_param_parse(const char *name);

/* Which of φ, γ, β are fitted (1) or held (0). All zero (the default)
 * fits f_mat and x W_min with each measurement's powder's
 * breakage_function; when one is fitted, the held ones and the start are
 * the first measurement's (the measurements are of one material). */
struct grind_fit_params {
    int fit[GRIND_FIT_NPARAM]; /* [GRIND_FIT_F_MAT], [.._X_WMIN] ignored */
};

struct grind_fit_meas {
    int condition;              /* index into the problem's mills */
    struct grind_powder powder; /* breakage is what the fit sets */
    double t_s;
    int n;
    double sizes_um[GRIND_FIT_MAX_POINTS];
    double passing[GRIND_FIT_MAX_POINTS];
    double sigma[GRIND_FIT_MAX_POINTS]; /* of passing, > 0 */
};

struct grind_fit_problem {
    int nconditions;
    const struct grind_mill *mills; /* nconditions */
    int nmeas;
    const struct grind_fit_meas *meas; /* nmeas */
    struct grind_fit_params params;
};

struct grind_fit_heldout {
    int condition;
    double rms_passing;   /* RMS of Q_model − Q over its points */
    double x50_rel_error; /* mean |x50 model / x50 measured − 1| over its
                             measurements (NAN: none brackets 0.5) */
};

struct grind_fit_result {
    double f_mat_kg_per_j_m, x_wmin_j_m_per_kg;
    double f_mat_stderr, x_wmin_stderr; /* absolute */
    double ln_stderr[2];                /* of ln f_mat, ln x_wmin */
    double correlation;                 /* of ln f_mat and ln x_wmin */
    double chi2;
    int npoints, dof;
    int iterations;
    int nheldout; /* 0 with a single condition */
    /* Every parameter by enum grind_fit_param: fitted[] 1 when fitted;
     * value[] the fitted value or, for a held one, the first measurement's
     * (its powder's breakage_function); stderr_[] absolute (NAN when held
     * or not determined); corr[][] of fitted pairs (NAN otherwise). */
    int fitted[GRIND_FIT_NPARAM];
    double value[GRIND_FIT_NPARAM];
    double stderr_[GRIND_FIT_NPARAM];
    double corr[GRIND_FIT_NPARAM][GRIND_FIT_NPARAM];
    int identifiable;  /* 0: singular, or some |corr| > CORR_MAX */
    char why_not[256]; /* which parameters, when not identifiable */
    struct grind_fit_heldout heldout[GRIND_FIT_MAX_CONDITIONS];
};

/* The fitted model's size distribution of each measurement (its powder
 * in its condition's mill at its t_s, at the fitted parameters), on the
 * sieve series: what a plot draws against the measured points. */
struct grind_fit_curves {
    int nmeas;
    int n[GRIND_FIT_MAX_MEAS];
    double size_um[GRIND_FIT_MAX_MEAS][GRIND_MAX_SIEVES];
    double passing[GRIND_FIT_MAX_MEAS][GRIND_MAX_SIEVES];
};

/* The curves of fit f of problem pr into *out (large: on the heap). 0, or
 * -1 with a message. */
int grind_fit_curves(const struct grind_fit_problem *pr,
                     const struct grind_fit_result *f,
                     struct grind_fit_curves *out, char *msg, size_t msglen);

/*
 * The checks grind_fit_run() makes before fitting (counts, conditions in
 * range, sizes increasing and > 0, passing in [0, 1], sigma > 0; mills are
 * not read). 0, or -1 with "measurements[i].field[k]: problem".
 */
int grind_fit_check(const struct grind_fit_problem *pr, char *msg,
                    size_t msglen);

/*
 * Fit. -1 with "field: problem" in msg for a bad problem (names the
 * measurement: "measurements[3].sigma[1]") or a fit that finds no
 * minimum.
 */
int grind_fit_run(const struct grind_fit_problem *pr,
                  struct grind_fit_result *out, char *msg, size_t msglen);

/*
 * The model's passing at the measurement's sizes with every parameter
 * given (value[] by enum grind_fit_param; a NAN φ, γ or β takes the
 * measurement's powder's), into q[0..meas->n), its x50 into *x50_um (may
 * be NULL). 0, or -1 with a message.
 */
int grind_fit_predict_all(const struct grind_mill *mill,
                          const struct grind_fit_meas *meas,
                          const double value[GRIND_FIT_NPARAM], double *q,
                          double *x50_um, char *msg, size_t msglen);

/*
 * The model's passing at the measurement's sizes for given parameters
 * (into q[0..meas->n)), and its x50 into *x50_um (may be NULL). 0, or -1
 * with a message.
 */
int grind_fit_predict(const struct grind_mill *mill,
                      const struct grind_fit_meas *meas, double f_mat,
                      double x_wmin, double *q, double *x50_um, char *msg,
                      size_t msglen);

/* x50 of a measured distribution: log-linear between its points (NAN when
 * they do not bracket 0.5). */
double grind_fit_measured_x50(const struct grind_fit_meas *meas);

#endif /* MILLSIM_GRIND_FIT_H */
