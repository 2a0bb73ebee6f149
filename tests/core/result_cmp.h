/*
 * result_cmp.h — what "the same result" means in the core tests: every
 * field but the two that describe the machine rather than the run, the
 * performance block and the threads_oversubscribed warning (its presence
 * and its numbers follow the load at the start and the team's timing,
 * core/dem/run.c). Every other warning is a judgement on the physics and
 * must match.
 */
#ifndef MS_TEST_RESULT_CMP_H
#define MS_TEST_RESULT_CMP_H

#include <string.h>

#include "millsim/dem/millsim.h"

/* r without its machine-state parts, in place. */
static inline void result_cmp_strip(struct ms_result *r)
{
    int k = 0;

    memset(&r->performance, 0, sizeof r->performance);
    for (int i = 0; i < r->n_warnings; i++)
        if (strcmp(r->warnings[i].code, "threads_oversubscribed") != 0)
            r->warnings[k++] = r->warnings[i];
    memset(&r->warnings[k], 0,
           (size_t)(MS_WARNINGS_MAX - k) * sizeof r->warnings[0]);
    r->n_warnings = k;
}

/* 1 when a and b are the same run (see above). */
static inline int result_cmp_same(struct ms_result a, struct ms_result b)
{
    result_cmp_strip(&a);
    result_cmp_strip(&b);
    return memcmp(&a, &b, sizeof a) == 0;
}

#endif /* MS_TEST_RESULT_CMP_H */
