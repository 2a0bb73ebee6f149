/*
 * api_jobs.c — /v1/jobs: submit, read, list, cancel, spectrum.
 *
 * Reads come in two views: the full job object (spec and result as
 * stored) and, with ?view=summary, the summary of job_view.h that the
 * dashboard polls; lists and summaries carry an ETag of their bytes, so
 * an unchanged poll is a 304 (etag.c).
 *
 * A job is validated by the codec (strict: unknown fields, wrong types,
 * ranges), checked against the cost limits (cost.h: --max-job-cost here,
 * the client's queued cost in the store), stored with its defaults filled
 * in (jobs_submit, which marks it as asked for by a client), and run by
 * the workers. Answers are job
 * objects rendered by job_view.c; store errors are answered by
 * http_reply_store_error().
 */
#include <microhttpd.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "app.h"
#include "config.h"
#include "cost.h"
#include "etag.h"
#include "http.h"
#include "job_dedup.h"
#include "job_output.h"
#include "job_view.h"
#include "job_mesh_req.h"
#include "jobs.h"
#include "metrics.h"
#include "millsim/codec/codec.h"
#include "millsim/codec/jsonout.h"
#include "millsim/codec/strbuf.h"
#include "router.h"
#include "store.h"
#include "util.h"
#include "executor.h"

#define JOBS_LIST_DEFAULT 50
#define JOBS_LIST_MAX     500

/* Reply with the job id as stored now (ETag, and 304 on a GET whose
 * If-None-Match names it). */
static void api_jobs_reply(struct http_req *req, struct store_conn *c,
                           int64_t id, unsigned status)
{
    struct store_job job;
    enum store_err e;
    size_t len = 0;
    char etag[ETAG_LEN] = "";
    char *text = job_view_cache_get(id, &len, etag);

    if (text == NULL) {
        e = store_job_get(c, id, 1, &job);
        if (e != STORE_OK) {
            http_reply_store_problem(req, e, NULL, "id", NULL,
                                     e == STORE_ENOTFOUND ? "no job %lld"
                                                          : "could not read "
                                                            "job %lld",
                                     (long long)id);
            return;
        }
        text = job_view_render(&job, &len);
        if (text != NULL && etag_of(text, len, etag) == 0)
            job_view_cache_put(&job, text, len, etag);
        store_job_cleanup(&job);
    }
    if (text != NULL && etag[0] != '\0') {
        http_reply_header(req, MHD_HTTP_HEADER_ETAG, etag);
        if (status == MHD_HTTP_OK && etag_not_modified(req, etag)) {
            free(text);
            http_reply_static(req, MHD_HTTP_NOT_MODIFIED, NULL, "", 0);
            return;
        }
    }
    http_reply_buf(req, status, "application/json", text, len);
}

/* ?view=full (the default) or summary; -1 after replying 400. Shared with
 * GET /v1/sweeps (jobs.h). */
int api_jobs_view(struct http_req *req, int *summary)
{
    const char *v = http_req_query(req, "view");

    *summary = v != NULL && strcmp(v, "summary") == 0;
    if (v != NULL && !*summary && strcmp(v, "full") != 0) {
        http_reply_problem(req, MHD_HTTP_BAD_REQUEST, "bad-query", "view", NULL,
                           "view must be full or summary");
        return -1;
    }
    return 0;
}

/* Idempotency-Key: an RFC 8941 sf-string ("...") or the bare Stripe form;
 * 1-64 of [A-Za-z0-9_-] inside. Copies the key into out. 0 or -1. */
static int api_jobs_idem_key(const char *h, char out[65])
{
    size_t n = strlen(h), i;

    if (n >= 2 && h[0] == '"' && h[n - 1] == '"') {
        h++;
        n -= 2;
    }
    if (n == 0 || n > 64)
        return -1;
    for (i = 0; i < n; i++) {
        char ch = h[i];
        if (!((ch >= 'a' && ch <= 'z') || (ch >= 'A' && ch <= 'Z') ||
              (ch >= '0' && ch <= '9') || ch == '_' || ch == '-'))
            return -1;
    }
    memcpy(out, h, n);
    out[n] = '\0';
    return 0;
}

/* ?dry_run= of POST /v1/jobs: 1 for "true", 0 for none or "false", -1
 * after replying 400 naming dry_run. */
static int api_jobs_dry_run(struct http_req *req)
{
    const char *v = http_req_query(req, "dry_run");

    if (v == NULL || strcmp(v, "false") == 0)
        return 0;
    if (strcmp(v, "true") == 0)
        return 1;
    http_reply_problem(req, MHD_HTTP_BAD_REQUEST, "bad-query", "dry_run", NULL,
                       "dry_run must be true or false");
    return -1;
}

/* POST /v1/jobs?dry_run=true: the checks of a submit, then the resolved
 * spec and its cost (200), with nothing stored or queued: what a form
 * shows before the user submits. */
static void api_jobs_dry_reply(struct http_req *req, const struct ms_spec *spec,
                               int64_t cost)
{
    json_t *sp = codec_spec_to_json(spec);
    int64_t ob[2];

    /* what its outputs would be charged against the storage quotas */
    job_output_bytes(http_req_app(req)->cfg, spec, ob);
    http_reply_json(req, MHD_HTTP_OK,
                    sp ? json_pack("{s:b,s:{s:I},s:{s:I,s:I},s:o}", "dry_run",
                                   1, "cost", "particle_steps",
                                   (json_int_t)cost, "storage", "frames_bytes",
                                   (json_int_t)ob[0], "collisions_bytes",
                                   (json_int_t)ob[1], "spec", sp)
                       : NULL);
}

/* The live job a client asked for whose spec the body of dedup key dkey
 * resolved to before (job_dedup.h): answered 200 as a duplicate (1), or
 * 0 when there is none (the caller goes on: decodes, then submits). */
static int api_jobs_duplicate(struct http_req *req, const char *dkey)
{
    struct app *app = http_req_app(req);
    char hash[65], loc[64];
    int64_t id = 0;
    int client = 0;

    if (!job_dedup_get(dkey, hash))
        return 0;
    struct store_conn *c = store_acquire(app->store);
    enum store_err e = store_job_find_live(c, hash, &id, &client);
    if (e == STORE_OK && client) {
        snprintf(loc, sizeof loc, "/v1/jobs/%lld", (long long)id);
        http_reply_header(req, "Content-Location", loc);
        api_jobs_reply(req, c, id, MHD_HTTP_OK);
    }
    store_release(app->store, c);
    return e == STORE_OK && client;
}

/* Memoize the spec hash the body of dedup key dkey resolved to. */
static void api_jobs_memo(const char *dkey, const struct ms_spec *spec)
{
    char *json = NULL, hash[65];

    if (jobs_spec_encode(spec, &json, hash) == 0)
        job_dedup_put(dkey, hash);
    free(json);
}

static const char *const api_jobs_create_query[] = {"dry_run", NULL};

static void api_jobs_create(struct http_req *req)
{
    struct app *app = http_req_app(req);
    struct codec_error cerr;
    struct ms_spec spec;
    struct jobs_submit_out out;
    struct store_charge charge;
    struct store_conn *c = NULL;
    const char *ih = http_req_header(req, "Idempotency-Key");
    char key[65];
    char loc[64];
    enum store_err err;
    json_t *body;
    int64_t cost = 0;
    int dry = api_jobs_dry_run(req);

    if (dry < 0)
        return;
    if (ih != NULL && api_jobs_idem_key(ih, key) != 0) {
        http_reply_problem(req, MHD_HTTP_BAD_REQUEST, "bad-header",
                           "Idempotency-Key", NULL,
                           "Idempotency-Key must be 1-64 characters of "
                           "A-Z a-z 0-9 _ - (optionally in double quotes)");
        return;
    }
    body = http_req_json_body(req);
    if (body == NULL)
        return;
    /* a duplicate naming a mesh: answered before the mesh is touched */
    char dkey[65] = "";
    if (!dry && ih == NULL && job_dedup_key(body, dkey) == 0 &&
        api_jobs_duplicate(req, dkey)) {
        json_decref(body);
        return;
    }
    /* a mesh chamber: the stored mesh it names, before decoding */
    struct ms_mesh mesh = {0};
    if (job_mesh_for_request(req, body, &mesh) != 0) {
        json_decref(body);
        return;
    }
    memset(&cerr, 0, sizeof cerr);
    if (codec_spec_from_json_mesh(body, mesh.nt ? &mesh : NULL, &spec, &cerr) !=
        0) {
        metrics_reject(METRICS_REJECT_INVALID);
        json_decref(body);
        ms_mesh_free(&mesh);
        http_reply_problem(req, MHD_HTTP_BAD_REQUEST, "invalid-field",
                           cerr.field, NULL, "%s%s%s", cerr.field,
                           cerr.field[0] ? ": " : "", cerr.message);
        return;
    }
    json_decref(body);
    /* the charge fits (a mesh chamber is prepared by the worker) */
    if (job_output_prepare(req, &spec, "") != 0) {
        metrics_reject(METRICS_REJECT_INVALID);
        ms_mesh_free(&mesh);
        return;
    }
    /* the spec keeps the id; nothing after this needs the triangles */
    spec.chamber.mesh = NULL;
    ms_mesh_free(&mesh);
    if (dkey[0] != '\0')
        api_jobs_memo(dkey, &spec);
    if (job_output_check(req, &spec, "") != 0)
        return;
    if (cost_check_job(req, &spec, "", &cost) != 0)
        return;
    if (dry) {
        api_jobs_dry_reply(req, &spec, cost);
        return;
    }
    struct store_out_quota oq;
    enum store_out_over over = STORE_OUT_OVER_NONE;
    charge = cost_charge(req);
    job_output_quota(app->cfg, &oq);
    charge.out = &oq;
    charge.over = &over;
    c = store_acquire(app->store);
    err = jobs_submit(app, c, &spec,
                      &(struct jobs_ask){.principal = http_req_principal(req),
                                         .idem_key = ih ? key : NULL,
                                         .client = 1,
                                         .charge = &charge},
                      &out);
    if (err == STORE_ECONFLICT) {
        http_reply_store_problem(req, err, "idempotency-key-reused",
                                 "Idempotency-Key", NULL,
                                 "this Idempotency-Key was used with a "
                                 "different job spec");
        goto out;
    }
    if (err == STORE_ESTORAGE) {
        int64_t bytes[2];
        job_output_bytes(app->cfg, &spec, bytes);
        job_output_quota_reply(req, over, app->cfg, bytes, "");
        goto out;
    }
    if (err != STORE_OK) {
        http_reply_store_error(req, err, "store the job");
        goto out;
    }
    snprintf(loc, sizeof loc, "/v1/jobs/%lld", (long long)out.id);
    http_reply_header(req, out.status == 202 ? "Location" : "Content-Location",
                      loc);
    if (out.replayed)
        http_reply_header(req, "Idempotent-Replayed", "true");
    api_jobs_reply(req, c, out.id, (unsigned)out.status);
out:
    store_release(app->store, c);
}

/* GET /v1/jobs/{id}?view=summary: the summary of one job (what the
 * dashboard polls until the job is final), tagged; never cached, since
 * it carries eta_s. */
static void api_jobs_get_summary(struct http_req *req, struct store_conn *c,
                                 int64_t id)
{
    struct store_job job;
    struct strbuf sb;
    enum store_err e = store_job_get(c, id, 1, &job);
    char *text;
    size_t len = 0;

    if (e != STORE_OK) {
        http_reply_store_problem(req, e, NULL, "id", NULL,
                                 e == STORE_ENOTFOUND ? "no job %lld"
                                                      : "could not read job "
                                                        "%lld",
                                 (long long)id);
        return;
    }
    strbuf_init(&sb, 16 * 1024 * 1024);
    job_view_render_summary_sb(&job, &sb, util_now_ms());
    store_job_cleanup(&job);
    text = strbuf_finish(&sb, &len);
    etag_reply_buf(req, MHD_HTTP_OK, "application/json", text, len);
}

static const char *const api_jobs_get_query[] = {"view", NULL};

static void api_jobs_get(struct http_req *req)
{
    struct app *app = http_req_app(req);
    struct store_conn *c;
    int summary = 0;

    if (api_jobs_view(req, &summary) != 0)
        return;
    c = store_acquire(app->store);
    if (summary)
        api_jobs_get_summary(req, c, http_req_id(req));
    else
        api_jobs_reply(req, c, http_req_id(req), MHD_HTTP_OK);
    store_release(app->store, c);
}

struct api_list_ctx {
    struct strbuf sb;
    int n;
    int summary;
    int64_t now_ms;
    int64_t last_id;
};

static int api_jobs_list_row(void *ctx, const struct store_job *job)
{
    struct api_list_ctx *l = ctx;

    if (l->n++ > 0)
        strbuf_puts(&l->sb, ",");
    if (l->summary)
        job_view_render_summary_sb(job, &l->sb, l->now_ms);
    else
        job_view_render_sb(job, &l->sb);
    l->last_id = job->id;
    return l->sb.failed;
}

/* The list's filters from the query: state, mill, sweep, warned.
 * 0, or -1 after replying 400 naming the parameter. */
static int api_jobs_filter(struct http_req *req, struct store_job_filter *f)
{
    const char *state = http_req_query(req, "state");
    const char *mill = http_req_query(req, "mill");
    const char *sweep = http_req_query(req, "sweep");
    const char *warned = http_req_query(req, "warned");
    int mill_ok = 0;

    f->state = -1;
    f->mill = NULL;
    f->sweep_id = 0;
    f->warned = -1;
    if (state != NULL && (f->state = store_state_parse(state)) < 0) {
        http_reply_problem(req, MHD_HTTP_BAD_REQUEST, "bad-query", "state",
                           NULL,
                           "state must be one of queued, running, "
                           "done, failed, cancelled");
        return -1;
    }
    if (mill != NULL) {
        for (const char *const *m = ms_mill_names(); *m != NULL; m++)
            if (strcmp(*m, mill) == 0)
                mill_ok = 1;
        if (!mill_ok) {
            http_reply_problem(req, MHD_HTTP_BAD_REQUEST, "bad-query", "mill",
                               NULL,
                               "mill must name a known mill (e.g. "
                               "emax, planetary)");
            return -1;
        }
        f->mill = mill;
    }
    if (sweep != NULL && util_parse_id(sweep, &f->sweep_id) != 0) {
        http_reply_problem(req, MHD_HTTP_BAD_REQUEST, "bad-query", "sweep",
                           NULL, "sweep must be a sweep id (1..2^63-1)");
        return -1;
    }
    if (warned != NULL) {
        if (strcmp(warned, "true") != 0 && strcmp(warned, "false") != 0) {
            http_reply_problem(req, MHD_HTTP_BAD_REQUEST, "bad-query", "warned",
                               NULL, "warned must be true or false");
            return -1;
        }
        f->warned = strcmp(warned, "true") == 0;
    }
    return 0;
}

/* The Link to the next page: the same query with cursor = last_id. */
static void api_jobs_next_link(struct http_req *req,
                               const struct store_job_filter *f, int summary,
                               long long limit, int64_t last_id)
{
    char link[512];
    char sweep[32] = "";

    if (f->sweep_id > 0)
        snprintf(sweep, sizeof sweep, "&sweep=%lld", (long long)f->sweep_id);
    snprintf(link, sizeof link,
             "</v1/jobs?limit=%lld&cursor=%lld%s%s%s%s%s%s%s>; rel=\"next\"",
             limit, (long long)last_id, f->state >= 0 ? "&state=" : "",
             f->state >= 0 ? store_state_name((enum store_state)f->state) : "",
             f->mill ? "&mill=" : "", f->mill ? f->mill : "", sweep,
             f->warned < 0 ? ""
             : f->warned   ? "&warned=true"
                           : "&warned=false",
             summary ? "&view=summary" : "");
    http_reply_header(req, "Link", link);
}

static const char *const api_jobs_list_query[] = {
    "state", "mill", "sweep", "warned", "view", "limit", "cursor", NULL};

static void api_jobs_list(struct http_req *req)
{
    struct app *app = http_req_app(req);
    struct api_list_ctx l = {.n = 0};
    struct store_job_filter f;
    struct store_conn *c;
    long long limit;
    int64_t before;
    int more = 0;
    enum store_err e;
    char *text;
    size_t len;

    if (api_jobs_filter(req, &f) != 0 || api_jobs_view(req, &l.summary) != 0)
        return;
    if (http_req_page(req, JOBS_LIST_DEFAULT, JOBS_LIST_MAX, &limit, &before) !=
        0)
        return;
    l.now_ms = util_now_ms();
    strbuf_init(&l.sb, 256 * 1024 * 1024);
    strbuf_puts(&l.sb, "{\"items\":[");
    c = store_acquire(app->store);
    e = store_job_list_where(c, &f, before, (int)limit, api_jobs_list_row, &l,
                             &more);
    store_release(app->store, c);
    if (e != STORE_OK) {
        strbuf_cleanup(&l.sb);
        http_reply_store_error(req, e, "list the jobs");
        return;
    }
    if (more && l.last_id > 0) {
        strbuf_printf(&l.sb, "],\"next_cursor\":\"%lld\"}",
                      (long long)l.last_id);
        api_jobs_next_link(req, &f, l.summary, limit, l.last_id);
    } else {
        strbuf_puts(&l.sb, "],\"next_cursor\":null}");
    }
    text = strbuf_finish(&l.sb, &len);
    /* A poll of an unchanged page is a 304 without a body. */
    etag_reply_buf(req, MHD_HTTP_OK, "application/json", text, len);
}

static void api_jobs_cancel(struct http_req *req)
{
    struct app *app = http_req_app(req);
    int64_t id = http_req_id(req);
    struct store_conn *c = store_acquire(app->store);
    enum store_state st = STORE_QUEUED;
    enum store_err e = store_job_cancel(c, id, &st);

    if (e == STORE_OK) {
        if (st == STORE_RUNNING)
            executor_cancel(app->exec, id);
        api_jobs_reply(req, c, id,
                       st == STORE_RUNNING ? MHD_HTTP_ACCEPTED : MHD_HTTP_OK);
    } else if (e == STORE_ENOTFOUND) {
        http_reply_store_problem(req, e, NULL, "id", NULL, "no job %lld",
                                 (long long)id);
    } else if (e == STORE_ECONFLICT) {
        http_reply_store_problem(
            req, e, NULL, "state",
            json_pack("{s:s}", "state", store_state_name(st)),
            "job %lld is %s; only queued or running jobs can be cancelled",
            (long long)id, store_state_name(st));
    } else {
        http_reply_store_problem(req, e, NULL, "", NULL,
                                 "could not cancel job %lld", (long long)id);
    }
    store_release(app->store, c);
}

/* CSV when the client asks for text/csv, or ?format=csv (a link: a
 * browser cannot set Accept), else JSON. 1, 0, or -1 after a 400. */
static int api_jobs_wants_csv(struct http_req *req)
{
    const char *accept = http_req_header(req, MHD_HTTP_HEADER_ACCEPT);
    const char *format = http_req_query(req, "format");

    if (format != NULL && strcmp(format, "csv") != 0 &&
        strcmp(format, "json") != 0) {
        http_reply_problem(req, MHD_HTTP_BAD_REQUEST, "bad-query", "format",
                           NULL, "format must be csv or json");
        return -1;
    }
    if (format != NULL)
        return strcmp(format, "csv") == 0;
    return accept != NULL && strstr(accept, "text/csv") != NULL;
}

static char *api_jobs_spectrum_csv(const char *spectrum, size_t *len)
{
    json_t *root = json_loads(spectrum, 0, NULL);
    json_t *edges = json_object_get(root, "bin_edges_j");
    json_t *rates = json_object_get(root, "collisions_per_s");
    struct strbuf sb;
    size_t n = json_array_size(rates);

    if (!json_is_array(edges) || !json_is_array(rates) ||
        json_array_size(edges) != n + 1) {
        json_decref(root);
        return NULL;
    }
    /* the per-class spectra (docs/job-spec.md#the-result-object): empty
     * cells for a result stored before they were kept */
    json_t *mm = json_object_get(root, "media_media");
    json_t *mw = json_object_get(root, "media_wall");
    if (json_array_size(mm) != n || json_array_size(mw) != n)
        mm = mw = NULL;
    strbuf_init(&sb, 16 * 1024 * 1024);
    strbuf_puts(&sb, "bin_low_j,bin_high_j,collisions_per_s,"
                     "media_media_per_s,media_wall_per_s\r\n");
    /* Each number as the JSON spectrum prints it (the fewest digits that
     * read back to the same double), not 17 digits. */
    for (size_t i = 0; i < n; i++) {
        jsonout_real(&sb, json_number_value(json_array_get(edges, i)));
        strbuf_puts(&sb, ",");
        jsonout_real(&sb, json_number_value(json_array_get(edges, i + 1)));
        strbuf_puts(&sb, ",");
        jsonout_real(&sb, json_number_value(json_array_get(rates, i)));
        if (mm != NULL) {
            strbuf_puts(&sb, ",");
            jsonout_real(&sb, json_number_value(json_array_get(mm, i)));
            strbuf_puts(&sb, ",");
            jsonout_real(&sb, json_number_value(json_array_get(mw, i)));
            strbuf_puts(&sb, "\r\n");
        } else {
            strbuf_puts(&sb, ",,\r\n");
        }
    }
    json_decref(root);
    return strbuf_finish(&sb, len);
}

static void api_jobs_spectrum(struct http_req *req)
{
    struct app *app = http_req_app(req);
    int64_t id = http_req_id(req);
    struct store_conn *c;
    enum store_state st = STORE_QUEUED;
    char *spectrum = NULL;
    enum store_err e;
    size_t len = 0;
    int want_csv = api_jobs_wants_csv(req);

    if (want_csv < 0)
        return;
    c = store_acquire(app->store);
    e = store_job_spectrum(c, id, &st, &spectrum);
    store_release(app->store, c);
    if (e == STORE_ENOTFOUND) {
        http_reply_store_problem(req, e, NULL, "id", NULL, "no job %lld",
                                 (long long)id);
    } else if (e == STORE_ECONFLICT) {
        http_reply_store_problem(
            req, e, NULL, "state",
            json_pack("{s:s}", "state", store_state_name(st)),
            "job %lld is %s; its spectrum exists once it is done",
            (long long)id, store_state_name(st));
    } else if (e != STORE_OK) {
        http_reply_store_problem(req, e, NULL, "", NULL,
                                 "could not read the spectrum of job %lld",
                                 (long long)id);
    } else if (want_csv) {
        char *csv = api_jobs_spectrum_csv(spectrum, &len);
        free(spectrum);
        http_reply_header(req, "Vary", "Accept");
        http_reply_buf(req, MHD_HTTP_OK, "text/csv; charset=utf-8", csv, len);
    } else {
        http_reply_header(req, "Vary", "Accept");
        http_reply_buf(req, MHD_HTTP_OK, "application/json", spectrum,
                       strlen(spectrum));
    }
}

static const char *const api_jobs_spectrum_query[] = {"format", NULL};

static const struct route api_jobs_routes[] = {
    {"POST", "/v1/jobs", api_jobs_create, ROUTE_WRITE | ROUTE_JSON_BODY,
     api_jobs_create_query},
    {"GET", "/v1/jobs", api_jobs_list, 0, api_jobs_list_query},
    {"GET", "/v1/jobs/{id}", api_jobs_get, 0, api_jobs_get_query},
    {"DELETE", "/v1/jobs/{id}", api_jobs_cancel, ROUTE_WRITE, NULL},
    {"GET", "/v1/jobs/{id}/spectrum", api_jobs_spectrum, 0,
     api_jobs_spectrum_query},
};

const struct route_module api_jobs = {
    .name = "jobs",
    .routes = api_jobs_routes,
    .count = sizeof api_jobs_routes / sizeof api_jobs_routes[0],
};
