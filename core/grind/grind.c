/*
 * grind.c — the grinding model of grind.h: powder checks, the sieve
 * series and the feed on it, the active mass per stressing event, the
 * breakage probability, the selection rates and the breakage matrix; the
 * batch grinding equation itself is grind_pbm.c. Every equation is in
 * docs/grinding.md with its source.
 *
 * Invariant: a report is either complete and consistent (the feed sums to
 * one, every column of b sums to one, every psd comes from the same S and
 * b) or grind_run() returned -1 and nothing in it is to be read.
 */
#include "grind_int.h"

#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <string.h>

#include "millsim/dem/surface.h"

#ifndef M_PI
#define M_PI 3.14159265358979323846
#endif

static const char *const breakage_names[] = {
    [GRIND_VOGEL_PEUKERT] = "vogel_peukert",
    [GRIND_CHO_AUSTIN] = "cho_austin",
};

const char *grind_breakage_name(enum grind_breakage_model m)
{
    return (unsigned)m <= GRIND_CHO_AUSTIN ? breakage_names[m] : "?";
}

int grind_breakage_parse(const char *name)
{
    for (int m = 0; name != NULL && m <= GRIND_CHO_AUSTIN; m++)
        if (strcmp(name, breakage_names[m]) == 0)
            return m;
    return -1;
}

void grind_powder_init(struct grind_powder *p)
{
    memset(p, 0, sizeof *p);
    p->mass_g = p->density_kg_m3 = p->bulk_porosity = NAN;
    p->min_size_um = p->active_kg = NAN;
    p->breakage.model = GRIND_VOGEL_PEUKERT;
    p->breakage.f_mat_kg_per_j_m = p->breakage.x_wmin_j_m_per_kg = NAN;
    p->breakage.a = p->breakage.m = p->breakage.c_j_per_g = NAN;
    p->bfun.phi = p->bfun.gamma = p->bfun.beta = NAN;
}

/* 0 when lo < v < hi (lo <= v with closed_lo), else the message. */
static int check_num(const char *field, double v, double lo, double hi,
                     int closed_lo, char *msg, size_t msglen)
{
    if (isfinite(v) && (closed_lo ? v >= lo : v > lo) && v < hi)
        return 0;
    snprintf(msg, msglen, "%s: must be a number in %s%g, %g) (got %g)", field,
             closed_lo ? "[" : "(", lo, hi, v);
    return -1;
}

static int check_feed(const struct grind_powder *p, char *msg, size_t msglen)
{
    char field[48];

    if (p->n_feed < 1 || p->n_feed > GRIND_MAX_FEED) {
        snprintf(msg, msglen, "feed.sizes_um: need 1 to %d sizes (got %d)",
                 GRIND_MAX_FEED, p->n_feed);
        return -1;
    }
    for (int k = 0; k < p->n_feed; k++) {
        double x = p->feed_sizes_um[k], q = p->feed_passing[k];
        snprintf(field, sizeof field, "feed.sizes_um[%d]", k);
        if (check_num(field, x, 0.0, 1e6, 0, msg, msglen) != 0)
            return -1;
        if (k > 0 && !(x > p->feed_sizes_um[k - 1])) {
            snprintf(msg, msglen,
                     "%s: sizes must increase strictly (%g after "
                     "%g)",
                     field, x, p->feed_sizes_um[k - 1]);
            return -1;
        }
        snprintf(field, sizeof field, "feed.passing[%d]", k);
        if (!(isfinite(q) && q >= 0.0 && q <= 1.0)) {
            snprintf(msg, msglen, "%s: must be a fraction in [0, 1] (got %g)",
                     field, q);
            return -1;
        }
        if (k > 0 && q < p->feed_passing[k - 1]) {
            snprintf(msg, msglen,
                     "%s: cumulative passing must not fall (%g "
                     "after %g)",
                     field, q, p->feed_passing[k - 1]);
            return -1;
        }
    }
    if (p->feed_passing[p->n_feed - 1] != 1.0) {
        snprintf(msg, msglen,
                 "feed.passing[%d]: the largest size must pass "
                 "completely (1, got %g)",
                 p->n_feed - 1, p->feed_passing[p->n_feed - 1]);
        return -1;
    }
    return 0;
}

static int check_breakage(const struct grind_breakage *b, char *msg,
                          size_t msglen)
{
    if (b->model == GRIND_VOGEL_PEUKERT)
        return check_num("breakage.f_mat_kg_per_j_m", b->f_mat_kg_per_j_m, 0.0,
                         1e12, 0, msg, msglen) ||
               check_num("breakage.x_wmin_j_m_per_kg", b->x_wmin_j_m_per_kg,
                         0.0, 1e6, 1, msg, msglen);
    if (b->model == GRIND_CHO_AUSTIN)
        return check_num("breakage.a", b->a, 0.0, 1e3, 0, msg, msglen) ||
               check_num("breakage.m", b->m, -10.0, 10.0, 0, msg, msglen) ||
               check_num("breakage.c_j_per_g", b->c_j_per_g, 0.0, 1e9, 0, msg,
                         msglen);
    snprintf(msg, msglen,
             "breakage.model: unknown (vogel_peukert, "
             "cho_austin)");
    return -1;
}

int grind_powder_check(struct grind_powder *p, int need_breakage, char *msg,
                       size_t msglen)
{
    if (check_num("mass_g", p->mass_g, 0.0, 1e7, 0, msg, msglen) ||
        check_num("density_kg_m3", p->density_kg_m3, 0.0, 1e5, 0, msg,
                  msglen) ||
        check_num("bulk_porosity", p->bulk_porosity, 0.0, 1.0, 1, msg,
                  msglen) ||
        check_feed(p, msg, msglen))
        return -1;
    double top = p->feed_sizes_um[p->n_feed - 1];
    if (isnan(p->min_size_um))
        p->min_size_um = top / 1024.0;
    if (check_num("min_size_um", p->min_size_um, 0.0, top, 0, msg, msglen))
        return -1;
    if (top / p->min_size_um >
        pow(2.0, 0.5 * (GRIND_MAX_SIEVES - 1)) * 1.0001) {
        snprintf(msg, msglen,
                 "min_size_um: at most %d sieves of the √2 series "
                 "below the top size %g µm (smallest %g µm)",
                 GRIND_MAX_SIEVES, top,
                 top / pow(2.0, 0.5 * (GRIND_MAX_SIEVES - 1)));
        return -1;
    }
    if (p->active_given &&
        check_num("active_mass.kg", p->active_kg, 0.0, 1e3, 0, msg, msglen))
        return -1;
    if (isnan(p->bfun.phi))
        p->bfun.phi = GRIND_BFUN_PHI;
    if (isnan(p->bfun.gamma))
        p->bfun.gamma = GRIND_BFUN_GAMMA;
    if (isnan(p->bfun.beta))
        p->bfun.beta = GRIND_BFUN_BETA;
    if (check_num("breakage_function.phi", p->bfun.phi, 0.0, 1.0 + 1e-15, 1,
                  msg, msglen) ||
        check_num("breakage_function.gamma", p->bfun.gamma, 0.0, 20.0, 0, msg,
                  msglen) ||
        check_num("breakage_function.beta", p->bfun.beta, 0.0, 20.0, 0, msg,
                  msglen))
        return -1;
    return need_breakage ? check_breakage(&p->breakage, msg, msglen) : 0;
}

/* ------------------------------------------------------------- the mill */

/* Inner surface of the analytic chamber (m²). */
static double chamber_area(const struct ms_chamber *c)
{
    if (c->shape == MS_SHAPE_CYLINDER) {
        double d = c->diameter_mm * 1e-3, l = c->length_mm * 1e-3;
        return M_PI * d * l + 0.5 * M_PI * d * d;
    }
    /* Stadium of width w and overall length l, depth h. */
    double w = c->width_mm * 1e-3, l = c->length_mm * 1e-3;
    double h = c->depth_mm * 1e-3;
    double perimeter = 2.0 * (l - w) + M_PI * w;
    double section = (l - w) * w + 0.25 * M_PI * w * w;
    return perimeter * h + 2.0 * section;
}

static int mesh_area(const struct ms_spec *spec, double *area, char *msg,
                     size_t msglen)
{
    struct ms_surface s;
    double sum = 0.0;

    if (ms_chamber_surface(spec, MS_SURFACE_MIN_SEGMENTS, &s, msg, msglen) !=
        MS_OK)
        return -1;
    for (int t = 0; t < s.nt; t++) {
        const double *a = s.xyz + 3 * s.tri[3 * t];
        const double *b = s.xyz + 3 * s.tri[3 * t + 1];
        const double *c = s.xyz + 3 * s.tri[3 * t + 2];
        double u[3] = {b[0] - a[0], b[1] - a[1], b[2] - a[2]};
        double v[3] = {c[0] - a[0], c[1] - a[1], c[2] - a[2]};
        double x = u[1] * v[2] - u[2] * v[1], y = u[2] * v[0] - u[0] * v[2];
        double z = u[0] * v[1] - u[1] * v[0];
        sum += 0.5 * sqrt(x * x + y * y + z * z);
    }
    ms_surface_free(&s);
    *area = sum;
    return 0;
}

int grind_mill_from_dem(const struct ms_spec *spec, const struct ms_result *res,
                        struct grind_mill *out, char *msg, size_t msglen)
{
    struct grind_mill m;

    memset(&m, 0, sizeof m);
    m.media_count = res->media_count;
    m.media_diameter_m = spec->media_diameter_mm * 1e-3;
    m.mantle_radius_m = INFINITY;
    if (spec->chamber.shape == MS_SHAPE_MESH) {
        if (mesh_area(spec, &m.wall_surface_m2, msg, msglen) != 0)
            return -1;
    } else {
        m.wall_surface_m2 = chamber_area(&spec->chamber);
        if (spec->chamber.shape == MS_SHAPE_CYLINDER)
            m.mantle_radius_m = 0.5e-3 * spec->chamber.diameter_mm;
    }
    for (int b = 0; b <= MS_SPECTRUM_BINS; b++)
        m.bin_edges_j[b] = res->bin_edges_j[b];
    for (int b = 0; b < MS_SPECTRUM_BINS; b++) {
        m.collisions_per_s[GRIND_MEDIA_MEDIA][b] =
            res->media_media.collisions_per_s[b];
        m.collisions_per_s[GRIND_MEDIA_WALL][b] =
            res->media_wall.collisions_per_s[b];
        if (!(isfinite(m.collisions_per_s[0][b]) &&
              isfinite(m.collisions_per_s[1][b]) &&
              isfinite(m.bin_edges_j[b]) && m.bin_edges_j[b] > 0.0)) {
            snprintf(msg, msglen,
                     "result.spectrum: no per-class spectrum "
                     "(media_media, media_wall) in this result");
            return -1;
        }
    }
    m.power_normal_w = res->power_normal_w;
    m.power_total_w = res->power_total_w;
    if (!(m.media_count > 0 && m.media_diameter_m > 0.0 &&
          m.wall_surface_m2 > 0.0)) {
        snprintf(msg, msglen,
                 "result.media_count: the job has no media or no "
                 "chamber surface");
        return -1;
    }
    *out = m;
    return 0;
}

/* ---------------------------------------------------------- the physics */

double grind_probability(const struct grind_breakage *b, double x_m,
                         double w_j_per_kg)
{
    if (b->model == GRIND_VOGEL_PEUKERT) {
        /* Vogel and Peukert (2003), master curve, one impact (k = 1). */
        double excess = w_j_per_kg - b->x_wmin_j_m_per_kg / x_m;
        if (!(excess > 0.0))
            return 0.0;
        return -expm1(-b->f_mat_kg_per_j_m * x_m * excess);
    }
    /* Cho and Austin (2003): fraction broken per impact, E in J/g. */
    double k_i = b->c_j_per_g * pow(x_m / 1e-3, b->m);
    double e = w_j_per_kg * 1e-3;
    if (!(e > k_i))
        return 0.0;
    double f = b->a * log(e / k_i);
    return f < 1.0 ? f : 1.0;
}

/* The layer model's active mass (ours, in the spirit of Schoenert's active
 * mass; derived in docs/grinding.md#active-mass): the bare surfaces' gap
 * near contact is h(r) = r^2 / (2 R*), both layers are captured where
 * h < 2L, i.e. within r^2 < 4 L R*, so the captured powder is the two
 * layers over that disc: m_A = 2 L * pi * 4 L R* * rho_bulk
 * = 8 pi rho_bulk L^2 R* (c = 8 pi). Checked against a numerical
 * integration of the captured volume in tests/grind/test_grind.c. */
double grind_active_mass_layer(double bulk_density_kg_m3, double layer_m,
                               double effective_radius_m)
{
    return 8.0 * M_PI * bulk_density_kg_m3 * layer_m * layer_m *
           effective_radius_m;
}

static void warn(struct grind_report *r, const char *code, const char *fmt, ...)
    __attribute__((format(printf, 3, 4)));

static void warn(struct grind_report *r, const char *code, const char *fmt, ...)
{
    va_list ap;

    if (r->n_warnings >= GRIND_WARNINGS_MAX)
        return;
    struct grind_warning *w = &r->warnings[r->n_warnings++];
    snprintf(w->code, sizeof w->code, "%s", code);
    va_start(ap, fmt);
    vsnprintf(w->detail, sizeof w->detail, fmt, ap);
    va_end(ap);
}

/* Cumulative feed passing at size x (µm): log-linear between the given
 * points, Schuhmann's slope 1 below the smallest (docs/grinding.md). */
static double feed_at(const struct grind_powder *p, double x)
{
    int n = p->n_feed;

    if (x >= p->feed_sizes_um[n - 1])
        return 1.0;
    if (x <= p->feed_sizes_um[0])
        return p->feed_passing[0] * x / p->feed_sizes_um[0];
    for (int k = 0; k + 1 < n; k++) {
        double lo = p->feed_sizes_um[k], hi = p->feed_sizes_um[k + 1];
        if (x <= hi) {
            double f = log(x / lo) / log(hi / lo);
            return p->feed_passing[k] +
                   f * (p->feed_passing[k + 1] - p->feed_passing[k]);
        }
    }
    return 1.0;
}

/* Sieves, feed fractions and class centres into r; model classes. */
static void build_classes(const struct grind_powder *p, struct grind_report *r,
                          struct grind_model *m)
{
    double top = p->feed_sizes_um[p->n_feed - 1];
    int k = 0;

    while (k < GRIND_MAX_SIEVES) {
        double s = top * pow(2.0, -0.5 * k);
        if (k > 0 && s < p->min_size_um * (1.0 - 1e-12))
            break;
        r->sieve_um[k++] = s;
    }
    r->nsieve = m->n = k;
    for (int i = 0; i < k; i++) {
        double upper = feed_at(p, r->sieve_um[i]);
        double lower = i + 1 < k ? feed_at(p, r->sieve_um[i + 1]) : 0.0;
        m->w0[i] = r->feed_fraction[i] = upper - lower;
        r->size_um[i] = i + 1 < k ? sqrt(r->sieve_um[i] * r->sieve_um[i + 1])
                                  : r->sieve_um[i] / sqrt(2.0);
    }
}

/* Austin's b_ij = B_ij − B_{i+1,j}, B_ij = φ (s_i/s_{j+1})^γ +
 * (1 − φ)(s_i/s_{j+1})^β; the pan takes B of the finest sieve. */
static void build_bfun(const struct grind_bfun *f, const struct grind_report *r,
                       struct grind_model *m)
{
    int n = m->n;

    for (int j = 0; j + 1 < n; j++) {
        double x = r->sieve_um[j + 1];
        for (int i = j + 1; i < n; i++) {
            double ra = r->sieve_um[i] / x;
            double bi =
                f->phi * pow(ra, f->gamma) + (1.0 - f->phi) * pow(ra, f->beta);
            double bn = 0.0;
            if (i + 1 < n) {
                double rb = r->sieve_um[i + 1] / x;
                bn = f->phi * pow(rb, f->gamma) +
                     (1.0 - f->phi) * pow(rb, f->beta);
            }
            m->b[i][j] = bi - bn;
        }
    }
}

/* L, R*, m_A and the stressing rate of each contact class. */
static void build_active(const struct grind_powder *p,
                         const struct grind_mill *mill, double mass_kg,
                         double factor, struct grind_report *r)
{
    double rho_bulk = p->density_kg_m3 * (1.0 - p->bulk_porosity);
    double radius = 0.5 * mill->media_diameter_m;
    double media_area = mill->media_count * M_PI * mill->media_diameter_m *
                        mill->media_diameter_m;
    double rstar[GRIND_NCONTACT];

    r->bulk_density_kg_m3 = rho_bulk;
    r->layer_thickness_m =
        mass_kg / rho_bulk / (media_area + mill->wall_surface_m2);
    rstar[GRIND_MEDIA_MEDIA] = 0.5 * radius;
    rstar[GRIND_MEDIA_WALL] = radius;
    if (isfinite(mill->mantle_radius_m) && mill->mantle_radius_m > radius) {
        /* A concave mantle: radii R along the axis and R R_J/(R_J − R)
         * across it; the captured ellipse has the area of their geometric
         * mean (docs/grinding.md#active-mass). */
        double across =
            radius * mill->mantle_radius_m / (mill->mantle_radius_m - radius);
        rstar[GRIND_MEDIA_WALL] = sqrt(radius * across);
    }
    for (int c = 0; c < GRIND_NCONTACT; c++) {
        double ev = 0.0;
        for (int b = 0; b < MS_SPECTRUM_BINS; b++)
            ev += mill->collisions_per_s[c][b];
        r->contact[c].events_per_s = ev;
        if (p->active_given) {
            r->contact[c].effective_radius_m = NAN;
            r->contact[c].active_mass_kg = p->active_kg;
        } else {
            r->contact[c].effective_radius_m = rstar[c];
            r->contact[c].active_mass_kg = grind_active_mass_layer(
                rho_bulk, r->layer_thickness_m, rstar[c]);
        }
        r->contact[c].active_mass_kg *= factor; /* 1 unless adjusted */
        r->contact[c].captured_per_s =
            ev * r->contact[c].active_mass_kg / mass_kg;
    }
}

/* S_i = (1/M_P) Σ_c Σ_b ν_cb m_A,c P(x_i, SE_b / m_A,c). */
static void build_selection(const struct grind_powder *p,
                            const struct grind_mill *mill, double mass_kg,
                            double eta, struct grind_report *r,
                            struct grind_model *m)
{
    for (int i = 0; i < m->n; i++) {
        double sum = 0.0;
        for (int c = 0; i + 1 < m->n && c < GRIND_NCONTACT; c++) {
            double ma = r->contact[c].active_mass_kg;
            for (int b = 0; b < MS_SPECTRUM_BINS; b++) {
                double nu = mill->collisions_per_s[c][b];
                if (nu <= 0.0)
                    continue;
                double se =
                    eta * /* 1 unless adjusted */
                    sqrt(mill->bin_edges_j[b] * mill->bin_edges_j[b + 1]);
                sum += nu * ma *
                       grind_probability(&p->breakage, r->size_um[i] * 1e-6,
                                         se / ma);
            }
        }
        m->s[i] = r->selection_per_s[i] = sum / mass_kg;
    }
}

/* The caller's factor on each S_i (struct grind_adjust); pan stays 0. */
static void adjust_selection(const struct grind_adjust *adj,
                             struct grind_report *r, struct grind_model *m)
{
    if (adj == NULL || adj->selection_factor == NULL)
        return;
    for (int i = 0; i + 1 < m->n; i++) {
        double f = adj->selection_factor(r->size_um[i], adj->ctx);
        m->s[i] = r->selection_per_s[i] = m->s[i] * (f > 0.0 ? f : 0.0);
    }
}

double grind_passing_at(const struct grind_report *r,
                        const struct grind_psd *psd, double size_um)
{
    int n = r->nsieve;

    if (size_um >= r->sieve_um[0])
        return 1.0;
    for (int k = 0; k + 1 < n; k++) {
        double hi = r->sieve_um[k], lo = r->sieve_um[k + 1];
        if (size_um >= lo) {
            double f = log(size_um / lo) / log(hi / lo);
            return psd->passing[k + 1] +
                   f * (psd->passing[k] - psd->passing[k + 1]);
        }
    }
    return NAN;
}

static void fill_psd(const struct grind_model *m, const struct grind_mill *mill,
                     double mass_kg, double t, struct grind_report *r,
                     struct grind_psd *psd)
{
    double w[GRIND_MAX_CLASSES];
    double rate = 0.0;

    grind_pbm_solve(m, t, w);
    grind_pbm_passing(m->n, w, psd->passing);
    psd->t_s = t;
    psd->x10_um = grind_pbm_size_at(r->nsieve, r->sieve_um, psd->passing, 0.1);
    psd->x50_um = grind_pbm_size_at(r->nsieve, r->sieve_um, psd->passing, 0.5);
    psd->x90_um = grind_pbm_size_at(r->nsieve, r->sieve_um, psd->passing, 0.9);
    psd->specific_energy_j_per_kg = mill->power_total_w * t / mass_kg;
    psd->specific_energy_normal_j_per_kg = mill->power_normal_w * t / mass_kg;
    for (int c = 0; c < GRIND_NCONTACT; c++)
        rate += r->contact[c].captured_per_s;
    psd->stressing_number = rate * t;
}

/* Passing at the target size after t seconds, minus one half. */
static double target_gap(const struct grind_model *m, struct grind_report *r,
                         const struct grind_mill *mill, double mass_kg,
                         double t)
{
    struct grind_psd psd;

    fill_psd(m, mill, mass_kg, t, r, &psd);
    return grind_passing_at(r, &psd, r->target_x50_um) - 0.5;
}

/* The time x50 reaches the target: bracket by doubling, bisect in ln t. */
static void find_target(const struct grind_model *m,
                        const struct grind_mill *mill, double mass_kg,
                        struct grind_report *r)
{
    double lo = 0.0, hi = 1.0;

    r->time_to_target_s = NAN;
    if (target_gap(m, r, mill, mass_kg, 0.0) >= 0.0) {
        r->time_to_target_s = 0.0;
        return;
    }
    while (target_gap(m, r, mill, mass_kg, hi) < 0.0) {
        lo = hi;
        hi *= 2.0;
        if (hi > 1e9) {
            warn(r, "target_not_reached",
                 "x50 does not reach %g µm within %g s of grinding",
                 r->target_x50_um, 1e9);
            return;
        }
    }
    for (int it = 0; it < 200 && hi - lo > 1e-12 * hi; it++) {
        double mid = lo > 0.0 ? sqrt(lo * hi) : 0.5 * hi;
        if (target_gap(m, r, mill, mass_kg, mid) < 0.0)
            lo = mid;
        else
            hi = mid;
    }
    r->time_to_target_s = hi;
    r->energy_to_target_j_per_kg = mill->power_total_w * hi / mass_kg;
    r->energy_to_target_normal_j_per_kg = mill->power_normal_w * hi / mass_kg;
}

static void warn_classes(const struct grind_powder *p,
                         const struct grind_model *m, struct grind_report *r)
{
    double top = r->sieve_um[0], bed = 2e6 * r->layer_thickness_m;
    int breaks = 0;

    if (!p->active_given && top > bed)
        warn(r, "coarse_feed",
             "the feed's top size %g µm exceeds the captured bed 2L = %g µm: "
             "the layer model assumes particles finer than the layer",
             top, bed);
    for (int i = 0; i + 1 < m->n; i++)
        breaks |= m->s[i] > 0.0;
    if (!breaks)
        warn(r, "no_breakage",
             "no stressing event exceeds the breakage threshold of any class "
             "(top size %g µm, finest sieve %g µm)",
             top, r->sieve_um[r->nsieve - 1]);
    for (int c = 0; c < GRIND_NCONTACT; c++)
        if (r->contact[c].active_mass_kg > 1e-3 * p->mass_g)
            warn(r, "active_mass_exceeds_powder",
                 "one event captures %g kg, more than the powder's %g kg",
                 r->contact[c].active_mass_kg, 1e-3 * p->mass_g);
    for (int t = 0; t < r->ntimes; t++) {
        const struct grind_psd *psd = &r->psd[t];
        if (psd->passing[r->nsieve - 1] > 0.01) {
            warn(r, "class_off_series",
                 "%.3g of the mass has fallen below the finest sieve at "
                 "t = %g s: lower min_size_um",
                 psd->passing[r->nsieve - 1], psd->t_s);
            break;
        }
    }
}

int grind_run(const struct grind_powder *powder, const struct grind_mill *mill,
              const double *times, int ntimes, double target_x50_um,
              struct grind_report *out, char *msg, size_t msglen)
{
    return grind_run_adjusted(powder, mill, NULL, times, ntimes, target_x50_um,
                              out, msg, msglen);
}

int grind_run_adjusted(const struct grind_powder *powder,
                       const struct grind_mill *mill,
                       const struct grind_adjust *adj, const double *times,
                       int ntimes, double target_x50_um,
                       struct grind_report *out, char *msg, size_t msglen)
{
    static struct grind_model zero_model;
    struct grind_powder p = *powder;
    struct grind_model m = zero_model;
    struct grind_report r;

    memset(&r, 0, sizeof r);
    if (grind_powder_check(&p, 1, msg, msglen) != 0)
        return -1;
    if (ntimes < 0 || ntimes > GRIND_MAX_TIMES) {
        snprintf(msg, msglen, "times_s: at most %d times (got %d)",
                 GRIND_MAX_TIMES, ntimes);
        return -1;
    }
    for (int t = 0; t < ntimes; t++)
        if (!(isfinite(times[t]) && times[t] >= 0.0 && times[t] <= 1e9)) {
            snprintf(msg, msglen,
                     "times_s[%d]: must be a time in [0, 1e9] s "
                     "(got %g)",
                     t, times[t]);
            return -1;
        }
    double mass_kg = p.mass_g * 1e-3;
    build_classes(&p, &r, &m);
    r.target_x50_um = target_x50_um;
    if (!isnan(target_x50_um) && !(isfinite(target_x50_um) &&
                                   target_x50_um >= r.sieve_um[r.nsieve - 1] &&
                                   target_x50_um < r.sieve_um[0])) {
        snprintf(msg, msglen,
                 "target_x50_um: must lie within the sieve "
                 "series [%g, %g) µm (got %g; lower min_size_um)",
                 r.sieve_um[r.nsieve - 1], r.sieve_um[0], target_x50_um);
        return -1;
    }
    build_active(&p, mill, mass_kg, adj ? adj->active_factor : 1.0, &r);
    double eta = adj && adj->energy_factor
                     ? adj->energy_factor(r.layer_thickness_m, adj->energy_ctx)
                     : 1.0;
    build_selection(&p, mill, mass_kg, eta, &r, &m);
    adjust_selection(adj, &r, &m);
    build_bfun(&p.bfun, &r, &m);
    r.ntimes = ntimes;
    for (int t = 0; t < ntimes; t++)
        fill_psd(&m, mill, mass_kg, times[t], &r, &r.psd[t]);
    r.time_to_target_s = r.energy_to_target_j_per_kg = NAN;
    r.energy_to_target_normal_j_per_kg = NAN;
    if (!isnan(target_x50_um))
        find_target(&m, mill, mass_kg, &r);
    warn_classes(&p, &m, &r);
    *out = r;
    return 0;
}
