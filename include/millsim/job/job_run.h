/*
 * job_run.h — one job run, the same for every door (library millsim_job):
 * the command (`millsim run`, cli/cmd_run.c, which is also the Slurm array
 * task with --out) and the daemon's local executor
 * (server/exec/executor_local.c) decode a job with job_decode(), wire their
 * outputs as sinks, and call job_run(), which prepares the spec once
 * (ms_prepare), runs it with the sinks, classifies what happened and
 * encodes the result. What stays with a door is where its job comes from
 * (flags and a file, or the store) and where the outcome goes (stdout and
 * an exit status, or the store).
 */
#ifndef MILLSIM_JOB_RUN_H
#define MILLSIM_JOB_RUN_H

#include <jansson.h>
#include <stddef.h>
#include <stdint.h>

#include "millsim/dem/mesh.h"
#include "millsim/dem/millsim.h"

/* Outputs a job may have (job_run refuses more: JOB_FAILED). */
#define JOB_MAX_OUTPUTS 8

/* What became of a job. */
enum job_class {
    JOB_DONE = 0,  /* the result is in; result_text / spectrum_text */
    JOB_INVALID,   /* the spec: does not decode, or the core refused it
                      (media that do not fit, ...); error is "field:
                      problem" (the command's exit status 2) */
    JOB_FAILED,    /* the simulation failed (unstable, out of memory) */
    JOB_CANCELLED, /* the progress callback asked to stop */
    JOB_OUTPUT     /* an output (sink) failed and stopped the run, or could
                      not be finished: output names which, error why */
};

/*
 * An output of a job: the core's sink (struct ms_sink, millsim.h) and how
 * to ask it what went wrong ("" or NULL: nothing; error may be NULL). A
 * sink that fails keeps its message and returns nonzero from frame or
 * events, or fails in end (its finish after the run).
 */
struct job_output {
    struct ms_sink sink;
    const char *(*error)(const void *ctx);
};

struct job_opts {
    int threads;             /* threads of the force loop (dem_team) */
    int max_threads;         /* with MS_THREADS_AUTO: at most this (0: any) */
    int simd;                /* enum ms_simd: the pair law path */
    ms_progress_fn progress; /* may be NULL */
    void *progress_ctx;
    double progress_interval_s;
    double frame_every_s; /* when an output takes frames */
};

struct job_outcome {
    enum job_class cls;
    ms_err rc;               /* the core's code (MS_OK when done) */
    char error[768];         /* cls != JOB_DONE: the message, "" if none */
    char field[128];         /* JOB_INVALID from job_decode: the field ("" if
                                the message names none) */
    int output;              /* JOB_OUTPUT: index of the output that failed */
    struct ms_result result; /* JOB_DONE */
    char *result_text;       /* JOB_DONE: the job's "result" JSON text
                                (codec_result_to_json, jsonout_dump),
                                NULL if it does not encode */
    char *spectrum_text;     /* JOB_DONE: its "spectrum" JSON text */
    uint64_t psteps;         /* JOB_DONE: particle-steps run */
};

/*
 * Decode a job object (codec_spec_from_json_mesh; mesh: the triangles of
 * a mesh chamber, or NULL) into a resolved *spec. 0, or -1 with *out set
 * to JOB_INVALID and the field and message of the codec.
 */
int job_decode(const json_t *job, const struct ms_mesh *mesh,
               struct ms_spec *spec, struct job_outcome *out);

/*
 * Run a resolved spec with the outputs (n of them, in order) and fill
 * *out (job_outcome_free it). The spec is prepared once here.
 */
void job_run(const struct ms_spec *spec, const struct job_opts *o,
             const struct job_output *outs, size_t n, struct job_outcome *out);

/* Free the texts of an outcome (NULL-safe) and zero them. */
void job_outcome_free(struct job_outcome *out);

#endif /* MILLSIM_JOB_RUN_H */
