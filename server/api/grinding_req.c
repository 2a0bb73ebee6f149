/*
 * grinding_req.c — see grinding_req.h.
 *
 * Invariant: a job named by a grinding request exists when the request is
 * stored (an id is checked, a spec queued first), and the mill of a job is
 * computed from nothing but its stored spec and result, so every door
 * that grinds on a job reads the same numbers.
 */
#include "grinding_req.h"

#include <math.h>
#include <microhttpd.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "app.h"
#include "cost.h"
#include "jobs.h"
#include "millsim/codec/grind_json.h"
#include "millsim/dem/millsim.h"
#include "util.h"

int grinding_req_decode(const json_t *obj, struct grinding_req *r,
                        struct codec_error *ce)
{
    const json_t *t = json_object_get(obj, "target_x50_um");

    memset(ce, 0, sizeof *ce);
    if (grind_json_powder(json_object_get(obj, "powder"), "powder", 1,
                          &r->powder, ce) != 0 ||
        grind_json_times(json_object_get(obj, "times_s"), "times_s", r->times,
                         &r->ntimes, ce) != 0)
        return -1;
    r->target = NAN;
    if (t != NULL && !json_is_null(t)) {
        if (!json_is_number(t) || !(json_number_value(t) > 0.0) ||
            !isfinite(json_number_value(t))) {
            snprintf(ce->field, sizeof ce->field, "target_x50_um");
            snprintf(ce->message, sizeof ce->message,
                     "expected a size in um > 0, or null");
            return -1;
        }
        r->target = json_number_value(t);
    }
    return 0;
}

int grinding_req_fit_cond(struct grinding_fit_work *w, int64_t id)
{
    for (int k = 0; k < w->njobs; k++)
        if (w->jobs[k] == id)
            return k;
    if (w->njobs >= GRIND_FIT_MAX_CONDITIONS)
        return -1;
    w->jobs[w->njobs] = id;
    return w->njobs++;
}

enum store_err grinding_req_fit_scan(struct store_conn *c, const char *job_ids,
                                     int *pending, int *running, char *msg,
                                     size_t len)
{
    json_t *ids = json_loads(job_ids ? job_ids : "[]", 0, NULL), *e;
    enum store_err err = ids ? STORE_OK : STORE_EIO;
    size_t i;

    *pending = 0;
    if (running != NULL)
        *running = 0;
    msg[0] = '\0';
    json_array_foreach(ids, i, e)
    {
        struct store_job job = {0};
        json_int_t id = json_integer_value(e);
        err = store_job_get(c, id, 0, &job);
        if (err == STORE_ENOTFOUND && msg[0] == '\0')
            snprintf(msg, len, "the DEM job %lld no longer exists",
                     (long long)id);
        else if (err == STORE_OK && msg[0] == '\0' &&
                 (job.state == STORE_FAILED || job.state == STORE_CANCELLED))
            snprintf(msg, len, "the DEM job %lld %s", (long long)id,
                     store_state_name(job.state));
        if (err == STORE_OK &&
            (job.state == STORE_QUEUED || job.state == STORE_RUNNING))
            *pending = 1;
        if (err == STORE_OK && job.state == STORE_RUNNING && running != NULL)
            *running = 1;
        store_job_cleanup(&job);
        if (err == STORE_ENOTFOUND)
            err = STORE_OK;
        if (err != STORE_OK)
            break;
    }
    json_decref(ids);
    return err;
}

/* An existing job id: 0, or -1 after replying. */
static int grinding_req_existing(struct http_req *req, struct store_conn *c,
                                 json_int_t id, const char *path)
{
    struct store_job j;
    enum store_err err = STORE_ENOTFOUND;

    memset(&j, 0, sizeof j);
    if (id >= 1)
        err = store_job_get(c, id, 0, &j);
    if (err == STORE_ENOTFOUND) {
        http_reply_problem(req, MHD_HTTP_UNPROCESSABLE_CONTENT, "invalid-field",
                           path, NULL, "%s: no job %lld", path, (long long)id);
        return -1;
    }
    if (err != STORE_OK) {
        http_reply_store_error(req, err, "read the job");
        return -1;
    }
    store_job_cleanup(&j);
    return 0;
}

int grinding_req_job(struct http_req *req, struct store_conn *c,
                     const json_t *v, const char *path, int64_t *out)
{
    static const struct ms_spec zero_spec;
    struct ms_spec spec = zero_spec;
    struct codec_error ce;
    struct jobs_submit_out o;
    char field[200];

    if (json_is_integer(v)) {
        if (grinding_req_existing(req, c, json_integer_value(v), path) != 0)
            return -1;
        *out = json_integer_value(v);
        return 0;
    }
    if (!json_is_object(v) || json_object_get(v, "result") != NULL) {
        snprintf(field, sizeof field, "%.120s%s", path,
                 json_is_object(v) ? ".result" : "");
        http_reply_problem(req, MHD_HTTP_BAD_REQUEST, "invalid-field", field,
                           NULL,
                           "%s: expected a job id or a job spec (the service "
                           "runs its own jobs)",
                           field);
        return -1;
    }
    memset(&ce, 0, sizeof ce);
    if (codec_spec_from_json(v, &spec, &ce) != 0) {
        snprintf(field, sizeof field, "%.60s.%.120s", path, ce.field);
        http_reply_problem(req, MHD_HTTP_BAD_REQUEST, "invalid-field", field,
                           NULL, "%s: %s", field, ce.message);
        return -1;
    }
    if (cost_check_job(req, &spec, "", NULL) != 0)
        return -1;
    struct store_charge charge = cost_charge(req);
    enum store_err err =
        jobs_submit(http_req_app(req), c, &spec,
                    &(struct jobs_ask){.client = 1, .charge = &charge}, &o);
    if (err != STORE_OK) {
        http_reply_store_error(req, err, "queue the job");
        return -1;
    }
    *out = o.id;
    return 0;
}

int grinding_req_mill(const struct store_job *job, struct grind_mill *mill,
                      char *msg, size_t len)
{
    static const struct ms_spec zero_spec;
    struct ms_spec spec = zero_spec;
    struct ms_result *res = malloc(sizeof *res);
    struct codec_error ce;
    json_t *js = json_loads(job->spec, 0, NULL);
    json_t *jr = job->result ? json_loads(job->result, 0, NULL) : NULL;
    int rc = -1;

    memset(&ce, 0, sizeof ce);
    if (res == NULL || js == NULL || jr == NULL)
        snprintf(msg, len, "the spec or result of job %lld could not be read",
                 (long long)job->id);
    else if (codec_spec_from_json(js, &spec, &ce) != 0)
        snprintf(msg, len,
                 "the spec of job %lld: %s: %s (mesh chambers are not "
                 "supported by /v1/grinding)",
                 (long long)job->id, ce.field, ce.message);
    else if (codec_result_from_json(jr, res) != 0)
        snprintf(msg, len, "the result of job %lld could not be read",
                 (long long)job->id);
    else if (grind_mill_from_dem(&spec, res, mill, msg, len) == 0)
        rc = 0;
    json_decref(js);
    json_decref(jr);
    free(res);
    return rc;
}

json_t *grinding_req_time(int64_t ms)
{
    char ts[32];

    if (ms <= 0)
        return json_null();
    util_format_time(ms, ts, sizeof ts);
    return json_string(ts);
}

void grinding_req_bad_core(struct http_req *req, const char *msg)
{
    const char *sep = strstr(msg, ": ");
    char field[128] = "";

    if (sep != NULL && (size_t)(sep - msg) < sizeof field) {
        memcpy(field, msg, (size_t)(sep - msg));
        field[sep - msg] = '\0';
    }
    http_reply_problem(req, MHD_HTTP_BAD_REQUEST, "invalid-field", field, NULL,
                       "%s", msg);
}
