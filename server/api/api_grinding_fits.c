/*
 * api_grinding_fits.c — fits of a material's breakage parameters over the
 * service (issue 21, docs/service.md#grinding, docs/grinding.md#the-fit):
 *
 *   POST /v1/grinding/fits  {measurements: [{conditions: <job id> | <spec>,
 *                           powder, t_s, sizes_um, passing, sigma}],
 *                           fit: [...]}: the fit of `millsim grind-fit`
 *                           (core/grind/grind_fit.c) once every job is
 *                           done; 202 + Location until then.
 *   GET  /v1/grinding/fits/{id}
 *
 * Handlers only: the fit is computed by grinding_settle.c in the job-final
 * hook (registered by api_grinding.c), SQL is store_grinding.c.
 *
 * Invariant: the request is stored, each conditions member replaced by the
 * id of its job, before the answer; a handler only reads what settling
 * wrote.
 *
 * Threading: handlers run on MHD threads and keep no shared state.
 */
#include <microhttpd.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "app.h"
#include "grinding_req.h"
#include "grinding_settle.h"
#include "http.h"
#include "millsim/codec/grind_json.h"
#include "millsim/codec/jsonout.h"
#include "millsim/grind/grind_fit.h"
#include "router.h"
#include "store.h"
#include "store_grinding.h"

static void grinding_fit_reply(struct http_req *req, struct store_conn *c,
                               int64_t id, unsigned pending_status,
                               int with_location)
{
    struct store_grinding g = {0};
    const char *state = "queued";
    char self[48], why[512];
    int pending = 0, running = 0;
    enum store_err err = store_grinding_fit_get(c, id, &g);

    if (err == STORE_OK && strcmp(g.state, "pending") == 0)
        err = grinding_req_fit_scan(c, g.job_ids, &pending, &running, why,
                                    sizeof why);
    state = strcmp(g.state, "pending") != 0 ? g.state
            : running                       ? "running"
                                            : "queued";
    if (err != STORE_OK) {
        http_reply_store_problem(req, err, NULL, "id", NULL,
                                 err == STORE_ENOTFOUND
                                     ? "no grinding fit %lld"
                                     : "could not read grinding fit %lld",
                                 (long long)id);
        store_grinding_cleanup(&g);
        return;
    }
    snprintf(self, sizeof self, "/v1/grinding/fits/%lld", (long long)id);
    if (with_location)
        http_reply_header(req, "Location", self);
    json_t *rq = json_loads(g.request, 0, NULL);
    json_t *ids = json_loads(g.job_ids ? g.job_ids : "[]", 0, NULL);
    json_t *fit = g.kinetics ? json_loads(g.kinetics, 0, NULL) : NULL;
    json_t *o = json_pack(
        "{s:I,s:s,s:o,s:o,s:o,s:o,s:o,s:o,s:{s:s}}", "id", (json_int_t)g.id,
        "state", state, "job_ids", ids ? ids : json_array(), "request",
        rq ? rq : json_null(), "fit", fit ? fit : json_null(), "error",
        g.error ? json_string(g.error) : json_null(), "created_at",
        grinding_req_time(g.created_at), "finished_at",
        grinding_req_time(g.finished_at), "links", "self", self);
    unsigned status =
        strcmp(g.state, "pending") == 0 ? pending_status : MHD_HTTP_OK;
    store_grinding_cleanup(&g);
    if (o == NULL)
        http_reply_store_error(req, STORE_ENOMEM, "render the fit");
    else
        http_reply_json(req, status, o);
}

/* The body's shape and every measurement decoded into w->meas (their
 * conditions not yet resolved); -1 after replying. */
static int grinding_fit_body(struct http_req *req, const json_t *body,
                             struct grinding_fit_work *w,
                             struct grind_fit_params *params)
{
    const json_t *list = json_object_get(body, "measurements");
    struct codec_error ce = {0};
    const char *key;
    json_t *v;
    size_t i;

    if (!json_is_object(body) || !json_is_array(list) ||
        json_array_size(list) == 0 ||
        json_array_size(list) > GRIND_FIT_MAX_MEAS) {
        http_reply_problem(req, MHD_HTTP_BAD_REQUEST, "invalid-field",
                           "measurements", NULL,
                           "measurements: expected {\"measurements\": [1 to "
                           "%d measurements]}",
                           GRIND_FIT_MAX_MEAS);
        return -1;
    }
    json_object_foreach((json_t *)body, key, v)
    {
        if (strcmp(key, "measurements") != 0 && strcmp(key, "fit") != 0) {
            http_reply_problem(req, MHD_HTTP_BAD_REQUEST, "invalid-field", key,
                               NULL, "%s: unknown field (measurements, fit)",
                               key);
            return -1;
        }
    }
    if (grind_json_fit_params(json_object_get(body, "fit"), "fit", params,
                              &ce) != 0)
        goto bad;
    json_array_foreach(list, i, v)
    {
        const json_t *cond;
        char path[48];
        snprintf(path, sizeof path, "measurements[%zu]", i);
        if (grind_json_measurement(v, path, &w->meas[i], &cond, &ce) != 0)
            goto bad;
    }
    return 0;
bad:
    http_reply_problem(req, MHD_HTTP_BAD_REQUEST, "invalid-field", ce.field,
                       NULL, "%s: %s", ce.field, ce.message);
    return -1;
}

/* Resolve each measurement's conditions to a job (replaced by its id in
 * stored) and check the problem; -1 after replying. */
static int grinding_fit_jobs(struct http_req *req, struct store_conn *c,
                             json_t *stored, struct grinding_fit_work *w,
                             const struct grind_fit_params *params)
{
    const json_t *list = json_object_get(stored, "measurements");
    char msg[512];
    size_t i;
    json_t *e;

    w->njobs = 0;
    json_array_foreach(list, i, e)
    {
        char path[64];
        int64_t job;
        snprintf(path, sizeof path, "measurements[%zu].conditions", i);
        if (grinding_req_job(req, c, json_object_get(e, "conditions"), path,
                             &job) != 0)
            return -1;
        if ((w->meas[i].condition = grinding_req_fit_cond(w, job)) < 0) {
            http_reply_problem(req, MHD_HTTP_BAD_REQUEST, "invalid-field", path,
                               NULL, "%s: at most %d distinct conditions", path,
                               GRIND_FIT_MAX_CONDITIONS);
            return -1;
        }
        json_object_set_new(e, "conditions", json_integer((json_int_t)job));
    }
    struct grind_fit_problem pr = {.nconditions = w->njobs,
                                   .mills = w->mills,
                                   .nmeas = (int)json_array_size(list),
                                   .meas = w->meas,
                                   .params = *params};
    if (grind_fit_check(&pr, msg, sizeof msg) != 0) {
        grinding_req_bad_core(req, msg);
        return -1;
    }
    return 0;
}

static void api_grinding_fit_create(struct http_req *req)
{
    struct app *app = http_req_app(req);
    json_t *body = http_req_json_body(req), *stored = NULL, *ids = NULL;
    struct grinding_fit_work *w = malloc(sizeof *w);
    struct grind_fit_params params;
    struct store_conn *c = NULL;
    char *text = NULL, *idtext = NULL;
    int64_t id;
    enum store_err err;

    if (body == NULL || w == NULL) {
        if (body != NULL)
            http_reply_store_error(req, STORE_ENOMEM, "read the request");
        goto out;
    }
    if (grinding_fit_body(req, body, w, &params) != 0)
        goto out;
    if ((stored = json_deep_copy(body)) == NULL) {
        http_reply_store_error(req, STORE_ENOMEM, "store the request");
        goto out;
    }
    c = store_acquire(app->store);
    if (grinding_fit_jobs(req, c, stored, w, &params) != 0)
        goto out;
    ids = json_array();
    for (int k = 0; ids != NULL && k < w->njobs; k++)
        json_array_append_new(ids, json_integer((json_int_t)w->jobs[k]));
    if (ids == NULL || (text = jsonout_dump(stored, NULL)) == NULL ||
        (idtext = jsonout_dump(ids, NULL)) == NULL) {
        http_reply_store_error(req, STORE_ENOMEM, "store the request");
        goto out;
    }
    if ((err = store_grinding_fit_put(c, text, idtext, grinding_settle_fit_row,
                                      NULL, &id)) != STORE_OK) {
        http_reply_store_error(req, err, "store the fit request");
        goto out;
    }
    grinding_fit_reply(req, c, id, MHD_HTTP_ACCEPTED, 1);
out:
    if (c != NULL)
        store_release(app->store, c);
    free(text);
    free(idtext);
    free(w);
    json_decref(ids);
    json_decref(stored);
    json_decref(body);
}

static void api_grinding_fit_get(struct http_req *req)
{
    struct app *app = http_req_app(req);
    struct store_conn *c = store_acquire(app->store);

    grinding_fit_reply(req, c, http_req_id(req), MHD_HTTP_OK, 0);
    store_release(app->store, c);
}

static const struct route grinding_fit_routes[] = {
    {"POST", "/v1/grinding/fits", api_grinding_fit_create,
     ROUTE_WRITE | ROUTE_JSON_BODY, NULL},
    {"GET", "/v1/grinding/fits/{id}", api_grinding_fit_get, 0, NULL},
};

const struct route_module api_grinding_fits = {
    .name = "grinding_fits",
    .routes = grinding_fit_routes,
    .count = sizeof grinding_fit_routes / sizeof grinding_fit_routes[0],
};
