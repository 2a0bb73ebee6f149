/*
 * api_collisions.c — GET /v1/jobs/{id}/collisions.csv: the collision log
 * a job kept (docs/collisions.md#the-service).
 *
 * The body is streamed: the header line, then the stored chunks one at a
 * time in run order, each read from the store when MHD can send more, so
 * a log of a million rows never sits in the daemon's memory whole. The
 * log is served once the job is done (409 before: a log being written is
 * a part of one, and a failed or cancelled job keeps none); a job whose
 * spec asked for no log, or no such job, is 404. X-Collision-Events and
 * X-Collision-Kept say how many events the window had and how many rows
 * follow (fewer when output.collisions.max_events cut the log).
 */
#include <microhttpd.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "app.h"
#include "http.h"
#include "job_output.h"
#include "millsim/io/collisions.h"
#include "router.h"
#include "store.h"
#include "store_collisions.h"

/* One streamed log. */
struct coll_stream {
    struct store *store;
    int64_t job_id;
    int64_t next_seq; /* first chunk not read yet */
    char *chunk;      /* the chunk being sent */
    size_t len, off;
    int header_sent;
    int64_t kept; /* rows the log had at the request (X-Collision-Kept) */
    int64_t rows; /* rows read so far */
};

static void coll_stream_free(void *ctx)
{
    struct coll_stream *cs = ctx;
    free(cs->chunk);
    free(cs);
}

static long coll_stream_read(void *ctx, uint64_t pos, char *buf, size_t max)
{
    struct coll_stream *cs = ctx;
    (void)pos;
    if (!cs->header_sent) {
        size_t n = strlen(COLLISIONS_CSV_HEADER);
        if (n > max)
            return HTTP_STREAM_ERROR;
        memcpy(buf, COLLISIONS_CSV_HEADER, n);
        cs->header_sent = 1;
        return (long)n;
    }
    while (cs->off == cs->len) {
        struct store_conn *c = store_acquire(cs->store);
        int64_t seq = 0;
        free(cs->chunk);
        cs->chunk = NULL;
        cs->len = cs->off = 0;
        enum store_err e = store_collisions_chunk(c, cs->job_id, cs->next_seq,
                                                  &seq, &cs->chunk, &cs->len);
        store_release(cs->store, c);
        /* fewer rows than the header promised: the log was deleted
         * meanwhile (--retain-outputs); cut, never short and whole */
        if (e == STORE_ENOTFOUND)
            return cs->rows < cs->kept ? HTTP_STREAM_ERROR : HTTP_STREAM_END;
        if (e != STORE_OK)
            return HTTP_STREAM_ERROR; /* the client sees a cut body */
        cs->next_seq = seq + 1;
        for (const char *p = cs->chunk;
             (p = memchr(p, '\n', cs->len - (size_t)(p - cs->chunk))) != NULL;
             p++)
            cs->rows++;
    }
    size_t n = cs->len - cs->off < max ? cs->len - cs->off : max;
    memcpy(buf, cs->chunk + cs->off, n);
    cs->off += n;
    return (long)n;
}

static void api_collisions_get(struct http_req *req)
{
    struct app *app = http_req_app(req);
    int64_t id = http_req_id(req);
    struct store_conn *c = store_acquire(app->store);
    struct store_job job;
    struct store_coll_log log = {0};
    enum store_err e = store_job_get(c, id, 0, &job);
    enum store_err le = STORE_ENOTFOUND;
    if (e == STORE_OK)
        le = store_collisions_log(c, id, &log);
    store_release(app->store, c);
    if (e != STORE_OK) {
        http_reply_store_problem(req, e, NULL, "id", NULL, "no job %lld",
                                 (long long)id);
        return;
    }
    enum store_state st = job.state;
    int64_t removed_at = job.outputs_removed_at;
    store_job_cleanup(&job);
    if (le == STORE_ENOTFOUND && job_output_gone(req, id, removed_at))
        return;
    if (le == STORE_ENOTFOUND && st == STORE_DONE) {
        http_reply_problem(req, MHD_HTTP_NOT_FOUND, "not-found", "", NULL,
                           "job %lld keeps no collision log (a spec asks for "
                           "one with output.collisions)",
                           (long long)id);
        return;
    }
    if (le != STORE_OK && le != STORE_ENOTFOUND) {
        http_reply_store_error(req, le, "read the collision log");
        return;
    }
    if (st != STORE_DONE || !log.complete) {
        http_reply_store_problem(
            req, STORE_ECONFLICT, NULL, "state",
            json_pack("{s:s}", "state", store_state_name(st)),
            "job %lld is %s; its collision log is served once it is done",
            (long long)id, store_state_name(st));
        return;
    }
    struct coll_stream *cs = calloc(1, sizeof *cs);
    if (cs == NULL) {
        http_reply_problem(req, MHD_HTTP_INTERNAL_SERVER_ERROR, "internal", "",
                           NULL, "out of memory");
        return;
    }
    cs->store = app->store;
    cs->job_id = id;
    cs->kept = log.kept;
    char num[32];
    snprintf(num, sizeof num, "%lld", (long long)log.events);
    http_reply_header(req, "X-Collision-Events", num);
    snprintf(num, sizeof num, "%lld", (long long)log.kept);
    http_reply_header(req, "X-Collision-Kept", num);
    http_reply_stream(req, MHD_HTTP_OK, "text/csv; charset=utf-8",
                      coll_stream_read, cs, coll_stream_free);
}

static const struct route api_collisions_routes[] = {
    {"GET", "/v1/jobs/{id}/collisions.csv", api_collisions_get, 0, NULL},
};

const struct route_module api_collisions = {
    .name = "collisions",
    .routes = api_collisions_routes,
    .count = sizeof api_collisions_routes / sizeof api_collisions_routes[0],
};
