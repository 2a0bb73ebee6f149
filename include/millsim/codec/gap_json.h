/*
 * gap_json.h — experiment sets and gap reports as JSON (issue 5 formats).
 *
 * One implementation for both doors: this file belongs to the
 * millsim_codec library (codec/) that the `millsim` command and millsimd
 * both link, so the CLI and the daemon accept and reject the same sets
 * with the same messages.
 *
 * Strict like codec.c: unknown keys, wrong types and non-finite numbers are
 * errors naming the JSON path ("measurements[3].series.t_s[2]: expected a
 * number"); conditions go through codec_spec_from_json() after the gap's
 * own field "chambers" is taken out, so job-spec rules apply unchanged.
 */
#ifndef MILLSIM_GAP_JSON_H
#define MILLSIM_GAP_JSON_H

#include <jansson.h>

#include "millsim/codec/codec.h"
#include "millsim/gap/gap.h"

/*
 * Parse an experiment set. On success *out is initialised and owned by
 * the caller (gap_set_cleanup) and has passed gap_set_validate(). Returns
 * 0, or -1 with *err naming the field.
 */
int gap_json_set_from(const json_t *root, struct gap_set *out,
                      struct codec_error *err);

/* The set as JSON in the input format (new reference, NULL on ENOMEM). */
json_t *gap_json_set_to(const struct gap_set *set);

/* The report in the output format of issue 5 (new reference). */
json_t *gap_json_report_to(const struct gap_report *rep);

/*
 * The options of a diagnosis (NULL or null: the defaults): {"windows":
 * {"settle_s", "warmup_s", "measure_s"} (seconds >= 0, null = the set's
 * own), "warmup_rev", "measure_media_s", "measure_rev" (the floors of
 * gap.h, >= 0, null = none)}, "replicates": {"baseline", "friction",
 * "restitution"} (1..GAP_REPLICATES_MAX seeds per point), "friction_grid":
 * [...], "restitution_grid": [...]}. Absent members keep
 * gap_opts_defaults(). 0, or -1 with *err naming the field under
 * "options".
 */
int gap_json_opts_from(const json_t *o, struct gap_opts *out,
                       struct codec_error *err);

/* The options with every default filled in: the stored form, which two
 * requests compare to find the same diagnosis. New reference. */
json_t *gap_json_opts_to(const struct gap_opts *o);

/* A powder as grind_json_powder() reads it: breakage (either form) when
 * its parameters are finite, breakage_function when not the default.
 * New reference. */
json_t *gap_json_powder_to(const struct grind_powder *p);

/* The virtual lab's truth record (new reference). */
json_t *gap_json_truth_to(enum gap_effect e, const double *params,
                          uint64_t seed, const char *set_name);

/* The same for a truth of several effects: {"set", "effect": "a+b",
 * "seed", "effects": [{"effect", "params", "location"}, ...]}; one effect
 * gives gap_json_truth_to()'s record. New reference. */
json_t *gap_json_truth_multi_to(const struct gap_truth *t, uint64_t seed,
                                const char *set_name);

/*
 * next_experiments (codec/gap_json_next.c). Items: [{"rank",
 * "observable", "conditions": job spec + "chambers", "duration_s" (series
 * only), "sigma": {"relative", "absolute_w"} or {"per_reading_c"} with
 * "assumed", "question", "separates": {"kind", "a": [effects], "b":
 * [effects]}, "expected_chi2_separation", "cumulative_chi2_separation",
 * "dem": "planned" | "interpolated"}]; questions: [{"kind", "a", "b",
 * "threshold", "now", "after"}]; runs: [job spec, ...] (the DEM runs the
 * new conditions need). New references.
 */
json_t *gap_json_next_items_to(const struct gap_next *next);
json_t *gap_json_next_questions_to(const struct gap_next *next);
json_t *gap_json_next_runs_to(const struct gap_next *next);
/* All three as {"next_experiments", "questions", "dem_runs"} (the answer
 * of a planning request). New reference. */
json_t *gap_json_next_to(const struct gap_next *next);

/*
 * Read a next_experiments array back (the items' "observable",
 * "conditions" and, for a series, "duration_s"; other members are
 * ignored), e.g. to measure them with the virtual lab. *out gets the items
 * and no runs. 0, or -1 with *err naming the path ("next_experiments[2]
 * .conditions.speed_rpm").
 */
int gap_json_next_from(const json_t *items, struct gap_next *out,
                       struct codec_error *err);

#endif /* MILLSIM_GAP_JSON_H */
