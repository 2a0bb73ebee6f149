/*
 * spec.c — job spec defaults and validation: the one place in millsim where
 * the allowed range of every field is decided. The CLI and the daemon both
 * come through ms_spec_resolve(), so a bad value gets the same message
 * through either door: "field: problem (allowed range)", the field named by
 * its JSON path.
 *
 * Resolving is pure: range checks and defaults, no lattice walk and no
 * mesh grid (ms_prepare, setup.c, builds what a run derives).
 *
 * Invariant: a resolved spec is complete (no NAN left except speed_ratio
 * for mills without a jar spin) and a fixed point: resolving it again
 * changes nothing, so the stored spec can be re-submitted as it is.
 */
#include "millsim/dem/millsim.h"

#include <math.h>
#include <stdio.h>
#include <string.h>

#include "millsim/dem/mesh.h"

#include "mill.h"
#include "vec.h"

#define BULK_POROSITY 0.41 /* Emax paper §2.4: eps = 0.41 for all sizes */

const char *ms_strerror(ms_err err)
{
    switch (err) {
    case MS_OK:
        return "ok";
    case MS_EINVAL:
        return "invalid spec";
    case MS_ENOMEM:
        return "out of memory";
    case MS_ECANCELLED:
        return "cancelled";
    case MS_EPLACE:
        return "media could not be placed";
    case MS_EUNSTABLE:
        return "simulation unstable";
    }
    return "unknown error";
}

/* Eq. 3 of the Emax paper solved for the media count. */
int ms_media_from_filling(double filling_ratio, double volume_ml,
                          double media_diameter_mm)
{
    double v = volume_ml * 1e-6;
    double d = media_diameter_mm * 1e-3;
    double vb = MS_PI * d * d * d / 6.0;
    return (int)lround(filling_ratio * v * (1.0 - BULK_POROSITY) / vb);
}

/* Inverse of Eq. 3: the filling ratio that N media make. */
static double filling_from_media(int n, double volume_ml, double d_mm)
{
    double d = d_mm * 1e-3;
    double vb = MS_PI * d * d * d / 6.0;
    return n * vb / ((1.0 - BULK_POROSITY) * volume_ml * 1e-6);
}

/* Rayleigh time step, Emax paper Eq. 2:
 * t = pi r sqrt(rho / G) / (0.1631 nu + 0.8766). */
double ms_rayleigh_step(double radius_m, double density, double shear_modulus,
                        double poisson)
{
    return MS_PI * radius_m * sqrt(density / shear_modulus) /
           (0.1631 * poisson + 0.8766);
}

ms_err ms_spec_defaults(struct ms_spec *s, const char *mill, char *msg,
                        size_t msglen)
{
    const struct mill *m = mill ? mill_find(mill) : NULL;

    memset(s, 0, sizeof *s);
    if (m == NULL) {
        char names[128] = "";
        for (const char *const *n = ms_mill_names(); *n; n++) {
            if (names[0])
                strncat(names, ", ", sizeof names - strlen(names) - 1);
            strncat(names, *n, sizeof names - strlen(names) - 1);
        }
        snprintf(msg, msglen, "mill: unknown mill '%.32s' (one of: %s)",
                 mill ? mill : "", names);
        return MS_EINVAL;
    }
    snprintf(s->mill, sizeof s->mill, "%s", m->name);
    s->speed_rpm = NAN;
    s->media_diameter_mm = NAN;
    s->filling_ratio = NAN;
    s->media_count = 0;
    s->chamber.mass_kg = 0.0;
    s->chamber.mesh_scale = NAN;
    s->chamber.mesh_axis = 2;
    for (int k = 0; k < 3; k++)
        s->chamber.mesh_center[k] = NAN;
    /* Emax paper Tables 1–2: zirconia covered with sulfide electrolyte. */
    s->material.density_kg_m3 = 5900.0;
    s->material.shear_modulus_pa = 8e10;
    s->material.poisson_ratio = 0.3;
    s->contact.restitution = 0.47;
    s->contact.static_friction = 0.58;
    s->contact.rolling_friction = 0.05;
    s->time.settle_s = 0.1;
    s->time.warmup_s = 0.5;
    s->time.measure_s = 1.0;
    s->time.timestep_fraction = 0.2;
    s->seed = 1;
    m->defaults(s);
    return MS_OK;
}

/* Range check helper: lo/hi inclusive unless the *_open flag is set. */
static int in_range(double x, double lo, int lo_open, double hi, int hi_open)
{
    if (!isfinite(x))
        return 0;
    if (lo_open ? !(x > lo) : !(x >= lo))
        return 0;
    if (hi_open ? !(x < hi) : !(x <= hi))
        return 0;
    return 1;
}

#define FAIL(...)                                                              \
    do {                                                                       \
        snprintf(msg, msglen, __VA_ARGS__);                                    \
        return MS_EINVAL;                                                      \
    } while (0)

#define NEED(cond, ...)                                                        \
    do {                                                                       \
        if (!(cond))                                                           \
            FAIL(__VA_ARGS__);                                                 \
    } while (0)

static int given(double x)
{
    return !isnan(x);
}

/* Default volume of a mill's jar, mL: Emax 125 mL (paper §2.4), planetary
 * 80 mL (paper Table 4). */
static double default_volume(const char *mill)
{
    return strcmp(mill, "emax") == 0 ? 125.0 : 80.0;
}

#define DEFAULT_DIAMETER_MM    50.0
#define DEFAULT_OVAL_WIDTH_MM  50.0
#define DEFAULT_OVAL_LENGTH_MM 75.0

static double oval_section_mm2(double width, double length)
{
    double a = 0.5 * width;
    return MS_PI * a * a + (length - width) * width;
}

/* Cylinder: V = pi D^2 L / 4; two of (V, D, L) give the third, and with
 * fewer given the mill's default volume and a 50 mm diameter fill in. */
static ms_err resolve_cylinder(struct ms_spec *s, double vdef, char *msg,
                               size_t msglen)
{
    struct ms_chamber *c = &s->chamber;
    double V = c->volume_ml * 1e3, D = c->diameter_mm, L = c->length_mm;
    int g = given(V) + given(D) + given(L);
    if (g == 3) {
        double want = MS_PI * D * D * L / 4.0;
        NEED(fabs(V - want) <= 1e-3 * want,
             "chamber.volume_ml: %.6g mL does not match diameter_mm and "
             "length_mm (they give %.6g mL)",
             V * 1e-3, want * 1e-3);
    } else {
        if (g == 0 || (g == 1 && given(D)))
            V = vdef * 1e3;
        if (!given(D) && (g == 0 || (g == 1 && given(V))))
            D = DEFAULT_DIAMETER_MM;
        if (!given(L))
            L = 4.0 * V / (MS_PI * D * D);
        else if (!given(D))
            D = sqrt(4.0 * V / (MS_PI * L));
        else if (!given(V))
            V = MS_PI * D * D * L / 4.0;
    }
    NEED(in_range(D, 1.0, 0, 2000.0, 0) && in_range(L, 1.0, 0, 2000.0, 0),
         "chamber: the derived cylinder (diameter %.4g mm, length %.4g mm)"
         " is outside [1, 2000] mm",
         D, L);
    /* A given volume is kept as given: V * 1e-3 of V = volume_ml * 1e3
     * can differ in the last bit, and resolving must change nothing
     * the second time (millsim.h). */
    if (!given(c->volume_ml))
        c->volume_ml = V * 1e-3;
    c->diameter_mm = D;
    c->length_mm = L;
    return MS_OK;
}

/* Oval (stadium): section A = pi (W/2)^2 + (L - W) W, V = A H; the depth
 * H or the volume gives the other (default volume when neither is). */
static ms_err resolve_oval(struct ms_spec *s, double vdef, char *msg,
                           size_t msglen)
{
    struct ms_chamber *c = &s->chamber;
    if (!given(c->width_mm))
        c->width_mm = DEFAULT_OVAL_WIDTH_MM;
    if (!given(c->length_mm))
        c->length_mm = c->width_mm > DEFAULT_OVAL_LENGTH_MM
                           ? c->width_mm
                           : DEFAULT_OVAL_LENGTH_MM;
    NEED(c->length_mm >= c->width_mm,
         "chamber.length_mm: must be >= width_mm (%.4g mm) for an oval",
         c->width_mm);
    double A = oval_section_mm2(c->width_mm, c->length_mm);
    double V = c->volume_ml * 1e3, H = c->depth_mm;
    if (given(V) && given(H)) {
        NEED(fabs(V - A * H) <= 1e-3 * A * H,
             "chamber.volume_ml: %.6g mL does not match width_mm, "
             "length_mm and depth_mm (they give %.6g mL)",
             V * 1e-3, A * H * 1e-3);
    } else if (given(H)) {
        V = A * H;
    } else {
        if (!given(V))
            V = vdef * 1e3;
        H = V / A;
    }
    NEED(in_range(H, 1.0, 0, 2000.0, 0),
         "chamber.depth_mm: the derived depth %.4g mm is outside "
         "[1, 2000] mm",
         H);
    if (!given(c->volume_ml)) /* kept as given, as for a cylinder */
        c->volume_ml = V * 1e-3;
    c->depth_mm = H;
    return MS_OK;
}

static int is_sha256_hex(const char *h)
{
    for (int i = 0; i < 64; i++)
        if (!((h[i] >= '0' && h[i] <= '9') || (h[i] >= 'a' && h[i] <= 'f')))
            return 0;
    return h[64] == '\0';
}

/* The mesh itself: named, loaded, one closed shell (docs/meshes.md). */
static ms_err check_mesh(const struct ms_chamber *c, char *msg, size_t msglen)
{
    const struct ms_mesh *m = c->mesh;
    NEED(is_sha256_hex(c->mesh_sha256),
         "chamber.mesh: expected the SHA-256 of a mesh file (64 lowercase "
         "hex digits)");
    NEED(m != NULL,
         "chamber.mesh: mesh %.64s is not known (give the file with --mesh "
         "FILE)",
         c->mesh_sha256);
    NEED(strcmp(m->sha256, c->mesh_sha256) == 0,
         "chamber.mesh: the mesh given is %.64s, not %.64s", m->sha256,
         c->mesh_sha256);
    NEED(m->sum.closed,
         "chamber.mesh: open shell: %d edges border only one triangle (the "
         "first at (%.6g, %.6g, %.6g)); the media would escape",
         m->sum.open_edges, m->sum.open_at[0], m->sum.open_at[1],
         m->sum.open_at[2]);
    NEED(m->sum.shells == 1,
         "chamber.mesh: %d separate closed shells; a jar is one",
         m->sum.shells);
    return MS_OK;
}

/* Mesh: scale, axis and centre (the jar's pose in the file), the volume
 * by the divergence theorem (ms_mesh_build), the sizes left NAN. */
static ms_err resolve_mesh(struct ms_spec *s, char *msg, size_t msglen)
{
    struct ms_chamber *c = &s->chamber;
    ms_err err = check_mesh(c, msg, msglen);
    if (err != MS_OK)
        return err;
    const struct ms_mesh_summary *sum = &c->mesh->sum;
    NEED(!given(c->diameter_mm) && !given(c->length_mm) &&
             !given(c->width_mm) && !given(c->depth_mm),
         "chamber: diameter_mm, length_mm, width_mm and depth_mm are not "
         "fields of shape mesh (the mesh gives the geometry)");
    if (!given(c->mesh_scale))
        c->mesh_scale = 0.001;
    NEED(in_range(c->mesh_scale, 1e-6, 0, 1e3, 0),
         "chamber.scale: must be in [1e-6, 1000] (metres per file unit: "
         "0.001 for a file in mm)");
    NEED(c->mesh_axis >= 0 && c->mesh_axis <= 2,
         "chamber.axis: must be \"x\", \"y\" or \"z\" (the file's axis "
         "that is the jar axis)");
    int ng = given(c->mesh_center[0]) + given(c->mesh_center[1]) +
             given(c->mesh_center[2]);
    NEED(ng == 0 || ng == 3,
         "chamber.center: give all three coordinates or none");
    for (int k = 0; k < 3; k++) {
        if (ng == 0)
            c->mesh_center[k] = 0.5 * (sum->bbox_lo[k] + sum->bbox_hi[k]);
        NEED(isfinite(c->mesh_center[k]) && fabs(c->mesh_center[k]) <= 1e9,
             "chamber.center[%d]: must be a finite number (file units)", k);
    }
    /* The mill moves the jar about the centre: one outside the mesh's box
     * puts the jar's middle more than its half-size off the path the mill
     * gives a jar's centre (issue 19, defect 11: 1 m off a 50 mm jar ran
     * as an orbit of another radius, with no word). */
    for (int k = 0; k < 3; k++)
        NEED(c->mesh_center[k] >= sum->bbox_lo[k] &&
                 c->mesh_center[k] <= sum->bbox_hi[k],
             "chamber.center[%d]: %.6g is outside the mesh's box [%.6g, %.6g] "
             "(file units): the jar centre must lie inside the jar (leave "
             "it out for the box centre)",
             k, c->mesh_center[k], sum->bbox_lo[k], sum->bbox_hi[k]);
    for (int k = 0; k < 3; k++) {
        double mm = 1e3 * c->mesh_scale * (sum->bbox_hi[k] - sum->bbox_lo[k]);
        NEED(in_range(mm, 1.0, 0, 2000.0, 0),
             "chamber.scale: the mesh is %.4g x %.4g x %.4g mm at scale %g; "
             "each side must be in [1, 2000] mm (is the scale right?)",
             1e3 * c->mesh_scale * (sum->bbox_hi[0] - sum->bbox_lo[0]),
             1e3 * c->mesh_scale * (sum->bbox_hi[1] - sum->bbox_lo[1]),
             1e3 * c->mesh_scale * (sum->bbox_hi[2] - sum->bbox_lo[2]),
             c->mesh_scale);
    }
    /* V in mL = file volume * scale^3 (m^3) * 1e6 */
    double sc = c->mesh_scale;
    double V = sum->volume * sc * sc * sc * 1e6;
    NEED(in_range(V, 0.1, 0, 1e5, 0),
         "chamber.mesh: encloses %.4g mL at scale %g (must be in [0.1, "
         "100000] mL)",
         V, sc);
    NEED(!given(c->volume_ml) || fabs(c->volume_ml - V) <= 1e-9 * V,
         "chamber.volume_ml: %.6g mL does not match the mesh's %.6g mL "
         "(leave it out: the volume comes from the mesh)",
         c->volume_ml, V);
    if (!given(c->volume_ml))
        c->volume_ml = V;
    c->diameter_mm = c->length_mm = c->width_mm = c->depth_mm = NAN;
    return MS_OK;
}

/* An analytic shape carries no mesh fields. */
static void clear_mesh_fields(struct ms_chamber *c)
{
    c->mesh_sha256[0] = '\0';
    c->mesh_scale = NAN;
    c->mesh_axis = 2;
    for (int k = 0; k < 3; k++)
        c->mesh_center[k] = NAN;
    c->mesh_contacts = MS_MESH_MERGED;
    c->mesh = NULL;
}

static ms_err resolve_chamber_sizes(struct ms_spec *s, char *msg, size_t msglen)
{
    struct ms_chamber *c = &s->chamber;
    const double vdef = default_volume(s->mill);

    NEED(c->shape == MS_SHAPE_CYLINDER || c->shape == MS_SHAPE_OVAL ||
             c->shape == MS_SHAPE_MESH,
         "chamber.shape: must be \"cylinder\", \"oval\" or \"mesh\"");
#define DIM(f)                                                                 \
    NEED(!given(c->f) || in_range(c->f, 1.0, 0, 2000.0, 0),                    \
         "chamber." #f ": must be in [1, 2000] mm")
    DIM(diameter_mm);
    DIM(length_mm);
    DIM(width_mm);
    DIM(depth_mm);
#undef DIM
    NEED(!given(c->volume_ml) || in_range(c->volume_ml, 0.1, 0, 1e5, 0),
         "chamber.volume_ml: must be in [0.1, 100000] mL");
    NEED(in_range(c->mass_kg, 0.0, 0, 1e4, 0),
         "chamber.mass_kg: must be in [0, 10000] kg (0 or null = infinite)");
    NEED(c->mesh_contacts == MS_MESH_MERGED ||
             c->mesh_contacts == MS_MESH_PER_TRIANGLE,
         "chamber.contacts: must be \"merged\" or \"per_triangle\"");

    if (c->shape == MS_SHAPE_MESH)
        return resolve_mesh(s, msg, msglen);
    clear_mesh_fields(c);
    if (c->shape == MS_SHAPE_CYLINDER) {
        NEED(!given(c->width_mm) && !given(c->depth_mm),
             "chamber.%s: not a field of shape cylinder (use diameter_mm, "
             "length_mm, volume_ml)",
             given(c->width_mm) ? "width_mm" : "depth_mm");
        ms_err err = resolve_cylinder(s, vdef, msg, msglen);
        if (err != MS_OK)
            return err;
    } else {
        NEED(!given(c->diameter_mm),
             "chamber.diameter_mm: not a field of shape oval (use width_mm, "
             "length_mm, depth_mm, volume_ml)");
        ms_err err = resolve_oval(s, vdef, msg, msglen);
        if (err != MS_OK)
            return err;
        c->diameter_mm = NAN;
    }
    if (c->shape == MS_SHAPE_CYLINDER) {
        c->width_mm = NAN;
        c->depth_mm = NAN;
    }
    return MS_OK;
}

static ms_err resolve_chamber(struct ms_spec *s, char *msg, size_t msglen)
{
    const struct ms_chamber *c = &s->chamber;
    ms_err err = resolve_chamber_sizes(s, msg, msglen);

    if (err != MS_OK)
        return err;
    /* A volume derived from the sizes (or the mesh) obeys the range that a
     * given one does, so the resolved spec, whose canonical text states
     * it, decodes again (tests/fuzz/fuzz_job_spec.c found a 1.5 x 2 mm
     * cylinder that did not). */
    NEED(in_range(c->volume_ml, 0.1, 0, 1e5, 0),
         "chamber: its sizes give %.6g mL; a chamber must hold [0.1, "
         "100000] mL",
         c->volume_ml);
    return MS_OK;
}

/* Gravity, material, contact, time and seed: plain range checks. */
static ms_err check_physics(const struct ms_spec *s, char *msg, size_t msglen)
{
    for (int k = 0; k < 3; k++)
        NEED(in_range(s->gravity_m_s2[k], -1000.0, 0, 1000.0, 0),
             "gravity_m_s2[%d]: must be in [-1000, 1000] m/s^2", k);

    NEED(in_range(s->material.density_kg_m3, 100.0, 0, 30000.0, 0),
         "material.density_kg_m3: must be in [100, 30000] kg/m^3");
    NEED(in_range(s->material.shear_modulus_pa, 1e5, 0, 1e12, 0),
         "material.shear_modulus_pa: must be in [1e5, 1e12] Pa");
    NEED(in_range(s->material.poisson_ratio, 0.0, 0, 0.5, 1),
         "material.poisson_ratio: must be in [0, 0.5)");
    NEED(in_range(s->contact.restitution, 0.01, 0, 1.0, 0),
         "contact.restitution: must be in [0.01, 1]");
    NEED(in_range(s->contact.static_friction, 0.0, 0, 10.0, 0),
         "contact.static_friction: must be in [0, 10]");
    NEED(in_range(s->contact.rolling_friction, 0.0, 0, 1.0, 0),
         "contact.rolling_friction: must be in [0, 1]");
    NEED(in_range(s->time.settle_s, 0.0, 0, 10.0, 0),
         "time.settle_s: must be in [0, 10] s");
    NEED(in_range(s->time.warmup_s, 0.0, 0, 100.0, 0),
         "time.warmup_s: must be in [0, 100] s");
    NEED(in_range(s->time.measure_s, 0.0, 1, 1000.0, 0),
         "time.measure_s: must be in (0, 1000] s");
    NEED(in_range(s->time.timestep_fraction, 0.0, 1, 1.0, 0),
         "time.timestep_fraction: must be in (0, 1] of the Rayleigh step");
    NEED(s->seed <= (UINT64_C(1) << 53), "seed: must be in [0, 2^53]");
    return MS_OK;
}

/* The media fit the jar, and their count: explicit, or from the filling
 * ratio by Eq. 3 (when both are given they must agree). */
static ms_err resolve_media_count(struct ms_spec *s, char *msg, size_t msglen)
{
    /* Media: larger than the jar? */
    const struct ms_chamber *c = &s->chamber;
    double dmax = c->shape == MS_SHAPE_CYLINDER
                      ? fmin(c->diameter_mm, c->length_mm)
                      : fmin(c->width_mm, c->depth_mm);
    if (c->shape == MS_SHAPE_MESH) {
        const struct ms_mesh_summary *m = &c->mesh->sum;
        dmax = INFINITY;
        for (int k = 0; k < 3; k++)
            dmax = fmin(dmax,
                        1e3 * c->mesh_scale * (m->bbox_hi[k] - m->bbox_lo[k]));
    }
    NEED(s->media_diameter_mm < dmax,
         "media_diameter_mm: %.4g mm does not fit the chamber (must be < "
         "%.4g mm)",
         s->media_diameter_mm, dmax);

    /* Media count: Eq. 3, or explicit (then the two must agree). */
    if (s->media_count != 0) {
        NEED(s->media_count >= 1 && s->media_count <= MS_MAX_MEDIA,
             "media_count: must be in [1, %d]", MS_MAX_MEDIA);
        if (given(s->filling_ratio)) {
            NEED(in_range(s->filling_ratio, 0.0, 1, 1.0, 1),
                 "filling_ratio: must be in (0, 1)");
            int n = ms_media_from_filling(s->filling_ratio, c->volume_ml,
                                          s->media_diameter_mm);
            NEED(n == s->media_count,
                 "media_count: %d disagrees with filling_ratio %.6g, which "
                 "gives %d media (Eq. 3); give one of the two",
                 s->media_count, s->filling_ratio, n);
        } else {
            s->filling_ratio = filling_from_media(s->media_count, c->volume_ml,
                                                  s->media_diameter_mm);
            /* The filling this count makes (Eq. 3) is what the canonical
             * spec states, and a filling must lie in (0, 1): a count past
             * it would be stored in a form that does not decode again. */
            NEED(s->filling_ratio < 1.0,
                 "media_count: %d media of %.4g mm make a filling ratio of "
                 "%.4g by Eq. 3, more than the jar holds (must be < 1)",
                 s->media_count, s->media_diameter_mm, s->filling_ratio);
        }
    } else {
        NEED(given(s->filling_ratio),
             "filling_ratio: required unless media_count is given (in "
             "(0, 1))");
        NEED(in_range(s->filling_ratio, 0.0, 1, 1.0, 1),
             "filling_ratio: must be in (0, 1)");
        int n = ms_media_from_filling(s->filling_ratio, c->volume_ml,
                                      s->media_diameter_mm);
        NEED(n >= 1,
             "filling_ratio: %.6g gives no media of %.4g mm in %.4g mL "
             "(Eq. 3); raise it or give media_count",
             s->filling_ratio, s->media_diameter_mm, c->volume_ml);
        NEED(n <= MS_MAX_MEDIA,
             "filling_ratio: gives %d media, more than the limit %d", n,
             MS_MAX_MEDIA);
        s->media_count = n;
    }
    /* Whether the charge fits the placement lattice is ms_prepare's
     * question (setup.c): answering it walks the lattice, and resolving is
     * validation and defaults only. */
    return MS_OK;
}

ms_err ms_spec_resolve(struct ms_spec *s, char *msg, size_t msglen)
{
    const struct mill *m = mill_find(s->mill);
    NEED(m != NULL, "mill: unknown mill '%.32s'", s->mill);

    NEED(given(s->speed_rpm), "speed_rpm: required (rpm, in (0, %g])",
         m->max_speed_rpm);
    NEED(in_range(s->speed_rpm, 0.0, 1, m->max_speed_rpm, 0),
         "speed_rpm: must be in (0, %g] rpm for mill %s", m->max_speed_rpm,
         m->name);
    NEED(given(s->media_diameter_mm),
         "media_diameter_mm: required (mm, in [0.5, 100])");
    NEED(in_range(s->media_diameter_mm, 0.5, 0, 100.0, 0),
         "media_diameter_mm: must be in [0.5, 100] mm");
    NEED(in_range(s->sun_radius_mm, 1.0, 0, 1000.0, 0),
         "sun_radius_mm: must be in [1, 1000] mm");
    if (m->has_speed_ratio) {
        NEED(isfinite(s->speed_ratio), "speed_ratio: must be a finite number");
    } else {
        NEED(!given(s->speed_ratio),
             "speed_ratio: only for mills with a jar spin (planetary); "
             "mill %s has none",
             m->name);
    }
    if (m->check(s, msg, msglen) != 0)
        return MS_EINVAL;

    ms_err err = resolve_chamber(s, msg, msglen);
    if (err != MS_OK)
        return err;

    NEED(!s->output.frames || (isfinite(s->output.frames_every_s) &&
                               s->output.frames_every_s > 0.0),
         "output.frames.every_s: required, a finite number of seconds > 0");
    if (!s->output.frames)
        s->output.frames_every_s = 0.0;
    NEED(!s->output.collisions ||
             (s->output.collisions_max_events >= 0 &&
              s->output.collisions_max_events <= MS_MAX_COLLISION_EVENTS),
         "output.collisions.max_events: an integer in [1, 1000000000]");
    if (!s->output.collisions)
        s->output.collisions_max_events = 0;

    err = check_physics(s, msg, msglen);
    if (err == MS_OK)
        err = resolve_media_count(s, msg, msglen);
    return err;
}
