/*
 * grind_json.h — the grinding model's JSON (docs/grinding.md#the-powder,
 * #the-kinetics-object, #the-fit), shared by `millsim grind`, `millsim
 * grind-fit` and the daemon's /v1/grinding, so both doors read the same
 * documents with the same errors and print the same numbers.
 *
 * Decoding is strict, as codec.c's: unknown members, wrong types and
 * non-finite numbers are errors naming their JSON path; ranges are checked
 * by grind_powder_check() (core/grind) and its "field: problem" message is
 * split into the codec_error, prefixed with the caller's path.
 *
 * Thread-safety: reentrant.
 */
#ifndef MILLSIM_GRIND_JSON_H
#define MILLSIM_GRIND_JSON_H

#include <jansson.h>

#include "millsim/codec/codec.h"
#include "millsim/grind/grind.h"
#include "millsim/grind/grind_fit.h"

/*
 * A powder object into *out (checked and defaulted). path prefixes the
 * field names of errors ("" or "powder"). need_breakage = 1: "breakage"
 * is required; 0 (a fit's powder): it must be absent. 0, or -1 with *err.
 */
int grind_json_powder(const json_t *obj, const char *path, int need_breakage,
                      struct grind_powder *out, struct codec_error *err);

/* An array of times in seconds (>= 0, at most GRIND_MAX_TIMES) into
 * times[], count in *n. 0, or -1 with *err naming path[k]. */
int grind_json_times(const json_t *arr, const char *path, double *times, int *n,
                     struct codec_error *err);

/* The kinetics object of a report (new reference, NULL on no memory). */
json_t *grind_json_report(const struct grind_report *r);

/*
 * One measurement of a fit set ({conditions, powder, t_s, sizes_um,
 * passing, sigma}; sigma a number or an array as long as sizes_um) into
 * *out, its condition left to the caller (out->condition = -1), the
 * conditions member (borrowed: an object, or an integer job id, which
 * only the service resolves) in *conditions. 0, or -1 with *err.
 */
int grind_json_measurement(const json_t *obj, const char *path,
                           struct grind_fit_meas *out,
                           const json_t **conditions, struct codec_error *err);

/* The fit's "fit" member (absent or null: none; else an array of the
 * names of φ, γ, β to fit beside f_mat and x W_min, grind_fit_param_name)
 * into *out. path names the member in errors ("fit", "fit[1]"). 0, or -1
 * with *err. */
int grind_json_fit_params(const json_t *v, const char *path,
                          struct grind_fit_params *out,
                          struct codec_error *err);

/* The fit object (new reference), with the fitted model's curve of each
 * measurement of pr when c is not NULL ("curves": [{measurement,
 * condition, t_s, sizes_um, passing}], else []). */
json_t *grind_json_fit(const struct grind_fit_result *f,
                       const struct grind_fit_problem *pr,
                       const struct grind_fit_curves *c);

#endif /* MILLSIM_GRIND_JSON_H */
