/*
 * api_grinding.c — grinding kinetics over the service (issue 21,
 * docs/service.md#grinding, docs/grinding.md):
 *
 *   POST /v1/grinding       {job: <id> | <spec>, powder, times_s,
 *                           target_x50_um}: checked exactly as `millsim
 *                           grind` checks its files (codec/grind_json.c,
 *                           then a dry grind_run for the times and the
 *                           target); a spec is queued as POST /v1/jobs
 *                           queues it (the same spec: the same job). 202 +
 *                           Location while the job runs, 200 with the
 *                           kinetics when it is done.
 *   GET  /v1/grinding       ?limit=: the newest results, no kinetics.
 *   GET  /v1/grinding/{id}  state (queued | running | done | failed), the
 *                           request, the kinetics once done, and the DEM
 *                           job's warnings (codec/warn_json.c).
 *
 * The fits are api_grinding_fits.c. Handlers only: the kinetics are
 * computed by grinding_settle.c in the job-final hook this module
 * registers at start, SQL is server/store/store_grinding.c, the maths
 * core/grind, the JSON codec/grind_json.c.
 *
 * Invariant: the request is stored before the answer (nothing accepted is
 * lost); a handler only reads what settling wrote.
 *
 * Threading: handlers run on MHD threads and keep no shared state.
 */
#include <math.h>
#include <microhttpd.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "app.h"
#include "grinding_req.h"
#include "grinding_settle.h"
#include "http.h"
#include "log.h"
#include "millsim/codec/jsonout.h"
#include "millsim/codec/warn_json.h"
#include "router.h"
#include "store.h"
#include "store_grinding.h"
#include "util.h"

/* The API state of row g and the warnings of its job's result
 * ([{code, detail, jobs}], docs/job-spec.md#warnings) into *warnings. */
static enum store_err grinding_job_view(struct store_conn *c,
                                        const struct store_grinding *g,
                                        const char **state, json_t **warnings)
{
    struct store_job job = {0};
    struct warn_tally t;
    enum store_err err;

    *state = g->state;
    *warnings = NULL;
    err = store_job_get(c, g->job_id, 0, &job);
    if (err == STORE_ENOTFOUND)
        return STORE_OK;
    if (err == STORE_OK && strcmp(g->state, "pending") == 0)
        *state = job.state == STORE_RUNNING ? "running" : "queued";
    if (err == STORE_OK && job.state == STORE_DONE && job.warnings > 0) {
        store_job_cleanup(&job);
        err = store_job_get(c, g->job_id, 1, &job);
    }
    warn_tally_init(&t);
    if (err == STORE_OK && job.result != NULL) {
        json_t *r = json_loads(job.result, 0, NULL);
        warn_tally_add_json(&t, r, json_integer((json_int_t)g->job_id));
        json_decref(r);
    }
    if (err == STORE_OK &&
        (*warnings = warn_tally_json(&t, "jobs", "DEM jobs")) == NULL)
        err = STORE_ENOMEM;
    warn_tally_cleanup(&t);
    store_job_cleanup(&job);
    return err;
}

/* Answer row id: 200 when settled, else pending_status. */
static void grinding_reply(struct http_req *req, struct store_conn *c,
                           int64_t id, unsigned pending_status,
                           int with_location)
{
    struct store_grinding g = {0};
    const char *state = "queued";
    json_t *warnings = NULL, *o = NULL;
    char self[48], job[48];
    enum store_err err = store_grinding_get(c, id, &g);

    if (err == STORE_OK)
        err = grinding_job_view(c, &g, &state, &warnings);
    if (err != STORE_OK) {
        http_reply_store_problem(req, err, NULL, "id", NULL,
                                 err == STORE_ENOTFOUND
                                     ? "no grinding %lld"
                                     : "could not read grinding %lld",
                                 (long long)id);
        goto out;
    }
    snprintf(self, sizeof self, "/v1/grinding/%lld", (long long)id);
    snprintf(job, sizeof job, "/v1/jobs/%lld", (long long)g.job_id);
    if (with_location)
        http_reply_header(req, "Location", self);
    json_t *rq = json_loads(g.request, 0, NULL);
    json_t *k = g.kinetics ? json_loads(g.kinetics, 0, NULL) : NULL;
    o = json_pack(
        "{s:I,s:s,s:I,s:o,s:o,s:o,s:o,s:o,s:o,s:{s:s,s:s}}", "id",
        (json_int_t)g.id, "state", state, "job_id", (json_int_t)g.job_id,
        "request", rq ? rq : json_null(), "kinetics", k ? k : json_null(),
        "warnings", warnings ? warnings : json_array(), "error",
        g.error ? json_string(g.error) : json_null(), "created_at",
        grinding_req_time(g.created_at), "finished_at",
        grinding_req_time(g.finished_at), "links", "self", self, "job", job);
    warnings = NULL;
    if (o == NULL)
        http_reply_store_error(req, STORE_ENOMEM, "render the grinding");
    else
        http_reply_json(
            req, strcmp(g.state, "pending") == 0 ? pending_status : MHD_HTTP_OK,
            o);
out:
    json_decref(warnings);
    store_grinding_cleanup(&g);
}

/* A dry run of the request on a mill with an empty spectrum: the checks
 * that need the sieve series (times, target) before anything is stored. */
static int grinding_dry(const struct grinding_req *r, char *msg, size_t len)
{
    static struct grind_mill dry;
    struct grind_report *rep = malloc(sizeof *rep);
    int rc;

    if (rep == NULL) {
        snprintf(msg, len, "out of memory");
        return -1;
    }
    dry.media_count = 1;
    dry.media_diameter_m = 1e-3;
    dry.wall_surface_m2 = 1.0;
    dry.mantle_radius_m = INFINITY;
    for (int b = 0; b <= MS_SPECTRUM_BINS; b++)
        dry.bin_edges_j[b] = 1e-12 * pow(10.0, b / 5.0);
    rc = grind_run(&r->powder, &dry, r->times, r->ntimes, r->target, rep, msg,
                   len);
    free(rep);
    return rc;
}

/* The body's members are all known; -1 after replying. */
static int grinding_keys(struct http_req *req, json_t *body)
{
    static const char *const keys[] = {"job", "powder", "times_s",
                                       "target_x50_um", NULL};
    const char *key;
    json_t *v;

    if (!json_is_object(body)) {
        http_reply_problem(req, MHD_HTTP_BAD_REQUEST, "invalid-field", "", NULL,
                           "expected an object {job, powder, times_s, "
                           "target_x50_um}");
        return -1;
    }
    json_object_foreach(body, key, v)
    {
        int known = 0;
        for (const char *const *k = keys; *k; k++)
            known |= strcmp(*k, key) == 0;
        if (!known) {
            http_reply_problem(req, MHD_HTTP_BAD_REQUEST, "invalid-field", key,
                               NULL,
                               "%s: unknown field (job, powder, "
                               "times_s, target_x50_um)",
                               key);
            return -1;
        }
    }
    if (json_object_get(body, "job") == NULL) {
        http_reply_problem(req, MHD_HTTP_BAD_REQUEST, "invalid-field", "job",
                           NULL, "job: required (a job id or a job spec)");
        return -1;
    }
    return 0;
}

static void api_grinding_create(struct http_req *req)
{
    struct app *app = http_req_app(req);
    json_t *body = http_req_json_body(req), *stored = NULL;
    struct grinding_req *r = malloc(sizeof *r);
    struct store_conn *c = NULL;
    struct codec_error ce;
    char msg[512], *text = NULL;
    int64_t job_id, id;
    enum store_err err;

    if (body == NULL || r == NULL) {
        if (body != NULL)
            http_reply_store_error(req, STORE_ENOMEM, "read the request");
        goto out;
    }
    if (grinding_keys(req, body) != 0)
        goto out;
    if (grinding_req_decode(body, r, &ce) != 0) {
        http_reply_problem(req, MHD_HTTP_BAD_REQUEST, "invalid-field", ce.field,
                           NULL, "%s: %s", ce.field, ce.message);
        goto out;
    }
    if (grinding_dry(r, msg, sizeof msg) != 0) {
        grinding_req_bad_core(req, msg);
        goto out;
    }
    stored =
        json_pack("{s:O,s:O,s:o}", "powder", json_object_get(body, "powder"),
                  "times_s", json_object_get(body, "times_s"), "target_x50_um",
                  isnan(r->target) ? json_null() : json_real(r->target));
    if (stored == NULL || (text = jsonout_dump(stored, NULL)) == NULL) {
        http_reply_store_error(req, STORE_ENOMEM, "store the request");
        goto out;
    }
    c = store_acquire(app->store);
    if (grinding_req_job(req, c, json_object_get(body, "job"), "job",
                         &job_id) != 0)
        goto out;
    if ((err = store_grinding_put(c, job_id, text, grinding_settle_row, NULL,
                                  &id)) != STORE_OK) {
        http_reply_store_error(req, err, "store the grinding request");
        goto out;
    }
    grinding_reply(req, c, id, MHD_HTTP_ACCEPTED, 1);
out:
    if (c != NULL)
        store_release(app->store, c);
    free(text);
    free(r);
    json_decref(stored);
    json_decref(body);
}

static void api_grinding_get(struct http_req *req)
{
    struct app *app = http_req_app(req);
    struct store_conn *c = store_acquire(app->store);

    grinding_reply(req, c, http_req_id(req), MHD_HTTP_OK, 0);
    store_release(app->store, c);
}

/* One row of the list, as GET /v1/grinding/{id} names its state. */
static int grinding_list_item(void *ctx, const struct store_grinding_row *r)
{
    const char *state = r->state;
    char self[48];

    if (strcmp(state, "pending") == 0)
        state = strcmp(r->job_state, "running") == 0 ? "running" : "queued";
    snprintf(self, sizeof self, "/v1/grinding/%lld", (long long)r->id);
    return json_array_append_new(
        ctx,
        json_pack("{s:I,s:I,s:s,s:o,s:o,s:{s:s}}", "id", (json_int_t)r->id,
                  "job_id", (json_int_t)r->job_id, "state", state, "created_at",
                  grinding_req_time(r->created_at), "finished_at",
                  grinding_req_time(r->finished_at), "links", "self", self));
}

/* GET /v1/grinding?limit=: the newest grinding results (1..200, default
 * 50), without their requests and kinetics. */
static const char *const api_grinding_list_query[] = {"limit", NULL};

static void api_grinding_list(struct http_req *req)
{
    struct app *app = http_req_app(req);
    const char *ls = http_req_query(req, "limit");
    long long limit = 50;
    char *end = NULL;
    json_t *items;
    struct store_conn *c;
    enum store_err e;

    if (ls != NULL) {
        limit = strtoll(ls, &end, 10);
        if (end == ls || *end != '\0' || limit < 1 || limit > 200) {
            http_reply_problem(req, MHD_HTTP_BAD_REQUEST, "bad-query", "limit",
                               NULL, "limit: an integer from 1 to 200");
            return;
        }
    }
    if ((items = json_array()) == NULL) {
        http_reply_store_error(req, STORE_ENOMEM, "list the grindings");
        return;
    }
    c = store_acquire(app->store);
    e = store_grinding_list(c, (int)limit, grinding_list_item, items);
    store_release(app->store, c);
    if (e != STORE_OK) {
        json_decref(items);
        http_reply_store_error(req, e, "list the grindings");
        return;
    }
    http_reply_json(req, MHD_HTTP_OK, json_pack("{s:o}", "items", items));
}

/* Start hook (before workers and HTTP): register the job-final hook that
 * settles grindings and fits, then settle those whose jobs became final
 * while no hook ran. */
static int grinding_start(struct app *app, char *err, size_t errlen)
{
    size_t checked = 0;
    enum store_err e;

    if (store_on_final(app->store, grinding_settle_job_final, NULL) != 0) {
        snprintf(err, errlen, "no room for the job-final hook");
        return -1;
    }
    if ((e = grinding_settle_pending(app->store, &checked)) != STORE_OK) {
        snprintf(err, errlen, "cannot settle the pending grindings: %s",
                 store_strerror(e));
        return -1;
    }
    log_msg(LOG_INFO, "grinding", "%zu pending grinding row(s) checked",
            checked);
    return 0;
}

static const struct route grinding_routes[] = {
    {"POST", "/v1/grinding", api_grinding_create, ROUTE_WRITE | ROUTE_JSON_BODY,
     NULL},
    {"GET", "/v1/grinding", api_grinding_list, 0, api_grinding_list_query},
    {"GET", "/v1/grinding/{id}", api_grinding_get, 0, NULL},
};

const struct route_module api_grinding = {
    .name = "grinding",
    .routes = grinding_routes,
    .count = sizeof grinding_routes / sizeof grinding_routes[0],
    .start = grinding_start,
};
