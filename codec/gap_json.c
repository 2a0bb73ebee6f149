/*
 * gap_json.c — experiment sets and gap reports as JSON; see gap_json.h.
 */
#include "codec_int.h"
#include "millsim/codec/gap_json.h"
#include "millsim/codec/grind_json.h"

#include <math.h>
#include <stdio.h>
#include <string.h>

static int get_number(const json_t *v, const char *path, double *out,
                      struct codec_error *err)
{
    if (!json_is_number(v) || !isfinite(json_number_value(v))) {
        codec_error_set(err, path, "%s", "expected a finite number");
        return -1;
    }
    *out = json_number_value(v);
    return 0;
}

static int number_array(const json_t *v, const char *path, double *out,
                        size_t *n, struct codec_error *err)
{
    char p[160];
    if (!json_is_array(v)) {
        codec_error_set(err, path, "%s", "expected an array of numbers");
        return -1;
    }
    if (json_array_size(v) > GAP_SERIES_MAX) {
        codec_error_set(err, path, "%s", "too many points (at most 256)");
        return -1;
    }
    for (size_t i = 0; i < json_array_size(v); i++) {
        snprintf(p, sizeof p, "%s[%zu]", path, i);
        if (get_number(json_array_get(v, i), p, &out[i], err) != 0)
            return -1;
    }
    *n = json_array_size(v);
    return 0;
}

/* measurements[i].conditions: job-spec fields plus "chambers". */
static int parse_conditions(const json_t *v, const char *base, const char *p,
                            struct gap_measurement *m, struct codec_error *err)
{
    char q[160];
    json_t *c, *ch;
    struct codec_error ce;

    if (!json_is_object(v)) {
        codec_error_set(err, p, "%s",
                        "expected an object (job-spec fields + chambers)");
        return -1;
    }
    c = json_deep_copy(v);
    if (c == NULL) {
        codec_error_set(err, p, "%s", "out of memory");
        return -1;
    }
    ch = json_object_get(c, "chambers");
    if (ch != NULL) {
        if (!json_is_integer(ch) || json_integer_value(ch) < 1 ||
            json_integer_value(ch) > 16) {
            json_decref(c);
            snprintf(q, sizeof q, "%s.conditions.chambers", base);
            codec_error_set(err, q, "%s", "expected an integer in [1, 16]");
            return -1;
        }
        m->chambers = (int)json_integer_value(ch);
        json_object_del(c, "chambers");
    }
    if (codec_spec_from_json(c, &m->spec, &ce) != 0) {
        json_decref(c);
        snprintf(q, sizeof q, "%.47s.conditions%s%.100s", base,
                 ce.field[0] ? "." : "", ce.field);
        codec_error_set(err, q, "%s", ce.message);
        return -1;
    }
    json_decref(c);
    return 0;
}

/* measurements[i].series: {"t_s": [...], "temperature_c": [...]}. */
static int parse_series(json_t *v, const char *p, struct gap_measurement *m,
                        struct codec_error *err)
{
    const char *k2;
    json_t *v2;
    size_t nt = 0, nT = 0;

    if (!json_is_object(v)) {
        codec_error_set(err, p, "%s",
                        "expected {\"t_s\": [...], \"temperature_c\": "
                        "[...]}");
        return -1;
    }
    json_object_foreach(v, k2, v2)
    {
        char p2[200];
        snprintf(p2, sizeof p2, "%s.%s", p, k2);
        if (strcmp(k2, "t_s") == 0) {
            if (number_array(v2, p2, m->t_s, &nt, err) != 0)
                return -1;
        } else if (strcmp(k2, "temperature_c") == 0) {
            if (number_array(v2, p2, m->temperature_c, &nT, err) != 0)
                return -1;
        } else {
            codec_error_set(err, p2, "%s",
                            "unknown field (t_s, temperature_c)");
            return -1;
        }
    }
    if (nt != nT) {
        codec_error_set(err, p, "%s", "t_s and temperature_c differ in length");
        return -1;
    }
    m->n_points = nt;
    return 0;
}

/* measurements[i].coolant: {"mass_kg": .., "cp_j_kg_k": ..}. */
static int parse_coolant(json_t *v, const char *p, struct gap_measurement *m,
                         struct codec_error *err)
{
    const char *k2;
    json_t *v2;

    if (!json_is_object(v)) {
        codec_error_set(err, p, "%s",
                        "expected {\"mass_kg\": .., \"cp_j_kg_k\": ..}");
        return -1;
    }
    json_object_foreach(v, k2, v2)
    {
        char p2[200];
        snprintf(p2, sizeof p2, "%s.%s", p, k2);
        if (strcmp(k2, "mass_kg") == 0) {
            if (get_number(v2, p2, &m->coolant_mass_kg, err) != 0)
                return -1;
        } else if (strcmp(k2, "cp_j_kg_k") == 0) {
            if (get_number(v2, p2, &m->coolant_cp_j_kg_k, err) != 0)
                return -1;
        } else {
            codec_error_set(err, p2, "%s",
                            "unknown field (mass_kg, cp_j_kg_k)");
            return -1;
        }
    }
    return 0;
}

/* The numeric members of a measurement, by name; NULL for any other key. */
static double *measurement_number(struct gap_measurement *m, const char *key)
{
    if (strcmp(key, "value") == 0)
        return &m->value;
    if (strcmp(key, "sigma") == 0)
        return &m->sigma;
    if (strcmp(key, "sigma_c") == 0)
        return &m->sigma_c;
    if (strcmp(key, "sigma_level_rel") == 0)
        return &m->sigma_level_rel;
    if (strcmp(key, "ambient_c") == 0)
        return &m->ambient_c;
    if (strcmp(key, "start_c") == 0)
        return &m->start_c;
    if (strcmp(key, "window_s") == 0)
        return &m->window_s;
    if (strcmp(key, "t_s") == 0)
        return &m->t_grind_s;
    return NULL;
}

/* psd: sizes_um, passing or sigma (an array there) into dst; their
 * lengths must agree (checked once all are read). */
static int psd_array(const json_t *v, const char *p, double *dst, size_t *n,
                     struct codec_error *err)
{
    double buf[GAP_SERIES_MAX];

    if (number_array(v, p, buf, n, err) != 0)
        return -1;
    if (*n < 2 || *n > GAP_PSD_MAX) {
        codec_error_set(err, p, "expected 2 to %d numbers (got %zu)",
                        GAP_PSD_MAX, *n);
        return -1;
    }
    memcpy(dst, buf, *n * sizeof *buf);
    return 0;
}

/* The psd members once read: all three, of one length. */
static int psd_complete(const struct gap_measurement *m, const char *base,
                        const size_t *len, struct codec_error *err)
{
    static const char *const names[3] = {"sizes_um", "passing", "sigma"};
    char p[160];

    for (int k = 0; k < 3; k++) {
        snprintf(p, sizeof p, "%s.%s", base, names[k]);
        if (len[k] == 0) {
            codec_error_set(err, p, "%s", "required for a psd (an array)");
            return -1;
        }
        if (len[k] != len[0]) {
            codec_error_set(err, p, "has %zu entries, sizes_um has %zu", len[k],
                            len[0]);
            return -1;
        }
    }
    if (!isfinite(m->t_grind_s)) {
        snprintf(p, sizeof p, "%s.t_s", base);
        codec_error_set(err, p, "%s", "required: the grinding time (s)");
        return -1;
    }
    return 0;
}

/* What every measurement must have once all its members are read. */
static int measurement_complete(const struct gap_measurement *m,
                                const char *base, int have_cond, int have_obs,
                                struct codec_error *err)
{
    char p[160];

    if (m->id[0] == '\0') {
        snprintf(p, sizeof p, "%s.id", base);
        codec_error_set(err, p, "%s", "required");
        return -1;
    }
    if (!have_cond) {
        snprintf(p, sizeof p, "%s.conditions", base);
        codec_error_set(err, p, "%s",
                        "required (mill, speed_rpm, media_diameter_mm, ...)");
        return -1;
    }
    if (!have_obs) {
        snprintf(p, sizeof p, "%s.observable", base);
        codec_error_set(err, p, "%s", "required");
        return -1;
    }
    if (m->observable == GAP_OBS_X50 && !isfinite(m->t_grind_s)) {
        snprintf(p, sizeof p, "%s.t_s", base);
        codec_error_set(err, p, "%s", "required: the grinding time (s)");
        return -1;
    }
    if (m->observable == GAP_OBS_PSD) {
        return 0; /* psd_complete */
    } else if (m->observable == GAP_OBS_TEMPERATURE) {
        if (m->n_points == 0) {
            snprintf(p, sizeof p, "%s.series", base);
            codec_error_set(err, p, "%s", "required for a temperature_series");
            return -1;
        }
    } else if (!isfinite(m->value) || !isfinite(m->sigma)) {
        snprintf(p, sizeof p, "%s.%s", base,
                 isfinite(m->value) ? "sigma" : "value");
        codec_error_set(err, p, "%s", "required for this observable");
        return -1;
    }
    return 0;
}

static int parse_measurement(const json_t *o, size_t i,
                             struct gap_measurement *m, struct codec_error *err)
{
    char base[48], p[160];
    const char *key;
    json_t *v;
    double *num;
    int have_obs = 0, have_cond = 0;
    size_t psd_len[3] = {0, 0, 0}; /* sizes_um, passing, sigma (array) */

    snprintf(base, sizeof base, "measurements[%zu]", i);
    if (!json_is_object(o)) {
        codec_error_set(err, base, "%s", "expected an object");
        return -1;
    }
    json_object_foreach((json_t *)o, key, v)
    {
        snprintf(p, sizeof p, "%s.%s", base, key);
        if (strcmp(key, "sizes_um") == 0 || strcmp(key, "passing") == 0 ||
            (strcmp(key, "sigma") == 0 && json_is_array(v))) {
            int k = key[0] == 's' && key[1] == 'i' && key[2] == 'z' ? 0
                    : key[0] == 'p'                                 ? 1
                                                                    : 2;
            double *dst = k == 0   ? m->sizes_um
                          : k == 1 ? m->passing
                                   : m->sigma_passing;
            if (psd_array(v, p, dst, &psd_len[k], err) != 0)
                return -1;
        } else if ((num = measurement_number(m, key)) != NULL) {
            if (get_number(v, p, num, err) != 0)
                return -1;
        } else if (strcmp(key, "id") == 0) {
            if (!json_is_string(v) || json_string_length(v) == 0 ||
                json_string_length(v) >= GAP_ID_MAX) {
                codec_error_set(err, p, "%s",
                                "expected a non-empty string (< 64 bytes)");
                return -1;
            }
            snprintf(m->id, sizeof m->id, "%s", json_string_value(v));
        } else if (strcmp(key, "conditions") == 0) {
            if (parse_conditions(v, base, p, m, err) != 0)
                return -1;
            have_cond = 1;
        } else if (strcmp(key, "observable") == 0) {
            int obs = json_is_string(v)
                          ? gap_observable_from_name(json_string_value(v))
                          : -1;
            if (obs < 0) {
                codec_error_set(err, p, "%s",
                                "expected one of power_w, power_heat_w, "
                                "temperature_series, collision_frequency_hz, "
                                "x50_um, psd");
                return -1;
            }
            m->observable = (enum gap_observable)obs;
            have_obs = 1;
        } else if (strcmp(key, "holdout") == 0) {
            if (!json_is_boolean(v)) {
                codec_error_set(err, p, "%s", "expected true or false");
                return -1;
            }
            m->holdout = json_is_true(v) ? 1 : 0;
        } else if (strcmp(key, "series") == 0) {
            if (parse_series(v, p, m, err) != 0)
                return -1;
        } else if (strcmp(key, "coolant") == 0) {
            if (parse_coolant(v, p, m, err) != 0)
                return -1;
        } else {
            codec_error_set(
                err, p, "%s",
                "unknown field (id, conditions, observable, value, sigma, "
                "holdout, series, coolant, ambient_c, sigma_c, "
                "sigma_level_rel, start_c, window_s, t_s, sizes_um, "
                "passing)");
            return -1;
        }
    }
    if (measurement_complete(m, base, have_cond, have_obs, err) != 0)
        return -1;
    if (m->observable == GAP_OBS_PSD) {
        if (psd_complete(m, base, psd_len, err) != 0)
            return -1;
        m->n_sizes = psd_len[0];
    } else if (psd_len[0] || psd_len[1] || psd_len[2]) {
        snprintf(p, sizeof p, "%s.%s", base,
                 psd_len[0]   ? "sizes_um"
                 : psd_len[1] ? "passing"
                              : "sigma");
        codec_error_set(err, p, "%s", "only for a psd");
        return -1;
    }
    return 0;
}

int gap_json_set_from(const json_t *root, struct gap_set *out,
                      struct codec_error *err)
{
    struct gap_set set;
    const json_t *ms;
    const char *key;
    json_t *v;
    char msg[320];

    memset(err, 0, sizeof *err);
    if (!json_is_object(root)) {
        codec_error_set(err, "", "%s",
                        "expected an object {\"name\", \"measurements\"}");
        return -1;
    }
    json_object_foreach((json_t *)root, key, v)
    {
        if (strcmp(key, "name") != 0 && strcmp(key, "measurements") != 0 &&
            strcmp(key, "powder") != 0) {
            codec_error_set(err, key, "%s",
                            "unknown field (name, measurements, powder)");
            return -1;
        }
    }
    ms = json_object_get(root, "measurements");
    if (!json_is_array(ms) || json_array_size(ms) == 0) {
        codec_error_set(err, "measurements", "%s",
                        "required: a non-empty array");
        return -1;
    }
    if (json_array_size(ms) > GAP_MEAS_MAX) {
        codec_error_set(err, "measurements", "%s", "too many (at most 1024)");
        return -1;
    }
    if (gap_set_init(&set, json_array_size(ms)) != MS_OK) {
        codec_error_set(err, "", "%s", "out of memory");
        return -1;
    }
    v = json_object_get(root, "name");
    if (v != NULL) {
        if (!json_is_string(v)) {
            codec_error_set(err, "name", "%s", "expected a string");
            goto bad;
        }
        snprintf(set.name, sizeof set.name, "%s", json_string_value(v));
    }
    v = json_object_get(root, "powder");
    if (v != NULL) {
        /* The material given (breakage) or fitted (none), docs/gap.md. */
        int given = json_is_object(v) && json_object_get(v, "breakage");
        if (grind_json_powder(v, "powder", given, &set.powder, err) != 0)
            goto bad;
        set.has_powder = 1;
    }
    for (size_t i = 0; i < set.n; i++)
        if (parse_measurement(json_array_get(ms, i), i, &set.m[i], err) != 0)
            goto bad;
    if (gap_set_validate(&set, msg, sizeof msg) != MS_OK) {
        /* "measurements[i] (id): field: problem" -> field, problem */
        const char *sep = strstr(msg, "): ");
        const char *sep2 = sep ? strstr(sep + 3, ": ") : NULL;
        if (sep && sep2) {
            char field[128];
            const char *b = strchr(msg, ' ');
            snprintf(field, sizeof field, "%.*s.%.*s", (int)(b - msg), msg,
                     (int)(sep2 - sep - 3), sep + 3);
            codec_error_set(err, field, "%s", sep2 + 2);
        } else {
            codec_error_set(err, "", "%s", msg);
        }
        goto bad;
    }
    *out = set;
    return 0;
bad:
    gap_set_cleanup(&set);
    return -1;
}

json_t *gap_json_powder_to(const struct grind_powder *p)
{
    json_t *o = json_object(), *feed = json_object();
    json_t *x = json_array(), *q = json_array();

    json_object_set_new(o, "mass_g", json_real(p->mass_g));
    json_object_set_new(o, "density_kg_m3", json_real(p->density_kg_m3));
    json_object_set_new(o, "bulk_porosity", json_real(p->bulk_porosity));
    for (int k = 0; k < p->n_feed; k++) {
        json_array_append_new(x, json_real(p->feed_sizes_um[k]));
        json_array_append_new(q, json_real(p->feed_passing[k]));
    }
    json_object_set_new(feed, "sizes_um", x);
    json_object_set_new(feed, "passing", q);
    json_object_set_new(o, "feed", feed);
    if (isfinite(p->min_size_um))
        json_object_set_new(o, "min_size_um", json_real(p->min_size_um));
    if (p->active_given) {
        json_t *a = json_object();
        json_object_set_new(a, "model", json_string("given"));
        json_object_set_new(a, "kg", json_real(p->active_kg));
        json_object_set_new(o, "active_mass", a);
    }
    if (p->breakage.model == GRIND_VOGEL_PEUKERT &&
        isfinite(p->breakage.f_mat_kg_per_j_m) &&
        isfinite(p->breakage.x_wmin_j_m_per_kg)) {
        json_t *b = json_object();
        json_object_set_new(b, "model", json_string("vogel_peukert"));
        json_object_set_new(b, "f_mat_kg_per_j_m",
                            json_real(p->breakage.f_mat_kg_per_j_m));
        json_object_set_new(b, "x_wmin_j_m_per_kg",
                            json_real(p->breakage.x_wmin_j_m_per_kg));
        json_object_set_new(o, "breakage", b);
    }
    if (p->breakage.model == GRIND_CHO_AUSTIN && isfinite(p->breakage.a) &&
        isfinite(p->breakage.m) && isfinite(p->breakage.c_j_per_g))
        json_object_set_new(o, "breakage",
                            json_pack("{s:s,s:f,s:f,s:f}", "model",
                                      "cho_austin", "a", p->breakage.a, "m",
                                      p->breakage.m, "c_j_per_g",
                                      p->breakage.c_j_per_g));
    /* Austin's breakage function, when it is not the default. */
    if ((isfinite(p->bfun.phi) && p->bfun.phi != GRIND_BFUN_PHI) ||
        (isfinite(p->bfun.gamma) && p->bfun.gamma != GRIND_BFUN_GAMMA) ||
        (isfinite(p->bfun.beta) && p->bfun.beta != GRIND_BFUN_BETA)) {
        json_t *f = json_object();
        if (isfinite(p->bfun.phi))
            json_object_set_new(f, "phi", json_real(p->bfun.phi));
        if (isfinite(p->bfun.gamma))
            json_object_set_new(f, "gamma", json_real(p->bfun.gamma));
        if (isfinite(p->bfun.beta))
            json_object_set_new(f, "beta", json_real(p->bfun.beta));
        json_object_set_new(o, "breakage_function", f);
    }
    return o;
}

json_t *gap_json_set_to(const struct gap_set *set)
{
    json_t *root = json_object(), *arr = json_array();

    json_object_set_new(root, "name", json_string(set->name));
    if (set->has_powder)
        json_object_set_new(root, "powder", gap_json_powder_to(&set->powder));
    for (size_t i = 0; i < set->n; i++) {
        const struct gap_measurement *m = &set->m[i];
        json_t *o = json_object();
        json_t *cond = codec_spec_to_json(&m->spec);
        json_object_set_new(cond, "chambers", json_integer(m->chambers));
        json_object_set_new(o, "id", json_string(m->id));
        json_object_set_new(o, "conditions", cond);
        json_object_set_new(o, "observable",
                            json_string(gap_observable_name(m->observable)));
        if (m->observable == GAP_OBS_TEMPERATURE) {
            json_t *s = json_object(), *t = json_array(), *T = json_array();
            for (size_t k = 0; k < m->n_points; k++) {
                json_array_append_new(t, json_real(m->t_s[k]));
                json_array_append_new(
                    T, json_real(round(m->temperature_c[k] * 1e4) / 1e4));
            }
            json_object_set_new(s, "t_s", t);
            json_object_set_new(s, "temperature_c", T);
            json_object_set_new(o, "series", s);
            json_object_set_new(o, "sigma_c", num(m->sigma_c));
            if (m->sigma_level_rel > 0.0)
                json_object_set_new(o, "sigma_level_rel",
                                    json_real(m->sigma_level_rel));
        } else if (m->observable == GAP_OBS_PSD) {
            json_t *x = json_array(), *q = json_array(), *s = json_array();
            for (size_t k = 0; k < m->n_sizes; k++) {
                json_array_append_new(x, json_real(m->sizes_um[k]));
                json_array_append_new(
                    q, json_real(round(m->passing[k] * 1e5) / 1e5));
                json_array_append_new(s, json_real(m->sigma_passing[k]));
            }
            json_object_set_new(o, "t_s", num(m->t_grind_s));
            json_object_set_new(o, "sizes_um", x);
            json_object_set_new(o, "passing", q);
            json_object_set_new(o, "sigma", s);
        } else {
            json_object_set_new(o, "value", num(m->value));
            json_object_set_new(o, "sigma", num(m->sigma));
            if (m->observable == GAP_OBS_X50)
                json_object_set_new(o, "t_s", num(m->t_grind_s));
        }
        if (m->observable == GAP_OBS_TEMPERATURE ||
            m->observable == GAP_OBS_POWER_HEAT) {
            json_t *c = json_object();
            json_object_set_new(c, "mass_kg", json_real(m->coolant_mass_kg));
            json_object_set_new(c, "cp_j_kg_k",
                                json_real(m->coolant_cp_j_kg_k));
            json_object_set_new(o, "coolant", c);
            if (isfinite(m->ambient_c))
                json_object_set_new(o, "ambient_c", json_real(m->ambient_c));
        }
        if (m->observable == GAP_OBS_POWER_HEAT) {
            if (isfinite(m->start_c))
                json_object_set_new(o, "start_c", json_real(m->start_c));
            json_object_set_new(o, "window_s", json_real(m->window_s));
        }
        if (m->holdout != GAP_HOLDOUT_UNSET)
            json_object_set_new(o, "holdout", json_boolean(m->holdout == 1));
        json_array_append_new(arr, o);
    }
    json_object_set_new(root, "measurements", arr);
    return root;
}

static json_t *slope(const struct gap_slope *s)
{
    json_t *o = json_object();
    json_object_set_new(o, "slope", num(s->slope));
    json_object_set_new(o, "stderr", num(s->stderr_));
    return o;
}

/* "effect.param" of a compound cause's parameter. */
static json_t *param_path(enum gap_effect e, int k)
{
    char buf[96];
    snprintf(buf, sizeof buf, "%s.%s", gap_effect_name(e),
             gap_effect_param_name(e, k));
    return json_string(buf);
}

/* The object of one fitted effect, a cause or a candidate: effect,
 * location, params and param_stderr by parameter name (in this order;
 * the caller adds the rest). New reference. */
static json_t *effect_fit_to(enum gap_effect e, int n, const double *params,
                             const double *param_stderr)
{
    json_t *o = json_object(), *p = json_object(), *ps = json_object();

    for (int k = 0; k < n; k++) {
        const char *name = gap_effect_param_name(e, k);
        json_object_set_new(p, name, num(params[k]));
        json_object_set_new(ps, name, num(param_stderr[k]));
    }
    json_object_set_new(o, "effect", json_string(gap_effect_name(e)));
    json_object_set_new(o, "location",
                        json_string(gap_location_name(gap_effect_location(e))));
    json_object_set_new(o, "params", p);
    json_object_set_new(o, "param_stderr", ps);
    return o;
}

/* causes, param_correlations, causes_excluded (gap.h). */
static void compound_to(const struct gap_report *r, json_t *root)
{
    json_t *causes = json_array(), *corr = json_array(), *ex = json_array();

    for (int j = 0; j < r->n_causes; j++) {
        const struct gap_cause *c = &r->causes[j];
        json_t *o =
            effect_fit_to(c->effect, c->n_params, c->params, c->param_stderr);
        json_object_set_new(o, "shrink_added", num(c->shrink_added));
        json_object_set_new(o, "holdout_chi2_gain", num(c->holdout_gain));
        json_object_set_new(o, "margin", num(c->margin));
        json_array_append_new(causes, o);
    }
    for (int j = 0; j < r->n_corr; j++) {
        const struct gap_corr *c = &r->corr[j];
        json_array_append_new(
            corr,
            json_pack("{s:o,s:o,s:o}", "a", param_path(c->effect_a, c->param_a),
                      "b", param_path(c->effect_b, c->param_b), "r",
                      num(c->r)));
    }
    for (int j = 0; j < r->n_excluded; j++)
        json_array_append_new(ex,
                              json_pack("{s:s,s:s}", "effect",
                                        gap_effect_name(r->excluded[j].effect),
                                        "reason", r->excluded[j].reason));
    json_object_set_new(root, "causes", causes);
    json_object_set_new(root, "param_correlations", corr);
    json_object_set_new(root, "causes_excluded", ex);
}

/* An array of n doubles (NAN as null). New reference. */
static json_t *nums(const double *v, size_t n)
{
    json_t *a = json_array();
    for (size_t k = 0; k < n; k++)
        json_array_append_new(a, num(v[k]));
    return a;
}

/* A size measurement's curves (gap.h, docs/gap.md#size-distributions):
 * t_s; for a psd its sizes_um and simulated_passing (raw DEM); under the
 * cause cause_simulated (x50) and, for a psd, cause_passing, null when
 * the cause is none. */
static void size_curves_to(const struct gap_meas_report *m, json_t *o)
{
    int psd = m->observable == GAP_OBS_PSD;

    json_object_set_new(o, "t_s", num(m->t_s));
    if (psd) {
        json_object_set_new(o, "sizes_um", nums(m->sizes_um, m->n_sizes));
        json_object_set_new(o, "simulated_passing",
                            nums(m->sim_passing, m->n_sizes));
    }
    json_object_set_new(o, "cause_simulated",
                        m->has_cause ? num(m->cause_x50_um) : json_null());
    if (psd)
        json_object_set_new(o, "cause_passing",
                            m->has_cause ? nums(m->cause_passing, m->n_sizes)
                                         : json_null());
}

json_t *gap_json_report_to(const struct gap_report *r)
{
    json_t *root = json_object(), *gap = json_object(), *per = json_array();
    json_t *where = json_object(), *dep = json_object(), *cands = json_array();
    json_t *hold = json_object(), *ids = json_array(), *hper = json_array();

    json_object_set_new(gap, "rms_log", num(r->rms_log));
    json_object_set_new(gap, "bias_log", num(r->bias_log));
    json_object_set_new(gap, "significant", json_boolean(r->significant));
    json_object_set_new(gap, "chi2", num(r->chi2));
    json_object_set_new(gap, "dof", json_integer(r->dof));
    json_object_set_new(gap, "p_value", num(r->p_value));
    for (size_t i = 0; i < r->n; i++) {
        const struct gap_meas_report *m = &r->per[i];
        json_t *o = json_object();
        json_object_set_new(o, "id", json_string(m->id));
        json_object_set_new(o, "observable",
                            json_string(gap_observable_name(m->observable)));
        json_object_set_new(o, "measured", num(m->measured));
        json_object_set_new(o, "simulated", num(m->simulated));
        json_object_set_new(o, "log_ratio", num(m->log_ratio));
        json_object_set_new(o, "sigma_log", num(m->sigma_log));
        json_object_set_new(o, "error_log", num(m->error_log));
        if (gap_observable_is_size(m->observable))
            size_curves_to(m, o);
        json_array_append_new(per, o);
        if (m->holdout) {
            json_t *h = json_object();
            json_array_append_new(ids, json_string(m->id));
            json_object_set_new(h, "id", json_string(m->id));
            json_object_set_new(h, "before", num(m->holdout_before));
            json_object_set_new(h, "after", num(m->holdout_after));
            json_array_append_new(hper, h);
        }
    }
    json_object_set_new(gap, "per_measurement", per);
    json_object_set_new(root, "gap", gap);
    if (r->material != 0) { /* size observables: the kinetics' material */
        json_t *mat = json_object();
        json_object_set_new(mat, "source",
                            json_string(r->material == 1 ? "given" : "fitted"));
        json_object_set_new(mat, "f_mat_kg_per_j_m", num(r->f_mat_kg_per_j_m));
        json_object_set_new(mat, "x_wmin_j_m_per_kg",
                            num(r->x_wmin_j_m_per_kg));
        if (r->material == 2) {
            json_object_set_new(mat, "f_mat_stderr", num(r->f_mat_stderr));
            json_object_set_new(mat, "x_wmin_stderr", num(r->x_wmin_stderr));
            json_object_set_new(mat, "correlation",
                                num(r->material_correlation));
            json_object_set_new(mat, "chi2", num(r->material_chi2));
            json_object_set_new(mat, "dof", json_integer(r->material_dof));
            json_object_set_new(mat, "p", num(r->material_p));
            json_object_set_new(mat, "fit",
                                json_string(r->material_poor ? "poor" : "ok"));
        }
        json_object_set_new(root, "material", mat);
    }

    json_object_set_new(dep, "speed_rpm", slope(&r->dep[GAP_DEP_SPEED]));
    json_object_set_new(dep, "media_diameter_mm",
                        slope(&r->dep[GAP_DEP_MEDIA]));
    json_object_set_new(dep, "filling_ratio", slope(&r->dep[GAP_DEP_FILLING]));
    json_object_set_new(dep, "chambers", slope(&r->dep[GAP_DEP_CHAMBERS]));
    if (r->planetary) { /* the planetary mill's own axes */
        json_object_set_new(dep, "speed_ratio",
                            slope(&r->dep[GAP_DEP_SPEED_RATIO]));
        json_object_set_new(dep, "sun_radius_mm",
                            slope(&r->dep[GAP_DEP_SUN_RADIUS]));
    }
    json_object_set_new(dep, "time_s", slope(&r->dep[GAP_DEP_TIME]));
    json_object_set_new(where, "dependence", dep);
    json_object_set_new(where, "location",
                        json_string(gap_location_name(r->location)));
    json_object_set_new(where, "summary", json_string(r->summary));
    json_object_set_new(root, "where", where);

    for (int k = 0; k < r->n_candidates; k++) {
        const struct gap_candidate *c = &r->cand[k];
        json_t *o =
            effect_fit_to(c->effect, c->n_params, c->params, c->param_stderr);
        json_object_set_new(o, "train_rms_log", num(c->train_rms_log));
        json_object_set_new(o, "holdout_rms_log", num(c->holdout_rms_log));
        json_object_set_new(o, "holdout_chi2", num(c->holdout_chi2));
        json_object_set_new(o, "score", num(c->score));
        json_object_set_new(o, "lambda", num(c->lambda));
        json_object_set_new(o, "identifiable", json_boolean(c->identifiable));
        json_object_set_new(o, "note", json_string(c->note));
        json_array_append_new(cands, o);
    }
    json_object_set_new(root, "candidates", cands);
    json_object_set_new(
        root, "cause",
        json_string(r->cause >= 0 ? gap_effect_name((enum gap_effect)r->cause)
                                  : "none"));
    json_object_set_new(hold, "ids", ids);
    json_object_set_new(
        hold, "mode",
        json_string(r->holdout_given ? "given" : "leave_one_group_out"));
    json_object_set_new(hold, "folds", json_integer(r->n_folds));
    json_object_set_new(hold, "rms_log_before", num(r->rms_before));
    json_object_set_new(hold, "rms_log_after", num(r->rms_after));
    json_object_set_new(hold, "shrink", num(r->shrink));
    json_object_set_new(hold, "noise_floor", num(r->noise_floor));
    json_object_set_new(hold, "shrink_explainable", num(r->shrink_explainable));
    json_object_set_new(hold, "passes", num(r->passes));
    json_object_set_new(hold, "per_measurement", hper);
    json_object_set_new(root, "holdout", hold);
    compound_to(r, root);
    json_object_set_new(root, "next_experiments",
                        gap_json_next_items_to(&r->next));
    json_object_set_new(root, "next_questions",
                        gap_json_next_questions_to(&r->next));
    json_object_set_new(root, "next_dem_runs", gap_json_next_runs_to(&r->next));
    return root;
}

json_t *gap_json_truth_multi_to(const struct gap_truth *t, uint64_t seed,
                                const char *set_name)
{
    json_t *o, *arr = json_array();
    char names[256] = "";
    size_t used = 0;

    if (t->n == 1)
        return gap_json_truth_to(t->effect[0], t->params[0], seed, set_name);
    for (int j = 0; j < t->n; j++) {
        int w = snprintf(names + used, sizeof names - used, "%s%s",
                         j ? "+" : "", gap_effect_name(t->effect[j]));
        if (w > 0 && (size_t)w < sizeof names - used)
            used += (size_t)w;
        json_array_append_new(
            arr, gap_json_truth_to(t->effect[j], t->params[j], seed, set_name));
    }
    /* "effect" names them all ("a+b"); "effects" holds each with its
     * parameters and location, as a single truth has them. */
    o = json_pack("{s:s,s:s,s:I}", "set", set_name, "effect", names, "seed",
                  (json_int_t)seed);
    for (size_t j = 0; j < json_array_size(arr); j++) {
        json_object_del(json_array_get(arr, j), "set");
        json_object_del(json_array_get(arr, j), "seed");
    }
    json_object_set_new(o, "effects", arr);
    return o;
}

json_t *gap_json_truth_to(enum gap_effect e, const double *params,
                          uint64_t seed, const char *set_name)
{
    json_t *o = json_object(), *p = json_object();
    for (int j = 0; j < gap_effect_n_params(e); j++)
        json_object_set_new(p, gap_effect_param_name(e, j),
                            json_real(params[j]));
    json_object_set_new(o, "set", json_string(set_name));
    json_object_set_new(o, "effect", json_string(gap_effect_name(e)));
    json_object_set_new(o, "params", p);
    json_object_set_new(o, "location",
                        json_string(gap_location_name(gap_effect_location(e))));
    json_object_set_new(o, "seed", json_integer((json_int_t)seed));
    return o;
}
