/*
 * job_dedup.h — duplicate detection for POST /v1/jobs before a mesh is
 * read or built (issue 19, defect 5): a bounded memo from a request body
 * naming a stored mesh to the hash of the canonical spec it resolved to,
 * so a duplicate is answered from the store's live-job lookup
 * (store_job_find_live) without loading, building or resolving the mesh.
 *
 * Invariant: an entry maps the canonical text of a body (its keys sorted,
 * compact) to the spec hash (jobs_spec_encode) that body resolved to in
 * this process. The resolution is a function of the body and of the
 * mesh's bytes, and a mesh never changes under its id (the SHA-256 of its
 * bytes), so an entry never goes stale; the memo holds JOB_DEDUP_SLOTS
 * entries and forgets the least recently used.
 *
 * Thread-safety: one mutex; any thread.
 */
#ifndef MS_JOB_DEDUP_H
#define MS_JOB_DEDUP_H

#include <jansson.h>

#define JOB_DEDUP_SLOTS 256

/* The memo key of a job body (the SHA-256 of its canonical text, hex): 0,
 * or -1 when the body names no mesh chamber (other bodies resolve in
 * microseconds: they are not memoized) or out of memory. */
int job_dedup_key(const json_t *body, char key[65]);

/* The spec hash memoized under key into hash: 1, or 0 when none. */
int job_dedup_get(const char *key, char hash[65]);

/* Memoize that the body of key resolved to spec hash. */
void job_dedup_put(const char *key, const char *hash);

#endif /* MS_JOB_DEDUP_H */
