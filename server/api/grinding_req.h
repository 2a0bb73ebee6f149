/*
 * grinding_req.h — what the grinding handlers (api_grinding.c,
 * api_grinding_fits.c), their settling (grinding_settle.c) and the x50
 * transfer (transfer_x50.c) share: the decoded request of a kinetics row,
 * the DEM job a request names (an id or a spec queued now), and the
 * grinding mill of a done job's stored spec and result
 * (docs/service.md#grinding).
 *
 * Thread-safety: reentrant; a request's connection is the caller's.
 */
#ifndef MS_GRINDING_REQ_H
#define MS_GRINDING_REQ_H

#include <jansson.h>
#include <stddef.h>
#include <stdint.h>

#include "http.h"
#include "millsim/codec/codec.h"
#include "millsim/grind/grind.h"
#include "millsim/grind/grind_fit.h"
#include "store.h"

/* What a kinetics request decodes to. */
struct grinding_req {
    struct grind_powder powder;
    double times[GRIND_MAX_TIMES];
    int ntimes;
    double target; /* NAN: none */
};

/* What a fit's checking and settling need, on the heap (the
 * measurements are large): the measurements, and the distinct jobs of
 * their conditions in the order of first use with their mills. */
struct grinding_fit_work {
    struct grind_fit_meas meas[GRIND_FIT_MAX_MEAS];
    struct grind_mill mills[GRIND_FIT_MAX_CONDITIONS];
    int64_t jobs[GRIND_FIT_MAX_CONDITIONS];
    int njobs;
};

/* The condition index of job id in w->jobs (appended when new); -1 when
 * GRIND_FIT_MAX_CONDITIONS are used. */
int grinding_req_fit_cond(struct grinding_fit_work *w, int64_t id);

/* The jobs of a fit row (job_ids: its JSON array of ids): *pending 1
 * when one is queued or running, *running (may be NULL) 1 when one runs,
 * and in msg why the fit can never be made (a job failed, cancelled or
 * gone; "" when it can). STORE_OK, or the store's error. */
enum store_err grinding_req_fit_scan(struct store_conn *c, const char *job_ids,
                                     int *pending, int *running, char *msg,
                                     size_t len);

/* Decode {powder, times_s, target_x50_um} (obj: a body or a stored
 * request; other members are the caller's). 0, or -1 with *ce naming the
 * member. */
int grinding_req_decode(const json_t *obj, struct grinding_req *r,
                        struct codec_error *ce);

/*
 * The DEM job of member v (named path in errors): an id that must exist
 * (else 422 "path: no job N"), or a job spec queued now exactly as
 * POST /v1/jobs queues it (the same spec: the same job; its errors 400 at
 * "path.<field>", its cost checked). 0 with the id in *out, or -1 after
 * replying.
 */
int grinding_req_job(struct http_req *req, struct store_conn *c,
                     const json_t *v, const char *path, int64_t *out);

/* The grinding mill of a done job from its stored spec and result
 * (grind_mill_from_dem). 0, or -1 with the reason in msg. */
int grinding_req_mill(const struct store_job *job, struct grind_mill *mill,
                      char *msg, size_t len);

/* A stored time (ms since the epoch) as RFC 3339 text; null for 0. */
json_t *grinding_req_time(int64_t ms);

/* Reply 400 to a core's "field: problem" message, naming the field. */
void grinding_req_bad_core(struct http_req *req, const char *msg);

#endif /* MS_GRINDING_REQ_H */
