/*
 * grind.h — from stressing conditions to product fineness (docs/grinding.md):
 * the active mass captured per stressing event, the breakage probability of
 * a particle stressed once (Vogel and Peukert 2003; Cho and Austin 2003),
 * the selection rate of each size class from the DEM's per-class
 * SE_normal spectrum, Austin's breakage function, and the batch grinding
 * equation solved exactly (triangular matrix exponential).
 *
 * Units: SI inside (m, kg, J, s); the structs keep the user-facing units
 * their field names carry (µm, g, J/g), exactly as the JSON contract
 * (docs/grinding.md#the-powder). Pure C11 + libm: no JSON.
 *
 * Sizes: a √2 sieve series s_0 > s_1 > ... > s_K from the feed's top size
 * down to the first sieve not below min_size_um; class i (0 <= i < K) lies
 * between s_{i+1} and s_i, class K is the pan (below s_K, never broken).
 *
 * Thread-safety: every function is reentrant; the structs belong to the
 * caller.
 */
#ifndef MILLSIM_GRIND_H
#define MILLSIM_GRIND_H

#include <stddef.h>

#include "millsim/dem/millsim.h"

#define GRIND_MAX_SIEVES   49 /* s_0..s_48: a size ratio of 2^24 */
#define GRIND_MAX_CLASSES  GRIND_MAX_SIEVES
#define GRIND_MAX_FEED     64
#define GRIND_MAX_TIMES    64
#define GRIND_NCONTACT     2 /* media–media, media–wall */
#define GRIND_WARNINGS_MAX 8

enum grind_contact { GRIND_MEDIA_MEDIA = 0, GRIND_MEDIA_WALL = 1 };

enum grind_breakage_model {
    GRIND_VOGEL_PEUKERT = 0, /* "vogel_peukert" */
    GRIND_CHO_AUSTIN = 1     /* "cho_austin" */
};

/* "vogel_peukert" / "cho_austin"; parse gives -1 for an unknown name. */
const char *grind_breakage_name(enum grind_breakage_model m);
int grind_breakage_parse(const char *name);

struct grind_breakage {
    enum grind_breakage_model model;
    double f_mat_kg_per_j_m;  /* vogel_peukert: f_Mat */
    double x_wmin_j_m_per_kg; /* vogel_peukert: x W_m,min */
    double a;                 /* cho_austin: Ā */
    double m;                 /* cho_austin: size exponent of K_i */
    double c_j_per_g;         /* cho_austin: K at x = 1 mm */
};

/* Austin's normalised cumulative breakage function (NAN: default). */
struct grind_bfun {
    double phi, gamma, beta;
};

/* Defaults of struct grind_bfun (docs/grinding.md#breakage-function). */
#define GRIND_BFUN_PHI   0.5
#define GRIND_BFUN_GAMMA 1.0
#define GRIND_BFUN_BETA  4.0

struct grind_powder {
    double mass_g;
    double density_kg_m3; /* solid density */
    double bulk_porosity; /* of the powder bed, [0, 1) */
    int n_feed;
    double feed_sizes_um[GRIND_MAX_FEED]; /* strictly increasing */
    double feed_passing[GRIND_MAX_FEED];  /* cumulative, by mass, last 1 */
    double min_size_um;                   /* NAN: top size / 2^10 */
    int active_given;                     /* 0: layer model, 1: given */
    double active_kg;                     /* the given active mass */
    struct grind_breakage breakage;
    struct grind_bfun bfun;
};

/* A powder with every number NAN, layer active mass, vogel_peukert. */
void grind_powder_init(struct grind_powder *p);

/*
 * Check every field's range and fill defaults (min_size_um, bfun). On error
 * returns -1 and writes "field: problem (allowed)" with the field named by
 * its JSON path ("feed.passing[2]", "breakage.f_mat_kg_per_j_m").
 * need_breakage = 0 skips the breakage parameters (a fit's powder).
 */
int grind_powder_check(struct grind_powder *p, int need_breakage, char *msg,
                       size_t msglen);

/* What the grinding model takes from a DEM job: geometry and spectra. */
struct grind_mill {
    int media_count;
    double media_diameter_m;
    double wall_surface_m2; /* inner surface of the chamber */
    double mantle_radius_m; /* radius of the concave mantle; INFINITY:
                               flat wall */
    double bin_edges_j[MS_SPECTRUM_BINS + 1];
    double collisions_per_s[GRIND_NCONTACT][MS_SPECTRUM_BINS];
    double power_normal_w, power_total_w;
};

/*
 * The mill of a resolved spec and its result: media, the chamber's inner
 * surface (analytic for cylinder and oval, the triangles of a mesh), the
 * cylinder's mantle radius (flat for oval and mesh chambers), the per-class
 * spectra and the powers. -1 with a message when the result has no
 * per-class spectrum or the chamber cannot be measured.
 */
int grind_mill_from_dem(const struct ms_spec *spec, const struct ms_result *res,
                        struct grind_mill *out, char *msg, size_t msglen);

/* One requested time. */
struct grind_psd {
    double t_s;
    double passing[GRIND_MAX_SIEVES];       /* at sieve_um[k], cumulative */
    double x10_um, x50_um, x90_um;          /* NAN below the sieve series */
    double specific_energy_j_per_kg;        /* total power: P_total t / M */
    double specific_energy_normal_j_per_kg; /* P_normal t / M */
    double stressing_number;                /* events per particle */
};

struct grind_warning {
    char code[32];
    char detail[224];
};

/* Everything the model computes for one powder in one mill. */
struct grind_report {
    int nsieve; /* K + 1 */
    double sieve_um[GRIND_MAX_SIEVES];
    double feed_fraction[GRIND_MAX_CLASSES];   /* w_i(0), pan last */
    double selection_per_s[GRIND_MAX_CLASSES]; /* S_i (pan: 0) */
    double size_um[GRIND_MAX_CLASSES];         /* geometric class centre */
    double bulk_density_kg_m3;
    double layer_thickness_m; /* L */
    struct {
        double effective_radius_m; /* R* (NAN with a given active mass) */
        double active_mass_kg;     /* m_A */
        double events_per_s;       /* Σ_b ν_b */
        double captured_per_s;     /* Σ_b ν_b m_A / M_P: stressing rate */
    } contact[GRIND_NCONTACT];
    int ntimes;
    struct grind_psd psd[GRIND_MAX_TIMES];
    double target_x50_um; /* NAN: none asked */
    double time_to_target_s;
    double energy_to_target_j_per_kg;        /* total */
    double energy_to_target_normal_j_per_kg; /* normal */
    int n_warnings;
    struct grind_warning warnings[GRIND_WARNINGS_MAX];
};

/*
 * The whole model: check the powder (as grind_powder_check), build the
 * classes, m_A, S and b, and solve the batch grinding equation at each of
 * times[0..ntimes) (>= 0, at most GRIND_MAX_TIMES), and the time to reach
 * target_x50_um (NAN: none). 0, or -1 with "field: problem" in msg.
 */
int grind_run(const struct grind_powder *powder, const struct grind_mill *mill,
              const double *times, int ntimes, double target_x50_um,
              struct grind_report *out, char *msg, size_t msglen);

/*
 * Adjustments a caller may lay over the model without changing its
 * equations (the gap diagnosis's hypotheses, core/gap/gap_size.c): the
 * active mass m_A of every contact class multiplied by active_factor (1:
 * the layer model or the given mass as they are), each class's S_i
 * multiplied by selection_factor(size_um of its centre, ctx) (NULL: 1),
 * and the stressing energy SE of every event that reaches the particles
 * multiplied by energy_factor(layer thickness L in m, energy_ctx) (NULL:
 * 1).
 */
struct grind_adjust {
    double active_factor;
    double (*selection_factor)(double size_um, const void *ctx);
    const void *ctx;
    double (*energy_factor)(double layer_m, const void *energy_ctx);
    const void *energy_ctx;
};

/* grind_run() under *adj (NULL: none, then exactly grind_run()). */
int grind_run_adjusted(const struct grind_powder *powder,
                       const struct grind_mill *mill,
                       const struct grind_adjust *adj, const double *times,
                       int ntimes, double target_x50_um,
                       struct grind_report *out, char *msg, size_t msglen);

/* The breakage probability of one stressing event at mass-specific energy
 * w_j_per_kg of a particle of size x_m (0 below the threshold, <= 1). */
double grind_probability(const struct grind_breakage *b, double x_m,
                         double w_j_per_kg);

/* m_A = 8π ρ_bulk L² R* (docs/grinding.md#active-mass, ours). */
double grind_active_mass_layer(double bulk_density_kg_m3, double layer_m,
                               double effective_radius_m);

/* Passing of a report's psd at size_um, log-linear between sieves (1 above
 * the top sieve; NAN below the finest). */
double grind_passing_at(const struct grind_report *r,
                        const struct grind_psd *psd, double size_um);

#endif /* MILLSIM_GRIND_H */
