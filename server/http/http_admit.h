/*
 * http_admit.h — the header checks of a request's first call (http.c),
 * each a pure predicate on what the client sent: its request id, its
 * media type, its Host, its bearer token and its body framing.
 */
#ifndef MILLSIM_HTTP_ADMIT_H
#define MILLSIM_HTTP_ADMIT_H

#include "config.h"
#include "http_int.h"

/* A client's X-Request-Id is 1-64 of [A-Za-z0-9-]; 0 for NULL. */
int http_admit_request_id(const char *s);

/* Content-Type ct is application/json (parameters allowed). */
int http_admit_json(const char *ct);

/* Content-Type ct is one of the mesh media types of POST /v1/meshes. */
int http_admit_mesh(const char *ct);

/* Host header host (NULL: none) names this daemon (see the .c). */
int http_admit_host(const struct config *cfg, const char *host);

/* The request carries "Authorization: Bearer <token>" with the configured
 * token (compared by hash in constant time); *present says whether it had
 * an Authorization header at all. */
int http_admit_token(struct http_req *req, int *present);

/* The request frames its body two ways (two Content-Length, or one with
 * Transfer-Encoding). */
int http_admit_ambiguous(struct http_req *req);

#endif
