/*
 * result_json.c — the result object and its spectrum as JSON, and back
 * (docs/job-spec.md#the-result-object): codec_result_to_json(),
 * codec_spectrum_to_json(), codec_result_from_json() of millsim/codec/codec.h.
 *
 * Every quantity that could not be computed (NAN) is written as null; the
 * reader turns an absent or null member back into NAN (integers 0) and
 * refuses wrong types and spectrum arrays of the wrong length.
 *
 * Thread-safety: all functions are reentrant; they keep no state.
 */
#include "millsim/codec/codec.h"

#include "codec_int.h"

#include <math.h>
#include <stddef.h>
#include <stdint.h>
#include <stdio.h>
#include <string.h>

/* ------------------------------------------------------------- results */

/* The spectrum of one contact class, or NULL when it is unknown (every
 * bin NAN: a result stored before the classes were kept). */
static json_t *class_spectrum(const struct ms_by_contact *c)
{
    int known = 0;
    for (int i = 0; i < MS_SPECTRUM_BINS; i++)
        known |= !isnan(c->collisions_per_s[i]);
    json_t *a = known ? json_array() : NULL;
    for (int i = 0; a != NULL && i < MS_SPECTRUM_BINS; i++)
        json_array_append_new(a, num(c->collisions_per_s[i]));
    return a;
}

json_t *codec_spectrum_to_json(const struct ms_result *r)
{
    json_t *o = json_object();
    json_t *edges = json_array();
    json_t *rate = json_array();

    if (o == NULL || edges == NULL || rate == NULL) {
        json_decref(rate);
        json_decref(edges);
        json_decref(o);
        return NULL;
    }
    for (int i = 0; i <= MS_SPECTRUM_BINS; i++)
        json_array_append_new(edges, num(r->bin_edges_j[i]));
    for (int i = 0; i < MS_SPECTRUM_BINS; i++)
        json_array_append_new(rate, num(r->collisions_per_s[i]));
    json_object_set_new(o, "bin_edges_j", edges);
    json_object_set_new(o, "collisions_per_s", rate);
    /* additive (docs/job-spec.md#the-result-object): the same bins split
     * by contact class, for breakage models that take one per class */
    json_t *mm = class_spectrum(&r->media_media);
    json_t *mw = class_spectrum(&r->media_wall);
    if (mm != NULL)
        json_object_set_new(o, "media_media", mm);
    if (mw != NULL)
        json_object_set_new(o, "media_wall", mw);
    return o;
}

static json_t *by_contact(const struct ms_by_contact *c)
{
    return json_pack("{s:o, s:o, s:o}", "collision_frequency_hz",
                     num(c->collision_frequency_hz), "normal_mean_j",
                     num(c->normal_mean_j), "power_normal_w",
                     num(c->power_normal_w));
}

/* The warnings as [{"code", "detail"}] (docs/job-spec.md#warnings). */
static json_t *warnings_to_json(const struct ms_result *r)
{
    json_t *a = json_array();

    for (int i = 0; a != NULL && i < r->n_warnings && i < MS_WARNINGS_MAX;
         i++) {
        json_t *w = json_pack("{s:s, s:s}", "code", r->warnings[i].code,
                              "detail", r->warnings[i].detail);
        if (w == NULL || json_array_append_new(a, w) != 0) {
            json_decref(a);
            return NULL;
        }
    }
    return a;
}

json_t *codec_result_to_json(const struct ms_result *r)
{
    json_t *o;

    /* json_pack "o" steals; a NULL member makes the whole pack fail and
     * release what it already holds. */
    o = json_pack(
        "{s:I, s:o, s:o,"
        " s:{s:o, s:o, s:o},"
        " s:{s:o, s:o, s:o},"
        " s:{s:o, s:o, s:o, s:o, s:o},"
        " s:{s:o, s:o},"
        " s:o,"
        " s:{s:o, s:o, s:o, s:o, s:o, s:o},"
        " s:o, s:i,"
        " s:{s:o, s:I, s:o, s:i, s:s?}}",
        "media_count", (json_int_t)r->media_count, "timestep_s",
        num(r->timestep_s), "collision_frequency_hz",
        num(r->collision_frequency_hz),
        /* */
        "stressing_energy_j", "normal_mean", num(r->se_normal_mean_j),
        "total_mean", num(r->se_total_mean_j), "event_dissipated_mean",
        num(r->event_dissipated_mean_j),
        /* */
        "power_w", "normal", num(r->power_normal_w), "total",
        num(r->power_total_w), "drive", num(r->power_drive_w),
        /* */
        "stderr", "collision_frequency_hz",
        num(r->stderr_.collision_frequency_hz), "normal_mean",
        num(r->stderr_.normal_mean), "power_total", num(r->stderr_.power_total),
        "power_normal", num(r->stderr_.power_normal), "power_drive",
        num(r->stderr_.power_drive),
        /* */
        "by_contact", "media_media", by_contact(&r->media_media), "media_wall",
        by_contact(&r->media_wall),
        /* */
        "spectrum", codec_spectrum_to_json(r),
        /* */
        "energy_balance", "drive_j", num(r->energy_balance.drive_j),
        "dissipated_j", num(r->energy_balance.dissipated_j), "kinetic_change_j",
        num(r->energy_balance.kinetic_change_j), "potential_change_j",
        num(r->energy_balance.potential_change_j), "elastic_change_j",
        num(r->energy_balance.elastic_change_j), "residual_rel",
        num(r->energy_balance.residual_rel),
        /* */
        "measured_s", num(r->measured_s), "batches", r->batches,
        /* */
        "performance", "wall_s", num(r->performance.wall_s), "steps",
        (json_int_t)r->performance.steps, "particle_steps_per_s",
        num(r->performance.particle_steps_per_s), "threads",
        r->performance.threads, "simd",
        r->performance.simd > MS_SIMD_AUTO ? ms_simd_name(r->performance.simd)
                                           : NULL);
    if (o != NULL && json_object_set_new(o, "warnings", warnings_to_json(r))) {
        json_decref(o);
        return NULL;
    }
    return o;
}

/* "warnings": absent or null reads as none (rows stored before the
 * warnings existed); otherwise an array of {code, detail} strings. */
static int get_warnings(const json_t *obj, struct ms_result *r)
{
    const json_t *a = json_object_get(obj, "warnings");
    const json_t *w;
    size_t i;

    r->n_warnings = 0;
    if (a == NULL || json_is_null(a))
        return 0;
    if (!json_is_array(a) || json_array_size(a) > MS_WARNINGS_MAX)
        return -1;
    json_array_foreach(a, i, w)
    {
        const char *code = json_string_value(json_object_get(w, "code"));
        const char *detail = json_string_value(json_object_get(w, "detail"));
        if (code == NULL || detail == NULL)
            return -1;
        snprintf(r->warnings[i].code, sizeof r->warnings[i].code, "%s", code);
        snprintf(r->warnings[i].detail, sizeof r->warnings[i].detail, "%s",
                 detail);
        r->n_warnings++;
    }
    return 0;
}

/* Result decoding is lenient about absence (older stored rows may lack a
 * field: it reads as NAN) but strict about types. */
static int get_num(const json_t *o, const char *key, double *out)
{
    const json_t *v = json_object_get(o, key);

    if (v == NULL || json_is_null(v)) {
        *out = NAN;
        return 0;
    }
    if (!json_is_number(v))
        return -1;
    *out = json_number_value(v);
    return 0;
}

static int get_int(const json_t *o, const char *key, long long *out)
{
    const json_t *v = json_object_get(o, key);

    *out = 0;
    if (v == NULL || json_is_null(v))
        return 0;
    if (!json_is_integer(v))
        return -1;
    *out = (long long)json_integer_value(v);
    return 0;
}

/* A member object; an absent one reads as an empty object. */
static const json_t *get_obj(const json_t *o, const char *key, int *bad)
{
    const json_t *v = json_object_get(o, key);

    if (v == NULL || json_is_null(v))
        return NULL;
    if (!json_is_object(v))
        *bad = 1;
    return json_is_object(v) ? v : NULL;
}

static int get_num_in(const json_t *parent, const char *key, double *out)
{
    if (parent == NULL) {
        *out = NAN;
        return 0;
    }
    return get_num(parent, key, out);
}

static int get_array(const json_t *o, const char *key, double *out, size_t n)
{
    const json_t *a = o ? json_object_get(o, key) : NULL;

    for (size_t i = 0; i < n; i++)
        out[i] = NAN;
    if (a == NULL || json_is_null(a))
        return 0;
    if (!json_is_array(a) || json_array_size(a) != n)
        return -1;
    for (size_t i = 0; i < n; i++) {
        const json_t *e = json_array_get(a, i);
        if (json_is_null(e))
            continue;
        if (!json_is_number(e))
            return -1;
        out[i] = json_number_value(e);
    }
    return 0;
}

int codec_result_from_json(const json_t *obj, struct ms_result *out)
{
    struct ms_result r;
    long long n = 0;
    int bad = 0;

    if (!json_is_object(obj))
        return -1;
    memset(&r, 0, sizeof r);

    const json_t *se = get_obj(obj, "stressing_energy_j", &bad);
    const json_t *pw = get_obj(obj, "power_w", &bad);
    const json_t *sd = get_obj(obj, "stderr", &bad);
    const json_t *bc = get_obj(obj, "by_contact", &bad);
    const json_t *mm = bc ? get_obj(bc, "media_media", &bad) : NULL;
    const json_t *mw = bc ? get_obj(bc, "media_wall", &bad) : NULL;
    const json_t *sp = get_obj(obj, "spectrum", &bad);
    const json_t *eb = get_obj(obj, "energy_balance", &bad);
    const json_t *pf = get_obj(obj, "performance", &bad);

    bad |= get_int(obj, "media_count", &n) < 0;
    if (n < 0 || n > INT32_MAX)
        bad = 1;
    r.media_count = (int)n;
    bad |= get_num(obj, "timestep_s", &r.timestep_s) < 0;
    bad |=
        get_num(obj, "collision_frequency_hz", &r.collision_frequency_hz) < 0;
    bad |= get_num_in(se, "normal_mean", &r.se_normal_mean_j) < 0;
    bad |= get_num_in(se, "total_mean", &r.se_total_mean_j) < 0;
    bad |=
        get_num_in(se, "event_dissipated_mean", &r.event_dissipated_mean_j) < 0;
    bad |= get_num_in(pw, "normal", &r.power_normal_w) < 0;
    bad |= get_num_in(pw, "total", &r.power_total_w) < 0;
    bad |= get_num_in(pw, "drive", &r.power_drive_w) < 0;
    bad |= get_num_in(sd, "collision_frequency_hz",
                      &r.stderr_.collision_frequency_hz) < 0;
    bad |= get_num_in(sd, "normal_mean", &r.stderr_.normal_mean) < 0;
    bad |= get_num_in(sd, "power_total", &r.stderr_.power_total) < 0;
    bad |= get_num_in(sd, "power_normal", &r.stderr_.power_normal) < 0;
    bad |= get_num_in(sd, "power_drive", &r.stderr_.power_drive) < 0;

    const json_t *parts[2] = {mm, mw};
    struct ms_by_contact *dst[2] = {&r.media_media, &r.media_wall};
    for (int i = 0; i < 2; i++) {
        bad |= get_num_in(parts[i], "collision_frequency_hz",
                          &dst[i]->collision_frequency_hz) < 0;
        bad |=
            get_num_in(parts[i], "normal_mean_j", &dst[i]->normal_mean_j) < 0;
        bad |=
            get_num_in(parts[i], "power_normal_w", &dst[i]->power_normal_w) < 0;
    }

    bad |=
        get_array(sp, "bin_edges_j", r.bin_edges_j, MS_SPECTRUM_BINS + 1) < 0;
    bad |= get_array(sp, "collisions_per_s", r.collisions_per_s,
                     MS_SPECTRUM_BINS) < 0;
    bad |= get_array(sp, "media_media", r.media_media.collisions_per_s,
                     MS_SPECTRUM_BINS) < 0;
    bad |= get_array(sp, "media_wall", r.media_wall.collisions_per_s,
                     MS_SPECTRUM_BINS) < 0;

    bad |= get_num_in(eb, "drive_j", &r.energy_balance.drive_j) < 0;
    bad |= get_num_in(eb, "dissipated_j", &r.energy_balance.dissipated_j) < 0;
    bad |= get_num_in(eb, "kinetic_change_j",
                      &r.energy_balance.kinetic_change_j) < 0;
    bad |= get_num_in(eb, "potential_change_j",
                      &r.energy_balance.potential_change_j) < 0;
    bad |= get_num_in(eb, "elastic_change_j",
                      &r.energy_balance.elastic_change_j) < 0;
    bad |= get_num_in(eb, "residual_rel", &r.energy_balance.residual_rel) < 0;

    bad |= get_num(obj, "measured_s", &r.measured_s) < 0;
    bad |= get_int(obj, "batches", &n) < 0;
    if (n < 0 || n > INT32_MAX)
        bad = 1;
    r.batches = (int)n;

    bad |= get_num_in(pf, "wall_s", &r.performance.wall_s) < 0;
    n = 0;
    if (pf != NULL)
        bad |= get_int(pf, "steps", &n) < 0;
    if (n < 0)
        bad = 1;
    r.performance.steps = (uint64_t)n;
    bad |= get_num_in(pf, "particle_steps_per_s",
                      &r.performance.particle_steps_per_s) < 0;
    n = 0;
    if (pf != NULL)
        bad |= get_int(pf, "threads", &n) < 0;
    if (n < 0 || n > INT32_MAX)
        bad = 1;
    r.performance.threads = (int)n;
    {
        /* absent or null in results stored before it was written */
        const json_t *sj = pf ? json_object_get(pf, "simd") : NULL;
        int path = json_is_string(sj) ? ms_simd_from_name(json_string_value(sj))
                                      : MS_SIMD_AUTO;
        if (sj != NULL && !json_is_null(sj) &&
            (path <= MS_SIMD_AUTO || !json_is_string(sj)))
            bad = 1;
        r.performance.simd = path > MS_SIMD_AUTO ? path : MS_SIMD_AUTO;
    }
    bad |= get_warnings(obj, &r) < 0;

    if (bad)
        return -1;
    *out = r;
    return 0;
}
