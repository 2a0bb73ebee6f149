/*
 * api_transfer.c — transfer of a grinding result between mills (issue 4):
 *
 *   POST /v1/transfer        settings of a target mill that reproduce a
 *                            source's SE_normal (max CF, or match CF or
 *                            power), confirmed by DEM jobs: 202 + Location
 *                            (201 when nothing is confirmed)
 *   GET  /v1/transfer/{id}   predicted and confirmed values side by side
 *
 * target.chamber (or job.chamber) may name a stored mesh: the confirmation
 * jobs then run in the lab's own jar, each decoded against the mesh as a
 * POST /v1/jobs on it would be (job_mesh.h, job_output.h).
 *
 * A body with "match": "x50" is the grinding transfer of issue 21 instead
 * (transfer_x50.c): candidate settings run by DEM, ranked by the time
 * they take to a target x50.
 *
 * The body is decoded by transfer_req.c, the models chosen by
 * model_choice.c, the maths is core/models/transfer.c, the SQL store_models.c.
 * A transfer stores its request, the predicted settings and the ids of
 * its confirmation jobs (queued as a client's: a diagnosis's DELETE never
 * cancels them); confirmed values are read from those jobs on every GET,
 * never copied, so they cannot go stale; so are the confirming jobs'
 * warnings, merged with those of a stored fit named as a model (kept as
 * they were when the transfer was made). Without a named model both mills
 * answer with their built-in models (model_choice.h), and the reply says
 * which (source_model, target_model).
 */
#include <math.h>
#include <microhttpd.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "app.h"
#include "cost.h"
#include "fit_cache.h"
#include "executor.h"
#include "http.h"
#include "job_mesh.h"
#include "job_output.h"
#include "jobs.h"
#include "millsim/codec/codec.h"
#include "millsim/codec/warn_json.h"
#include "millsim/models/fit.h"
#include "millsim/models/models.h"
#include "millsim/models/transfer.h"
#include "model_choice.h"
#include "router.h"
#include "store.h"
#include "store_models.h"
#include "transfer_req.h"
#include "transfer_x50.h"
#include "util.h"

static json_t *num(double v)
{
    return isfinite(v) ? json_real(v) : json_null();
}

static double get_num(const json_t *o, const char *key)
{
    const json_t *v = json_object_get(o, key);
    return json_is_number(v) ? json_number_value(v) : NAN;
}

/* Reply 422 for a failed model choice. */
static void transfer_no_model(struct http_req *req, const char *type,
                              const struct codec_error *ce)
{
    http_reply_problem(req, MHD_HTTP_UNPROCESSABLE_CONTENT, type, ce->field,
                       NULL, "%s: %s", ce->field, ce->message);
}

/* The warnings of the stored fits a model set is made of (its name:
 * "fit:3", "fit:2+fit:5"; a built-in model has none), merged into w with
 * "<role> model fit:<id>: " before each detail. */
static void transfer_model_warnings(json_t *w, const char *role,
                                    const char *name)
{
    const char *p = name;

    while ((p = strstr(p, "fit:")) != NULL) {
        struct fit_cache_entry e;
        char *body = NULL, prefix[64];
        long long id = strtoll(p + 4, NULL, 10);
        json_t *fit;

        p += 4;
        if (id <= 0 || !fit_cache_get((int64_t)id, &e, &body))
            continue;
        fit = body ? json_loads(body, 0, NULL) : NULL;
        snprintf(prefix, sizeof prefix, "%s model fit:%lld: ", role, id);
        (void)warn_json_merge(w, json_object_get(fit, "warnings"), "jobs",
                              prefix);
        json_decref(fit);
        free(body);
    }
}

/* The source's values into r->problem: a setting evaluated by its models,
 * or the given values. Returns what the transfer stores as "source" (new
 * reference), NULL after replying. */
static json_t *transfer_source(struct http_req *req, struct transfer_req *r)
{
    struct transfer_problem *p = &r->problem;
    struct fit_result fits[FIT_NQ];
    struct models_prediction sp;
    struct models_set set;
    struct codec_error ce;
    const char *type;
    char name[160], msg[256];
    json_t *v;

    if (r->source_mill[0] == '\0')
        return json_pack("{s:o,s:o,s:o}", "se_normal_j", num(p->se_normal_j),
                         "collision_frequency_hz",
                         num(p->collision_frequency_hz), "power_w",
                         num(p->power_w));
    if ((type =
             model_choice_pick("source.model", r->source_mill, r->source_model,
                               &set, fits, name, sizeof name, &ce)) != NULL) {
        transfer_no_model(req, type, &ce);
        return NULL;
    }
    if (set.builtin == NULL) {
        double vol = NAN;
        (void)model_choice_media(r->source_mill, r->source_x, &vol);
        set.chamber_volume_ml = vol;
    }
    if (models_set_predict(&set, r->source_x, &sp, msg, sizeof msg) != MS_OK) {
        http_reply_problem(req, MHD_HTTP_UNPROCESSABLE_CONTENT, "invalid-field",
                           "source", NULL, "source: %s", msg);
        return NULL;
    }
    p->se_normal_j = sp.value[FIT_Q_SE_NORMAL_MEAN];
    p->collision_frequency_hz = sp.value[FIT_Q_COLLISION_FREQUENCY];
    p->power_w = sp.value[FIT_Q_POWER_TOTAL];
    if (!isfinite(p->power_w))
        p->power_w = sp.value[FIT_Q_POWER_NORMAL];
    v = model_choice_prediction_json(&sp);
    json_object_set_new(v, "model", json_string(name));
    json_object_set_new(v, "model_warnings", json_array());
    transfer_model_warnings(json_object_get(v, "model_warnings"), "source",
                            name);
    json_object_set_new(v, "extrapolated", json_boolean(sp.extrapolated != 0));
    json_object_set_new(v, "se_normal_j", num(p->se_normal_j));
    if (p->power_quantity == FIT_Q_POWER_NORMAL)
        p->power_w = get_num(json_object_get(v, "power_w"), "normal");
    return v;
}

/* The target's models and the best settings into s[] (*ns of them).
 * *tname gets the target set's name. 0, or -1 after replying. */
static int transfer_solve_target(struct http_req *req,
                                 const struct transfer_req *r,
                                 struct transfer_setting *s, size_t *ns,
                                 char *tname, size_t tnamelen)
{
    const struct transfer_problem *p = &r->problem;
    struct fit_result fits[FIT_NQ];
    struct models_set set;
    struct codec_error ce;
    const char *type;
    char msg[256];

    if ((type =
             model_choice_pick("target.model", r->target_mill, r->target_model,
                               &set, fits, tname, tnamelen, &ce)) != NULL) {
        transfer_no_model(req, type, &ce);
        return -1;
    }
    if (set.builtin == NULL) {
        double x[FIT_NPARAM] = {
            p->speed_lo, p->ndiameters ? p->diameters[0] : p->diameter_lo,
            p->filling_lo};
        double vol = NAN;
        (void)model_choice_media(r->target_mill, x, &vol);
        set.chamber_volume_ml = vol;
    }
    if (transfer_solve(&set, p, s, TRANSFER_REQ_MAX_CONFIRM, ns, msg,
                       sizeof msg) != MS_OK) {
        char field[40] = "";
        sscanf(msg, "%39[a-z_.]:", field);
        http_reply_problem(req, MHD_HTTP_UNPROCESSABLE_CONTENT, "no-setting",
                           field, NULL, "%s", msg);
        return -1;
    }
    return 0;
}

/* The confirmation jobs' spec overrides: the caller's "job" (e.g. time
 * windows, seed) with target.chamber over its chamber. New reference. */
static json_t *transfer_job_obj(const struct transfer_req *r)
{
    json_t *o = r->job ? json_deep_copy(r->job) : json_object();

    if (o != NULL && r->chamber != NULL)
        json_object_set_new(o, "chamber", json_deep_copy(r->chamber));
    return o;
}

/* The stored mesh the confirmation jobs' chamber names (target.chamber,
 * else job.chamber), loaded as a job's is (job_mesh_load): *mesh stays
 * empty when it names none. 0, or -1 after replying 422 naming the field
 * (or a store error). */
static int transfer_target_mesh(struct http_req *req,
                                const struct transfer_req *r,
                                struct ms_mesh *mesh)
{
    struct app *app = http_req_app(req);
    const char *field = r->chamber ? "target.chamber.mesh" : "job.chamber.mesh";
    char id[65], msg[512] = "";
    enum store_err serr = STORE_OK;
    json_t *o = transfer_job_obj(r);
    struct store_conn *c;
    enum job_mesh_rc rc;

    if (o == NULL) {
        http_reply_store_error(req, STORE_ENOMEM, "read the chamber");
        return -1;
    }
    c = store_acquire(app->store);
    rc = job_mesh_load(c, o, mesh, id, &serr, msg, sizeof msg);
    store_release(app->store, c);
    json_decref(o);
    if (rc == JOB_MESH_NONE)
        return 0;
    if (rc == JOB_MESH_OK && executor_can(app->exec, EXECUTOR_CAN_MESH))
        return 0;
    if (rc == JOB_MESH_OK) {
        ms_mesh_free(mesh);
        http_reply_problem(req, MHD_HTTP_UNPROCESSABLE_CONTENT, "invalid-field",
                           field, NULL,
                           "%s: this executor cannot run mesh chambers", field);
    } else if (rc == JOB_MESH_STORE) {
        http_reply_store_error(req, serr, "read the mesh");
    } else if (rc == JOB_MESH_UNKNOWN) {
        http_reply_problem(req, MHD_HTTP_UNPROCESSABLE_CONTENT, "invalid-field",
                           field, NULL,
                           "%s: no mesh %s is stored (POST the file to "
                           "/v1/meshes first)",
                           field, id);
    } else {
        http_reply_problem(req, MHD_HTTP_UNPROCESSABLE_CONTENT, "invalid-field",
                           field, NULL, "%s: %s", field, msg);
    }
    return -1;
}

/* The spec of the DEM run that confirms setting s: the target mill's
 * defaults, the setting, and the caller's "job" overrides (e.g. time
 * windows, seed) with target.chamber, resolved (against mesh, the stored
 * mesh that chamber names, or NULL) and prepared as a job's is
 * (job_output_prepare). 0, or -1 after replying. */
static int transfer_confirm_spec(struct http_req *req,
                                 const struct transfer_req *r,
                                 const struct transfer_setting *s,
                                 const struct ms_mesh *mesh,
                                 struct ms_spec *out)
{
    json_t *spec_obj = transfer_job_obj(r);
    struct codec_error ce;
    int bad;

    if (spec_obj == NULL) {
        http_reply_store_error(req, STORE_ENOMEM, "build the confirmation");
        return -1;
    }
    json_object_set_new(spec_obj, "mill", json_string(r->target_mill));
    json_object_set_new(spec_obj, "speed_rpm", json_real(s->x[0]));
    json_object_set_new(spec_obj, "media_diameter_mm", json_real(s->x[1]));
    json_object_set_new(spec_obj, "filling_ratio", json_real(s->x[2]));
    memset(&ce, 0, sizeof ce);
    bad = codec_spec_from_json_mesh(spec_obj, mesh, out, &ce);
    json_decref(spec_obj);
    if (bad != 0) {
        const char *pre = r->chamber && strncmp(ce.field, "chamber", 7) == 0
                              ? "target."
                              : "job.";
        char field[sizeof ce.field + 8];
        snprintf(field, sizeof field, "%s%s", pre, ce.field);
        http_reply_problem(req, MHD_HTTP_BAD_REQUEST, "invalid-field", field,
                           NULL, "%s: %s", field, ce.message);
        return -1;
    }
    /* as POST /v1/jobs: the charge fits (a mesh chamber is prepared by
     * its worker, job_output.h) */
    if (job_output_prepare(req, out, "confirmation: ") != 0)
        return -1;
    out->chamber.mesh = NULL; /* the spec keeps the id */
    return 0;
}

/* The settings as stored, with the job ids of the first nconfirm, queued
 * on c (the request's one connection) and charged to the client; every
 * confirmation spec is decoded and checked against --max-job-cost before
 * the first is queued. New reference; NULL after replying. */
static json_t *transfer_settings(struct http_req *req, struct store_conn *c,
                                 const struct transfer_req *r,
                                 const struct transfer_setting *s, size_t ns,
                                 const struct ms_mesh *mesh)
{
    struct ms_spec specs[TRANSFER_REQ_MAX_CONFIRM];
    struct store_charge charge = cost_charge(req);
    size_t nc = (size_t)r->nconfirm < ns ? (size_t)r->nconfirm : ns;
    json_t *settings;

    for (size_t i = 0; i < nc; i++) {
        char what[48];
        snprintf(what, sizeof what, "confirmation %zu: ", i);
        if (transfer_confirm_spec(req, r, &s[i], mesh, &specs[i]) != 0 ||
            cost_check_job(req, &specs[i], what, NULL) != 0)
            return NULL;
    }
    settings = json_array();
    for (size_t i = 0; i < ns; i++) {
        json_t *st = json_pack("{s:f,s:f,s:f,s:o,s:f,s:b}", "speed_rpm",
                               s[i].x[0], "media_diameter_mm", s[i].x[1],
                               "filling_ratio", s[i].x[2], "predicted",
                               model_choice_prediction_json(&s[i].pred),
                               "se_normal_rel_error", s[i].se_rel_error,
                               "extrapolated", s[i].extrapolated);
        struct jobs_submit_out o;
        enum store_err e;

        if (i < nc) {
            e = jobs_submit(http_req_app(req), c, &specs[i],
                            &(struct jobs_ask){.client = 1, .charge = &charge},
                            &o);
            if (e != STORE_OK) {
                http_reply_store_error(req, e,
                                       "queue the confirmation jobs (those "
                                       "queued so far stay queued)");
                json_decref(st);
                json_decref(settings);
                return NULL;
            }
            json_object_set_new(st, "job_id", json_integer((json_int_t)o.id));
        }
        json_array_append_new(settings, st);
    }
    return settings;
}

/* One setting's confirmation from its job (counts into the tallies). */
struct transfer_tally {
    int pending, failed, confirmed, outside, jobs;
    struct warn_tally warned; /* the done confirming jobs' warnings */
};

static void transfer_confirmation(struct store_conn *c, json_t *st,
                                  double target, double tol,
                                  struct transfer_tally *t)
{
    json_t *jid = json_object_get(st, "job_id");
    struct store_job job;
    struct ms_result res;
    json_t *rj;

    if (!json_is_integer(jid))
        return;
    t->jobs++;
    if (store_job_get(c, (int64_t)json_integer_value(jid), 1, &job) !=
        STORE_OK) {
        json_object_set_new(st, "job_state", json_string("unknown"));
        t->failed++;
        return;
    }
    json_object_set_new(st, "job_state",
                        json_string(store_state_name(job.state)));
    if (job.state == STORE_QUEUED || job.state == STORE_RUNNING) {
        t->pending++;
    } else if (job.state != STORE_DONE || job.result == NULL) {
        t->failed++;
    } else if ((rj = json_loads(job.result, 0, NULL)) == NULL ||
               codec_result_from_json(rj, &res) != 0) {
        json_decref(rj);
        t->failed++;
    } else {
        double rel = res.se_normal_mean_j / target - 1.0;
        int ok = fabs(rel) <= tol;
        warn_tally_add_json(&t->warned, rj, json_copy(jid));
        json_decref(rj);
        json_object_set_new(
            st, "confirmed",
            json_pack("{s:o,s:{s:o,s:o},s:{s:o,s:o},s:o,s:b}",
                      "collision_frequency_hz", num(res.collision_frequency_hz),
                      "stressing_energy_j", "normal_mean",
                      num(res.se_normal_mean_j), "total_mean",
                      num(res.se_total_mean_j), "power_w", "normal",
                      num(res.power_normal_w), "total", num(res.power_total_w),
                      "se_normal_rel_error", num(rel), "within_tolerance", ok));
        t->confirmed++;
        t->outside += !ok;
    }
    store_job_cleanup(&job);
}

/* Reply with the stored transfer, confirmed values read from its jobs. */
static void transfer_reply(struct http_req *req, struct store_conn *c,
                           int64_t id, const char *body, int64_t created_at,
                           unsigned status)
{
    json_t *o = json_loads(body, 0, NULL);
    json_t *src = json_object_get(o, "source");
    double tol = get_num(o, "tolerance");
    double target = get_num(src, "se_normal_j");
    struct transfer_tally t = {0};
    size_t i;
    json_t *st, *w;
    char ts[32];

    if (o == NULL) {
        http_reply_store_error(req, STORE_EIO, "read the transfer");
        return;
    }
    if (transfer_x50_is(o)) {
        transfer_x50_reply(req, c, id, o, created_at, status);
        return;
    }
    if (isnan(target))
        target =
            get_num(json_object_get(src, "stressing_energy_j"), "normal_mean");
    warn_tally_init(&t.warned);
    json_array_foreach(json_object_get(o, "settings"), i, st)
        transfer_confirmation(c, st, target, tol, &t);
    /* What the answer rests on: the confirming jobs read now, and the
     * stored fits of its models as they were when it was made. */
    w = warn_tally_json(&t.warned, "jobs", "confirming jobs");
    warn_tally_cleanup(&t.warned);
    if (w == NULL ||
        warn_json_merge(w, json_object_get(src, "model_warnings"), "jobs",
                        "") != 0 ||
        warn_json_merge(w, json_object_get(o, "target_model_warnings"), "jobs",
                        "") != 0) {
        json_decref(w);
        json_decref(o);
        http_reply_store_error(req, STORE_ENOMEM, "render the transfer");
        return;
    }
    json_object_set_new(o, "warnings", w);
    /* Which models answered, side by side (the source's also stays in
     * source.model): null for a source given as values. */
    st = json_object_get(src, "model");
    json_object_set_new(o, "source_model",
                        json_is_string(st) ? json_copy(st) : json_null());
    util_format_time(created_at, ts, sizeof ts);
    json_object_set_new(o, "id", json_integer((json_int_t)id));
    json_object_set_new(o, "state",
                        json_string(t.jobs == 0     ? "predicted"
                                    : t.pending > 0 ? "confirming"
                                    : t.failed > 0  ? "failed"
                                    : t.outside > 0 ? "not_confirmed"
                                                    : "confirmed"));
    json_object_set_new(o, "created_at", json_string(ts));
    http_reply_json(req, status, o);
}

static void api_transfer_create(struct http_req *req)
{
    struct app *app = http_req_app(req);
    json_t *body = http_req_json_body(req), *src = NULL, *settings, *stored,
           *tw;
    struct transfer_setting s[TRANSFER_REQ_MAX_CONFIRM];
    struct store_conn *c = NULL;
    struct transfer_req r;
    struct codec_error ce;
    struct ms_mesh mesh = {0};
    char tname[160], loc[48], *text = NULL;
    int64_t id, now;
    size_t ns = 0;
    enum store_err e;

    if (body == NULL)
        return;
    if (transfer_x50_is(body)) {
        transfer_x50_create(req, body);
        goto out;
    }
    /* Before the request's connection is borrowed: a first load borrows
     * its own (none once the start hook loaded the fits). */
    if ((e = fit_cache_load(app->store)) != STORE_OK) {
        http_reply_store_error(req, e, "load the stored fits");
        goto out;
    }
    if (transfer_req_decode(body, &r, &ce) != 0) {
        http_reply_problem(req, MHD_HTTP_BAD_REQUEST, "invalid-field", ce.field,
                           NULL, "%s: %s", ce.field, ce.message);
        goto out;
    }
    if ((src = transfer_source(req, &r)) == NULL ||
        transfer_solve_target(req, &r, s, &ns, tname, sizeof tname) != 0)
        goto out;
    /* the target's jar as a stored mesh: loaded before the request's one
     * connection is borrowed (job_mesh_load borrows its own) */
    if (r.nconfirm > 0 && transfer_target_mesh(req, &r, &mesh) != 0)
        goto out;
    /* One connection for the rest of the request: the confirmation jobs,
     * the transfer row and the reply. */
    c = store_acquire(app->store);
    if ((settings = transfer_settings(req, c, &r, s, ns,
                                      mesh.nt ? &mesh : NULL)) == NULL)
        goto out;
    tw = json_array();
    transfer_model_warnings(tw, "target", tname);
    stored = json_pack(
        "{s:O,s:o,s:o,s:s,s:s,s:s,s:f,s:O,s:o}", "source", src, "target_model",
        json_string(tname), "target_model_warnings", tw, "target_mill",
        r.target_mill, "objective",
        transfer_objective_name(r.problem.objective), "power",
        r.problem.power_quantity == FIT_Q_POWER_NORMAL ? "normal" : "total",
        "tolerance", r.problem.tolerance, "request", body, "settings",
        settings);
    text = stored ? json_dumps(stored, JSON_COMPACT | JSON_REAL_PRECISION(17))
                  : NULL;
    json_decref(stored);
    if (text == NULL) {
        http_reply_store_error(req, STORE_ENOMEM, "encode the transfer");
        goto out;
    }
    if ((e = store_models_transfer_put(c, text, &id, &now)) != STORE_OK) {
        http_reply_store_error(req, e, "store the transfer");
        goto out;
    }
    snprintf(loc, sizeof loc, "/v1/transfer/%lld", (long long)id);
    http_reply_header(req, "Location", loc);
    transfer_reply(req, c, id, text, now,
                   r.nconfirm > 0 ? MHD_HTTP_ACCEPTED : MHD_HTTP_CREATED);
out:
    if (c != NULL)
        store_release(app->store, c);
    ms_mesh_free(&mesh);
    json_decref(src);
    json_decref(body);
    free(text);
}

static void api_transfer_get(struct http_req *req)
{
    struct app *app = http_req_app(req);
    struct store_conn *c = store_acquire(app->store);
    int64_t id = http_req_id(req), created = 0;
    char *body = NULL;
    enum store_err e = store_models_transfer_get(c, id, &body, &created);

    if (e == STORE_OK)
        transfer_reply(req, c, id, body, created, MHD_HTTP_OK);
    else
        http_reply_store_problem(req, e, NULL, "id", NULL,
                                 e == STORE_ENOTFOUND ? "no transfer %lld"
                                                      : "could not read "
                                                        "transfer %lld",
                                 (long long)id);
    free(body);
    store_release(app->store, c);
}

static const struct route routes[] = {
    {"POST", "/v1/transfer", api_transfer_create, ROUTE_WRITE | ROUTE_JSON_BODY,
     NULL},
    {"GET", "/v1/transfer/{id}", api_transfer_get, 0, NULL},
};

const struct route_module api_transfer = {
    .name = "transfer",
    .routes = routes,
    .count = sizeof routes / sizeof routes[0],
};
