/*
 * metrics.c — see metrics.h. The request histogram is a fixed array
 * [route][method][status][bucket] of atomics; a series with a zero count is
 * not rendered, so the output stays small.
 */
#include "metrics.h"

#include <stdatomic.h>
#include <stdio.h>
#include <string.h>
#include <time.h>

#include "millsim/dem/millsim.h"
#include "millsim/codec/strbuf.h"
#include "util.h"

static const char *const m_methods[] = {"GET",    "HEAD",  "POST",    "PUT",
                                        "DELETE", "PATCH", "OPTIONS", "other"};
#define M_NMETHODS (sizeof m_methods / sizeof m_methods[0])

static const unsigned m_codes[] = {200, 201, 202, 204, 304, 400, 401,
                                   403, 404, 405, 406, 409, 413, 414,
                                   415, 422, 429, 431, 500, 503, 0};
#define M_NCODES (sizeof m_codes / sizeof m_codes[0]) /* 0 = other */

static const double m_buckets[] = {0.0005, 0.001, 0.0025, 0.005, 0.01, 0.025,
                                   0.05,   0.1,   0.25,   0.5,   1.0,  2.5};
#define M_NBUCKETS (sizeof m_buckets / sizeof m_buckets[0])

struct m_series {
    atomic_uint_fast64_t count;
    atomic_uint_fast64_t sum_us;
    atomic_uint_fast64_t bucket[M_NBUCKETS]; /* non-cumulative */
};

static struct m_series m_http[METRICS_MAX_ROUTES + 1][M_NMETHODS][M_NCODES];
static const char *m_routes[METRICS_MAX_ROUTES + 1];
static size_t m_nroutes;
static atomic_uint_fast64_t m_rejects[METRICS_REJECT_COUNT];
static atomic_int m_inflight;
static atomic_int m_conn_open;
static atomic_llong m_mesh_uploading;
static atomic_uint_fast64_t m_jobs_done, m_jobs_failed, m_jobs_cancelled;
static atomic_uint_fast64_t m_job_us, m_job_count;
static atomic_uint_fast64_t m_particle_steps;
static atomic_uint_fast64_t m_recovered;
static atomic_int m_reports_computing;
static atomic_uint_fast64_t m_report_us, m_report_count;
static atomic_uint_fast64_t m_store_retries;
static double m_start_time;

static atomic_uint_fast64_t m_conn_refused;

static const char *const m_reject_names[METRICS_REJECT_COUNT] = {
    "body_too_large", "queue_full",  "unauthorized",      "bad_json",
    "invalid",        "draining",    "disk_full",         "cost_quota",
    "too_costly",     "bad_host",    "headers_too_large", "slow_headers",
    "storage_quota",  "uploads_busy"};

void metrics_set_routes(const char *const *templates, size_t n)
{
    if (n > METRICS_MAX_ROUTES)
        n = METRICS_MAX_ROUTES;
    for (size_t i = 0; i < n; i++)
        m_routes[i] = templates[i];
    m_routes[n] = "unmatched";
    m_nroutes = n;
    m_start_time = (double)util_now_ms() / 1000.0;
}

static size_t m_method_index(const char *method)
{
    for (size_t i = 0; i + 1 < M_NMETHODS; i++)
        if (strcmp(method, m_methods[i]) == 0)
            return i;
    return M_NMETHODS - 1;
}

static size_t m_code_index(unsigned status)
{
    for (size_t i = 0; i + 1 < M_NCODES; i++)
        if (m_codes[i] == status)
            return i;
    return M_NCODES - 1;
}

void metrics_http_observe(size_t route, const char *method, unsigned status,
                          double seconds)
{
    struct m_series *s;
    size_t b = 0;

    if (route > m_nroutes)
        route = m_nroutes;
    s = &m_http[route][m_method_index(method)][m_code_index(status)];
    while (b < M_NBUCKETS && seconds > m_buckets[b])
        b++;
    atomic_fetch_add_explicit(&s->count, 1, memory_order_relaxed);
    atomic_fetch_add_explicit(&s->sum_us, (uint_fast64_t)(seconds * 1e6),
                              memory_order_relaxed);
    if (b < M_NBUCKETS)
        atomic_fetch_add_explicit(&s->bucket[b], 1, memory_order_relaxed);
}

void metrics_reject(enum metrics_reject reason)
{
    if ((unsigned)reason < METRICS_REJECT_COUNT)
        atomic_fetch_add_explicit(&m_rejects[reason], 1, memory_order_relaxed);
}

void metrics_conn_refused(void)
{
    atomic_fetch_add_explicit(&m_conn_refused, 1, memory_order_relaxed);
}

void metrics_conn_open(int delta)
{
    atomic_fetch_add_explicit(&m_conn_open, delta, memory_order_relaxed);
}

void metrics_mesh_uploading(long long delta)
{
    atomic_fetch_add_explicit(&m_mesh_uploading, delta, memory_order_relaxed);
}

void metrics_inflight(int delta)
{
    atomic_fetch_add_explicit(&m_inflight, delta, memory_order_relaxed);
}

void metrics_job_finished(const char *result, double seconds,
                          uint64_t particle_steps)
{
    if (strcmp(result, "done") == 0)
        atomic_fetch_add_explicit(&m_jobs_done, 1, memory_order_relaxed);
    else if (strcmp(result, "failed") == 0)
        atomic_fetch_add_explicit(&m_jobs_failed, 1, memory_order_relaxed);
    else
        atomic_fetch_add_explicit(&m_jobs_cancelled, 1, memory_order_relaxed);
    atomic_fetch_add_explicit(&m_job_us, (uint_fast64_t)(seconds * 1e6),
                              memory_order_relaxed);
    atomic_fetch_add_explicit(&m_job_count, 1, memory_order_relaxed);
    atomic_fetch_add_explicit(&m_particle_steps, particle_steps,
                              memory_order_relaxed);
}

void metrics_jobs_recovered(int n)
{
    if (n > 0)
        atomic_fetch_add_explicit(&m_recovered, (uint_fast64_t)n,
                                  memory_order_relaxed);
}

void metrics_report_computing(int delta, double seconds)
{
    atomic_fetch_add_explicit(&m_reports_computing, delta,
                              memory_order_relaxed);
    if (delta < 0 && seconds >= 0.0) {
        atomic_fetch_add_explicit(&m_report_us, (uint_fast64_t)(seconds * 1e6),
                                  memory_order_relaxed);
        atomic_fetch_add_explicit(&m_report_count, 1, memory_order_relaxed);
    }
}

void metrics_store_retry(void)
{
    atomic_fetch_add_explicit(&m_store_retries, 1, memory_order_relaxed);
}

#define LOAD(x)                                                                \
    ((unsigned long long)atomic_load_explicit(&(x), memory_order_relaxed))

/* The per-route request counters and latency histograms. */
static void render_http(struct strbuf *sbp)
{
    strbuf_puts(sbp,
                "# HELP millsim_http_requests_total HTTP requests answered, "
                "by route template, method and status.\n"
                "# TYPE millsim_http_requests_total counter\n");
    for (size_t r = 0; r <= m_nroutes; r++)
        for (size_t m = 0; m < M_NMETHODS; m++)
            for (size_t c = 0; c < M_NCODES; c++) {
                unsigned long long n = LOAD(m_http[r][m][c].count);
                char code[8];
                if (n == 0)
                    continue;
                snprintf(code, sizeof code, "%u", m_codes[c]);
                strbuf_printf(sbp,
                              "millsim_http_requests_total{route=\"%s\","
                              "method=\"%s\",code=\"%s\"} %llu\n",
                              m_routes[r], m_methods[m],
                              m_codes[c] ? code : "other", n);
            }
    strbuf_puts(sbp, "# HELP millsim_http_request_duration_seconds Time "
                     "from request headers to the response being sent.\n"
                     "# TYPE millsim_http_request_duration_seconds "
                     "histogram\n");
    for (size_t r = 0; r <= m_nroutes; r++)
        for (size_t m = 0; m < M_NMETHODS; m++)
            for (size_t c = 0; c < M_NCODES; c++) {
                struct m_series *s = &m_http[r][m][c];
                unsigned long long n = LOAD(s->count), cum = 0;
                char labels[256], code[8];
                if (n == 0)
                    continue;
                snprintf(code, sizeof code, "%u", m_codes[c]);
                snprintf(labels, sizeof labels,
                         "route=\"%s\",method=\"%s\",code=\"%s\"", m_routes[r],
                         m_methods[m], m_codes[c] ? code : "other");
                for (size_t b = 0; b < M_NBUCKETS; b++) {
                    cum += LOAD(s->bucket[b]);
                    strbuf_printf(sbp,
                                  "millsim_http_request_duration_seconds_"
                                  "bucket{%s,le=\"%g\"} %llu\n",
                                  labels, m_buckets[b], cum);
                }
                strbuf_printf(sbp,
                              "millsim_http_request_duration_seconds_bucket"
                              "{%s,le=\"+Inf\"} %llu\n"
                              "millsim_http_request_duration_seconds_sum{%s}"
                              " %.6f\n"
                              "millsim_http_request_duration_seconds_count"
                              "{%s} %llu\n",
                              labels, n, labels, (double)LOAD(s->sum_us) / 1e6,
                              labels, n);
            }
}

char *metrics_render(const int64_t *jobs_by_state, size_t nstates,
                     const char *const *state_names, int workers_busy,
                     int workers_total, const struct metrics_disk *disk,
                     size_t *out_len)
{
    struct strbuf sb;

    strbuf_init(&sb, 8 * 1024 * 1024);
    render_http(&sb);
    strbuf_puts(&sb, "# HELP millsim_http_rejected_total Requests refused "
                     "before reaching a handler, by reason.\n"
                     "# TYPE millsim_http_rejected_total counter\n");
    for (int i = 0; i < METRICS_REJECT_COUNT; i++)
        strbuf_printf(&sb, "millsim_http_rejected_total{reason=\"%s\"} %llu\n",
                      m_reject_names[i], LOAD(m_rejects[i]));
    strbuf_printf(&sb,
                  "# HELP millsim_http_connections_refused_total Connections "
                  "closed at once because their address held its share "
                  "(--per-ip-limit, --connection-reserve).\n"
                  "# TYPE millsim_http_connections_refused_total counter\n"
                  "millsim_http_connections_refused_total"
                  "{reason=\"per_ip_limit\"} %llu\n",
                  LOAD(m_conn_refused));
    strbuf_printf(&sb,
                  "# HELP millsim_db_disk_full 1 while writes to the "
                  "database fail because its disk is full.\n"
                  "# TYPE millsim_db_disk_full gauge\n"
                  "millsim_db_disk_full %d\n"
                  "# HELP millsim_db_disk_free_bytes Space left on the file "
                  "system of the database (-1: unknown).\n"
                  "# TYPE millsim_db_disk_free_bytes gauge\n"
                  "millsim_db_disk_free_bytes %lld\n"
                  "# HELP millsim_db_disk_full_errors_total Writes that "
                  "failed on a full disk.\n"
                  "# TYPE millsim_db_disk_full_errors_total counter\n"
                  "millsim_db_disk_full_errors_total %llu\n",
                  disk ? disk->full : 0, disk ? disk->free_bytes : -1LL,
                  disk ? (unsigned long long)disk->full_errors : 0ULL);
    strbuf_printf(&sb,
                  "# HELP millsim_http_inflight_requests Requests being "
                  "answered now.\n"
                  "# TYPE millsim_http_inflight_requests gauge\n"
                  "millsim_http_inflight_requests %d\n",
                  atomic_load_explicit(&m_inflight, memory_order_relaxed));
    strbuf_printf(&sb,
                  "# HELP millsim_http_connections_open Connections the "
                  "daemon holds now: accepted and not yet closed.\n"
                  "# TYPE millsim_http_connections_open gauge\n"
                  "millsim_http_connections_open %d\n",
                  atomic_load_explicit(&m_conn_open, memory_order_relaxed));
    strbuf_printf(&sb,
                  "# HELP millsim_mesh_upload_bytes Bytes of mesh uploads on "
                  "their way in: each reserves its Content-Length (else "
                  "--max-mesh-bytes) of the 4 x --max-mesh-bytes bound.\n"
                  "# TYPE millsim_mesh_upload_bytes gauge\n"
                  "millsim_mesh_upload_bytes %lld\n",
                  (long long)atomic_load_explicit(&m_mesh_uploading,
                                                  memory_order_relaxed));
    strbuf_printf(
        &sb,
        "# HELP millsim_diagnosis_reports_computing Diagnosis "
        "reports being computed now (outside every transaction).\n"
        "# TYPE millsim_diagnosis_reports_computing gauge\n"
        "millsim_diagnosis_reports_computing %d\n"
        "# HELP millsim_diagnosis_report_seconds Wall time of the "
        "diagnosis reports computed by this process.\n"
        "# TYPE millsim_diagnosis_report_seconds summary\n"
        "millsim_diagnosis_report_seconds_sum %.6f\n"
        "millsim_diagnosis_report_seconds_count %llu\n",
        atomic_load_explicit(&m_reports_computing, memory_order_relaxed),
        (double)LOAD(m_report_us) / 1e6, LOAD(m_report_count));
    strbuf_puts(&sb, "# HELP millsim_jobs Jobs in the database, by state.\n"
                     "# TYPE millsim_jobs gauge\n");
    for (size_t i = 0; i < nstates; i++)
        strbuf_printf(&sb, "millsim_jobs{state=\"%s\"} %lld\n", state_names[i],
                      (long long)jobs_by_state[i]);
    strbuf_printf(&sb,
                  "# HELP millsim_queue_depth Jobs waiting for a worker.\n"
                  "# TYPE millsim_queue_depth gauge\n"
                  "millsim_queue_depth %lld\n"
                  "# HELP millsim_workers Worker threads, busy and total.\n"
                  "# TYPE millsim_workers gauge\n"
                  "millsim_workers{status=\"busy\"} %d\n"
                  "millsim_workers{status=\"total\"} %d\n",
                  nstates > 0 ? (long long)jobs_by_state[0] : 0LL, workers_busy,
                  workers_total);
    strbuf_printf(&sb,
                  "# HELP millsim_jobs_completed_total Jobs ended by this "
                  "process, by result.\n"
                  "# TYPE millsim_jobs_completed_total counter\n"
                  "millsim_jobs_completed_total{result=\"done\"} %llu\n"
                  "millsim_jobs_completed_total{result=\"failed\"} %llu\n"
                  "millsim_jobs_completed_total{result=\"cancelled\"} %llu\n"
                  "# HELP millsim_job_duration_seconds Wall time of ended "
                  "jobs.\n"
                  "# TYPE millsim_job_duration_seconds summary\n"
                  "millsim_job_duration_seconds_sum %.6f\n"
                  "millsim_job_duration_seconds_count %llu\n"
                  "# HELP millsim_particle_steps_total Particle-steps "
                  "simulated by finished jobs (steps x media).\n"
                  "# TYPE millsim_particle_steps_total counter\n"
                  "millsim_particle_steps_total %llu\n"
                  "# HELP millsim_jobs_recovered_total Running jobs put "
                  "back in the queue at start-up.\n"
                  "# TYPE millsim_jobs_recovered_total counter\n"
                  "millsim_jobs_recovered_total %llu\n"
                  "# HELP millsim_job_store_retries_total Writes of a job's "
                  "outcome that failed (busy, full or failing database) and "
                  "were retried.\n"
                  "# TYPE millsim_job_store_retries_total counter\n"
                  "millsim_job_store_retries_total %llu\n"
                  "# HELP millsim_build_info Version of the daemon.\n"
                  "# TYPE millsim_build_info gauge\n"
                  "millsim_build_info{version=\"%s\"} 1\n"
                  "# HELP process_start_time_seconds Start time of the "
                  "process since the Unix epoch.\n"
                  "# TYPE process_start_time_seconds gauge\n"
                  "process_start_time_seconds %.3f\n",
                  LOAD(m_jobs_done), LOAD(m_jobs_failed),
                  LOAD(m_jobs_cancelled), (double)LOAD(m_job_us) / 1e6,
                  LOAD(m_job_count), LOAD(m_particle_steps), LOAD(m_recovered),
                  LOAD(m_store_retries), MS_VERSION, m_start_time);
    return strbuf_finish(&sb, out_len);
}
