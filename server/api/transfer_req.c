/*
 * transfer_req.c — see transfer_req.h.
 */
#include "transfer_req.h"

#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <string.h>

#include "model_choice.h"

static int transfer_req_fail(struct codec_error *err, const char *field,
                             const char *fmt, ...)
    __attribute__((format(printf, 3, 4)));

static int transfer_req_fail(struct codec_error *err, const char *field,
                             const char *fmt, ...)
{
    va_list ap;

    snprintf(err->field, sizeof err->field, "%s", field);
    va_start(ap, fmt);
    vsnprintf(err->message, sizeof err->message, fmt, ap);
    va_end(ap);
    return -1;
}

static double transfer_req_num(const json_t *o, const char *key)
{
    const json_t *v = json_object_get(o, key);
    return json_is_number(v) ? json_number_value(v) : NAN;
}

/* [lo, hi] or a single number into lo and hi. 0 or -1. */
static int transfer_req_range(const json_t *v, double *lo, double *hi)
{
    if (json_is_number(v)) {
        *lo = *hi = json_number_value(v);
        return 0;
    }
    if (json_is_array(v) && json_array_size(v) == 2 &&
        json_is_number(json_array_get(v, 0)) &&
        json_is_number(json_array_get(v, 1))) {
        *lo = json_number_value(json_array_get(v, 0));
        *hi = json_number_value(json_array_get(v, 1));
        return 0;
    }
    return -1;
}

static int transfer_req_source(const json_t *src, struct transfer_req *r,
                               struct codec_error *err)
{
    const char *mill = json_string_value(json_object_get(src, "mill"));
    struct transfer_problem *p = &r->problem;

    if (mill == NULL) { /* given values */
        p->se_normal_j = transfer_req_num(src, "se_normal_j");
        p->collision_frequency_hz =
            transfer_req_num(src, "collision_frequency_hz");
        p->power_w = transfer_req_num(src, "power_w");
        return 0;
    }
    if (!model_choice_mill_known(mill))
        return transfer_req_fail(err, "source.mill", "unknown mill");
    snprintf(r->source_mill, sizeof r->source_mill, "%s", mill);
    for (int k = 0; k < FIT_NPARAM; k++)
        r->source_x[k] =
            transfer_req_num(src, fit_param_name((enum fit_param)k));
    r->source_model = json_string_value(json_object_get(src, "model"));
    p->se_normal_j = p->collision_frequency_hz = p->power_w = NAN;
    return 0;
}

static int transfer_req_diameters(const json_t *dv, struct transfer_problem *p,
                                  struct codec_error *err)
{
    if (json_is_object(dv)) {
        p->diameter_lo = transfer_req_num(dv, "min");
        p->diameter_hi = transfer_req_num(dv, "max");
    } else if (json_is_number(dv)) {
        p->diameters[0] = json_number_value(dv);
        p->ndiameters = 1;
    } else if (json_is_array(dv) && json_array_size(dv) >= 1 &&
               json_array_size(dv) <= TRANSFER_MAX_DIAMETERS) {
        size_t i;
        json_t *e;
        json_array_foreach(dv, i, e) p->diameters[i] =
            json_is_number(e) ? json_number_value(e) : NAN;
        p->ndiameters = json_array_size(dv);
    } else {
        return transfer_req_fail(err, "target.media_diameter_mm",
                                 "1..%d sizes or {\"min\":..,\"max\":..}",
                                 TRANSFER_MAX_DIAMETERS);
    }
    return 0;
}

static int transfer_req_target(const json_t *tgt, struct transfer_req *r,
                               struct codec_error *err)
{
    const char *mill = json_string_value(json_object_get(tgt, "mill"));
    const json_t *dv = json_object_get(tgt, "media_diameter_mm");
    struct transfer_problem *p = &r->problem;

    if (mill == NULL || !model_choice_mill_known(mill))
        return transfer_req_fail(err, "target.mill", "emax or planetary");
    snprintf(r->target_mill, sizeof r->target_mill, "%s", mill);
    if (transfer_req_range(json_object_get(tgt, "speed_rpm"), &p->speed_lo,
                           &p->speed_hi) != 0 ||
        transfer_req_range(json_object_get(tgt, "filling_ratio"),
                           &p->filling_lo, &p->filling_hi) != 0 ||
        dv == NULL)
        return transfer_req_fail(err, "target",
                                 "speed_rpm and filling_ratio as [min, max] "
                                 "or a number, media_diameter_mm as a list "
                                 "of sizes or {\"min\":..,\"max\":..}");
    if (transfer_req_diameters(dv, p, err) != 0)
        return -1;
    r->target_model = json_string_value(json_object_get(tgt, "model"));
    r->chamber = json_object_get(tgt, "chamber");
    if (r->chamber != NULL && !json_is_object(r->chamber))
        return transfer_req_fail(err, "target.chamber",
                                 "a chamber object, as a job spec's (e.g. "
                                 "{\"shape\": \"mesh\", \"mesh\": id})");
    return 0;
}

int transfer_req_decode(const json_t *body, struct transfer_req *out,
                        struct codec_error *err)
{
    struct transfer_req r;
    const json_t *src = json_object_get(body, "source");
    const json_t *tgt = json_object_get(body, "target");
    const char *obj = json_string_value(json_object_get(body, "objective"));
    const char *pw = json_string_value(json_object_get(body, "power"));
    const json_t *conf = json_object_get(body, "confirm");
    const json_t *job = json_object_get(body, "job");
    long long nconfirm = conf ? json_integer_value(conf) : 1;
    double tol = transfer_req_num(body, "tolerance");
    int o;

    memset(&r, 0, sizeof r);
    if (!json_is_object(src) || !json_is_object(tgt))
        return transfer_req_fail(err, json_is_object(src) ? "target" : "source",
                                 "source and target objects are required");
    if (transfer_req_source(src, &r, err) != 0)
        return -1;
    o = obj ? transfer_objective_parse(obj) : TRANSFER_MAX_CF;
    if (o < 0)
        return transfer_req_fail(err, "objective",
                                 "max_collision_frequency, "
                                 "match_collision_frequency or match_power");
    r.problem.objective = (enum transfer_objective)o;
    r.problem.power_quantity = pw && strcmp(pw, "normal") == 0
                                   ? FIT_Q_POWER_NORMAL
                                   : FIT_Q_POWER_TOTAL;
    r.problem.tolerance = isnan(tol) ? 0.1 : tol;
    if ((conf && !json_is_integer(conf)) || nconfirm < 0 ||
        nconfirm > TRANSFER_REQ_MAX_CONFIRM)
        return transfer_req_fail(err, "confirm",
                                 "number of settings to confirm by DEM, 0..%d",
                                 TRANSFER_REQ_MAX_CONFIRM);
    r.nconfirm = (int)nconfirm;
    if (transfer_req_target(tgt, &r, err) != 0)
        return -1;
    r.problem.reject_extrapolated =
        json_is_true(json_object_get(body, "reject_extrapolated"));
    r.job = json_is_object(job) ? job : NULL;
    *out = r;
    return 0;
}
