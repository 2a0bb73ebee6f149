/*
 * http_req.c — the request and reply API of handlers (http.h): reading a
 * request (path parameters, headers, query, body) and building its one
 * reply, problem documents (RFC 9457) and the one mapping of store errors
 * to HTTP answers. The life cycle around it is http.c.
 */
#include <microhttpd.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "app.h"
#include "config.h"
#include "http_int.h"
#include "log.h"
#include "metrics.h"
#include "millsim/codec/jsonout.h"
#include "router.h"
#include "util.h"

/* Problem types: slug -> title (the title is the same for every
 * occurrence of a type, as RFC 9457 asks). Documented in openapi.json. */
static const struct {
    const char *slug;
    const char *title;
} http_problems[] = {
    {"bad-json", "Malformed JSON"},
    {"invalid-field", "Invalid field"},
    {"bad-query", "Invalid query parameter"},
    {"bad-header", "Invalid header"},
    {"host-not-allowed", "Host not allowed"},
    {"unauthorized", "Missing or invalid bearer token"},
    {"forbidden", "Not allowed without the bearer token"},
    {"not-found", "Not found"},
    {"method-not-allowed", "Method not allowed"},
    {"conflict", "Conflict with the resource's state"},
    {"body-too-large", "Request body too large"},
    {"unsupported-media-type", "Unsupported media type"},
    {"idempotency-key-reused", "Idempotency-Key reused with another body"},
    {"queue-full", "Job queue full"},
    {"shutting-down", "Service shutting down"},
    {"busy", "Database busy"},
    {"disk-full", "Database disk full"},
    {"cost-quota", "Queued cost of the client at its cap"},
    {"job-too-costly", "Job too costly"},
    {"too-many-jobs", "Too many jobs in one request"},
    {"internal", "Internal error"},
    {"no-model", "No model for the request"},
    {"no-points", "Nothing to fit"},
    {"fit-failed", "The fit failed"},
    {"no-setting", "No setting meets the request"},
    {"invalid-plan", "The DEM runs cannot be planned"},
    {"frames-quota", "Frames over the per-job quota"},
    {"frames-unsupported", "Frames not captured by this executor"},
    {"collisions-quota", "Collision log over the per-job quota"},
    {"collisions-unsupported", "Collision log not captured by this executor"},
    {"mesh-storage-quota", "Mesh storage at its quota"},
    {"output-storage-quota", "Output storage at its quota"},
    {"outputs-removed", "Outputs removed by the retention policy"},
};

/* ------------------------------------------------------------ accessors */

struct app *http_req_app(const struct http_req *req)
{
    return req->h->app;
}

const char *http_req_method(const struct http_req *req)
{
    return req->method;
}

const char *http_req_principal(const struct http_req *req)
{
    return req->principal;
}

const char *http_req_client(const struct http_req *req)
{
    return req->client;
}

const char *http_req_param(const struct http_req *req, size_t i)
{
    return i < req->match.nparams ? req->match.params[i] : NULL;
}

int64_t http_req_id(const struct http_req *req)
{
    int64_t id = 0;

    for (size_t i = 0; i < req->match.nparams; i++)
        if (util_parse_id(req->match.params[i], &id) == 0)
            return id;
    return 0;
}

const char *http_req_header(const struct http_req *req, const char *name)
{
    return MHD_lookup_connection_value(req->conn, MHD_HEADER_KIND, name);
}

const char *http_req_query(const struct http_req *req, const char *key)
{
    return MHD_lookup_connection_value(req->conn, MHD_GET_ARGUMENT_KIND, key);
}

struct http_qkeys {
    const char *keys[ROUTER_QUERY_MAX];
    const char *values[ROUTER_QUERY_MAX];
    size_t n;
};

static enum MHD_Result http_qkeys_iter(void *cls, enum MHD_ValueKind kind,
                                       const char *key, const char *value)
{
    struct http_qkeys *q = cls;

    (void)kind;
    q->values[q->n] = value;
    q->keys[q->n++] = key;
    return q->n < ROUTER_QUERY_MAX ? MHD_YES : MHD_NO;
}

int http_req_query_check(struct http_req *req, const char *const *allowed)
{
    static const char *const none[] = {NULL};
    struct http_qkeys q = {.n = 0};
    size_t bad = 0;
    int dup = 0;

    MHD_get_connection_values(req->conn, MHD_GET_ARGUMENT_KIND, http_qkeys_iter,
                              &q);
    if (router_query_check(q.keys, q.n, allowed ? allowed : none, &bad, &dup) ==
        0) {
        for (size_t i = 0; i < q.n; i++)
            if (q.values[i] == NULL) { /* "?limit", not "?limit=5" */
                http_reply_problem(req, MHD_HTTP_BAD_REQUEST, "bad-query",
                                   q.keys[i], NULL,
                                   "query parameter \"%.64s\" has no value "
                                   "(write %.64s=VALUE)",
                                   q.keys[i], q.keys[i]);
                return -1;
            }
        return 0;
    }
    http_reply_problem(req, MHD_HTTP_BAD_REQUEST, "bad-query", q.keys[bad],
                       NULL,
                       dup ? "query parameter \"%.64s\" given twice"
                           : "unknown query parameter \"%.64s\"",
                       q.keys[bad]);
    return -1;
}

int http_req_page(struct http_req *req, long long def, long long max,
                  long long *limit, int64_t *before)
{
    const char *limit_s = http_req_query(req, "limit");
    const char *cursor = http_req_query(req, "cursor");

    *limit = def;
    *before = 0;
    if (limit_s != NULL && util_parse_long(limit_s, 1, max, limit) != 0) {
        http_reply_problem(req, MHD_HTTP_BAD_REQUEST, "bad-query", "limit",
                           NULL, "limit must be an integer in 1..%lld", max);
        return -1;
    }
    if (cursor != NULL && util_parse_id(cursor, before) != 0) {
        http_reply_problem(req, MHD_HTTP_BAD_REQUEST, "bad-query", "cursor",
                           NULL,
                           "cursor must be a next_cursor value from an "
                           "earlier page");
        return -1;
    }
    return 0;
}

const char *http_req_body(const struct http_req *req, size_t *len)
{
    *len = req->body_len;
    return req->body;
}

json_t *http_req_json_body(struct http_req *req)
{
    json_error_t jerr;
    json_t *root;

    if (req->body_len == 0) {
        http_reply_problem(req, MHD_HTTP_BAD_REQUEST, "bad-json", "body", NULL,
                           "a JSON object body is required");
        return NULL;
    }
    root = json_loadb(req->body, req->body_len, JSON_REJECT_DUPLICATES, &jerr);
    if (root == NULL) {
        metrics_reject(METRICS_REJECT_BAD_JSON);
        http_reply_problem(req, MHD_HTTP_BAD_REQUEST, "bad-json", "body",
                           json_pack("{s:i, s:i, s:i}", "line", jerr.line,
                                     "column", jerr.column, "position",
                                     jerr.position),
                           "%s at line %d, column %d (byte %d)", jerr.text,
                           jerr.line, jerr.column, jerr.position);
        return NULL;
    }
    if (!json_is_object(root)) {
        json_decref(root);
        http_reply_problem(req, MHD_HTTP_BAD_REQUEST, "bad-json", "body", NULL,
                           "the body must be a JSON object");
        return NULL;
    }
    return root;
}

/* -------------------------------------------------------------- replies */

void http_reply_header(struct http_req *req, const char *name,
                       const char *value)
{
    if (req->nheaders == HTTP_MAX_HEADERS)
        return;
    req->hname[req->nheaders] = strdup(name);
    req->hvalue[req->nheaders] = strdup(value);
    if (req->hname[req->nheaders] == NULL ||
        req->hvalue[req->nheaders] == NULL) {
        free(req->hname[req->nheaders]);
        free(req->hvalue[req->nheaders]);
        return;
    }
    req->nheaders++;
}

static int http_take_reply(struct http_req *req)
{
    if (req->replied) {
        log_msg(LOG_ERROR, "double_reply", "%s %s answered twice", req->method,
                req->path);
        return -1;
    }
    req->replied = 1;
    return 0;
}

void http_reply_buf(struct http_req *req, unsigned status,
                    const char *content_type, char *buf, size_t len)
{
    if (buf == NULL) {
        http_reply_problem(req, MHD_HTTP_INTERNAL_SERVER_ERROR, "internal", "",
                           NULL, "out of memory");
        return;
    }
    if (http_take_reply(req) != 0) {
        free(buf);
        return;
    }
    req->status = status;
    req->ctype = content_type;
    req->resp = buf;
    req->resp_len = len;
}

void http_reply_stream(struct http_req *req, unsigned status,
                       const char *content_type, http_stream_fn fn, void *ctx,
                       void (*free_fn)(void *ctx))
{
    if (http_take_reply(req) != 0) {
        if (free_fn)
            free_fn(ctx);
        return;
    }
    req->status = status;
    req->ctype = content_type;
    req->stream = fn;
    req->stream_ctx = ctx;
    req->stream_free = free_fn;
}

void http_reply_static(struct http_req *req, unsigned status,
                       const char *content_type, const char *buf, size_t len)
{
    if (http_take_reply(req) != 0)
        return;
    req->status = status;
    req->ctype = content_type;
    req->resp_static = buf;
    req->resp_len = len;
}

void http_reply_json(struct http_req *req, unsigned status, json_t *body)
{
    size_t len = 0;
    char *text = jsonout_dump(body, &len);

    json_decref(body);
    http_reply_buf(req, status, "application/json", text, len);
}

static const char *http_problem_title(const char *slug)
{
    for (size_t i = 0; i < sizeof http_problems / sizeof http_problems[0]; i++)
        if (strcmp(http_problems[i].slug, slug) == 0)
            return http_problems[i].title;
    return "Error";
}

void http_reply_problem(struct http_req *req, unsigned status, const char *type,
                        const char *field, json_t *extra, const char *fmt, ...)
{
    char detail[512], typeuri[96];
    va_list ap;
    json_t *p;
    char *text;

    va_start(ap, fmt);
    vsnprintf(detail, sizeof detail, fmt, ap);
    va_end(ap);
    snprintf(typeuri, sizeof typeuri, "/problems/%s", type);
    p = json_pack("{s:s, s:s, s:i, s:s, s:s, s:s, s:s}", "type", typeuri,
                  "title", http_problem_title(type), "status", (int)status,
                  "detail", detail, "instance", req->path, "request_id",
                  req->request_id, "field", field ? field : "");
    if (p == NULL) /* detail or path not UTF-8: say less */
        p = json_pack("{s:s, s:s, s:i, s:s, s:s, s:s}", "type", typeuri,
                      "title", http_problem_title(type), "status", (int)status,
                      "detail", "(not representable)", "request_id",
                      req->request_id, "field", "");
    if (p != NULL && extra != NULL)
        json_object_update(p, extra);
    json_decref(extra);
    text = p ? json_dumps(p, JSON_COMPACT) : NULL;
    json_decref(p);
    if (text == NULL) {
        static const char oom[] = "{\"type\":\"/problems/internal\","
                                  "\"title\":\"Internal error\","
                                  "\"status\":500,\"field\":\"\"}";
        http_reply_static(req, MHD_HTTP_INTERNAL_SERVER_ERROR,
                          "application/problem+json", oom, sizeof oom - 1);
        return;
    }
    http_reply_buf(req, status, "application/problem+json", text, strlen(text));
}

/* What each store error means to a client (http.h). */
static const struct {
    enum store_err err;
    unsigned status;
    const char *type;
    const char *retry_after; /* NULL: no Retry-After */
    const char *reason;      /* appended to the detail; NULL: none */
} http_store_errors[] = {
    {STORE_EBUSY, MHD_HTTP_SERVICE_UNAVAILABLE, "busy", "1",
     "the database is busy; retry"},
    {STORE_EDISKFULL, MHD_HTTP_SERVICE_UNAVAILABLE, "disk-full", "30",
     "the disk of the database is full; nothing was stored, retry once "
     "space is freed"},
    {STORE_EQUOTA, MHD_HTTP_TOO_MANY_REQUESTS, "cost-quota", "60", NULL},
    {STORE_ESTORAGE, MHD_HTTP_INSUFFICIENT_STORAGE, "output-storage-quota",
     NULL,
     "the outputs would pass a storage quota (--max-frames-storage, "
     "--max-collisions-storage or their per-client forms)"},
    {STORE_EFULL, MHD_HTTP_TOO_MANY_REQUESTS, "queue-full", "10", NULL},
    {STORE_ENOTFOUND, MHD_HTTP_NOT_FOUND, "not-found", NULL, NULL},
    {STORE_ECONFLICT, MHD_HTTP_CONFLICT, "conflict", NULL, NULL},
    {STORE_ENOMEM, MHD_HTTP_INTERNAL_SERVER_ERROR, "internal", NULL,
     "out of memory"},
};

void http_reply_store_problem(struct http_req *req, enum store_err err,
                              const char *conflict_type, const char *field,
                              json_t *extra, const char *fmt, ...)
{
    unsigned status = MHD_HTTP_INTERNAL_SERVER_ERROR;
    const char *type = "internal", *retry = NULL, *reason = "database error";
    char text[400];
    va_list ap;

    va_start(ap, fmt);
    vsnprintf(text, sizeof text, fmt, ap);
    va_end(ap);
    for (size_t i = 0;
         i < sizeof http_store_errors / sizeof http_store_errors[0]; i++)
        if (http_store_errors[i].err == err) {
            status = http_store_errors[i].status;
            type = http_store_errors[i].type;
            retry = http_store_errors[i].retry_after;
            reason = http_store_errors[i].reason;
        }
    if (err == STORE_ECONFLICT && conflict_type != NULL) {
        status = MHD_HTTP_UNPROCESSABLE_CONTENT;
        type = conflict_type;
    }
    if (err != STORE_ENOTFOUND && err != STORE_ECONFLICT)
        field = ""; /* the store's own trouble, not the input's */
    if (retry != NULL)
        http_reply_header(req, "Retry-After", retry);
    if (err == STORE_EFULL) {
        metrics_reject(METRICS_REJECT_QUEUE_FULL);
        http_reply_problem(req, status, type, field, extra,
                           "%s: the job queue is full (--max-queue %lld); "
                           "retry later",
                           text, req->h->app->cfg->max_queue);
    } else if (err == STORE_EQUOTA) {
        metrics_reject(METRICS_REJECT_COST_QUOTA);
        http_reply_problem(req, status, type, field, extra,
                           "%s: the jobs this client (%s) has queued would "
                           "cost more than --max-client-cost %.3g "
                           "particle-steps; retry when some have started",
                           text, req->client,
                           (double)req->h->app->cfg->max_client_cost);
    } else if (reason != NULL) {
        if (err == STORE_EDISKFULL)
            metrics_reject(METRICS_REJECT_DISK_FULL);
        http_reply_problem(req, status, type, field, extra, "%s: %s", text,
                           reason);
    } else {
        http_reply_problem(req, status, type, field, extra, "%s", text);
    }
}

void http_reply_store_error(struct http_req *req, enum store_err err,
                            const char *what)
{
    http_reply_store_problem(req, err, NULL, "", NULL, "could not %s", what);
}
