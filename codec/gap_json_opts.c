/*
 * gap_json_opts.c — the options of a gap diagnosis as JSON (gap_json.h:
 * gap_json_opts_from, gap_json_opts_to; docs/gap.md#in-the-service): the
 * re-run grids, windows and their floors, replicates, max_causes and
 * next. Split from gap_json.c (sets and reports) along this seam.
 *
 * Invariant: every refused option names its JSON path ("options.next.budget").
 */
#include "codec_int.h"
#include "millsim/codec/gap_json.h"

#include <math.h>
#include <stdio.h>
#include <string.h>

/* The windows (null = the set's own) and then their floors (gap.h). */
#define OPTS_WINDOW_KEYS 6
static const char *const opts_window_keys[OPTS_WINDOW_KEYS] = {
    "settle_s",   "warmup_s",        "measure_s",
    "warmup_rev", "measure_media_s", "measure_rev"};

static double *opts_window(struct gap_opts *o, int i)
{
    double *const w[OPTS_WINDOW_KEYS] = {&o->settle_s,        &o->warmup_s,
                                         &o->measure_s,       &o->warmup_rev,
                                         &o->measure_media_s, &o->measure_rev};
    return w[i];
}

#define OPTS_REPLICATE_KEYS 3
static const char *const opts_replicate_keys[OPTS_REPLICATE_KEYS] = {
    "baseline", "friction", "restitution"};

static int *opts_replicate(struct gap_opts *o, int i)
{
    int *const r[OPTS_REPLICATE_KEYS] = {
        &o->replicates, &o->friction_replicates, &o->restitution_replicates};
    return r[i];
}

/* A re-run grid: 0..GAP_GRID_MAX finite numbers. 0 or -1 (*err). */
static int opts_grid(const json_t *v, const char *field, double *grid, int *n,
                     struct codec_error *err)
{
    char path[128];
    size_t i;
    json_t *e;

    if (!json_is_array(v) || json_array_size(v) > GAP_GRID_MAX) {
        snprintf(path, sizeof path, "expected an array of at most %d numbers",
                 GAP_GRID_MAX);
        codec_error_set(err, field, "%s", path);
        return -1;
    }
    json_array_foreach(v, i, e)
    {
        if (!json_is_number(e) || !isfinite(json_number_value(e))) {
            snprintf(path, sizeof path, "%s[%zu]", field, i);
            codec_error_set(err, path, "%s", "expected a number");
            return -1;
        }
        grid[i] = json_number_value(e);
    }
    *n = (int)json_array_size(v);
    return 0;
}

/* options.windows: seconds (null = the set's own) and floors (null =
 * none). */
static int opts_windows(const json_t *v, struct gap_opts *g,
                        struct codec_error *err)
{
    char path[128];
    const char *wk;
    json_t *wv;

    if (!json_is_object(v)) {
        codec_error_set(
            err, "options.windows", "%s",
            "expected {\"settle_s\", \"warmup_s\", \"measure_s\", "
            "\"warmup_rev\", \"measure_media_s\", \"measure_rev\"}");
        return -1;
    }
    json_object_foreach((json_t *)v, wk, wv)
    {
        int i = 0;
        while (i < OPTS_WINDOW_KEYS && strcmp(opts_window_keys[i], wk))
            i++;
        if (i == OPTS_WINDOW_KEYS) {
            snprintf(path, sizeof path, "options.windows.%.60s", wk);
            codec_error_set(
                err, path, "%s",
                "unknown field (settle_s, warmup_s, measure_s, warmup_rev, "
                "measure_media_s, measure_rev)");
            return -1;
        }
        if (json_is_null(wv)) { /* the set's own; no floor */
            *opts_window(g, i) = i < 3 ? NAN : 0.0;
            continue;
        }
        double s = json_is_number(wv) ? json_number_value(wv) : NAN;
        if (!isfinite(s) || s < 0.0 || (i == 2 && s <= 0.0) ||
            (i >= 3 && s > 1e4)) {
            snprintf(path, sizeof path, "options.windows.%s",
                     opts_window_keys[i]);
            codec_error_set(
                err, path, "%s",
                i == 2  ? "expected seconds > 0 (or null)"
                : i < 3 ? "expected seconds >= 0 (or null)"
                        : "expected a number in [0, 1e4] (or null: no floor)");
            return -1;
        }
        *opts_window(g, i) = s;
    }
    return 0;
}

/* options.replicates: 1..GAP_REPLICATES_MAX seeds per planned point. */
static int opts_replicates(const json_t *v, struct gap_opts *g,
                           struct codec_error *err)
{
    char path[128], msg[64];
    const char *rk;
    json_t *rv;

    if (!json_is_object(v)) {
        codec_error_set(
            err, "options.replicates", "%s",
            "expected {\"baseline\", \"friction\", \"restitution\"}");
        return -1;
    }
    json_object_foreach((json_t *)v, rk, rv)
    {
        int i = 0;
        while (i < OPTS_REPLICATE_KEYS && strcmp(opts_replicate_keys[i], rk))
            i++;
        if (i == OPTS_REPLICATE_KEYS) {
            snprintf(path, sizeof path, "options.replicates.%.60s", rk);
            codec_error_set(err, path, "%s",
                            "unknown field (baseline, friction, restitution)");
            return -1;
        }
        if (!json_is_integer(rv) || json_integer_value(rv) < 1 ||
            json_integer_value(rv) > GAP_REPLICATES_MAX) {
            snprintf(path, sizeof path, "options.replicates.%s",
                     opts_replicate_keys[i]);
            snprintf(msg, sizeof msg, "expected an integer 1 to %d",
                     GAP_REPLICATES_MAX);
            codec_error_set(err, path, "%s", msg);
            return -1;
        }
        *opts_replicate(g, i) = (int)json_integer_value(rv);
    }
    return 0;
}

/* An integer option in [lo, hi] at path. 0 or -1 (*err). */
static int opts_int(const json_t *v, const char *path, int lo, int hi, int *out,
                    struct codec_error *err)
{
    char msg[64];
    if (!json_is_integer(v) || json_integer_value(v) < lo ||
        json_integer_value(v) > hi) {
        snprintf(msg, sizeof msg, "expected an integer %d to %d", lo, hi);
        codec_error_set(err, path, "%s", msg);
        return -1;
    }
    *out = (int)json_integer_value(v);
    return 0;
}

/* options.next: {"budget": 0..GAP_NEXT_MAX, "new_conditions": 0..}. */
static int opts_next(const json_t *v, struct gap_opts *g,
                     struct codec_error *err)
{
    const char *k;
    json_t *x;
    char path[128];

    if (!json_is_object(v)) {
        codec_error_set(err, "options.next", "%s",
                        "expected {\"budget\", \"new_conditions\"}");
        return -1;
    }
    json_object_foreach((json_t *)v, k, x)
    {
        int rc;
        snprintf(path, sizeof path, "options.next.%.60s", k);
        if (strcmp(k, "budget") == 0)
            rc = opts_int(x, path, 0, GAP_NEXT_MAX, &g->next_budget, err);
        else if (strcmp(k, "new_conditions") == 0)
            rc = opts_int(x, path, 0, GAP_NEXT_MAX, &g->next_new_conditions,
                          err);
        else {
            codec_error_set(err, path, "%s",
                            "unknown field (budget, new_conditions)");
            rc = -1;
        }
        if (rc != 0)
            return -1;
    }
    return 0;
}

int gap_json_opts_from(const json_t *o, struct gap_opts *out,
                       struct codec_error *err)
{
    struct gap_opts g;
    char path[128];
    const char *key;
    json_t *v;
    int rc = 0;

    gap_opts_defaults(&g);
    if (o == NULL || json_is_null(o)) {
        *out = g;
        return 0;
    }
    if (!json_is_object(o)) {
        codec_error_set(
            err, "options", "%s",
            "expected an object (windows, replicates, friction_grid, "
            "restitution_grid, max_causes, next)");
        return -1;
    }
    json_object_foreach((json_t *)o, key, v)
    {
        if (strcmp(key, "windows") == 0) {
            rc = opts_windows(v, &g, err);
        } else if (strcmp(key, "replicates") == 0) {
            rc = opts_replicates(v, &g, err);
        } else if (strcmp(key, "friction_grid") == 0) {
            rc = opts_grid(v, "options.friction_grid", g.friction_grid,
                           &g.n_friction, err);
        } else if (strcmp(key, "restitution_grid") == 0) {
            rc = opts_grid(v, "options.restitution_grid", g.restitution_grid,
                           &g.n_restitution, err);
        } else if (strcmp(key, "max_causes") == 0) {
            rc = opts_int(v, "options.max_causes", 1, GAP_COMBO_MAX,
                          &g.max_causes, err);
        } else if (strcmp(key, "next") == 0) {
            rc = opts_next(v, &g, err);
        } else {
            snprintf(path, sizeof path, "options.%.60s", key);
            codec_error_set(
                err, path, "%s",
                "unknown field (windows, replicates, friction_grid, "
                "restitution_grid, max_causes, next)");
            rc = -1;
        }
        if (rc != 0)
            return -1;
    }
    *out = g;
    return 0;
}

json_t *gap_json_opts_to(const struct gap_opts *o)
{
    struct gap_opts g = *o;
    json_t *w = json_object(), *r = json_object(), *fg = json_array(),
           *rg = json_array();

    for (int i = 0; i < OPTS_WINDOW_KEYS; i++)
        json_object_set_new(w, opts_window_keys[i], num(*opts_window(&g, i)));
    for (int i = 0; i < OPTS_REPLICATE_KEYS; i++)
        json_object_set_new(r, opts_replicate_keys[i],
                            json_integer(*opts_replicate(&g, i)));
    for (int i = 0; i < o->n_friction; i++)
        json_array_append_new(fg, json_real(o->friction_grid[i]));
    for (int i = 0; i < o->n_restitution; i++)
        json_array_append_new(rg, json_real(o->restitution_grid[i]));
    return json_pack("{s:o,s:o,s:o,s:o,s:i,s:{s:i,s:i}}", "windows", w,
                     "replicates", r, "friction_grid", fg, "restitution_grid",
                     rg, "max_causes", o->max_causes, "next", "budget",
                     o->next_budget, "new_conditions", o->next_new_conditions);
}
