/*
 * api_sweeps.c — /v1/sweeps: a grid over speed x media size x filling for
 * one mill, with shared options, as one job per point.
 *
 * Body: the fields of a job spec, except that speed_rpm, media_diameter_mm
 * and filling_ratio are replaced by the lists speeds_rpm,
 * media_diameters_mm and filling_ratios. Points run speed-major (speed
 * outermost, filling innermost). Every point is validated by the codec
 * and checked against the cost limits (at most --max-jobs-per-request
 * points, else 400 naming the list; each at most --max-job-cost, cost.h)
 * before anything is stored; then the sweep and all its jobs are written
 * in one transaction (which also keeps the client's queued cost under
 * --max-client-cost), so a sweep is either whole or absent.
 *
 * GET /v1/sweeps lists the sweeps (state and counts, no jobs); GET
 * /v1/sweeps/{id}?view=summary gives the jobs as summaries (job_view.h).
 * Both are tagged (etag.c), so a poll of an unchanged sweep is a 304.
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
#include "job_mesh_req.h"
#include "job_output.h"
#include "job_view.h"
#include "jobs.h"
#include "millsim/codec/codec.h"
#include "millsim/codec/jsonout.h"
#include "millsim/codec/strbuf.h"
#include "router.h"
#include "store.h"
#include "util.h"
#include "executor.h"

static const char *const sweep_lists[3] = {"speeds_rpm", "media_diameters_mm",
                                           "filling_ratios"};
static const char *const sweep_fields[3] = {"speed_rpm", "media_diameter_mm",
                                            "filling_ratio"};

struct sweep_render {
    struct strbuf sb;
    int n;
    int summary; /* ?view=summary: the jobs' summaries (job_view.h) */
    int64_t now_ms;
    int64_t counts[STORE_NSTATES];
};

static int sweeps_row(void *ctx, const struct store_job *job)
{
    struct sweep_render *r = ctx;

    if (r->n++ > 0)
        strbuf_puts(&r->sb, ",");
    if (r->summary)
        job_view_render_summary_sb(job, &r->sb, r->now_ms);
    else
        job_view_render_sb(job, &r->sb);
    if ((unsigned)job->state < STORE_NSTATES)
        r->counts[job->state]++;
    return r->sb.failed;
}

/* queued if all queued; running while any is queued or running; else done
 * if all done, failed if any failed, otherwise cancelled. */
static const char *sweeps_state(const int64_t *c, int n)
{
    if (c[STORE_QUEUED] == n)
        return "queued";
    if (c[STORE_QUEUED] + c[STORE_RUNNING] > 0)
        return "running";
    if (c[STORE_DONE] == n)
        return "done";
    return c[STORE_FAILED] > 0 ? "failed" : "cancelled";
}

/* The counts object of a sweep: {"queued": n, ...} in state order. */
static void sweeps_counts(struct strbuf *sb, const int64_t *counts)
{
    strbuf_puts(sb, "\"counts\":{");
    for (int i = 0; i < STORE_NSTATES; i++)
        strbuf_printf(sb, "%s\"%s\":%lld", i ? "," : "",
                      store_state_name((enum store_state)i),
                      (long long)counts[i]);
    strbuf_puts(sb, "}");
}

static void sweeps_reply(struct http_req *req, struct store_conn *c, int64_t id,
                         unsigned status, int summary)
{
    struct sweep_render r;
    struct store_sweep sw = {0};
    enum store_err e;
    char ts[40];
    char *text;
    size_t len;

    memset(&r, 0, sizeof r);
    r.summary = summary;
    r.now_ms = util_now_ms();
    strbuf_init(&r.sb, 256 * 1024 * 1024);
    strbuf_puts(&r.sb, ",\"jobs\":[");
    e = store_sweep_get(c, id, &sw, sweeps_row, &r);
    if (e != STORE_OK) {
        strbuf_cleanup(&r.sb);
        http_reply_store_problem(req, e, NULL, "id", NULL,
                                 e == STORE_ENOTFOUND ? "no sweep %lld"
                                                      : "could not read sweep "
                                                        "%lld",
                                 (long long)id);
        return;
    }
    util_format_time(sw.created_at, ts, sizeof ts);
    {
        struct strbuf head;
        strbuf_init(&head, 256 * 1024 * 1024);
        strbuf_printf(&head,
                      "{\"id\":%lld,\"mill\":\"%s\",\"created_at\":\"%s\","
                      "\"state\":\"%s\",\"points\":%d,",
                      (long long)sw.id, sw.mill, ts,
                      sweeps_state(r.counts, r.n), r.n);
        sweeps_counts(&head, r.counts);
        strbuf_printf(&head, ",\"grid\":%s", sw.grid ? sw.grid : "null");
        strbuf_append(&head, r.sb.data ? r.sb.data : "", r.sb.len);
        strbuf_puts(&head, "]}");
        strbuf_cleanup(&r.sb);
        store_sweep_cleanup(&sw);
        text = strbuf_finish(&head, &len);
    }
    etag_reply_buf(req, status, "application/json", text, len);
}

/* The three lists: non-empty arrays of numbers. 0, or -1 after a reply. */
static int sweeps_lists(struct http_req *req, json_t *body, json_t **lists,
                        size_t *total)
{
    *total = 1;
    for (int k = 0; k < 3; k++) {
        json_t *a = json_object_get(body, sweep_lists[k]);
        size_t i;
        json_t *v;

        if (json_object_get(body, sweep_fields[k]) != NULL) {
            http_reply_problem(req, MHD_HTTP_BAD_REQUEST, "invalid-field",
                               sweep_fields[k], NULL,
                               "%s: not allowed in a sweep; give the list "
                               "%s",
                               sweep_fields[k], sweep_lists[k]);
            return -1;
        }
        if (!json_is_array(a) || json_array_size(a) == 0) {
            http_reply_problem(req, MHD_HTTP_BAD_REQUEST, "invalid-field",
                               sweep_lists[k], NULL,
                               "%s: required, a non-empty array of numbers",
                               sweep_lists[k]);
            return -1;
        }
        json_array_foreach(a, i, v)
        {
            if (!json_is_number(v)) {
                char field[64];
                snprintf(field, sizeof field, "%s[%zu]", sweep_lists[k], i);
                http_reply_problem(req, MHD_HTTP_BAD_REQUEST, "invalid-field",
                                   field, NULL, "%s: must be a number", field);
                return -1;
            }
        }
        lists[k] = a;
        *total *= json_array_size(a);
        /* Checked list by list, so the product cannot overflow. A grid
         * too large is a bad body (400 naming the list), as it was before
         * the limit became --max-jobs-per-request. */
        if (*total > (size_t)http_req_app(req)->cfg->max_jobs_per_request) {
            http_reply_problem(req, MHD_HTTP_BAD_REQUEST, "invalid-field",
                               sweep_lists[k], NULL,
                               "a sweep may have at most %d points "
                               "(--max-jobs-per-request)",
                               http_req_app(req)->cfg->max_jobs_per_request);
            return -1;
        }
    }
    if (json_object_get(body, "media_count") != NULL) {
        http_reply_problem(req, MHD_HTTP_BAD_REQUEST, "invalid-field",
                           "media_count", NULL,
                           "media_count: not allowed in a sweep (the charge "
                           "follows from filling_ratios)");
        return -1;
    }
    return 0;
}

/*
 * Point idx of the grid (the done-th): shared with the three swept fields
 * set, decoded against the sweep's mesh (if its chamber is one), checked
 * (output, cost) and encoded into *spec_out / hash. 0 on success, 1 when
 * the request was answered (a bad point), -1 when out of memory.
 */
static int sweep_point(struct http_req *req, json_t *shared,
                       json_t *const lists[3], const size_t idx[3], size_t done,
                       const struct ms_mesh *mesh, char **spec_out,
                       char hash[65], int64_t *cost, int64_t out_bytes[2],
                       char mill[MS_NAME_MAX])
{
    struct codec_error cerr;
    struct ms_spec spec;
    char what[48];

    for (int k = 0; k < 3; k++)
        json_object_set(shared, sweep_fields[k],
                        json_array_get(lists[k], idx[k]));
    memset(&cerr, 0, sizeof cerr);
    if (codec_spec_from_json_mesh(shared, mesh->nt ? mesh : NULL, &spec,
                                  &cerr) != 0) {
        char field[160];
        snprintf(field, sizeof field, "%s", cerr.field);
        for (int k = 0; k < 3; k++)
            if (strcmp(cerr.field, sweep_fields[k]) == 0)
                snprintf(field, sizeof field, "%s[%zu]", sweep_lists[k],
                         idx[k]);
        http_reply_problem(req, MHD_HTTP_BAD_REQUEST, "invalid-field", field,
                           json_pack("{s:i}", "point", (int)done),
                           "point %zu: %s%s%s", done, field,
                           field[0] ? ": " : "", cerr.message);
        return 1;
    }
    snprintf(what, sizeof what, "point %zu: ", done);
    if (job_output_prepare(req, &spec, what) != 0)
        return 1;
    /* the spec keeps the mesh's id; nothing after this needs the triangles */
    spec.chamber.mesh = NULL;
    if (job_output_check(req, &spec, what) != 0 ||
        cost_check_job(req, &spec, what, cost) != 0)
        return 1;
    job_output_bytes(http_req_app(req)->cfg, &spec, out_bytes);
    if (jobs_spec_encode(&spec, spec_out, hash) != 0)
        return -1;
    snprintf(mill, MS_NAME_MAX, "%s", spec.mill);
    return 0;
}

static void sweeps_create(struct http_req *req)
{
    struct app *app = http_req_app(req);
    json_t *body = http_req_json_body(req);
    json_t *lists[3] = {NULL, NULL, NULL};
    json_t *shared = NULL, *grid = NULL;
    char **specs = NULL, (*hashes)[65] = NULL;
    const char **sp = NULL, **hp = NULL, **mp = NULL;
    int64_t *ids = NULL, *costs = NULL, *obytes = NULL;
    struct store_charge charge = cost_charge(req);
    struct store_out_quota oq;
    enum store_out_over over = STORE_OUT_OVER_NONE;
    char mill[MS_NAME_MAX] = "";
    char *grid_text = NULL;
    size_t total = 0, done = 0, fresh = 0;
    int64_t sweep_id = 0;
    struct store_conn *c = NULL;
    struct ms_mesh mesh = {0};
    enum store_err e;

    if (body == NULL)
        return;
    if (sweeps_lists(req, body, lists, &total) != 0)
        goto out;
    shared = json_deep_copy(body);
    grid = json_pack("{s:O, s:O, s:O}", sweep_lists[0], lists[0],
                     sweep_lists[1], lists[1], sweep_lists[2], lists[2]);
    specs = calloc(total, sizeof *specs);
    hashes = calloc(total, sizeof *hashes);
    sp = calloc(total, sizeof *sp);
    hp = calloc(total, sizeof *hp);
    mp = calloc(total, sizeof *mp);
    ids = calloc(total, sizeof *ids);
    costs = calloc(total, sizeof *costs);
    obytes = calloc(2 * total, sizeof *obytes);
    if (shared == NULL || grid == NULL || specs == NULL || hashes == NULL ||
        sp == NULL || hp == NULL || mp == NULL || ids == NULL ||
        costs == NULL || obytes == NULL)
        goto oom;
    job_output_quota(app->cfg, &oq);
    charge.out = &oq;
    charge.over = &over;
    for (int k = 0; k < 3; k++)
        json_object_del(shared, sweep_lists[k]);
    if (job_mesh_for_request(req, shared, &mesh) != 0)
        goto out;
    for (size_t a = 0; a < json_array_size(lists[0]); a++)
        for (size_t b = 0; b < json_array_size(lists[1]); b++)
            for (size_t f = 0; f < json_array_size(lists[2]); f++) {
                size_t idx[3] = {a, b, f};
                int rc = sweep_point(req, shared, lists, idx, done, &mesh,
                                     &specs[done], hashes[done], &costs[done],
                                     &obytes[2 * done], mill);
                if (rc > 0)
                    goto out;
                if (rc < 0)
                    goto oom;
                sp[done] = specs[done];
                hp[done] = hashes[done];
                done++;
            }
    for (size_t i = 0; i < total; i++)
        mp[i] = mill;
    json_object_set_new(grid, "mill", json_string(mill));
    grid_text = jsonout_dump(grid, NULL);
    if (grid_text == NULL)
        goto oom;
    c = store_acquire(app->store);
    e = store_sweep_create(c, mill, grid_text, total, sp, hp, mp, costs, obytes,
                           &charge, app->cfg->max_queue, app->cfg->max_attempts,
                           &sweep_id, ids, &fresh);
    if (e == STORE_OK) {
        char loc[64];
        if (fresh > 0)
            executor_ring(app->exec);
        snprintf(loc, sizeof loc, "/v1/sweeps/%lld", (long long)sweep_id);
        http_reply_header(req, "Location", loc);
        sweeps_reply(req, c, sweep_id, MHD_HTTP_ACCEPTED, 0);
    } else if (e == STORE_ESTORAGE) {
        int64_t sum[2] = {0, 0};
        for (size_t i = 0; i < total; i++) {
            sum[0] += obytes[2 * i];
            sum[1] += obytes[2 * i + 1];
        }
        job_output_quota_reply(req, over, app->cfg, sum, "the sweep's jobs: ");
    } else {
        http_reply_store_problem(req, e, NULL, "", NULL,
                                 "could not store the sweep's %zu jobs (none "
                                 "was queued)",
                                 total);
    }
    goto out;
oom:
    http_reply_store_error(req, STORE_ENOMEM, "build the sweep");
out:
    store_release(app->store, c);
    for (size_t i = 0; specs != NULL && i < total; i++)
        free(specs[i]);
    free(specs);
    free(obytes);
    free(hashes);
    free(sp);
    free(hp);
    free(mp);
    free(ids);
    free(costs);
    free(grid_text);
    json_decref(grid);
    json_decref(shared);
    json_decref(body);
    ms_mesh_free(&mesh);
}

static const char *const sweeps_get_query[] = {"view", NULL};

static void sweeps_get(struct http_req *req)
{
    struct app *app = http_req_app(req);
    struct store_conn *c;
    int summary = 0;

    if (api_jobs_view(req, &summary) != 0)
        return;
    c = store_acquire(app->store);
    sweeps_reply(req, c, http_req_id(req), MHD_HTTP_OK, summary);
    store_release(app->store, c);
}

struct sweeps_list_ctx {
    struct strbuf sb;
    int n;
    int64_t last_id;
};

static int sweeps_list_row(void *ctx, const struct store_sweep_row *row)
{
    struct sweeps_list_ctx *l = ctx;
    char ts[40];

    util_format_time(row->sweep.created_at, ts, sizeof ts);
    strbuf_printf(&l->sb,
                  "%s{\"id\":%lld,\"mill\":\"%s\",\"created_at\":\"%s\","
                  "\"state\":\"%s\",\"points\":%d,",
                  l->n++ ? "," : "", (long long)row->sweep.id, row->sweep.mill,
                  ts, sweeps_state(row->counts, row->points), row->points);
    sweeps_counts(&l->sb, row->counts);
    strbuf_printf(&l->sb,
                  ",\"warned\":%d,\"grid\":%s,\"links\":{\"self\":"
                  "\"/v1/sweeps/%lld\",\"jobs\":\"/v1/jobs?sweep=%lld\"}}",
                  row->warned, row->sweep.grid ? row->sweep.grid : "null",
                  (long long)row->sweep.id, (long long)row->sweep.id);
    l->last_id = row->sweep.id;
    return l->sb.failed;
}

/* GET /v1/sweeps: newest first, each with its state and counts (no
 * jobs), cursor-paged like /v1/jobs, tagged. */
static const char *const sweeps_list_query[] = {"limit", "cursor", NULL};

static void sweeps_list(struct http_req *req)
{
    struct app *app = http_req_app(req);
    struct sweeps_list_ctx l = {.n = 0};
    struct store_conn *c;
    long long limit;
    int64_t before;
    int more = 0;
    enum store_err e;
    char *text;
    size_t len;

    if (http_req_page(req, 50, 500, &limit, &before) != 0)
        return;
    strbuf_init(&l.sb, 64 * 1024 * 1024);
    strbuf_puts(&l.sb, "{\"items\":[");
    c = store_acquire(app->store);
    e = store_sweep_list(c, before, (int)limit, sweeps_list_row, &l, &more);
    store_release(app->store, c);
    if (e != STORE_OK) {
        strbuf_cleanup(&l.sb);
        http_reply_store_error(req, e, "list the sweeps");
        return;
    }
    if (more && l.last_id > 0) {
        char link[128];
        strbuf_printf(&l.sb, "],\"next_cursor\":\"%lld\"}",
                      (long long)l.last_id);
        snprintf(link, sizeof link,
                 "</v1/sweeps?limit=%lld&cursor=%lld>; rel=\"next\"", limit,
                 (long long)l.last_id);
        http_reply_header(req, "Link", link);
    } else {
        strbuf_puts(&l.sb, "],\"next_cursor\":null}");
    }
    text = strbuf_finish(&l.sb, &len);
    etag_reply_buf(req, MHD_HTTP_OK, "application/json", text, len);
}

static const struct route api_sweeps_routes[] = {
    {"POST", "/v1/sweeps", sweeps_create, ROUTE_WRITE | ROUTE_JSON_BODY, NULL},
    {"GET", "/v1/sweeps", sweeps_list, 0, sweeps_list_query},
    {"GET", "/v1/sweeps/{id}", sweeps_get, 0, sweeps_get_query},
};

const struct route_module api_sweeps = {
    .name = "sweeps",
    .routes = api_sweeps_routes,
    .count = sizeof api_sweeps_routes / sizeof api_sweeps_routes[0],
};
