pkg_check_modules(JANSSON REQUIRED IMPORTED_TARGET jansson)
pkg_check_modules(MHD REQUIRED IMPORTED_TARGET libmicrohttpd)
# GET /v1/jobs/{id}/frames.tar (api_frames_tar.c): Debian's libarchive
pkg_check_modules(LIBARCHIVE REQUIRED IMPORTED_TARGET libarchive)
find_package(SQLite3 REQUIRED)

# The schema migrations and the OpenAPI document are compiled in, so an
# installed millsimd needs no schema/ directory. A new schema/NNNN_*.sql
# is picked up at the next build (CONFIGURE_DEPENDS).
file(GLOB MS_MIGRATIONS CONFIGURE_DEPENDS
     ${PROJECT_SOURCE_DIR}/schema/[0-9][0-9][0-9][0-9]_*.sql)
list(SORT MS_MIGRATIONS)
set(MS_OPENAPI ${PROJECT_SOURCE_DIR}/schema/openapi.json)
set(MS_DASHBOARD ${CMAKE_CURRENT_SOURCE_DIR}/web/dashboard.html)
# The dashboard's plots are Debian's Chart.js (libjs-chart.js, installed by
# scripts/setup.sh), compiled in like the page: nothing is fetched at build
# time, and the browser loads nothing from outside the daemon.
find_file(MS_CHARTJS chart.min.js PATHS /usr/share/javascript/chart.js
          NO_DEFAULT_PATH)
if(NOT MS_CHARTJS)
  message(FATAL_ERROR "chart.min.js not found in /usr/share/javascript/"
          "chart.js: install Debian's libjs-chart.js (scripts/setup.sh)")
endif()
set(MS_ASSET_FILES ${CMAKE_CURRENT_SOURCE_DIR}/web/dashboard.js
    ${CMAKE_CURRENT_SOURCE_DIR}/web/dashboard_plot.js
    ${CMAKE_CURRENT_SOURCE_DIR}/web/dashboard_gap.js
    ${CMAKE_CURRENT_SOURCE_DIR}/web/dashboard_gap_size.js
    ${CMAKE_CURRENT_SOURCE_DIR}/web/dashboard_compare.js
    ${CMAKE_CURRENT_SOURCE_DIR}/web/dashboard_grind.js
    ${CMAKE_CURRENT_SOURCE_DIR}/web/dashboard.css
    ${CMAKE_CURRENT_SOURCE_DIR}/web/favicon.svg ${MS_CHARTJS})
set(MS_ASSETS "app.js=${CMAKE_CURRENT_SOURCE_DIR}/web/dashboard.js"
    "plot.js=${CMAKE_CURRENT_SOURCE_DIR}/web/dashboard_plot.js"
    "gap.js=${CMAKE_CURRENT_SOURCE_DIR}/web/dashboard_gap.js"
    "gapsize.js=${CMAKE_CURRENT_SOURCE_DIR}/web/dashboard_gap_size.js"
    "compare.js=${CMAKE_CURRENT_SOURCE_DIR}/web/dashboard_compare.js"
    "grind.js=${CMAKE_CURRENT_SOURCE_DIR}/web/dashboard_grind.js"
    "app.css=${CMAKE_CURRENT_SOURCE_DIR}/web/dashboard.css"
    "favicon.svg=${CMAKE_CURRENT_SOURCE_DIR}/web/favicon.svg"
    "chart.js=${MS_CHARTJS}")
set(MS_EMBEDDED_C ${CMAKE_CURRENT_BINARY_DIR}/embedded.c)
add_custom_command(
  OUTPUT ${MS_EMBEDDED_C}
  COMMAND ${CMAKE_COMMAND} -DOUT=${MS_EMBEDDED_C} -DOPENAPI=${MS_OPENAPI}
          -DDASHBOARD=${MS_DASHBOARD} "-DMIGRATIONS=${MS_MIGRATIONS}"
          "-DASSETS=${MS_ASSETS}"
          -P ${CMAKE_CURRENT_SOURCE_DIR}/web/embed.cmake
  DEPENDS ${MS_MIGRATIONS} ${MS_OPENAPI} ${MS_DASHBOARD} ${MS_ASSET_FILES}
          ${CMAKE_CURRENT_SOURCE_DIR}/web/embed.cmake
  COMMENT "Embedding schema migrations, openapi.json and the dashboard"
  VERBATIM)

# The daemon in layers, each a static library of its own folder whose
# headers only the layers above it see (PUBLIC include directory), so a
# header of a higher layer cannot even be included below it
# (docs/architecture.md#layers-and-link-targets; scripts/deps.sh checks
# the arrows):
#   web    the compiled-in assets: migrations, openapi.json, the dashboard
#   base   configuration, logging, metrics, small helpers
#   store  SQLite: every SQL statement of the daemon
#   exec   the executors (local workers, Slurm) and the job outputs they store
#   http   libmicrohttpd, the router, replies and request checks
#   api    the API modules and the request logic they share
# Every .c file of a folder belongs to its library: a new API module is a
# new file in api/ (plus one line in api/api.c), nothing here.
function(ms_server_layer name dir)
  file(GLOB srcs CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/${dir}/*.c)
  add_library(${name} STATIC ${srcs} ${ARGN})
  target_include_directories(${name} PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/${dir})
  target_compile_definitions(${name} PRIVATE _DEFAULT_SOURCE)
endfunction()

add_library(millsim_web STATIC ${MS_EMBEDDED_C})
target_include_directories(millsim_web PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/web)

ms_server_layer(millsim_srvbase base)
target_link_libraries(millsim_srvbase PUBLIC millsim_codec millsim_core
  millsim_util PkgConfig::JANSSON Threads::Threads)

ms_server_layer(millsim_store store)
target_link_libraries(millsim_store PUBLIC millsim_srvbase millsim_web
  SQLite::SQLite3)

ms_server_layer(millsim_exec exec)
target_link_libraries(millsim_exec PUBLIC millsim_store millsim_job
  millsim_io millsim_codec millsim_core)

ms_server_layer(millsim_http http)
target_link_libraries(millsim_http PUBLIC millsim_store PkgConfig::MHD)

ms_server_layer(millsim_api api)
target_link_libraries(millsim_api PUBLIC millsim_http millsim_exec
  millsim_store millsim_web PkgConfig::LIBARCHIVE)

# millsim_server: the whole daemon but main.c, so tests link it.
add_library(millsim_server INTERFACE)
target_link_libraries(millsim_server INTERFACE millsim_api millsim_http
  millsim_exec millsim_store millsim_srvbase millsim_web)

add_executable(millsimd main.c)
target_link_libraries(millsimd PRIVATE millsim_server)
install(TARGETS millsimd RUNTIME DESTINATION bin)
