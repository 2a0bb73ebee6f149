/*
 * gap_json_next.c — next experiments as JSON and back (gap_json.h).
 *
 * The report's next_experiments (and the answer of a planning request)
 * carry each proposed measurement with the conditions a lab would write
 * into its next set (a job spec plus "chambers", as the measurements of a
 * set have them), so that a planning script can measure them and send
 * them back unchanged; gap_json_next_from() reads exactly those members.
 */
#include "codec_int.h"
#include "millsim/codec/gap_json.h"

#include <math.h>
#include <stdio.h>
#include <string.h>

static json_t *effects(const struct gap_combo *k)
{
    json_t *a = json_array();
    for (int j = 0; j < k->n; j++)
        json_array_append_new(a, json_string(gap_effect_name(k->e[j])));
    return a;
}

static const char *kind_name(enum gap_question_kind k)
{
    return k == GAP_Q_IDENTIFY ? "identify" : "leading";
}

json_t *gap_json_next_items_to(const struct gap_next *nx)
{
    json_t *arr = json_array();

    for (int k = 0; k < nx->n; k++) {
        const struct gap_next_item *it = &nx->item[k];
        const struct gap_question *q = &nx->q[it->question];
        json_t *o = json_object(), *cond = codec_spec_to_json(&it->spec);
        json_t *sg = json_object();
        json_object_set_new(cond, "chambers", json_integer(it->chambers));
        json_object_set_new(o, "rank", json_integer(k + 1));
        json_object_set_new(o, "observable",
                            json_string(gap_observable_name(it->observable)));
        json_object_set_new(o, "conditions", cond);
        if (it->observable == GAP_OBS_TEMPERATURE) {
            json_object_set_new(o, "duration_s", num(it->duration_s));
            json_object_set_new(sg, "per_reading_c", num(it->sigma));
        } else if (gap_observable_is_size(it->observable)) {
            json_object_set_new(o, "t_s", num(it->t_s));
            if (it->observable == GAP_OBS_PSD) {
                json_t *sz = json_array();
                for (size_t j = 0; j < it->n_sizes; j++)
                    json_array_append_new(sz, num(it->sizes_um[j]));
                json_object_set_new(o, "sizes_um", sz);
                json_object_set_new(sg, "passing_relative", num(it->sigma));
                json_object_set_new(sg, "passing_absolute", num(it->sigma_abs));
            } else {
                json_object_set_new(sg, "relative", num(it->sigma));
            }
        } else {
            json_object_set_new(sg, "relative", num(it->sigma));
            json_object_set_new(sg, "absolute_w", num(it->sigma_abs));
        }
        json_object_set_new(sg, "assumed", json_boolean(it->sigma_assumed));
        json_object_set_new(o, "sigma", sg);
        json_object_set_new(o, "question", json_integer(it->question));
        json_object_set_new(o, "separates",
                            json_pack("{s:s,s:o,s:o}", "kind",
                                      kind_name(q->kind), "a", effects(&q->a),
                                      "b", effects(&q->b)));
        json_object_set_new(o, "expected_chi2_separation", num(it->chi2_alone));
        json_object_set_new(o, "cumulative_chi2_separation",
                            num(it->chi2_cumulative));
        json_object_set_new(
            o, "dem",
            json_string(it->dem_interpolated ? "interpolated" : "planned"));
        json_array_append_new(arr, o);
    }
    return arr;
}

json_t *gap_json_next_questions_to(const struct gap_next *nx)
{
    json_t *arr = json_array();

    for (int k = 0; k < nx->n_questions; k++) {
        const struct gap_question *q = &nx->q[k];
        json_array_append_new(
            arr, json_pack("{s:s,s:o,s:o,s:o,s:o,s:o,s:o}", "kind",
                           kind_name(q->kind), "a", effects(&q->a), "b",
                           effects(&q->b), "threshold", num(q->threshold),
                           "now", num(q->now), "after", num(q->after), "weight",
                           num(q->weight)));
    }
    return arr;
}

json_t *gap_json_next_runs_to(const struct gap_next *nx)
{
    json_t *arr = json_array();
    for (size_t r = 0; r < nx->runs.n_runs; r++)
        json_array_append_new(arr, codec_spec_to_json(&nx->runs.runs[r].spec));
    return arr;
}

json_t *gap_json_next_to(const struct gap_next *nx)
{
    return json_pack("{s:o,s:o,s:o}", "next_experiments",
                     gap_json_next_items_to(nx), "questions",
                     gap_json_next_questions_to(nx), "dem_runs",
                     gap_json_next_runs_to(nx));
}

/* One item's observable, conditions and duration. */
static int item_from(const json_t *o, size_t k, struct gap_next_item *it,
                     struct codec_error *err)
{
    char path[96], sub[224];
    const json_t *v;
    struct codec_error ce;
    int obs;

    snprintf(path, sizeof path, "next_experiments[%zu]", k);
    if (!json_is_object(o)) {
        codec_error_set(err, path, "%s", "expected an object");
        return -1;
    }
    v = json_object_get(o, "observable");
    obs =
        json_is_string(v) ? gap_observable_from_name(json_string_value(v)) : -1;
    if (obs < 0) {
        snprintf(sub, sizeof sub, "%s.observable", path);
        codec_error_set(
            err, sub, "%s",
            "expected one of power_w, power_heat_w, temperature_series, "
            "collision_frequency_hz, x50_um, psd");
        return -1;
    }
    it->observable = (enum gap_observable)obs;
    v = json_object_get(o, "conditions");
    if (!json_is_object(v)) {
        snprintf(sub, sizeof sub, "%s.conditions", path);
        codec_error_set(err, sub, "%s",
                        "expected an object (job spec + chambers)");
        return -1;
    }
    json_t *c = json_deep_copy(v);
    json_t *ch = c ? json_object_get(c, "chambers") : NULL;
    it->chambers = 1;
    if (ch != NULL) {
        if (!json_is_integer(ch) || json_integer_value(ch) < 1 ||
            json_integer_value(ch) > 16) {
            json_decref(c);
            snprintf(sub, sizeof sub, "%s.conditions.chambers", path);
            codec_error_set(err, sub, "%s", "expected an integer in [1, 16]");
            return -1;
        }
        it->chambers = (int)json_integer_value(ch);
        json_object_del(c, "chambers");
    }
    if (c == NULL || codec_spec_from_json(c, &it->spec, &ce) != 0) {
        json_decref(c);
        snprintf(sub, sizeof sub, "%s.conditions%s%.100s", path,
                 ce.field[0] ? "." : "", c ? ce.field : "");
        codec_error_set(err, sub, "%s", c ? ce.message : "out of memory");
        return -1;
    }
    json_decref(c);
    it->duration_s = NAN;
    if (it->observable == GAP_OBS_TEMPERATURE) {
        v = json_object_get(o, "duration_s");
        if (!json_is_number(v) || !(json_number_value(v) >= 120.0) ||
            json_number_value(v) > 60.0 * (GAP_SERIES_MAX - 1)) {
            snprintf(sub, sizeof sub, "%s.duration_s", path);
            codec_error_set(err, sub, "%s",
                            "expected seconds in [120, 15300] for a series");
            return -1;
        }
        it->duration_s = json_number_value(v);
    }
    it->t_s = NAN;
    it->n_sizes = 0;
    if (gap_observable_is_size(it->observable)) {
        v = json_object_get(o, "t_s");
        if (!json_is_number(v) || !(json_number_value(v) >= 0.0) ||
            !isfinite(json_number_value(v))) {
            snprintf(sub, sizeof sub, "%s.t_s", path);
            codec_error_set(err, sub, "%s",
                            "expected the grinding time in s (>= 0)");
            return -1;
        }
        it->t_s = json_number_value(v);
    }
    if (it->observable == GAP_OBS_PSD) {
        v = json_object_get(o, "sizes_um");
        size_t n = json_is_array(v) ? json_array_size(v) : 0;
        for (size_t j = 0; j < n && n >= 2 && n <= GAP_PSD_MAX; j++) {
            const json_t *e = json_array_get(v, j);
            double x = json_is_number(e) ? json_number_value(e) : NAN;
            if (!(x > 0.0) || !isfinite(x) ||
                (j > 0 && !(x > it->sizes_um[j - 1]))) {
                n = 0;
                break;
            }
            it->sizes_um[j] = x;
        }
        if (n < 2 || n > GAP_PSD_MAX) {
            snprintf(sub, sizeof sub, "%s.sizes_um", path);
            codec_error_set(err, sub,
                            "expected 2 to %d sizes in µm, > 0, increasing",
                            GAP_PSD_MAX);
            return -1;
        }
        it->n_sizes = n;
    }
    it->condition = -1;
    return 0;
}

int gap_json_next_from(const json_t *items, struct gap_next *out,
                       struct codec_error *err)
{
    struct gap_next nx;

    memset(err, 0, sizeof *err);
    memset(&nx, 0, sizeof nx);
    if (!json_is_array(items) || json_array_size(items) == 0 ||
        json_array_size(items) > GAP_NEXT_MAX) {
        codec_error_set(err, "next_experiments", "%s",
                        "expected an array of 1 to 16 items");
        return -1;
    }
    for (size_t k = 0; k < json_array_size(items); k++)
        if (item_from(json_array_get(items, k), k, &nx.item[k], err) != 0)
            return -1;
    nx.n = (int)json_array_size(items);
    *out = nx;
    return 0;
}
