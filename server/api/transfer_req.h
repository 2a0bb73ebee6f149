/*
 * transfer_req.h — the body of POST /v1/transfer, decoded. Pure: a json_t
 * in, a plain struct and a codec-style error naming the offending member
 * out; no HTTP, no SQL, no allocation (so it can be fuzzed on its own).
 * What needs the stored fits (the models of source and target) and the
 * maths (transfer_solve) is the handler's, api_transfer.c.
 *
 *   {"source": {"mill": M, "speed_rpm": .., "media_diameter_mm": ..,
 *               "filling_ratio": .., "model": ..}      a setting, or
 *              {"se_normal_j": .., "collision_frequency_hz": ..,
 *               "power_w": ..}                         given values,
 *    "target": {"mill": M, "speed_rpm": [lo, hi] | n,
 *               "filling_ratio": [lo, hi] | x,
 *               "media_diameter_mm": [d, ...] | d | {"min": .., "max": ..},
 *               "model": ..},
 *    "objective": max_collision_frequency (default) |
 *                 match_collision_frequency | match_power,
 *    "power": "total" (default) | "normal", "tolerance": 0.1 (default),
 *    "confirm": 0..TRANSFER_REQ_MAX_CONFIRM (default 1),
 *    "reject_extrapolated": bool, "job": {spec overrides}}
 *
 * As before this decoder existed, "power", "tolerance",
 * "reject_extrapolated", "job" and the source's numbers are read
 * leniently: a member of the wrong type counts as absent (transfer_solve
 * and the job codec then name what is missing).
 *
 * Thread-safety: reentrant.
 */
#ifndef MS_TRANSFER_REQ_H
#define MS_TRANSFER_REQ_H

#include <jansson.h>

#include "millsim/codec/codec.h"
#include "millsim/models/fit.h"
#include "millsim/dem/millsim.h"
#include "millsim/models/transfer.h"

#define TRANSFER_REQ_MAX_CONFIRM 3

struct transfer_req {
    /* The source: a setting (source_mill set) or given values. */
    char source_mill[MS_NAME_MAX]; /* "" for given values */
    double source_x[FIT_NPARAM];   /* the setting; NAN where absent */
    const char *source_model;      /* NULL: the built-in model */
    /* The problem without the source's values (se_normal_j,
     * collision_frequency_hz, power_w: the given ones, or NAN for a
     * setting, which the handler evaluates). */
    struct transfer_problem problem;
    char target_mill[MS_NAME_MAX];
    const char *target_model; /* NULL: the built-in model */
    int nconfirm;             /* settings to confirm by DEM */
    const json_t *job;        /* spec overrides: an object or NULL */
    /* target.chamber: the confirmation jobs' chamber (an object, e.g. a
     * stored mesh, {"shape": "mesh", "mesh": id}), over job's; NULL: job's
     * chamber, else the target mill's own jar */
    const json_t *chamber;
};

/* Decode body (an object). 0 with *out written, or -1 with *err (field:
 * "source", "target.mill", "objective", ...). The strings and job of *out
 * point into body: valid while body lives. */
int transfer_req_decode(const json_t *body, struct transfer_req *out,
                        struct codec_error *err);

#endif /* MS_TRANSFER_REQ_H */
