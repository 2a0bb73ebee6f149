/*
 * jsonout.h — compact JSON text of a jansson value with the shortest real
 * numbers that read back to the same double (0.3, not jansson's
 * 0.29999999999999999), so stored specs and results are both exact and
 * readable. Object members keep their insertion order.
 */
#ifndef MS_JSONOUT_H
#define MS_JSONOUT_H

#include <jansson.h>
#include <stddef.h>

/* malloc'd text, or NULL (out of memory, NaN/Inf, or a NULL value). */
char *jsonout_dump(const json_t *value, size_t *out_len);

#endif /* MS_JSONOUT_H */
