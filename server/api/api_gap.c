/*
 * api_gap.c — the sim-to-real gap diagnosis over the service (issue 5):
 *
 *   POST   /v1/experiments       store an experiment set, validated
 *                                exactly like `millsim diagnose`
 *                                (gap_json.c): 201, or 200 with the stored
 *                                copy of an identical set
 *   GET    /v1/experiments       the sets, newest first (without bodies)
 *   GET    /v1/experiments/{id}  the set, its size and its diagnoses
 *   POST   /v1/diagnoses         {"experiment_id": N} or {"experiment":
 *                                set}, optional "options" (DEM windows,
 *                                re-run grids): plans the DEM runs
 *                                (gap_plan_make), queues them
 *                                (jobs_submit), 202 + Location
 *   GET    /v1/diagnoses         newest first, ?experiment_id= ?state=
 *   GET    /v1/diagnoses/{id}    state, progress, jobs; the report once
 *                                done
 *   DELETE /v1/diagnoses/{id}    cancel it and the jobs nobody else wants
 *
 * This file holds the handlers only: JSON of sets, options and reports
 * through codec/gap_json.c, SQL through store_gap.c, and settling (the
 * report) in gap_settle.c; the maths is core/gap.c.
 *
 * Life of a diagnosis. Its row is 'pending' until it is settled once:
 * done with the report, failed with the reason, or cancelled. It is never
 * settled on a request thread (gap_settle.h): a job failing or being
 * cancelled fails it inside that change's write transaction; once every
 * distinct job is done (in the transaction of the worker that finishes
 * the last one, through the job-final hook this module registers at
 * start, or in its own insert when every run was final already), the
 * report worker computes the report outside any transaction and stores it
 * in one short one. So a POST answers at once even when the report takes
 * minutes, and a GET or list only reads. While pending, the API state
 * (queued | running) and the progress (fraction of its distinct jobs that
 * are done) are read from its jobs, in the same read snapshot as the row:
 * running with progress 1 is a report being computed. At start, the start
 * hook settles the pending diagnoses whose jobs became final while no hook
 * ran (crash recovery, rows of older daemons) and starts the report
 * worker, which computes every pending report again, before HTTP serves.
 *
 * The plan itself is not stored, only its job links: at settling each
 * re-made run's canonical spec hash is checked against its job.
 *
 * Queueing and the cost limits: gap_req.c (shared with POST /v1/plans,
 * api_plans.c, whose plans are diagnoses seen through their next
 * experiments). The same set with the same options while its diagnosis is
 * pending or done returns that diagnosis (200).
 *
 * Cancelling (DELETE): the diagnosis becomes cancelled and each of its
 * unfinished jobs that no other pending diagnosis, no sweep and no client
 * (POST /v1/jobs, a transfer) asked for is cancelled, in one transaction
 * (store_gap_diag_cancel); the answer lists the jobs cancelled, those
 * still stopping (running: their workers stop them) and those kept.
 *
 * Threading: handlers run on MHD threads and keep no shared state.
 */
#include <math.h>
#include <microhttpd.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "app.h"
#include "gap_req.h"
#include "gap_settle.h"
#include "http.h"
#include "log.h"
#include "millsim/codec/codec.h"
#include "millsim/gap/gap.h"
#include "millsim/codec/gap_json.h"
#include "millsim/dem/millsim.h"
#include "router.h"
#include "store.h"
#include "store_gap.h"
#include "util.h"
#include "executor.h"

#define GAP_EXP_DIAG_LIST 100 /* diagnoses listed with an experiment */
#define GAP_LIST_DEFAULT  50
#define GAP_LIST_MAX      500

/* ------------------------------------------------------------ helpers */

static json_t *gap_num(double v)
{
    return isfinite(v) ? json_real(v) : json_null();
}

static json_t *gap_ids_json(const int64_t *ids, size_t n)
{
    json_t *a = json_array();

    for (size_t i = 0; i < n; i++)
        json_array_append_new(a, json_integer((json_int_t)ids[i]));
    return a;
}

/* -------------------------------------------------------- experiments */

static json_t *gap_exp_json(struct store_conn *c, const struct store_gap_exp *e)
{
    json_t *set = json_loads(e->body, 0, NULL);
    int64_t ids[GAP_EXP_DIAG_LIST];
    size_t n = 0;
    char self[48];

    if (store_gap_exp_diagnoses(c, e->id, GAP_EXP_DIAG_LIST, ids, &n) !=
        STORE_OK)
        n = 0;
    snprintf(self, sizeof self, "/v1/experiments/%lld", (long long)e->id);
    return json_pack("{s:I,s:s,s:I,s:I,s:o,s:o,s:{s:s},s:o}", "id",
                     (json_int_t)e->id, "name", e->name ? e->name : "",
                     "measurements", (json_int_t)e->n_measurements,
                     "conditions", (json_int_t)e->n_conditions, "created_at",
                     gap_req_time(e->created_at), "diagnoses",
                     gap_ids_json(ids, n), "links", "self", self, "set",
                     set ? set : json_null());
}

/* Reply with experiment id; with_location adds its Location (POST). */
static void gap_exp_reply(struct http_req *req, struct store_conn *c,
                          int64_t id, unsigned status, int with_location)
{
    struct store_gap_exp e;
    enum store_err err = store_gap_exp_get(c, id, &e);

    if (err != STORE_OK) {
        http_reply_store_problem(req, err, NULL, "id", NULL,
                                 err == STORE_ENOTFOUND
                                     ? "no experiment set %lld"
                                     : "could not read experiment set %lld",
                                 (long long)id);
        return;
    }
    if (with_location) {
        char loc[48];
        snprintf(loc, sizeof loc, "/v1/experiments/%lld", (long long)id);
        http_reply_header(req, "Location", loc);
    }
    http_reply_json(req, status, gap_exp_json(c, &e));
    store_gap_exp_cleanup(&e);
}

static void api_experiments_create(struct http_req *req)
{
    struct app *app = http_req_app(req);
    json_t *body = http_req_json_body(req);
    struct gap_set set = {0};
    struct store_conn *c = NULL;
    int64_t id;
    int existing;

    if (body == NULL)
        return;
    if (gap_req_set_parse(req, body, "", &set) != 0)
        goto out;
    c = store_acquire(app->store);
    if (gap_req_exp_store(req, c, body, &set, &id, &existing) != 0)
        goto out;
    gap_exp_reply(req, c, id, existing ? MHD_HTTP_OK : MHD_HTTP_CREATED, 1);
out:
    if (c != NULL)
        store_release(app->store, c);
    gap_set_cleanup(&set);
    json_decref(body);
}

static void api_experiments_get(struct http_req *req)
{
    struct app *app = http_req_app(req);
    struct store_conn *c = store_acquire(app->store);

    gap_exp_reply(req, c, http_req_id(req), MHD_HTTP_OK, 0);
    store_release(app->store, c);
}

/* ---------------------------------------------------------- diagnoses */

/* The runs and the distinct job ids (in plan order) of a diagnosis. */
static json_t *gap_runs_json(const struct store_gap_runs *runs, json_t **ids)
{
    json_t *rs = json_array();

    *ids = json_array();
    for (size_t i = 0; i < runs->n; i++) {
        const struct store_gap_run *x = &runs->v[i];
        size_t j = 0;
        while (j < i && runs->v[j].job_id != x->job_id)
            j++;
        if (j == i)
            json_array_append_new(*ids, json_integer((json_int_t)x->job_id));
        json_array_append_new(
            rs, json_pack("{s:I,s:I,s:s,s:o,s:I,s:s}", "run", (json_int_t)i,
                          "condition", (json_int_t)x->condition, "kind",
                          x->kind, "value", gap_num(x->value), "job_id",
                          (json_int_t)x->job_id, "job_state",
                          store_state_name(x->state)));
    }
    return rs;
}

static json_t *gap_diag_json(const struct store_gap_diag *d,
                             const struct store_gap_runs *runs)
{
    struct gap_req_counts k;
    json_t *ids, *rs = gap_runs_json(runs, &ids);
    json_t *opts = json_loads(d->options, 0, NULL);
    json_t *report = d->report ? json_loads(d->report, 0, NULL) : NULL;
    const char *state;
    double progress;
    char self[48], exp[48];
    json_t *warned;

    gap_req_count(runs, &k);
    state = gap_req_state(d, &k, &progress);
    warned = gap_req_warnings(report);
    snprintf(self, sizeof self, "/v1/diagnoses/%lld", (long long)d->id);
    snprintf(exp, sizeof exp, "/v1/experiments/%lld",
             (long long)d->experiment_id);
    return json_pack(
        "{s:I,s:I,s:s,s:f,s:o,s:{s:I,s:I,s:I,s:I,s:I},s:o,s:o,s:o,s:o,s:o,"
        "s:{s:s,s:s},s:o,s:o}",
        "id", (json_int_t)d->id, "experiment_id", (json_int_t)d->experiment_id,
        "state", state, "progress", progress, "options",
        opts ? opts : json_null(), "jobs", "total", (json_int_t)k.jobs,
        "queued", (json_int_t)k.queued, "running", (json_int_t)k.running,
        "done", (json_int_t)k.done, "failed", (json_int_t)k.failed, "job_ids",
        ids, "runs", rs, "created_at", gap_req_time(d->created_at),
        "finished_at", gap_req_time(d->finished_at), "error",
        d->error ? json_string(d->error) : json_null(), "links", "self", self,
        "experiment", exp, "report", report ? report : json_null(), "warnings",
        warned);
}

/* The diagnosis object of id as stored now (new reference); NULL after
 * replying. */
static json_t *gap_diag_read(struct http_req *req, struct store_conn *c,
                             int64_t id)
{
    struct store_gap_diag d = {0};
    struct store_gap_runs runs = {0};
    enum store_err err = store_gap_diag_get(c, id, &d, &runs);
    json_t *o;

    if (err != STORE_OK) {
        http_reply_store_problem(req, err, NULL, "id", NULL,
                                 err == STORE_ENOTFOUND
                                     ? "no diagnosis %lld"
                                     : "could not read diagnosis %lld",
                                 (long long)id);
        return NULL;
    }
    o = gap_diag_json(&d, &runs);
    store_gap_runs_cleanup(&runs);
    store_gap_diag_cleanup(&d);
    if (o == NULL)
        http_reply_store_error(req, STORE_ENOMEM, "render the diagnosis");
    return o;
}

/* Reply with diagnosis id; with_location adds its Location (POST). */
static void gap_diag_reply(struct http_req *req, struct store_conn *c,
                           int64_t id, unsigned status, int with_location)
{
    json_t *o = gap_diag_read(req, c, id);

    if (o == NULL)
        return;
    if (with_location) {
        char loc[48];
        snprintf(loc, sizeof loc, "/v1/diagnoses/%lld", (long long)id);
        http_reply_header(req, "Location", loc);
    }
    http_reply_json(req, status, o);
}

static void api_diagnoses_create(struct http_req *req)
{
    static const char *const keys[] = {"experiment_id", "experiment", "options",
                                       NULL};
    struct app *app = http_req_app(req);
    json_t *body = http_req_json_body(req);
    struct gap_req r = {0};
    struct store_conn *c = NULL;
    int64_t id;
    int found;

    if (body == NULL)
        return;
    if (gap_req_decode(req, body, keys, "experiment_id, experiment, options",
                       &r) != 0)
        goto out;
    c = store_acquire(app->store);
    if (gap_req_set(req, c, &r) == 0 &&
        gap_req_diagnosis(req, c, &r, &id, &found) == 0)
        gap_diag_reply(req, c, id, found ? MHD_HTTP_OK : MHD_HTTP_ACCEPTED, 1);
out:
    if (c != NULL)
        store_release(app->store, c);
    gap_req_cleanup(&r);
    json_decref(body);
}

static void api_diagnoses_get(struct http_req *req)
{
    struct app *app = http_req_app(req);
    struct store_conn *c = store_acquire(app->store);

    gap_diag_reply(req, c, http_req_id(req), MHD_HTTP_OK, 0);
    store_release(app->store, c);
}

/* DELETE /v1/diagnoses/{id}: 200 with the cancelled diagnosis and
 * cancelled_jobs, stopping_jobs, kept_jobs; 404; 409 once settled. */
static void api_diagnoses_cancel(struct http_req *req)
{
    struct app *app = http_req_app(req);
    int64_t id = http_req_id(req);
    struct store_conn *c = store_acquire(app->store);
    struct store_gap_cancel x = {0};
    enum store_err e = store_gap_diag_cancel(c, id, &x);
    json_t *o;

    if (e == STORE_ECONFLICT) {
        const char *st = store_gap_state_name(x.state);
        http_reply_store_problem(
            req, e, NULL, "state", json_pack("{s:s}", "state", st),
            "diagnosis %lld is %s; only a pending (queued or running) "
            "diagnosis can be cancelled",
            (long long)id, st);
        goto out;
    }
    if (e != STORE_OK) {
        http_reply_store_problem(req, e, NULL, "id", NULL,
                                 e == STORE_ENOTFOUND
                                     ? "no diagnosis %lld"
                                     : "could not cancel diagnosis %lld",
                                 (long long)id);
        goto out;
    }
    for (size_t i = 0; i < x.nstopping; i++)
        executor_cancel(app->exec, x.stopping[i]);
    gap_settle_abandon(id); /* a report being computed gives up */
    if ((o = gap_diag_read(req, c, id)) == NULL)
        goto out;
    json_object_set_new(o, "cancelled_jobs",
                        gap_ids_json(x.cancelled, x.ncancelled));
    json_object_set_new(o, "stopping_jobs",
                        gap_ids_json(x.stopping, x.nstopping));
    json_object_set_new(o, "kept_jobs", gap_ids_json(x.kept, x.nkept));
    http_reply_json(req, MHD_HTTP_OK, o);
out:
    store_gap_cancel_cleanup(&x);
    store_release(app->store, c);
}

/* ------------------------------------------------------------ lists */

struct gap_page {
    json_t *items;
    int64_t last;
};

/* Reply with a list page {"items", "next_cursor"} and a Link header to
 * the next page (base: the path; filters: "&k=v" each). */
static void gap_page_reply(struct http_req *req, struct gap_page *p, int more,
                           long long limit, const char *base,
                           const char *filters)
{
    json_t *next = json_null();

    if (more && p->last > 0) {
        char cur[24], link[512];
        snprintf(cur, sizeof cur, "%lld", (long long)p->last);
        next = json_string(cur);
        snprintf(link, sizeof link,
                 "<%s?limit=%lld&cursor=%lld%s>; rel=\"next\"", base, limit,
                 (long long)p->last, filters);
        http_reply_header(req, "Link", link);
    }
    http_reply_json(
        req, MHD_HTTP_OK,
        json_pack("{s:o,s:o}", "items", p->items, "next_cursor", next));
}

static int gap_exp_list_item(void *ctx, const struct store_gap_exp_row *r)
{
    struct gap_page *p = ctx;
    char self[48];

    snprintf(self, sizeof self, "/v1/experiments/%lld", (long long)r->id);
    p->last = r->id;
    return json_array_append_new(
        p->items,
        json_pack("{s:I,s:s,s:I,s:I,s:o,s:{s:s}}", "id", (json_int_t)r->id,
                  "name", r->name, "measurements",
                  (json_int_t)r->n_measurements, "conditions",
                  (json_int_t)r->n_conditions, "created_at",
                  gap_req_time(r->created_at), "links", "self", self));
}

/* GET /v1/experiments?limit=&cursor=: newest first, without the sets. */
static const char *const api_experiments_list_query[] = {"limit", "cursor",
                                                         NULL};

static void api_experiments_list(struct http_req *req)
{
    struct app *app = http_req_app(req);
    struct gap_page p = {.items = json_array()};
    struct store_conn *c;
    enum store_err e;
    long long limit;
    int64_t before;
    int more = 0;

    if (http_req_page(req, GAP_LIST_DEFAULT, GAP_LIST_MAX, &limit, &before) !=
        0) {
        json_decref(p.items);
        return;
    }
    c = store_acquire(app->store);
    e = store_gap_exp_list(c, before, (int)limit, gap_exp_list_item, &p, &more);
    store_release(app->store, c);
    if (e != STORE_OK) {
        json_decref(p.items);
        http_reply_store_error(req, e, "list the experiment sets");
        return;
    }
    gap_page_reply(req, &p, more, limit, "/v1/experiments", "");
}

static int gap_diag_list_item(void *ctx, const struct store_gap_diag_row *r)
{
    struct gap_page *p = ctx;
    int is_done = strcmp(r->state, "done") == 0;
    double progress = is_done ? 1.0
                      : r->jobs_total
                          ? (double)r->jobs_done / (double)r->jobs_total
                          : 0.0;
    char self[48];

    snprintf(self, sizeof self, "/v1/diagnoses/%lld", (long long)r->id);
    p->last = r->id;
    return json_array_append_new(
        p->items,
        json_pack("{s:I,s:I,s:s,s:f,s:{s:I,s:I},s:o,s:o,s:o,s:o,s:o,s:{s:s}}",
                  "id", (json_int_t)r->id, "experiment_id",
                  (json_int_t)r->experiment_id, "state", r->state, "progress",
                  progress, "jobs", "total", (json_int_t)r->jobs_total, "done",
                  (json_int_t)r->jobs_done, "cause",
                  r->cause ? json_string(r->cause) : json_null(), "shrink",
                  gap_num(r->shrink), "error",
                  r->error ? json_string(r->error) : json_null(), "created_at",
                  gap_req_time(r->created_at), "finished_at",
                  gap_req_time(r->finished_at), "links", "self", self));
}

/*
 * GET /v1/diagnoses?experiment_id=&state=&limit=&cursor=: newest first,
 * each with its state and progress as GET /v1/diagnoses/{id} reports them
 * (a diagnosis whose jobs are all done is done: settled with its last
 * job), its cause and shrink once done, its error once failed. state
 * filters on queued, running, done, failed or cancelled.
 */
static const char *const api_diagnoses_list_query[] = {"experiment_id", "state",
                                                       "limit", "cursor", NULL};

static void api_diagnoses_list(struct http_req *req)
{
    static const char *const states[] = {"queued", "running", "done", "failed",
                                         "cancelled"};
    struct app *app = http_req_app(req);
    const char *exp_s = http_req_query(req, "experiment_id");
    const char *state_s = http_req_query(req, "state");
    struct gap_page p = {0};
    struct store_conn *c;
    enum store_err e;
    long long limit;
    int64_t before, exp_id = 0;
    int want = -1, more = 0;
    char filters[96] = "";

    if (http_req_page(req, GAP_LIST_DEFAULT, GAP_LIST_MAX, &limit, &before) !=
        0)
        return;
    if (exp_s != NULL && util_parse_id(exp_s, &exp_id) != 0) {
        http_reply_problem(req, MHD_HTTP_BAD_REQUEST, "bad-query",
                           "experiment_id", NULL,
                           "experiment_id must be an experiment set's id");
        return;
    }
    for (int i = 0; state_s != NULL && i < 5; i++)
        if (strcmp(state_s, states[i]) == 0)
            want = i;
    if (state_s != NULL && want < 0) {
        http_reply_problem(req, MHD_HTTP_BAD_REQUEST, "bad-query", "state",
                           NULL,
                           "state must be one of queued, running, done, "
                           "failed, cancelled");
        return;
    }
    snprintf(filters, sizeof filters, "%s%.20s%s%s",
             exp_s ? "&experiment_id=" : "", exp_s ? exp_s : "",
             want >= 0 ? "&state=" : "", want >= 0 ? states[want] : "");
    p.items = json_array();
    c = store_acquire(app->store);
    e = store_gap_diag_list(c, exp_id, want >= 0 ? states[want] : NULL, before,
                            (int)limit, gap_diag_list_item, &p, &more);
    store_release(app->store, c);
    if (e != STORE_OK) {
        json_decref(p.items);
        http_reply_store_error(req, e, "list the diagnoses");
        return;
    }
    gap_page_reply(req, &p, more, limit, "/v1/diagnoses", filters);
}

/* ------------------------------------------------------------- start */

/* Start hook (before workers and HTTP): register the job-final hook that
 * settles diagnoses, settle those whose jobs became final while no hook
 * ran, and start the report worker (gap_settle.h). */
static int gap_start(struct app *app, char *err, size_t errlen)
{
    size_t checked = 0;
    enum store_err e;

    if (store_on_final(app->store, gap_settle_job_final, NULL) != 0) {
        snprintf(err, errlen, "no room for the job-final hook");
        return -1;
    }
    if ((e = gap_settle_start(app->store, &checked)) != STORE_OK) {
        snprintf(err, errlen, "cannot settle the pending diagnoses: %s",
                 store_strerror(e));
        return -1;
    }
    log_msg(LOG_INFO, "diagnoses", "%zu pending diagnosis(es) checked",
            checked);
    return 0;
}

static const struct route routes[] = {
    {"POST", "/v1/experiments", api_experiments_create,
     ROUTE_WRITE | ROUTE_JSON_BODY, NULL},
    {"GET", "/v1/experiments", api_experiments_list, 0,
     api_experiments_list_query},
    {"GET", "/v1/experiments/{id}", api_experiments_get, 0, NULL},
    {"POST", "/v1/diagnoses", api_diagnoses_create,
     ROUTE_WRITE | ROUTE_JSON_BODY, NULL},
    {"GET", "/v1/diagnoses", api_diagnoses_list, 0, api_diagnoses_list_query},
    {"GET", "/v1/diagnoses/{id}", api_diagnoses_get, 0, NULL},
    {"DELETE", "/v1/diagnoses/{id}", api_diagnoses_cancel, ROUTE_WRITE, NULL},
};

const struct route_module api_gap = {
    .name = "gap",
    .routes = routes,
    .count = sizeof routes / sizeof routes[0],
    .start = gap_start,
    .stop = gap_settle_stop,
};
