/*
 * log.h — one line per event on stderr, either text or JSON lines
 * (--log-format). Each line is built in memory and written with a single
 * fwrite, so lines from different threads never interleave. Never log
 * tokens, Authorization headers or request bodies.
 *
 * Thread-safety: every function may be called from any thread after
 * log_init().
 */
#ifndef MS_LOG_H
#define MS_LOG_H

#include <stdarg.h>
#include <stdint.h>

enum log_level { LOG_DEBUG = 0, LOG_INFO, LOG_WARN, LOG_ERROR };
enum log_format { LOG_FORMAT_TEXT = 0, LOG_FORMAT_JSON };

/* Configure once, before threads start. Defaults: text, info. */
void log_init(enum log_format format, enum log_level min_level);

/* A free-form event: {"ts","level","event","msg"}. */
void log_msg(enum log_level level, const char *event, const char *fmt, ...)
    __attribute__((format(printf, 3, 4)));
void log_vmsg(enum log_level level, const char *event, const char *fmt,
              va_list ap) __attribute__((format(printf, 3, 0)));

/* An event about a job: adds "job_id". */
void log_job(enum log_level level, const char *event, int64_t job_id,
             const char *fmt, ...) __attribute__((format(printf, 4, 5)));

/* The access log line of one request. */
void log_request(const char *request_id, const char *method, const char *route,
                 const char *path, unsigned status, double dur_ms);

#endif /* MS_LOG_H */
