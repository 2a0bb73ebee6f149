/*
 * api_frames_tar.c — GET /v1/jobs/{id}/frames.tar: every frame file of a
 * job in one tar archive, for a ParaView user who wants the series in one
 * download (docs/frames.md#the-service).
 *
 * The archive is written by libarchive (POSIX ustar, pax headers only
 * where ustar cannot say it) and holds job-<id>/run.pvd, then
 * job-<id>/media_NNNNNN.vtp and jar_NNNNNN.vtp of every frame: byte for
 * byte the documents GET /v1/jobs/{id}/frames/{file} serves, so that
 * `tar xf` and opening run.pvd gives what the single files give. The frame
 * list is read once, at the request; a running job's archive holds the
 * frames committed by then, and its run.pvd lists exactly those.
 *
 * Streamed: one document at a time is read from the store (a connection
 * borrowed per document) and archived into a buffer that MHD drains, so a
 * series of hundreds of megabytes never sits in the daemon's memory whole.
 * A store error half-way closes the connection (the client sees a cut
 * archive, never a short one that looks whole).
 */
#include <archive.h>
#include <archive_entry.h>
#include <microhttpd.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include "app.h"
#include "http.h"
#include "job_frames.h"
#include "job_output.h"
#include "router.h"
#include "store.h"
#include "store_frames.h"

/* One archive being sent. Documents are numbered 0 (run.pvd), then
 * 1 + 2k (media of frame k) and 2 + 2k (its jar). */
struct tar_stream {
    struct store *store;
    int64_t job_id;
    long *idx;
    double *t;
    size_t n;
    size_t next; /* the next document to archive */
    char *pvd;
    size_t pvd_len;
    struct archive *a;
    time_t mtime;
    char *buf; /* archived bytes not sent yet: buf[off..len) */
    size_t len, off, cap;
    int closed; /* the archive's end is in buf */
};

static la_ssize_t tar_sink(struct archive *a, void *ctx, const void *data,
                           size_t n)
{
    struct tar_stream *ts = ctx;
    (void)a;
    if (ts->len + n > ts->cap) {
        size_t cap = ts->cap ? ts->cap : 64 * 1024;
        while (cap < ts->len + n)
            cap *= 2;
        char *p = realloc(ts->buf, cap);
        if (p == NULL)
            return -1;
        ts->buf = p;
        ts->cap = cap;
    }
    memcpy(ts->buf + ts->len, data, n);
    ts->len += n;
    return (la_ssize_t)n;
}

static void tar_free(void *ctx)
{
    struct tar_stream *ts = ctx;
    if (ts->a != NULL)
        archive_write_free(ts->a); /* also when the client went away */
    free(ts->idx);
    free(ts->t);
    free(ts->pvd);
    free(ts->buf);
    free(ts);
}

/* Archive one document under job-<id>/name. */
static int tar_add(struct tar_stream *ts, const char *name, const char *data,
                   size_t len)
{
    struct archive_entry *e = archive_entry_new();
    char path[64];
    int ok;

    if (e == NULL)
        return -1;
    snprintf(path, sizeof path, "job-%lld/%s", (long long)ts->job_id, name);
    archive_entry_set_pathname(e, path);
    archive_entry_set_filetype(e, AE_IFREG);
    archive_entry_set_perm(e, 0644);
    archive_entry_set_size(e, (la_int64_t)len);
    archive_entry_set_mtime(e, ts->mtime, 0);
    ok = archive_write_header(ts->a, e) == ARCHIVE_OK &&
         (len == 0 || archive_write_data(ts->a, data, len) == (la_ssize_t)len);
    archive_entry_free(e);
    return ok ? 0 : -1;
}

/* Archive the next document (or the archive's end): 0, or -1. */
static int tar_step(struct tar_stream *ts)
{
    char name[32], *doc = NULL;
    size_t len = 0;
    enum store_err e;
    struct store_conn *c;
    int rc;

    if (ts->next == 0) {
        ts->next++;
        return tar_add(ts, "run.pvd", ts->pvd, ts->pvd_len);
    }
    if (ts->next > 2 * ts->n) {
        ts->closed = 1;
        return archive_write_close(ts->a) == ARCHIVE_OK ? 0 : -1;
    }
    size_t k = (ts->next - 1) / 2;
    int jar = (int)((ts->next - 1) % 2);
    c = store_acquire(ts->store);
    e = store_frame_get(c, ts->job_id, ts->idx[k], jar, &doc, &len);
    store_release(ts->store, c);
    if (e != STORE_OK)
        return -1;
    job_frames_name(ts->idx[k], jar, name, sizeof name);
    rc = tar_add(ts, name, doc, len);
    free(doc);
    ts->next++;
    return rc;
}

static long tar_read(void *ctx, uint64_t pos, char *out, size_t max)
{
    struct tar_stream *ts = ctx;
    (void)pos;
    while (ts->off == ts->len) {
        ts->off = ts->len = 0;
        if (ts->closed)
            return HTTP_STREAM_END;
        if (tar_step(ts) != 0)
            return HTTP_STREAM_ERROR;
    }
    size_t n = ts->len - ts->off < max ? ts->len - ts->off : max;
    memcpy(out, ts->buf + ts->off, n);
    ts->off += n;
    return (long)n;
}

static int tar_open(struct tar_stream *ts)
{
    ts->a = archive_write_new();
    if (ts->a == NULL ||
        archive_write_set_format_pax_restricted(ts->a) != ARCHIVE_OK ||
        /* no blocking: the stream is exactly the archive, ending with its
         * two zero records */
        archive_write_set_bytes_per_block(ts->a, 0) != ARCHIVE_OK ||
        archive_write_open(ts->a, ts, NULL, tar_sink, NULL) != ARCHIVE_OK)
        return -1;
    return 0;
}

static void api_frames_tar_get(struct http_req *req)
{
    struct app *app = http_req_app(req);
    int64_t id = http_req_id(req);
    struct tar_stream *ts = calloc(1, sizeof *ts);
    struct store_conn *c;
    enum store_err e;
    char disp[96];

    if (ts == NULL) {
        http_reply_problem(req, MHD_HTTP_INTERNAL_SERVER_ERROR, "internal", "",
                           NULL, "out of memory");
        return;
    }
    ts->store = app->store;
    ts->job_id = id;
    ts->mtime = time(NULL);
    c = store_acquire(app->store);
    e = store_frames_list(c, id, &ts->idx, &ts->t, &ts->n);
    store_release(app->store, c);
    if (e == STORE_OK)
        e = job_frames_pvd_of(ts->idx, ts->t, ts->n, &ts->pvd, &ts->pvd_len);
    if (e == STORE_ENOTFOUND) {
        tar_free(ts);
        if (job_output_gone(req, id, -1))
            return;
        http_reply_problem(req, MHD_HTTP_NOT_FOUND, "not-found", "", NULL,
                           "job %lld has no frames (frames are written when "
                           "the spec asks for output.frames, and deleted "
                           "when the job is cancelled)",
                           (long long)id);
        return;
    }
    if (e != STORE_OK) {
        tar_free(ts);
        http_reply_store_error(req, e, "read the frames");
        return;
    }
    if (tar_open(ts) != 0) {
        tar_free(ts);
        http_reply_problem(req, MHD_HTTP_INTERNAL_SERVER_ERROR, "internal", "",
                           NULL, "could not start the archive");
        return;
    }
    snprintf(disp, sizeof disp, "attachment; filename=\"job-%lld-frames.tar\"",
             (long long)id);
    http_reply_header(req, "Content-Disposition", disp);
    http_reply_stream(req, MHD_HTTP_OK, "application/x-tar", tar_read, ts,
                      tar_free);
}

static const struct route api_frames_tar_routes[] = {
    {"GET", "/v1/jobs/{id}/frames.tar", api_frames_tar_get, 0, NULL},
};

const struct route_module api_frames_tar = {
    .name = "frames_tar",
    .routes = api_frames_tar_routes,
    .count = sizeof api_frames_tar_routes / sizeof api_frames_tar_routes[0],
};
