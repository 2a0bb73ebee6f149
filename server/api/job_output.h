/*
 * job_output.h — what a job spec asks to have written besides its result
 * (output.frames, output.collisions), checked before the job is accepted:
 * supported by the executor, and within the per-job quotas. One check for
 * every door that makes jobs from a spec (POST /v1/jobs, POST /v1/sweeps).
 */
#ifndef MS_JOB_OUTPUT_H
#define MS_JOB_OUTPUT_H

#include <stdint.h>

#include "http.h"
#include "millsim/dem/millsim.h"
#include "store.h"

struct config;

/*
 * Answer 422 and return nonzero when spec's output cannot be accepted:
 * frames-unsupported / collisions-unsupported when the executor cannot
 * capture them (executor_can: the Slurm executor),
 * frames-quota (--frames-quota-mb), collisions-quota
 * (--max-collision-events). what prefixes the detail ("point 3: " for a
 * sweep, "" for a job); the problem's field is the spec field.
 */
int job_output_check(struct http_req *req, const struct ms_spec *spec,
                     const char *what);

/*
 * Answer and return nonzero when spec (resolved) cannot be prepared
 * (ms_prepare: the one place a charge is found to fit its chamber): 422
 * invalid-field naming the field for media that do not fit, 503 when out
 * of memory. what prefixes the detail, as job_output_check. A mesh
 * chamber is not prepared here (it takes seconds for a large mesh): its
 * worker prepares it, and a job whose mesh chamber does not fit fails
 * with the same message. Nothing of the setup is kept. Thread-safe.
 */
int job_output_prepare(struct http_req *req, const struct ms_spec *spec,
                       const char *what);

/*
 * The bytes a job of spec is charged for its outputs until it ends
 * (schema/0019_outputs.sql): out[0] its frames (frames_bytes_estimate),
 * out[1] its collision log (the events it keeps × COLLISIONS_CSV_ROW_MAX,
 * an upper bound); 0 for an output it does not ask for.
 */
void job_output_bytes(const struct config *cfg, const struct ms_spec *spec,
                      int64_t out[2]);

/* The storage quotas on outputs of cfg (--max-frames-storage, ...). */
void job_output_quota(const struct config *cfg, struct store_out_quota *q);

/*
 * Answer 507 output-storage-quota: the new job(s) would take the bytes
 * charged past the quota over names (field output.frames or
 * output.collisions, quota the flag, limit_bytes, bytes the request's
 * charge of that kind). what prefixes the detail.
 */
void job_output_quota_reply(struct http_req *req, enum store_out_over over,
                            const struct config *cfg, const int64_t bytes[2],
                            const char *what);

/*
 * For an output route that found nothing of job id: answer 410
 * outputs-removed naming the policy (--retain-outputs) and return 1 when
 * the retention sweeper removed the job's outputs, else 0 (nothing
 * answered). removed_at is the job's outputs_removed_at when the caller
 * read the job, or -1 to read it here.
 */
int job_output_gone(struct http_req *req, int64_t id, int64_t removed_at);

#endif /* MS_JOB_OUTPUT_H */
