/*
 * api.c — the registry of API modules (api.h). Each module is one
 * server/api/api_<name>.c that ends in a `const struct route_module
 * api_<name>` (see server/http/router.c for its shape); its X() line here
 * puts its routes in the table, in this order.
 */
#include "api.h"

/* The API modules, in the order their routes are tried. */
#define API_MODULES(X)                                                         \
    X(api_system)                                                              \
    X(api_jobs)                                                                \
    X(api_sweeps)                                                              \
    X(api_predict)                                                             \
    X(api_fits)                                                                \
    X(api_transfer)                                                            \
    X(api_frames)                                                              \
    X(api_frames_tar)                                                          \
    X(api_collisions)                                                          \
    X(api_meshes)                                                              \
    X(api_gap)                                                                 \
    X(api_plans)                                                               \
    X(api_grinding)                                                            \
    X(api_grinding_fits)                                                       \
    X(api_admin)                                                               \
    X(api_retention)

#define X(m) extern const struct route_module m;
API_MODULES(X)
#undef X

const struct route_module *const api_modules[] = {
#define X(m) &m,
    API_MODULES(X)
#undef X
};

const size_t api_module_count = sizeof api_modules / sizeof api_modules[0];
