/*
 * metrics.h — process-wide counters for GET /metrics (Prometheus text
 * format 0.0.4). Counters are C11 atomics updated with relaxed ordering:
 * cheap on the request path, and a scrape sees each counter consistent on
 * its own (not a snapshot across counters, which Prometheus does not need).
 * Labels are bounded: route *templates* from the router table, a fixed set
 * of methods and status codes.
 */
#ifndef MS_METRICS_H
#define MS_METRICS_H

#include <stddef.h>
#include <stdint.h>

#define METRICS_MAX_ROUTES 64

/* Name the route templates (index = router's route index); the last index
 * used for requests that matched no route is n. Call once at start. */
void metrics_set_routes(const char *const *templates, size_t n);

/* One answered request. route = index given to metrics_set_routes (n for
 * unmatched), method = request method, status = HTTP status. */
void metrics_http_observe(size_t route, const char *method, unsigned status,
                          double seconds);

/* Rejections by reason (body_too_large, queue_full, unauthorized, ...). */
enum metrics_reject {
    METRICS_REJECT_BODY_TOO_LARGE = 0,
    METRICS_REJECT_QUEUE_FULL,
    METRICS_REJECT_UNAUTHORIZED,
    METRICS_REJECT_BAD_JSON,
    METRICS_REJECT_INVALID,
    METRICS_REJECT_DRAINING,
    METRICS_REJECT_DISK_FULL,  /* a write met a full disk (503) */
    METRICS_REJECT_COST_QUOTA, /* the client's queued cost cap (429) */
    METRICS_REJECT_TOO_COSTLY, /* a job or request above its limit (422) */
    METRICS_REJECT_BAD_HOST,   /* a Host that is not this daemon's (421) */
    METRICS_REJECT_HEADERS_TOO_LARGE, /* headers or URI past the memory
                                         limit (MHD's 431/414) */
    METRICS_REJECT_SLOW_HEADERS,      /* header block not complete in time */
    METRICS_REJECT_STORAGE_QUOTA,     /* a store at its byte quota (507) */
    METRICS_REJECT_UPLOADS_BUSY,      /* mesh uploads at their bound (503) */
    METRICS_REJECT_COUNT
};
void metrics_reject(enum metrics_reject reason);

/* A connection refused by the per-address limit (conn_limit.h). */
void metrics_conn_refused(void);

/* A connection was accepted (+1) or closed (-1): the open-connections
 * gauge, the daemon's own count of what it holds. */
void metrics_conn_open(int delta);

/* Mesh upload bytes reserved (+) or given back (-) within the uploads'
 * bound (http.c): the gauge of what is on its way in now. */
void metrics_mesh_uploading(long long delta);

/* The disk state rendered with the other gauges (store_disk_*). */
struct metrics_disk {
    int full;             /* the last write failed: the disk is full */
    long long free_bytes; /* -1 when unknown */
    uint64_t full_errors; /* SQLITE_FULL errors since the start */
};

void metrics_inflight(int delta);

/* A job ended: result is "done", "failed" or "cancelled"; particle_steps
 * simulated (steps x media) is added to the total. */
void metrics_job_finished(const char *result, double seconds,
                          uint64_t particle_steps);
void metrics_jobs_recovered(int n);
/* The diagnosis report worker (server/api/gap_settle.c) began (+1) or
 * ended (-1) computing a report, which took seconds (< 0: it ran out of
 * memory, not counted). */
void metrics_report_computing(int delta, double seconds);
/* An executor's write of a job's outcome failed and will be retried. */
void metrics_store_retry(void);

/* Render everything, with the job gauges (jobs per state, indexed as enum
 * store_state, and the queue depth) and the disk state given by the
 * caller. malloc'd text. */
char *metrics_render(const int64_t *jobs_by_state, size_t nstates,
                     const char *const *state_names, int workers_busy,
                     int workers_total, const struct metrics_disk *disk,
                     size_t *out_len);

#endif /* MS_METRICS_H */
