/*
 * http_int.h — what http.c (the libmicrohttpd life cycle of a request)
 * and http_req.c (the request and reply API of handlers, http.h) share and
 * nothing else sees: the server and per-request structs.
 */
#ifndef MS_HTTP_INT_H
#define MS_HTTP_INT_H

#include <microhttpd.h>
#include <stdatomic.h>
#include <stddef.h>

#include "http.h"
#include "router.h"

#define HTTP_MAX_HEADERS 10

struct http {
    struct app *app;
    struct MHD_Daemon *d;
    MHD_socket listen_fd;
    int quiesced;
    char id_prefix[16];
    atomic_uint_fast64_t seq;
    struct conn_limit *limit; /* connections per client address */
    struct conn_watch *watch; /* header deadlines (conn_watch.h) */
    /* bytes of mesh bodies being received now: each POST /v1/meshes
     * reserves its declared length (chunked: --max-mesh-bytes) until it
     * completes, at most HTTP_MESH_INFLIGHT_FILES x --max-mesh-bytes */
    atomic_llong mesh_inflight;
};

/* How many largest mesh files may be on their way in at once (the memory
 * bound of the uploads: 256 MiB at the default --max-mesh-bytes). */
#define HTTP_MESH_INFLIGHT_FILES 4

/* More query parameters than this are refused with 414 before
 * libmicrohttpd stores them: 0.9.75 keeps each in the connection's
 * memory pool and, once that is full, closes the connection without an
 * answer (issue 19, defect 7). */
#define HTTP_QUERY_PARAMS_MAX 64

struct http_req {
    struct http *h;
    struct MHD_Connection *conn;
    int begun;         /* the access handler has seen the request */
    long query_params; /* parameters in the query (0: none) */
    int query_refused; /* over HTTP_QUERY_PARAMS_MAX: answered 414 */
    double t0;
    char method[16];
    char path[256];
    char request_id[72];
    struct route_match match;
    size_t metrics_route; /* router index, or router_count() if none */
    const char *principal;
    char client[64]; /* "token", or "addr:<client address>" */
    /* body */
    char *body;
    size_t body_len, body_alloc;
    int too_big;
    /* the cap of this route's body: --max-mesh-bytes for a mesh file
     * (ROUTE_MESH_BODY), else --max-body; the flag that sets it; the
     * Content-Length declared (-1 none), which bounds the buffer */
    long long body_max;
    const char *body_flag;
    long long body_declared;
    long long mesh_reserved; /* of http.mesh_inflight, given back at the end */
    /* the reply */
    int replied;
    int sent;
    unsigned status;
    const char *ctype;
    char *resp; /* owned unless resp_static */
    const char *resp_static;
    size_t resp_len;
    http_stream_fn stream; /* set: the body comes from stream (stream_ctx,
                              freed by stream_free), not from resp */
    void *stream_ctx;
    void (*stream_free)(void *ctx);
    size_t nheaders;
    char *hname[HTTP_MAX_HEADERS];
    char *hvalue[HTTP_MAX_HEADERS];
};

/* Check the query string against the route's keys (route.query): every
 * key declared, none repeated, each with a value. On failure stores a 400
 * bad-query reply and returns -1 (http_req.c). */
int http_req_query_check(struct http_req *req, const char *const *allowed);

/* Send the reply stored in req (http.c). */
enum MHD_Result http_send(struct http_req *req);

#endif /* MS_HTTP_INT_H */
