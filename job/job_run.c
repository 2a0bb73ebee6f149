/*
 * job_run.c — one job run for every door (include/millsim/job/job_run.h):
 * decode, prepare once, run with the door's sinks, classify, encode.
 *
 * Invariant: the outcome's class follows from the core's code and the
 * outputs' own errors alone, in this order: an output that failed (the
 * first in the door's order), then a refused spec, a cancel, a failed
 * simulation; a result is encoded only when none of them happened.
 */
#include "millsim/job/job_run.h"

#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "millsim/codec/codec.h"
#include "millsim/codec/jsonout.h"

int job_decode(const json_t *job, const struct ms_mesh *mesh,
               struct ms_spec *spec, struct job_outcome *out)
{
    struct codec_error cerr;
    memset(&cerr, 0, sizeof cerr);
    memset(out, 0, sizeof *out);
    if (codec_spec_from_json_mesh(job, mesh, spec, &cerr) == 0)
        return 0;
    out->cls = JOB_INVALID;
    out->rc = MS_EINVAL;
    snprintf(out->field, sizeof out->field, "%s", cerr.field);
    snprintf(out->error, sizeof out->error, "%s", cerr.message);
    return -1;
}

/* The first output that says it failed, or -1. */
static int failed_output(const struct job_output *outs, size_t n)
{
    for (size_t k = 0; k < n; k++) {
        const char *e = outs[k].error ? outs[k].error(outs[k].sink.ctx) : NULL;
        if (e && e[0])
            return (int)k;
    }
    return -1;
}

/* The result's two texts and its particle-steps. */
static void encode(struct job_outcome *out)
{
    const struct ms_result *res = &out->result;
    json_t *rj = codec_result_to_json(res);
    json_t *sj = codec_spectrum_to_json(res);
    out->result_text = rj ? jsonout_dump(rj, NULL) : NULL;
    out->spectrum_text = sj ? jsonout_dump(sj, NULL) : NULL;
    out->psteps = res->performance.steps *
                  (uint64_t)(res->media_count > 0 ? res->media_count : 0);
    json_decref(rj);
    json_decref(sj);
}

void job_run(const struct ms_spec *spec, const struct job_opts *o,
             const struct job_output *outs, size_t n, struct job_outcome *out)
{
    struct ms_sink sinks[JOB_MAX_OUTPUTS];
    char msg[512] = "";
    ms_err rc;

    memset(out, 0, sizeof *out);
    if (n > JOB_MAX_OUTPUTS) {
        out->cls = JOB_FAILED;
        out->rc = MS_EINVAL;
        snprintf(out->error, sizeof out->error,
                 "%zu outputs: a job has at most %d", n, JOB_MAX_OUTPUTS);
        return;
    }
    for (size_t k = 0; k < n; k++)
        sinks[k] = outs[k].sink;
    struct ms_setup *su = ms_prepare(spec, &rc, msg, sizeof msg);
    if (su) {
        int threads = o->threads;
        if (threads == MS_THREADS_AUTO) {
            threads = ms_threads_auto(ms_setup_spec(su)->media_count);
            if (o->max_threads > 0 && threads > o->max_threads)
                threads = o->max_threads;
        }
        const struct ms_run_opts ro = {
            .threads = threads,
            .simd = o->simd,
            .progress = o->progress,
            .progress_ctx = o->progress_ctx,
            .progress_interval_s = o->progress_interval_s,
            .sinks = sinks,
            .n_sinks = n,
            .frame_every_s = o->frame_every_s,
        };
        rc = ms_run(su, &ro, &out->result, msg, sizeof msg);
        ms_setup_free(su);
    } else {
        /* never begun: the outputs learn it as a run that did not start */
        for (size_t k = 0; k < n; k++)
            if (outs[k].sink.end)
                outs[k].sink.end(outs[k].sink.ctx, rc);
    }
    out->rc = rc;
    int bad = failed_output(outs, n);
    if (bad >= 0) {
        out->cls = JOB_OUTPUT;
        out->output = bad;
        snprintf(out->error, sizeof out->error, "%s",
                 outs[bad].error(outs[bad].sink.ctx));
    } else if (rc == MS_EINVAL || rc == MS_EPLACE) {
        out->cls = JOB_INVALID;
        snprintf(out->error, sizeof out->error, "%s",
                 msg[0] ? msg : ms_strerror(rc));
    } else if (rc == MS_ECANCELLED) {
        out->cls = JOB_CANCELLED;
        snprintf(out->error, sizeof out->error, "%s", msg);
    } else if (rc != MS_OK) {
        out->cls = JOB_FAILED;
        snprintf(out->error, sizeof out->error, "%s", msg);
    } else {
        out->cls = JOB_DONE;
        encode(out);
    }
}

void job_outcome_free(struct job_outcome *out)
{
    if (!out)
        return;
    free(out->result_text);
    free(out->spectrum_text);
    out->result_text = out->spectrum_text = NULL;
}
