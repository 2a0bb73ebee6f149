/*
 * job_view.h — the job object of the API: rendering a stored job row as
 * JSON text, its entity tag, and a cache of the rendered done jobs.
 *
 * The object: id, state, progress, mill, created_at, started_at,
 * finished_at, attempts, max_attempts, cancel_requested, cost
 * ({"particle_steps": N}, the estimate of cost.h; computed from the spec
 * for a row stored before migration 0006), queue_position, executor,
 * slurm_job_id (the run id of store_job: only Slurm gives one), error,
 * links,
 * spec, result. The stored spec and result are spliced in verbatim (the
 * daemon wrote them as JSON), so a job's text is the same through every
 * route.
 *
 * The summary (?view=summary, what the dashboard polls) is the same object
 * up to links, then eta_s and warned, the spec's setting (mill, speed_rpm,
 * media_diameter_mm, filling_ratio, media_count, speed_ratio, seed, time)
 * and the result without its spectrum, per-contact split and performance:
 * about a tenth of the bytes.
 *
 * Thread-safety: rendering is reentrant; the cache is thread-safe.
 */
#ifndef MS_JOB_VIEW_H
#define MS_JOB_VIEW_H

#include <stddef.h>
#include <stdint.h>

#include "millsim/codec/strbuf.h"
#include "etag.h" /* ETAG_LEN: the cache keeps etag_of()'s tag */
#include "store.h"

/* The job object as JSON text, malloc'd; NULL when out of memory. */
char *job_view_render(const struct store_job *job, size_t *out_len);

/* Append the same object to a string builder. */
void job_view_render_sb(const struct store_job *job, struct strbuf *sb);

/* Append the summary of the job; now_ms (util_now_ms) dates eta_s, the
 * running job's remaining seconds from its progress so far. Sets
 * sb->failed when a stored document cannot be read back. */
void job_view_render_summary_sb(const struct store_job *job, struct strbuf *sb,
                                int64_t now_ms);

/*
 * A cache of rendered done jobs (a done job never changes again), so
 * repeated GETs and duplicate POSTs skip SQLite and rendering. get returns
 * a malloc'd copy (NULL on a miss); put ignores jobs that are not done.
 * job_view_cache_clear frees everything (at exit).
 */
char *job_view_cache_get(int64_t id, size_t *out_len, char out_etag[ETAG_LEN]);
void job_view_cache_put(const struct store_job *job, const char *text,
                        size_t len, const char *etag);
void job_view_cache_clear(void);
/* Forget job id's rendering (its outputs were removed: it changed). */
void job_view_cache_drop(int64_t id);

#endif /* MS_JOB_VIEW_H */
