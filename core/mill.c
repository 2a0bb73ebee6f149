/*
 * mill.c — the registry of mills. A new mill is one file plus one line in
 * mills[] below (see mill.h).
 */
#include "mill.h"

#include <string.h>

extern const struct mill ms_mill_emax;
extern const struct mill ms_mill_planetary;

static const struct mill *const mills[] = {
    &ms_mill_emax,
    &ms_mill_planetary,
};

#define N_MILLS (sizeof mills / sizeof mills[0])

static const char *mill_names[N_MILLS + 1];

const struct mill *mill_find(const char *name)
{
    for (size_t i = 0; i < N_MILLS; i++)
        if (strcmp(mills[i]->name, name) == 0)
            return mills[i];
    return NULL;
}

const char *const *ms_mill_names(void)
{
    /* Filled on every call with the same constant pointers: idempotent, so
     * concurrent first calls are harmless. */
    for (size_t i = 0; i < N_MILLS; i++)
        mill_names[i] = mills[i]->name;
    mill_names[N_MILLS] = NULL;
    return mill_names;
}

void mill_pose_rest(struct mill_pose *out)
{
    memset(out, 0, sizeof *out);
    out->rot[0] = out->rot[4] = out->rot[8] = 1.0;
}
