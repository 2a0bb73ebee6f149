/*
 * embedded.h — files compiled into the binary by server/embed.cmake: the
 * numbered schema migrations (schema/NNNN_*.sql, in order) and
 * schema/openapi.json and the dashboard page (server/dashboard.html).
 * Static storage, NUL-terminated.
 */
#ifndef MS_EMBEDDED_H
#define MS_EMBEDDED_H

struct embed_migration {
    int version;      /* NNNN of the file name */
    const char *name; /* "0001_init.sql" */
    const char *sql;
    unsigned long len;
};

extern const struct embed_migration embed_migrations[]; /* {0} terminated */
extern const unsigned embed_migrations_count;
extern const char *const embed_openapi;
extern const unsigned long embed_openapi_len;
extern const char *const embed_dashboard; /* server/dashboard.html */
extern const unsigned long embed_dashboard_len;

#endif /* MS_EMBEDDED_H */
