/*
 * api_frames.c — GET /v1/jobs/{id}/frames/{file}: the frames a job wrote
 * for ParaView (docs/frames.md#the-service).
 *
 * {file} is run.pvd (the time index, rendered from the stored frames by
 * job_frames_pvd) or media_NNNNNN.vtp / jar_NNNNNN.vtp (a stored
 * document, byte for byte what `millsim run --frames` writes for the same
 * job). A job without frames, or a name that is none of these, is 404.
 * Frames appear while the job runs (each is committed as it is written),
 * so a client may watch a running job.
 */
#include <microhttpd.h>
#include <stdio.h>
#include <string.h>

#include "app.h"
#include "http.h"
#include "job_frames.h"
#include "job_output.h"
#include "router.h"
#include "store.h"
#include "store_frames.h"

static void api_frames_get(struct http_req *req)
{
    struct app *app = http_req_app(req);
    int64_t id = http_req_id(req);
    const char *file = http_req_param(req, 1);
    struct store_conn *c;
    enum store_err err;
    char *buf = NULL;
    size_t len = 0;
    long idx;
    int jar;

    if (file == NULL)
        file = "";
    if (strcmp(file, "run.pvd") != 0 &&
        job_frames_parse_name(file, &idx, &jar) != 0) {
        http_reply_problem(req, MHD_HTTP_NOT_FOUND, "not-found", "", NULL,
                           "no frame file '%s': the files are run.pvd, "
                           "media_NNNNNN.vtp and jar_NNNNNN.vtp",
                           file);
        return;
    }
    c = store_acquire(app->store);
    if (strcmp(file, "run.pvd") == 0)
        err = job_frames_pvd(c, id, &buf, &len);
    else
        err = store_frame_get(c, id, idx, jar, &buf, &len);
    store_release(app->store, c);
    if (err == STORE_ENOTFOUND && job_output_gone(req, id, -1))
        return;
    if (err == STORE_ENOTFOUND) {
        http_reply_problem(req, MHD_HTTP_NOT_FOUND, "not-found", "", NULL,
                           "job %lld has no %s (frames are written when "
                           "the spec asks for output.frames)",
                           (long long)id, file);
        return;
    }
    if (err != STORE_OK) {
        http_reply_store_error(req, err, "read the frames");
        return;
    }
    http_reply_buf(req, MHD_HTTP_OK, "application/xml", buf, len);
}

static const struct route api_frames_routes[] = {
    {"GET", "/v1/jobs/{id}/frames/{file}", api_frames_get, 0, NULL},
};

const struct route_module api_frames = {
    .name = "frames",
    .routes = api_frames_routes,
    .count = sizeof api_frames_routes / sizeof api_frames_routes[0],
};
