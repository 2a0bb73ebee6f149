/*
 * job_output.c — see job_output.h.
 */
#include "job_output.h"

#include <string.h>

#include "app.h"
#include "config.h"
#include "executor.h"
#include "job_collisions.h"
#include "job_frames.h"
#include "metrics.h"
#include "store_outputs.h"
#include "util.h"
#include "millsim/dem/mesh.h"
#include "millsim/io/collisions.h"
#include "millsim/io/frames.h"

int job_output_check(struct http_req *req, const struct ms_spec *spec,
                     const char *what)
{
    struct app *app = http_req_app(req);
    char msg[300];

    if (spec->output.frames && !executor_can(app->exec, EXECUTOR_CAN_FRAMES)) {
        /* the run happens on a node: no frame sink reaches the store */
        http_reply_problem(req, 422, "frames-unsupported", "output.frames",
                           NULL,
                           "%soutput.frames: frames are not captured when "
                           "jobs run on Slurm (--executor slurm); submit "
                           "without output.frames, or run millsim run "
                           "--frames DIR "
                           "(docs/frames.md#frames-and-the-slurm-executor)",
                           what);
        return -1;
    }
    if (spec->output.collisions &&
        !executor_can(app->exec, EXECUTOR_CAN_COLLISIONS)) {
        /* as frames: the node's run has no sink into the store */
        http_reply_problem(
            req, 422, "collisions-unsupported", "output.collisions", NULL,
            "%soutput.collisions: the collision log is not captured when "
            "jobs run on Slurm (--executor slurm); submit without "
            "output.collisions, or run millsim run --collisions FILE "
            "(docs/collisions.md#the-slurm-executor)",
            what);
        return -1;
    }
    if (job_frames_check(spec, app->cfg->frames_quota_mb << 20, msg,
                         sizeof msg) != 0) {
        http_reply_problem(req, 422, "frames-quota", "output.frames.every_s",
                           NULL, "%soutput.frames.every_s: %s", what, msg);
        return -1;
    }
    if (job_collisions_check(spec, app->cfg->max_collision_events, msg,
                             sizeof msg) != 0) {
        http_reply_problem(req, 422, "collisions-quota",
                           "output.collisions.max_events", NULL,
                           "%soutput.collisions.max_events: %s", what, msg);
        return -1;
    }
    return 0;
}

void job_output_bytes(const struct config *cfg, const struct ms_spec *spec,
                      int64_t out[2])
{
    out[0] = out[1] = 0;
    if (spec->output.frames) {
        double b = frames_bytes_estimate(spec, spec->output.frames_every_s);
        double cap = (double)(cfg->frames_quota_mb << 20);
        /* the worker stops a run at the per-job quota */
        out[0] = (int64_t)(b < cap ? b : cap);
    }
    if (spec->output.collisions) {
        long long ev = spec->output.collisions_max_events > 0
                           ? spec->output.collisions_max_events
                           : cfg->max_collision_events;
        out[1] = (int64_t)ev * COLLISIONS_CSV_ROW_MAX;
    }
}

void job_output_quota(const struct config *cfg, struct store_out_quota *q)
{
    q->max_frames = cfg->max_frames_storage;
    q->max_client_frames = cfg->max_client_frames_storage;
    q->max_collisions = cfg->max_collisions_storage;
    q->max_client_collisions = cfg->max_client_collisions_storage;
}

void job_output_quota_reply(struct http_req *req, enum store_out_over over,
                            const struct config *cfg, const int64_t bytes[2],
                            const char *what)
{
    int frames =
        over == STORE_OUT_OVER_FRAMES || over == STORE_OUT_OVER_CLIENT_FRAMES;
    int client = over == STORE_OUT_OVER_CLIENT_FRAMES ||
                 over == STORE_OUT_OVER_CLIENT_COLLISIONS;
    const char *flag =
        frames ? (client ? "max-client-frames-storage" : "max-frames-storage")
               : (client ? "max-client-collisions-storage"
                         : "max-collisions-storage");
    long long max = frames ? (client ? cfg->max_client_frames_storage
                                     : cfg->max_frames_storage)
                           : (client ? cfg->max_client_collisions_storage
                                     : cfg->max_collisions_storage);
    const char *field = frames ? "output.frames" : "output.collisions";

    metrics_reject(METRICS_REJECT_STORAGE_QUOTA);
    http_reply_problem(
        req, 507, "output-storage-quota", field,
        json_pack("{s:s, s:I, s:I}", "quota", flag, "limit_bytes",
                  (json_int_t)max, "bytes", (json_int_t)bytes[frames ? 0 : 1]),
        "%s%s: the %s of this request (about %lld bytes) would take the "
        "bytes held by %s past --%s %lld; nothing was queued (outputs are "
        "freed when jobs are cancelled or by --retain-outputs)",
        what, field, frames ? "frames" : "collision logs",
        (long long)bytes[frames ? 0 : 1],
        client ? "this client's jobs" : "all jobs", flag, max);
}

int job_output_gone(struct http_req *req, int64_t id, int64_t removed_at)
{
    struct app *app = http_req_app(req);
    char ts[40];

    if (removed_at < 0) {
        struct store_conn *c = store_acquire(app->store);
        if (store_outputs_removed_at(c, id, &removed_at) != STORE_OK)
            removed_at = 0;
        store_release(app->store, c);
    }
    if (removed_at <= 0)
        return 0;
    util_format_time(removed_at, ts, sizeof ts);
    http_reply_problem(
        req, 410, "outputs-removed", "id",
        json_pack("{s:s, s:s}", "policy", "retain-outputs", "removed_at", ts),
        "job %lld: its frames and collision log were removed "
        "at %s by the retention policy (--retain-outputs %g "
        "days; docs/service.md#retention)",
        (long long)id, ts, app->cfg->retain_outputs_days);
    return 1;
}

/* ------------------------------------------- preparing on the HTTP thread
 *
 * ms_prepare of a mesh chamber builds its distance grid and walks its
 * lattice: 0.8-1.9 s for 20,000 triangles, which held an HTTP thread for
 * the first job on a mesh (and on each new media diameter or count),
 * while a unrelated /healthz waited (issue 19, defect 5). A mesh chamber
 * is therefore not prepared here: the worker prepares every job before it
 * runs it (job/job_run.c), and a mesh chamber the grid cannot index, or
 * whose media do not fit, fails its job with ms_prepare's message naming
 * the field. What the codec checks when it resolves the spec (the mesh's
 * box, chamber.center inside it, the filling of Eq. 3 below 1) is still
 * answered 400/422 here. Any other chamber prepares in about a
 * millisecond and is refused here as before. */
int job_output_prepare(struct http_req *req, const struct ms_spec *spec,
                       const char *what)
{
    char msg[512] = "", field[128] = "";
    ms_err err;

    if (spec->chamber.shape == MS_SHAPE_MESH)
        return 0; /* prepared by the worker (above) */
    struct ms_setup *su = ms_prepare(spec, &err, msg, sizeof msg);

    if (su != NULL) {
        ms_setup_free(su);
        return 0;
    }
    if (err == MS_ENOMEM) {
        http_reply_problem(req, 503, "out-of-memory", "", NULL,
                           "%sthe job could not be prepared: out of memory",
                           what);
        return -1;
    }
    /* "field: problem", the field a path without spaces */
    const char *sep = strstr(msg, ": ");
    size_t flen = sep ? (size_t)(sep - msg) : 0;
    if (sep && flen > 0 && flen < sizeof field && !memchr(msg, ' ', flen)) {
        memcpy(field, msg, flen);
        field[flen] = '\0';
    }
    http_reply_problem(req, 422, "invalid-field", field, NULL, "%s%s", what,
                       msg);
    return -1;
}
