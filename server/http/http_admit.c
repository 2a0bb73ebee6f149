/*
 * http_admit.c — see http_admit.h. The checks http_first (http.c) makes
 * on the header block before a byte of the body is read; none of them
 * keeps state, so each answers from its arguments alone.
 */
#include "http_admit.h"

#include <microhttpd.h>
#include <openssl/crypto.h>
#include <stdio.h>
#include <string.h>
#include <strings.h>

#include "app.h"
#include "millsim/util/sha256.h"

int http_admit_request_id(const char *s)
{
    size_t n = 0;

    if (s == NULL)
        return 0;
    for (; s[n] != '\0'; n++) {
        char ch = s[n];
        if (n >= 64 || !((ch >= 'a' && ch <= 'z') || (ch >= 'A' && ch <= 'Z') ||
                         (ch >= '0' && ch <= '9') || ch == '-'))
            return 0;
    }
    return n > 0;
}

int http_admit_json(const char *ct)
{
    static const char want[] = "application/json";
    size_t n = sizeof want - 1;

    if (ct == NULL)
        return 0;
    while (*ct == ' ')
        ct++;
    if (strncasecmp(ct, want, n) != 0)
        return 0;
    ct += n;
    while (*ct == ' ')
        ct++;
    return *ct == '\0' || *ct == ';';
}

/* POST /v1/meshes takes the mesh file in one of these media types
 * (parameters allowed): a cross-origin form can send only text/plain,
 * multipart/form-data and x-www-form-urlencoded without a CORS preflight
 * (issue 19, defect 3). */
int http_admit_mesh(const char *ct)
{
    static const char *const types[] = {"model/stl", "application/sla",
                                        "model/obj",
                                        "application/octet-stream"};

    if (ct == NULL)
        return 0;
    while (*ct == ' ')
        ct++;
    for (size_t i = 0; i < sizeof types / sizeof types[0]; i++) {
        size_t n = strlen(types[i]);
        const char *rest = ct + n;

        if (strncasecmp(ct, types[i], n) != 0)
            continue;
        while (*rest == ' ')
            rest++;
        if (*rest == '\0' || *rest == ';')
            return 1;
    }
    return 0;
}

/* One name against the Host header's name part (len bytes). */
static int http_admit_host_is(const char *name, const char *host, size_t len)
{
    return strlen(name) == len && strncasecmp(name, host, len) == 0;
}

/* The Host header names a loopback name, the --listen address (when it
 * is not a wildcard) or an --allowed-host, with any port; a request
 * without Host (HTTP/1.0) passes: a browser always sends one. This is
 * what makes DNS rebinding useless against a loopback daemon (issue 19,
 * defect 3). */
int http_admit_host(const struct config *cfg, const char *host)
{
    static const char *const loopback[] = {"localhost", "127.0.0.1", "[::1]"};
    const char *end;
    size_t len;
    char listen[264];

    if (host == NULL)
        return 1;
    if (host[0] == '[') {
        end = strchr(host, ']');
        if (end == NULL)
            return 0;
        end++;
    } else {
        end = strchr(host, ':');
        if (end == NULL)
            end = host + strlen(host);
    }
    if (*end == ':' &&
        (end[1] == '\0' || strspn(end + 1, "0123456789") != strlen(end + 1) ||
         strlen(end + 1) > 5))
        return 0;
    if (*end != ':' && *end != '\0')
        return 0;
    len = (size_t)(end - host);
    for (size_t i = 0; i < sizeof loopback / sizeof loopback[0]; i++)
        if (http_admit_host_is(loopback[i], host, len))
            return 1;
    for (int i = 0; i < cfg->n_allowed_hosts; i++)
        if (strcmp(cfg->allowed_hosts[i], "*") == 0 ||
            http_admit_host_is(cfg->allowed_hosts[i], host, len))
            return 1;
    if (strcmp(cfg->listen_host, "0.0.0.0") == 0 ||
        strcmp(cfg->listen_host, "::") == 0)
        return 0;
    snprintf(listen, sizeof listen, cfg->listen_ipv6 ? "[%s]" : "%s",
             cfg->listen_host);
    return http_admit_host_is(listen, host, len);
}

/* Check "Authorization: Bearer <token>" against the configured token. */
int http_admit_token(struct http_req *req, int *present)
{
    const char *auth = http_req_header(req, MHD_HTTP_HEADER_AUTHORIZATION);
    unsigned char md[32];

    *present = auth != NULL;
    if (auth == NULL || strncasecmp(auth, "Bearer ", 7) != 0)
        return 0;
    auth += 7;
    while (*auth == ' ')
        auth++;
    if (*auth == '\0' || sha256_bytes(auth, strlen(auth), md) != 0)
        return 0;
    return CRYPTO_memcmp(md, req->h->app->token_sha256, 32) == 0;
}

struct http_admit_framing {
    int content_length, transfer_encoding;
};

static enum MHD_Result http_admit_framing_iter(void *cls,
                                               enum MHD_ValueKind kind,
                                               const char *key,
                                               const char *value)
{
    struct http_admit_framing *f = cls;

    (void)kind;
    (void)value;
    if (strcasecmp(key, MHD_HTTP_HEADER_CONTENT_LENGTH) == 0)
        f->content_length++;
    else if (strcasecmp(key, MHD_HTTP_HEADER_TRANSFER_ENCODING) == 0)
        f->transfer_encoding++;
    return MHD_YES;
}

/* Two Content-Length headers, or Content-Length with Transfer-Encoding:
 * a proxy in front may frame the body differently from libmicrohttpd
 * (which takes the first), so one request could hide another (request
 * smuggling; RFC 9112, section 6.3, lets a server reject it). */
int http_admit_ambiguous(struct http_req *req)
{
    struct http_admit_framing f = {0, 0};

    MHD_get_connection_values(req->conn, MHD_HEADER_KIND,
                              http_admit_framing_iter, &f);
    return f.content_length > 1 ||
           (f.content_length > 0 && f.transfer_encoding > 0);
}
