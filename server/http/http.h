/*
 * http.h — the libmicrohttpd front end and the request/response API that
 * route handlers use.
 *
 * Threading: MHD runs an internal thread pool (epoll). A handler runs on
 * one of those threads and must never block for long: it validates,
 * reads and writes the store in short transactions (store*.c) and ends
 * with exactly one http_reply_*() call. It runs no simulation (the
 * workers do) and computes no diagnosis report (the report worker does,
 * outside any transaction: server/api/gap_settle.h).
 * Everything reached through a struct http_req is valid until the handler
 * returns.
 */
#ifndef MS_HTTP_H
#define MS_HTTP_H

#include <jansson.h>
#include <stddef.h>
#include <stdint.h>

#include "store.h"

struct app;
struct http;
struct http_req;

typedef void (*http_handler_fn)(struct http_req *req);

/* Serve on listen_fd, a socket bound and listening already (sock.h),
 * which MHD owns from now on. Connections per client address are
 * limited by conn_limit.h (--per-ip-limit, --connection-reserve). 0, or
 * -1 with err. */
int http_start(struct app *app, int listen_fd, struct http **out, char *err,
               size_t errlen);
/* Stop accepting new connections (SIGTERM); open ones are served. */
void http_quiesce(struct http *h);
/* Connections currently open. */
unsigned http_connections(struct http *h);
/* Close everything and free h (NULL-safe). */
void http_stop(struct http *h);

/* ---------------------------------------------------- for handlers */

struct app *http_req_app(const struct http_req *req);
const char *http_req_method(const struct http_req *req);
/* Who is calling: "token" with a valid bearer token, else "anonymous". */
const char *http_req_principal(const struct http_req *req);
/* The client its jobs are charged to (cost.h): "token" for a write with
 * the valid bearer token, else "addr:<client address>". */
const char *http_req_client(const struct http_req *req);
/* The i-th {param} of the route pattern (NULL past the last). */
const char *http_req_param(const struct http_req *req, size_t i);
/* The first {id} parameter, already checked by the router (1..INT64_MAX). */
int64_t http_req_id(const struct http_req *req);
/* A request header (case-insensitive name) or NULL. */
const char *http_req_header(const struct http_req *req, const char *name);
/* A query argument or NULL. */
const char *http_req_query(const struct http_req *req, const char *key);
/* The page of a list request: ?limit= (1..max, default def) and ?cursor=
 * (a next_cursor of an earlier page: list ids below it; 0 when absent).
 * On a bad value replies 400 naming it and returns -1. */
int http_req_page(struct http_req *req, long long def, long long max,
                  long long *limit, int64_t *before);
/* The raw body (the bytes as received, up to --max-body) and its length;
 * valid until the reply. */
const char *http_req_body(const struct http_req *req, size_t *len);
/* Parse the body as a JSON object (strict: duplicate keys, trailing bytes,
 * NaN, overflowing numbers are errors). NULL after replying 400. New ref. */
json_t *http_req_json_body(struct http_req *req);

/* Add a response header (copied). Call before or after the body. */
void http_reply_header(struct http_req *req, const char *name,
                       const char *value);
/* Reply with a JSON document (stolen, NULL = 500). */
void http_reply_json(struct http_req *req, unsigned status, json_t *body);
/* Reply with a malloc'd buffer (stolen; NULL = 500). */
void http_reply_buf(struct http_req *req, unsigned status,
                    const char *content_type, char *buf, size_t len);
/*
 * Reply with a body of unknown length read piece by piece (chunked
 * transfer): MHD calls fn(ctx, pos, buf, max) from its own thread after
 * the handler has returned, each time it can send more; fn returns the
 * bytes it wrote (1..max), 0 = nothing yet is not allowed, or
 * HTTP_STREAM_END / HTTP_STREAM_ERROR (the connection is then closed, so
 * the client sees a truncated body, never a silently short one). free_fn
 * (may be NULL) gets ctx once the response is gone, whatever happened.
 */
typedef long (*http_stream_fn)(void *ctx, uint64_t pos, char *buf, size_t max);
#define HTTP_STREAM_END   (-1L)
#define HTTP_STREAM_ERROR (-2L)
void http_reply_stream(struct http_req *req, unsigned status,
                       const char *content_type, http_stream_fn fn, void *ctx,
                       void (*free_fn)(void *ctx));
/* Reply with static bytes (not copied). */
void http_reply_static(struct http_req *req, unsigned status,
                       const char *content_type, const char *buf, size_t len);
/*
 * RFC 9457 problem: {"type": "/problems/<type>", "title", "status",
 * "detail", "instance", "request_id", "field"}. type is a slug from the
 * table in http.c ("invalid-field", "not-found", ...); field names the
 * offending input (JSON path, header, query key or "" for the request).
 * extra (stolen, may be NULL) adds members.
 */
void http_reply_problem(struct http_req *req, unsigned status, const char *type,
                        const char *field, json_t *extra, const char *fmt, ...)
    __attribute__((format(printf, 6, 7)));

/*
 * The one mapping of a failed store call (err != STORE_OK) to its problem
 * reply, for every handler:
 *
 *   STORE_EBUSY      503 busy + Retry-After: 1   "<detail>: the database
 *                                                 is busy; retry"
 *   STORE_EFULL      429 queue-full + Retry-After: 10 (counted in the
 *                    metrics)  "<detail>: the job queue is full
 *                    (--max-queue N); retry later"
 *   STORE_ENOTFOUND  404 not-found               "<detail>"
 *   STORE_ECONFLICT  409 conflict (the resource's state refuses it), or,
 *                    with conflict_type, 422 of that type (the input
 *                    conflicts with what is stored)  "<detail>"
 *   STORE_EDISKFULL  503 disk-full + Retry-After: 30 (counted)
 *                                                "<detail>: the disk of the
 *                                                 database is full; ..."
 *   STORE_EQUOTA     429 cost-quota + Retry-After: 60 (counted)
 *                                                "<detail>: the jobs this
 *                                                 client has queued would
 *                                                 cost more than ..."
 *   STORE_ENOMEM,
 *   STORE_EIO        500 internal                "<detail>: out of memory"
 *                                                 / ": database error"
 *
 * detail (printf format) is the caller's sentence: what could not be done
 * and, for not-found and conflict, why. field names the input a not-found
 * or conflict is about (NULL: ""); the store's own errors (busy, full,
 * memory, I/O) are the request's, field "". extra (stolen, may be NULL)
 * adds members.
 */
void http_reply_store_problem(struct http_req *req, enum store_err err,
                              const char *conflict_type, const char *field,
                              json_t *extra, const char *fmt, ...)
    __attribute__((format(printf, 6, 7)));
/* The same with detail "could not <what>", no field and no extra. */
void http_reply_store_error(struct http_req *req, enum store_err err,
                            const char *what);

#endif /* MS_HTTP_H */
