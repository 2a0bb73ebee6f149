/*
 * api_meshes.c — POST /v1/meshes and GET /v1/meshes/{id}: chamber meshes
 * (docs/meshes.md#the-service).
 *
 * POST takes the mesh file itself as the body (binary STL, ASCII STL or
 * OBJ as model/stl, application/sla, model/obj or application/octet-stream
 * (else 415), at most --max-mesh-bytes bytes (default and ceiling 64 MiB,
 * STORE_MESH_MAX_BYTES; 413 naming the flag, from Content-Length before
 * the body is read: server/http/http.c) and 200,000 triangles),
 * builds it with the core's reader and checks (io/mesh_read.c,
 * core/dem/mesh.c) and stores the bytes under their SHA-256, which is the
 * mesh's id: 201 the first time, 200 with the same summary when the same
 * file was stored before. A file the reader refuses is 422 naming what is
 * wrong (field "body"). A new mesh that would pass --max-mesh-storage
 * (all meshes) or --max-client-mesh-storage (the meshes its client stored
 * first, the identity the cost limits use) is 507 mesh-storage-quota
 * naming the flag. An open shell is stored (its summary says
 * "closed": false); a job cannot use it. GET returns the summary, 404 for
 * an id not stored (a malformed id is 404 too: it names nothing).
 */
#include <microhttpd.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "app.h"
#include "config.h"
#include "mesh_cache.h"
#include "metrics.h"
#include "http.h"
#include "millsim/io/mesh_read.h"
#include "router.h"
#include "store.h"
#include "store_meshes.h"
#include "millsim/util/sha256.h"

static int is_mesh_id(const char *id)
{
    if (id == NULL || strlen(id) != 64)
        return 0;
    for (int i = 0; i < 64; i++)
        if (!((id[i] >= '0' && id[i] <= '9') || (id[i] >= 'a' && id[i] <= 'f')))
            return 0;
    return 1;
}

/* The summary object of a built mesh (docs/meshes.md#the-service). */
static json_t *summary_json(const char *id, const struct ms_mesh *m,
                            const char *format, size_t bytes)
{
    const struct ms_mesh_summary *s = &m->sum;
    json_t *o = json_pack(
        "{s:s, s:s, s:I, s:i, s:i, s:[f, f, f], s:[f, f, f], s:b, s:i, s:i, "
        "s:i}",
        "id", id, "format", format, "bytes", (json_int_t)bytes, "triangles",
        s->triangles, "vertices", s->vertices, "bbox_min", s->bbox_lo[0],
        s->bbox_lo[1], s->bbox_lo[2], "bbox_max", s->bbox_hi[0], s->bbox_hi[1],
        s->bbox_hi[2], "closed", s->closed, "shells", s->shells, "flipped",
        s->flipped, "open_edges", s->open_edges);
    if (o != NULL)
        json_object_set_new(o, "volume",
                            s->closed ? json_real(s->volume) : json_null());
    return o;
}

/* 507 mesh-storage-quota: a new mesh of len bytes would pass the quota
 * over names (issue 19, defect 4). The same file again is never refused:
 * it is stored already and costs nothing. */
static void reply_quota(struct http_req *req, enum store_mesh_over over,
                        const struct store_mesh_quota *q, size_t len)
{
    int client = over == STORE_MESH_OVER_CLIENT;
    const char *flag = client ? "max-client-mesh-storage" : "max-mesh-storage";
    long long max = client ? q->max_client : q->max_total;

    metrics_reject(METRICS_REJECT_STORAGE_QUOTA);
    http_reply_problem(
        req, MHD_HTTP_INSUFFICIENT_STORAGE, "mesh-storage-quota", "body",
        json_pack("{s:s, s:I, s:I}", "quota", flag, "limit_bytes",
                  (json_int_t)max, "bytes", (json_int_t)len),
        "body: storing this mesh (%zu bytes) would pass --%s %lld bytes "
        "(%s); meshes already stored are reused free of charge",
        len, flag, max,
        client ? "the meshes this client stored" : "all stored meshes");
}

static void api_meshes_create(struct http_req *req)
{
    struct app *app = http_req_app(req);
    size_t len;
    const char *body = http_req_body(req, &len);
    struct ms_mesh m;
    char msg[512], id[65];

    if (len == 0) {
        http_reply_problem(req, MHD_HTTP_BAD_REQUEST, "invalid-field", "body",
                           NULL,
                           "the body must be the mesh file (binary STL, "
                           "ASCII STL or OBJ)");
        return;
    }
    if (len > STORE_MESH_MAX_BYTES) {
        /* --max-mesh-bytes is at most the store's limit, so the HTTP layer
         * refused it already; kept so no config can make a mesh be
         * acknowledged and not stored (issue 19, defect 2). */
        http_reply_problem(req, MHD_HTTP_CONTENT_TOO_LARGE, "body-too-large",
                           "body", NULL,
                           "a mesh file may have at most %d bytes "
                           "(--max-mesh-bytes); this one has %zu",
                           STORE_MESH_MAX_BYTES, len);
        return;
    }
    const unsigned char *b = (const unsigned char *)body;
    ms_err err = ms_mesh_parse(b, len, &m, msg, sizeof msg);
    if (err == MS_ENOMEM) {
        http_reply_json(req, MHD_HTTP_INTERNAL_SERVER_ERROR, NULL);
        return;
    }
    if (err != MS_OK) {
        http_reply_problem(req, MHD_HTTP_UNPROCESSABLE_CONTENT, "invalid-field",
                           "body", NULL, "%s", msg);
        return;
    }
    if (sha256_hex(body, len, id) != 0) {
        ms_mesh_free(&m);
        http_reply_json(req, MHD_HTTP_INTERNAL_SERVER_ERROR, NULL);
        return;
    }
    json_t *sum = summary_json(id, &m, ms_mesh_format(b, len), len);
    char *text = sum ? json_dumps(sum, JSON_COMPACT | JSON_SORT_KEYS) : NULL;
    if (text == NULL) {
        ms_mesh_free(&m);
        json_decref(sum);
        http_reply_json(req, MHD_HTTP_INTERNAL_SERVER_ERROR, NULL);
        return;
    }
    int created = 0;
    enum store_mesh_over over = STORE_MESH_OVER_NONE;
    const struct store_mesh_quota quota = {
        .client = http_req_client(req),
        .max_total = app->cfg->max_mesh_storage,
        .max_client = app->cfg->max_client_mesh_storage,
    };
    struct store_conn *c = store_acquire(app->store);
    enum store_err serr =
        store_mesh_put(c, id, body, len, text, &quota, &over, &created);
    store_release(app->store, c);
    free(text);
    /* stored: the first job naming it need not read and build it again
     * (mesh_cache.h) */
    if (serr == STORE_OK) {
        memcpy(m.sha256, id, 65);
        mesh_cache_put(id, &m);
    }
    ms_mesh_free(&m);
    if (serr == STORE_EQUOTA) {
        json_decref(sum);
        reply_quota(req, over, &quota, len);
        return;
    }
    if (serr != STORE_OK) {
        json_decref(sum);
        http_reply_store_error(req, serr, "store the mesh");
        return;
    }
    char loc[96];
    snprintf(loc, sizeof loc, "/v1/meshes/%s", id);
    http_reply_header(req, "Location", loc);
    http_reply_json(req, created ? MHD_HTTP_CREATED : MHD_HTTP_OK, sum);
}

static void api_meshes_get(struct http_req *req)
{
    struct app *app = http_req_app(req);
    const char *id = http_req_param(req, 0);
    char *text = NULL;

    if (!is_mesh_id(id)) {
        http_reply_problem(req, MHD_HTTP_NOT_FOUND, "not-found", "", NULL,
                           "a mesh id is the SHA-256 of its file: 64 "
                           "lowercase hex digits");
        return;
    }
    struct store_conn *c = store_acquire(app->store);
    enum store_err err = store_mesh_summary(c, id, &text);
    store_release(app->store, c);
    if (err == STORE_ENOTFOUND) {
        http_reply_problem(req, MHD_HTTP_NOT_FOUND, "not-found", "", NULL,
                           "no mesh %s (POST the file to /v1/meshes)", id);
        return;
    }
    if (err != STORE_OK) {
        http_reply_store_error(req, err, "read the mesh");
        return;
    }
    http_reply_buf(req, MHD_HTTP_OK, "application/json", text, strlen(text));
}

static const struct route api_meshes_routes[] = {
    {"POST", "/v1/meshes", api_meshes_create, ROUTE_WRITE | ROUTE_MESH_BODY,
     NULL},
    {"GET", "/v1/meshes/{mesh}", api_meshes_get, 0, NULL},
};

const struct route_module api_meshes = {
    .name = "meshes",
    .routes = api_meshes_routes,
    .count = sizeof api_meshes_routes / sizeof api_meshes_routes[0],
};
