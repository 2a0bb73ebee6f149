/*
 * api_plans.c — the next measurements of a set, for planning scripts
 * (issue 14; docs/gap.md#plans):
 *
 *   POST /v1/plans        {"experiment_id": N} or {"experiment": set},
 *                         "budget" (measurements, 1..GAP_NEXT_MAX),
 *                         optional "new_conditions" (0..GAP_NEXT_MAX,
 *                         default 2) and "options" (those of a diagnosis
 *                         but "next"): 200 with the measurements when the
 *                         DEM runs they need are done, else 202 with the
 *                         jobs queued and Location /v1/plans/{id} to poll
 *   GET  /v1/plans/{id}   the same object: state, progress, jobs, and
 *                         next_experiments once done
 *
 * What a plan needs. The next-experiment search (core/gap/gap_next.c) works on
 * the diagnosis's own results: its questions are the effects the set
 * cannot identify and the two best hypotheses it cannot tell apart, and
 * each candidate measurement is scored by how far it separates fitted
 * effects, every one of which needs the baseline runs and the friction and
 * restitution re-runs at every condition of the set. A plan therefore
 * needs exactly the DEM runs of a diagnosis with options.next = {budget,
 * new_conditions}, and it is that diagnosis: this module asks gap_req.c
 * for the diagnosis of (set, options) — found, or queued with its runs —
 * and renders only its next experiments, questions and the DEM runs the
 * proposed new conditions would need (the codec's JSON, as the report
 * stores it). The plan's id is the diagnosis's id; the same set, options
 * and budget posted here or to /v1/diagnoses share one row and one set of
 * jobs, and a second plan of a set already diagnosed with other budgets
 * computes at once (its insert settles it: one gap_diagnose on the request
 * thread, tens of milliseconds).
 *
 * Why 202 rather than an answer from the runs present: with some runs
 * missing the search has no counterpart for some conditions and no
 * re-run signature for the DEM effects, so its questions and its ranking
 * would be other ones, changing as runs finish; a planning script wants
 * the measurements it can trust, once, and the diagnoses' poll loop
 * already gives it that. The DEM runs a proposed new condition needs are
 * listed (next_dem_runs), not queued: the lab may never measure there.
 *
 * Threading: handlers run on MHD threads and keep no shared state.
 */
#include <microhttpd.h>
#include <stdio.h>
#include <string.h>

#include "app.h"
#include "gap_req.h"
#include "http.h"
#include "millsim/gap/gap.h"
#include "router.h"
#include "store.h"
#include "store_gap.h"

#define PLAN_NEW_DEFAULT 2 /* new conditions, as options.next's default */

/* Integer member key of body in [lo, hi] into *out (def when absent and
 * not required). 0, or -1 after replying 400 naming it. */
static int plan_int(struct http_req *req, const json_t *body, const char *key,
                    int required, int lo, int hi, int def, int *out)
{
    const json_t *v = json_object_get(body, key);

    if (v == NULL && !required) {
        *out = def;
        return 0;
    }
    if (v == NULL || !json_is_integer(v) || json_integer_value(v) < lo ||
        json_integer_value(v) > hi) {
        http_reply_problem(req, MHD_HTTP_BAD_REQUEST, "invalid-field", key,
                           NULL, "%s: %s an integer in [%d, %d]%s", key,
                           v == NULL ? "required:" : "expected", lo, hi,
                           strcmp(key, "budget") == 0
                               ? " (how many measurements to propose)"
                               : " (how many of them may be at conditions "
                                 "without DEM runs)");
        return -1;
    }
    *out = (int)json_integer_value(v);
    return 0;
}

/* The plan object of a diagnosis (new reference). */
static json_t *plan_json(const struct store_gap_diag *d,
                         const struct store_gap_runs *runs)
{
    json_t *opts = json_loads(d->options, 0, NULL);
    json_t *rep = d->report ? json_loads(d->report, 0, NULL) : NULL;
    json_t *next = json_object_get(opts, "next");
    json_t *causes = json_array(), *c;
    struct gap_req_counts k;
    const char *state;
    double progress;
    char self[48], diag[48], exp[48];
    size_t i;

    gap_req_count(runs, &k);
    state = gap_req_state(d, &k, &progress);
    json_array_foreach(json_object_get(rep, "causes"), i, c)
        json_array_append(causes, json_object_get(c, "effect"));
    snprintf(self, sizeof self, "/v1/plans/%lld", (long long)d->id);
    snprintf(diag, sizeof diag, "/v1/diagnoses/%lld", (long long)d->id);
    snprintf(exp, sizeof exp, "/v1/experiments/%lld",
             (long long)d->experiment_id);
#define PLAN_PART(key) (rep ? json_incref(json_object_get(rep, key)) : NULL)
    json_t *o = json_pack(
        "{s:I,s:I,s:s,s:f,s:O*,s:O*,s:o*,s:{s:I,s:I,s:I,s:I,s:I},s:o,"
        "s:O*,s:o,s:O*,s:o*,s:o*,s:o*,s:o,s:o,s:o,s:o,s:{s:s,s:s,s:s}}",
        "id", (json_int_t)d->id, "experiment_id", (json_int_t)d->experiment_id,
        "state", state, "progress", progress, "budget",
        json_object_get(next, "budget"), "new_conditions",
        json_object_get(next, "new_conditions"), "options", opts, "jobs",
        "total", (json_int_t)k.jobs, "queued", (json_int_t)k.queued, "running",
        (json_int_t)k.running, "done", (json_int_t)k.done, "failed",
        (json_int_t)k.failed, "job_ids", gap_req_job_ids(runs), "cause",
        rep ? json_object_get(rep, "cause") : NULL, "causes",
        rep ? causes : json_null(), "significant",
        rep ? json_object_get(json_object_get(rep, "gap"), "significant")
            : NULL,
        "next_experiments", PLAN_PART("next_experiments"), "next_questions",
        PLAN_PART("next_questions"), "next_dem_runs",
        PLAN_PART("next_dem_runs"), "warnings", gap_req_warnings(rep), "error",
        d->error ? json_string(d->error) : json_null(), "created_at",
        gap_req_time(d->created_at), "finished_at",
        gap_req_time(d->finished_at), "links", "self", self, "diagnosis", diag,
        "experiment", exp);
#undef PLAN_PART
    /* json_pack's "O*" and "o*" leave out a NULL member: put null back so
     * every plan has the same keys. */
    static const char *const keys[] = {
        "budget",         "new_conditions", "options",
        "cause",          "significant",    "next_experiments",
        "next_questions", "next_dem_runs",  NULL};
    for (size_t j = 0; o != NULL && keys[j] != NULL; j++)
        if (json_object_get(o, keys[j]) == NULL)
            json_object_set_new(o, keys[j], json_null());
    if (rep == NULL)
        json_decref(causes);
    json_decref(rep);
    return o;
}

/* Reply with plan id. post: 200 done, 202 pending (with Location; a plan
 * over existing runs is pending while the report worker computes it,
 * gap_settle.h), and a 422 problem for a plan that failed as it was made
 * (a job it links failed); else 200. */
static void plan_reply(struct http_req *req, struct store_conn *c, int64_t id,
                       int post)
{
    struct store_gap_diag d = {0};
    struct store_gap_runs runs = {0};
    enum store_err err = store_gap_diag_get(c, id, &d, &runs);
    unsigned status = MHD_HTTP_OK;
    json_t *o;
    char loc[48];

    if (err != STORE_OK) {
        http_reply_store_problem(req, err, NULL, "id", NULL,
                                 err == STORE_ENOTFOUND
                                     ? "no plan %lld"
                                     : "could not read plan %lld",
                                 (long long)id);
        return;
    }
    if (post &&
        (d.state == STORE_GAP_FAILED || d.state == STORE_GAP_CANCELLED)) {
        http_reply_problem(req, MHD_HTTP_UNPROCESSABLE_CONTENT, "plan-failed",
                           "experiment", NULL,
                           "the next measurements of this set cannot be "
                           "computed: %s (diagnosis %lld)",
                           d.error ? d.error : "cancelled", (long long)id);
        goto out;
    }
    if (post && d.state == STORE_GAP_PENDING)
        status = MHD_HTTP_ACCEPTED;
    if ((o = plan_json(&d, &runs)) == NULL) {
        http_reply_store_error(req, STORE_ENOMEM, "render the plan");
        goto out;
    }
    if (post) {
        snprintf(loc, sizeof loc, "/v1/plans/%lld", (long long)id);
        http_reply_header(req, "Location", loc);
    }
    http_reply_json(req, status, o);
out:
    store_gap_runs_cleanup(&runs);
    store_gap_diag_cleanup(&d);
}

static void api_plans_create(struct http_req *req)
{
    static const char *const keys[] = {"experiment_id",  "experiment", "budget",
                                       "new_conditions", "options",    NULL};
    struct app *app = http_req_app(req);
    json_t *body = http_req_json_body(req);
    struct gap_req r = {0};
    struct store_conn *c = NULL;
    int64_t id;
    int budget, new_cond, found;

    if (body == NULL)
        return;
    if (gap_req_decode(req, body, keys,
                       "experiment_id, experiment, budget, new_conditions, "
                       "options",
                       &r) != 0)
        goto out;
    if (json_object_get(json_object_get(body, "options"), "next") != NULL) {
        http_reply_problem(req, MHD_HTTP_BAD_REQUEST, "invalid-field",
                           "options.next", NULL,
                           "options.next: a plan takes budget and "
                           "new_conditions at the top level of the body");
        goto out;
    }
    if (plan_int(req, body, "budget", 1, 1, GAP_NEXT_MAX, 0, &budget) != 0 ||
        plan_int(req, body, "new_conditions", 0, 0, GAP_NEXT_MAX,
                 PLAN_NEW_DEFAULT, &new_cond) != 0)
        goto out;
    r.opts.next_budget = budget;
    r.opts.next_new_conditions = new_cond;
    c = store_acquire(app->store);
    if (gap_req_set(req, c, &r) == 0 &&
        gap_req_diagnosis(req, c, &r, &id, &found) == 0)
        plan_reply(req, c, id, 1);
out:
    if (c != NULL)
        store_release(app->store, c);
    gap_req_cleanup(&r);
    json_decref(body);
}

static void api_plans_get(struct http_req *req)
{
    struct app *app = http_req_app(req);
    struct store_conn *c = store_acquire(app->store);

    plan_reply(req, c, http_req_id(req), 0);
    store_release(app->store, c);
}

static const struct route routes[] = {
    {"POST", "/v1/plans", api_plans_create, ROUTE_WRITE | ROUTE_JSON_BODY,
     NULL},
    {"GET", "/v1/plans/{id}", api_plans_get, 0, NULL},
};

const struct route_module api_plans = {
    .name = "plans",
    .routes = routes,
    .count = sizeof routes / sizeof routes[0],
};
