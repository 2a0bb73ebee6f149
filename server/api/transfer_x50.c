/*
 * transfer_x50.c — see transfer_x50.h.
 *
 * Invariant: the stored transfer holds only the request and the job ids;
 * every time, energy and the choice of the best setting is recomputed
 * from the jobs' stored results by grind_run on each GET, so the answer
 * is what `millsim grind --target-x50` gives for each job and never goes
 * stale.
 */
#include "transfer_x50.h"

#include <math.h>
#include <microhttpd.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "app.h"
#include "cost.h"
#include "grinding_req.h"
#include "millsim/codec/codec.h"
#include "millsim/codec/grind_json.h"
#include "millsim/codec/jsonout.h"
#include "millsim/dem/millsim.h"
#include "millsim/grind/grind.h"
#include "store_models.h"
#include "util.h"

#define X50_SPEEDS 5
#define X50_DIAMS  4

int transfer_x50_is(const json_t *body)
{
    const char *m = json_string_value(json_object_get(body, "match"));
    return m != NULL && strcmp(m, "x50") == 0;
}

static void bad(struct http_req *req, const char *field, const char *what)
{
    http_reply_problem(req, MHD_HTTP_BAD_REQUEST, "invalid-field", field, NULL,
                       "%s: %s", field, what);
}

/* Values of a number or array member: [lo, hi] spread on n log-spaced
 * points (spread) or the list itself; count into *n. */
static int values(const json_t *v, int spread, int max, double *out, int *n)
{
    size_t i;
    json_t *e;

    if (json_is_number(v)) {
        out[0] = json_number_value(v);
        *n = 1;
        return isfinite(out[0]) && out[0] > 0.0 ? 0 : -1;
    }
    if (!json_is_array(v) || json_array_size(v) == 0 ||
        json_array_size(v) > (size_t)(spread ? 2 : max))
        return -1;
    json_array_foreach(v, i, e)
    {
        if (!json_is_number(e) || !(json_number_value(e) > 0.0))
            return -1;
        out[i] = json_number_value(e);
    }
    *n = (int)json_array_size(v);
    if (spread && *n == 2) {
        double lo = out[0], hi = out[1];
        if (!(hi > lo))
            return -1;
        for (int k = 0; k < X50_SPEEDS; k++)
            out[k] = lo * pow(hi / lo, k / (X50_SPEEDS - 1.0));
        *n = X50_SPEEDS;
    }
    return 0;
}

/* The body's checks that need no job: powder, target size, objective. */
static int check_body(struct http_req *req, const json_t *body)
{
    static const char *const keys[] = {
        "match",         "source",    "target", "powder", "target_x50_um",
        "target_mass_g", "objective", "job",    NULL};
    struct grind_powder p;
    struct codec_error ce;
    const char *key, *obj;
    json_t *v;

    json_object_foreach((json_t *)body, key, v)
    {
        int known = 0;
        for (const char *const *k = keys; *k; k++)
            known |= strcmp(*k, key) == 0;
        if (!known) {
            bad(req, key, "unknown field for match x50");
            return -1;
        }
    }
    memset(&ce, 0, sizeof ce);
    if (grind_json_powder(json_object_get(body, "powder"), "powder", 1, &p,
                          &ce) != 0) {
        bad(req, ce.field, ce.message);
        return -1;
    }
    v = json_object_get(body, "target_x50_um");
    if (!json_is_number(v) || !(json_number_value(v) > 0.0)) {
        bad(req, "target_x50_um", "required: the x50 to reach, in um (> 0)");
        return -1;
    }
    v = json_object_get(body, "target_mass_g");
    if (v != NULL && !(json_is_number(v) && json_number_value(v) > 0.0)) {
        bad(req, "target_mass_g", "the powder mass in mill B, g (> 0)");
        return -1;
    }
    obj = json_string_value(json_object_get(body, "objective"));
    if (json_object_get(body, "objective") != NULL &&
        (obj == NULL ||
         (strcmp(obj, "same_time") != 0 && strcmp(obj, "least_time") != 0))) {
        bad(req, "objective", "same_time (default) or least_time");
        return -1;
    }
    v = json_object_get(body, "job");
    if (v != NULL && !json_is_object(v)) {
        bad(req, "job", "spec overrides of the candidates: an object");
        return -1;
    }
    return 0;
}

void transfer_x50_create(struct http_req *req, const json_t *body)
{
    struct app *app = http_req_app(req);
    const json_t *src = json_object_get(body, "source");
    const json_t *tgt = json_object_get(body, "target");
    const json_t *over = json_object_get(body, "job");
    const char *mill = json_string_value(json_object_get(tgt, "mill"));
    double speeds[X50_SPEEDS], diams[X50_DIAMS], fill = 0.3;
    int ns = 0, nd = 0;
    struct store_conn *c = NULL;
    json_t *cands = NULL, *stored = NULL;
    char *text = NULL, loc[48];
    int64_t src_job = 0, id, now;
    enum store_err e;

    if (check_body(req, body) != 0)
        return;
    if (!json_is_object(tgt) || mill == NULL) {
        bad(req, "target.mill", "required: the mill to transfer to");
        return;
    }
    if (values(json_object_get(tgt, "speed_rpm"), 1, 2, speeds, &ns) != 0) {
        bad(req, "target.speed_rpm", "a speed, or [lo, hi] in rpm");
        return;
    }
    if (values(json_object_get(tgt, "media_diameter_mm"), 0, X50_DIAMS, diams,
               &nd) != 0) {
        bad(req, "target.media_diameter_mm", "a size, or up to 4 sizes in mm");
        return;
    }
    if (json_object_get(tgt, "filling_ratio") != NULL) {
        fill = json_number_value(json_object_get(tgt, "filling_ratio"));
        if (!json_is_number(json_object_get(tgt, "filling_ratio"))) {
            bad(req, "target.filling_ratio", "a number (default 0.3)");
            return;
        }
    }
    if (!(json_is_integer(src) || json_is_object(src))) {
        bad(req, "source", "a job id or a job spec");
        return;
    }
    if (cost_check_count(req, (size_t)(ns * nd + 1), "target") != 0)
        return;
    c = store_acquire(app->store);
    if (grinding_req_job(req, c, src, "source", &src_job) != 0)
        goto out;
    cands = json_array();
    for (int a = 0; a < ns; a++)
        for (int b = 0; b < nd; b++) {
            json_t *spec = over ? json_deep_copy(over) : json_object();
            int64_t job;
            char path[64];
            snprintf(path, sizeof path, "candidates[%d]", a * nd + b);
            json_object_set_new(spec, "mill", json_string(mill));
            json_object_set_new(spec, "speed_rpm", json_real(speeds[a]));
            json_object_set_new(spec, "media_diameter_mm", json_real(diams[b]));
            json_object_set_new(spec, "filling_ratio", json_real(fill));
            int rc = grinding_req_job(req, c, spec, path, &job);
            json_decref(spec);
            if (rc != 0)
                goto out;
            json_array_append_new(
                cands, json_pack("{s:f,s:f,s:f,s:I}", "speed_rpm", speeds[a],
                                 "media_diameter_mm", diams[b], "filling_ratio",
                                 fill, "job_id", (json_int_t)job));
        }
    stored = json_pack("{s:s,s:O,s:I,s:O}", "match", "x50", "request", body,
                       "source_job", (json_int_t)src_job, "candidates", cands);
    if (stored == NULL || (text = jsonout_dump(stored, NULL)) == NULL) {
        http_reply_store_error(req, STORE_ENOMEM, "encode the transfer");
        goto out;
    }
    if ((e = store_models_transfer_put(c, text, &id, &now)) != STORE_OK) {
        http_reply_store_error(req, e, "store the transfer");
        goto out;
    }
    snprintf(loc, sizeof loc, "/v1/transfer/%lld", (long long)id);
    http_reply_header(req, "Location", loc);
    transfer_x50_reply(req, c, id, stored, now, MHD_HTTP_ACCEPTED);
    stored = NULL;
out:
    if (c != NULL)
        store_release(app->store, c);
    json_decref(cands);
    json_decref(stored);
    free(text);
}

/* The time to the target of one job: {job_id, job_state,
 * time_to_target_s, energy_to_target_j_per_kg, ..._normal_..., warnings}
 * into entry; *t the time (NAN unless done), *pending / *failed counted. */
static void job_time(struct store_conn *c, int64_t job_id,
                     const struct grind_powder *powder, double target,
                     json_t *entry, double *t, int *pending, int *failed)
{
    struct store_job job;
    struct grind_mill mill;
    char msg[256] = "";

    *t = NAN;
    memset(&job, 0, sizeof job);
    if (store_job_get(c, job_id, 1, &job) != STORE_OK) {
        json_object_set_new(entry, "job_state", json_string("missing"));
        (*failed)++;
        return;
    }
    json_object_set_new(entry, "job_state",
                        json_string(store_state_name(job.state)));
    if (job.state == STORE_QUEUED || job.state == STORE_RUNNING)
        (*pending)++;
    else if (job.state != STORE_DONE)
        (*failed)++;
    if (job.state == STORE_DONE) {
        struct grind_report *rep = malloc(sizeof *rep);
        if (rep != NULL &&
            grinding_req_mill(&job, &mill, msg, sizeof msg) == 0 &&
            grind_run(powder, &mill, NULL, 0, target, rep, msg, sizeof msg) ==
                0) {
            *t = rep->time_to_target_s;
            json_t *w = json_array();
            for (int k = 0; k < rep->n_warnings; k++)
                json_array_append_new(w, json_string(rep->warnings[k].code));
            json_object_set_new(entry, "time_to_target_s",
                                isfinite(*t) ? json_real(*t) : json_null());
            json_object_set_new(entry, "energy_to_target_j_per_kg",
                                isfinite(*t)
                                    ? json_real(rep->energy_to_target_j_per_kg)
                                    : json_null());
            json_object_set_new(
                entry, "energy_to_target_normal_j_per_kg",
                isfinite(*t) ? json_real(rep->energy_to_target_normal_j_per_kg)
                             : json_null());
            json_object_set_new(entry, "warnings", w);
        } else {
            json_object_set_new(entry, "error",
                                json_string(msg[0] ? msg : "not readable"));
        }
        free(rep);
    }
    store_job_cleanup(&job);
}

void transfer_x50_reply(struct http_req *req, struct store_conn *c, int64_t id,
                        json_t *o, int64_t created_at, unsigned status)
{
    const json_t *rq = json_object_get(o, "request");
    const char *obj = json_string_value(json_object_get(rq, "objective"));
    int least = obj != NULL && strcmp(obj, "least_time") == 0;
    double target = json_number_value(json_object_get(rq, "target_x50_um"));
    const json_t *mb = json_object_get(rq, "target_mass_g");
    struct grind_powder ps, pt;
    struct codec_error ce;
    int pending = 0, failed = 0, best = -1, cfail = 0;
    double ts, best_score = INFINITY;
    json_t *source = json_object(), *e;
    char when[32];
    size_t i;

    memset(&ce, 0, sizeof ce);
    if (grind_json_powder(json_object_get(rq, "powder"), "powder", 1, &ps,
                          &ce) != 0) {
        json_decref(o);
        json_decref(source);
        http_reply_store_error(req, STORE_EIO, "read the transfer");
        return;
    }
    pt = ps;
    if (json_is_number(mb))
        pt.mass_g = json_number_value(mb);
    json_object_set_new(source, "job_id",
                        json_incref(json_object_get(o, "source_job")));
    job_time(c, json_integer_value(json_object_get(o, "source_job")), &ps,
             target, source, &ts, &pending, &failed);
    json_array_foreach(json_object_get(o, "candidates"), i, e)
    {
        double t;
        int before = pending + cfail;
        job_time(c, json_integer_value(json_object_get(e, "job_id")), &pt,
                 target, e, &t, &pending, &cfail);
        if (pending + cfail > before || !isfinite(t))
            continue;
        double score = least ? t : fabs(log(t / ts));
        if (score < best_score) {
            best_score = score;
            best = (int)i;
        }
        if (!least && isfinite(ts))
            json_object_set_new(e, "time_ratio", json_real(t / ts));
    }
    const char *state = pending ? "running"
                        : failed || best < 0 || (!least && !isfinite(ts))
                            ? "failed"
                            : "done";
    json_object_set_new(o, "source", source);
    json_object_set_new(o, "id", json_integer((json_int_t)id));
    json_object_set_new(o, "state", json_string(state));
    json_object_set_new(o, "objective",
                        json_string(least ? "least_time" : "same_time"));
    json_object_set_new(
        o, "best",
        strcmp(state, "done") == 0
            ? json_deep_copy(json_array_get(json_object_get(o, "candidates"),
                                            (size_t)best))
            : json_null());
    util_format_time(created_at, when, sizeof when);
    json_object_set_new(o, "created_at", json_string(when));
    http_reply_json(req, pending ? status : MHD_HTTP_OK, o);
}
