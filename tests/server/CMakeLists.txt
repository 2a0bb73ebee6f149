# Server tests: a C unit test of the store, and live-daemon tests in python3
# (stdlib only) that start millsimd on 127.0.0.1 with port 0.
add_executable(test_server_store test_store.c)
target_link_libraries(test_server_store PRIVATE millsim_server ms_check)
add_test(NAME server_store COMMAND test_server_store)
# The Slurm executor's parts that need no cluster (issue 13).
add_executable(test_server_slurm_unit test_slurm_unit.c)
target_link_libraries(test_server_slurm_unit PRIVATE millsim_server ms_check)
add_test(NAME server_slurm_unit COMMAND test_server_slurm_unit)
add_executable(test_server_job_retry test_job_retry.c)
target_link_libraries(test_server_job_retry PRIVATE millsim_exec ms_check)
add_test(NAME server_job_retry COMMAND test_server_job_retry)
# The per-address connection cap, exact under concurrent accepts.
add_executable(test_server_conn_limit test_conn_limit.c)
target_link_libraries(test_server_conn_limit PRIVATE millsim_http ms_check)
add_test(NAME server_conn_limit COMMAND test_server_conn_limit)

find_program(MS_PYTHON3 NAMES python3 PATHS /usr/bin NO_DEFAULT_PATH)
if(NOT MS_PYTHON3)
  find_program(MS_PYTHON3 NAMES python3)
endif()

set(MS_SERVER_TESTS server_store server_slurm_unit server_job_retry
    server_conn_limit)
if(MS_PYTHON3)
  foreach(t api bad_requests crash concurrency models gap busy diagnoses
            dashboard_api lock cost diskfull_writes edges threads cancel plans
            migrate harden backup quotas mesh_jobs outputs mesh_upload
            mesh_transfer gap_size gap_report sim_threads)
    add_test(NAME server_${t}
             COMMAND ${MS_PYTHON3} ${CMAKE_CURRENT_SOURCE_DIR}/test_${t}.py
                     $<TARGET_FILE:millsimd>)
    list(APPEND MS_SERVER_TESTS server_${t})
  endforeach()
  # The same job through the command and the daemon: the same JSON text.
  if(TARGET millsim)
    add_test(NAME server_doors
             COMMAND ${MS_PYTHON3} ${CMAKE_CURRENT_SOURCE_DIR}/test_doors.py
                     $<TARGET_FILE:millsimd> $<TARGET_FILE:millsim>)
    set_tests_properties(server_doors PROPERTIES TIMEOUT 120)
    list(APPEND MS_SERVER_TESTS server_doors)
    # Warnings that travel to fits, transfers, diagnoses and plans, through
    # both doors; predict and transfer answer with the built-in model unless
    # one is named (issue 20 parts 3 and 4).
    add_test(NAME server_warnings
             COMMAND ${MS_PYTHON3} ${CMAKE_CURRENT_SOURCE_DIR}/test_warnings.py
                     $<TARGET_FILE:millsimd> $<TARGET_FILE:millsim>)
    set_tests_properties(server_warnings PROPERTIES TIMEOUT 240)
    list(APPEND MS_SERVER_TESTS server_warnings)
    # Frames through the daemon: stored, served, equal to the command's.
    add_test(NAME server_frames
             COMMAND ${MS_PYTHON3} ${CMAKE_CURRENT_SOURCE_DIR}/test_frames_http.py
                     $<TARGET_FILE:millsimd> $<TARGET_FILE:millsim>)
    set_tests_properties(server_frames PROPERTIES TIMEOUT 180)
    list(APPEND MS_SERVER_TESTS server_frames)
    # The collision log through the daemon: stored, streamed, equal to the
    # command's, adding up to the result, deleted with its job.
    add_test(NAME server_collisions
             COMMAND ${MS_PYTHON3} ${CMAKE_CURRENT_SOURCE_DIR}/test_collisions_http.py
                     $<TARGET_FILE:millsimd> $<TARGET_FILE:millsim>)
    set_tests_properties(server_collisions PROPERTIES TIMEOUT 180)
    list(APPEND MS_SERVER_TESTS server_collisions)
    # Chamber meshes: stored by SHA-256, summarised, run, equal to the
    # command's run on the file (docs/meshes.md#the-service).
    add_test(NAME server_meshes
             COMMAND ${MS_PYTHON3} ${CMAKE_CURRENT_SOURCE_DIR}/test_meshes.py
                     $<TARGET_FILE:millsimd> $<TARGET_FILE:millsim>)
    set_tests_properties(server_meshes PROPERTIES TIMEOUT 180)
    list(APPEND MS_SERVER_TESTS server_meshes)
  endif()
  # A full disk while a job runs (issue 10, defect 2): mounts a tmpfs, so
  # it needs root; elsewhere it exits 77 and is shown as skipped.
  add_test(NAME server_diskfull
           COMMAND ${MS_PYTHON3} ${CMAKE_CURRENT_SOURCE_DIR}/test_diskfull.py
                   $<TARGET_FILE:millsimd>)
  set_tests_properties(server_diskfull PROPERTIES TIMEOUT 120
                       SKIP_RETURN_CODE 77)
  list(APPEND MS_SERVER_TESTS server_diskfull)
  # clients/python/millsim_client.py (issues 14, 20): its retries on a fake
  # server, and every call against a daemon with --token-file (a few short
  # jobs and a three-point sweep).
  add_test(NAME server_client
           COMMAND ${MS_PYTHON3} ${CMAKE_CURRENT_SOURCE_DIR}/test_client.py
                   $<TARGET_FILE:millsimd>)
  set_tests_properties(server_client PROPERTIES TIMEOUT 120)
  list(APPEND MS_SERVER_TESTS server_client)
  # `pip install clients/python` in a fresh venv, offline (issue 20).
  add_test(NAME server_client_pip
           COMMAND ${MS_PYTHON3} ${CMAKE_CURRENT_SOURCE_DIR}/test_client_pip.py
                   ${PROJECT_SOURCE_DIR}/clients/python
                   ${CMAKE_CURRENT_BINARY_DIR}/client_pip)
  set_tests_properties(server_client_pip PROPERTIES TIMEOUT 180
                       SKIP_RETURN_CODE 77)
  list(APPEND MS_SERVER_TESTS server_client_pip)
  # The docs match the daemon (issue 20): --help and --routes against
  # docs/service.md and schema/openapi.json, and a live /healthz.
  add_test(NAME server_docs
           COMMAND ${MS_PYTHON3} ${CMAKE_CURRENT_SOURCE_DIR}/test_docs.py
                   $<TARGET_FILE:millsimd> ${PROJECT_SOURCE_DIR})
  list(APPEND MS_SERVER_TESTS server_docs)
  # clients/python/examples/gap_loop.py: diagnose, next measurements from
  # POST /v1/plans, measured by the virtual lab, diagnose again (84 short
  # DEM runs, 31 s on two cores); Release builds only.
  if(TARGET millsim AND NOT MS_SANITIZE)
    add_test(NAME server_examples
             COMMAND ${MS_PYTHON3} ${CMAKE_CURRENT_SOURCE_DIR}/test_examples.py
                     $<TARGET_FILE:millsimd> $<TARGET_FILE:millsim>
                     ${CMAKE_CURRENT_BINARY_DIR}/examples)
    set_tests_properties(server_examples PROPERTIES TIMEOUT 900)
    list(APPEND MS_SERVER_TESTS server_examples)
    # clients/python/examples/target_se.py: a sweep per mill (16 short
    # jobs), fits, a transfer per mill confirmed by one DEM job (~20 s).
    add_test(NAME server_example_target_se
             COMMAND ${MS_PYTHON3}
                     ${CMAKE_CURRENT_SOURCE_DIR}/test_example_target_se.py
                     $<TARGET_FILE:millsimd>)
    set_tests_properties(server_example_target_se PROPERTIES TIMEOUT 300)
    list(APPEND MS_SERVER_TESTS server_example_target_se)
  endif()
  set_tests_properties(server_api server_crash PROPERTIES TIMEOUT 150)
  # Issue 10's regressions. server_diskfull_writes (new writes refused
  # while the disk is full, then recovery) mounts a tmpfs: as root only,
  # else it exits 77 and CTest reports it skipped (CI runs as root).
  set_tests_properties(server_lock server_cost server_diskfull_writes
                       server_harden server_backup
                       PROPERTIES TIMEOUT 120)
  # server_edges waits up to 180 s for 2,000 flooded connections to settle
  # (the clients' SYN retries run to 127 s): a liveness bound.
  set_tests_properties(server_edges PROPERTIES TIMEOUT 400)
  set_tests_properties(server_diskfull_writes PROPERTIES SKIP_RETURN_CODE 77)
  set_tests_properties(server_threads PROPERTIES TIMEOUT 300)
  set_tests_properties(server_cancel PROPERTIES TIMEOUT 300)
  # The soak (60 s of mixed load, a kill -9 and a restart) is a benchmark
  # of the plain build: under a sanitizer its DEM jobs outlast the drain.
  if(NOT MS_SANITIZE)
    set(MS_SOAK_SECONDS 60)
    add_test(NAME server_soak
             COMMAND ${MS_PYTHON3} ${CMAKE_CURRENT_SOURCE_DIR}/test_soak.py
                     $<TARGET_FILE:millsimd> ${MS_SOAK_SECONDS})
    set_tests_properties(server_soak PROPERTIES TIMEOUT 600)
    list(APPEND MS_SERVER_TESTS server_soak)
  endif()
  set_tests_properties(server_bad_requests server_concurrency server_busy
                       server_dashboard_api PROPERTIES TIMEOUT 90)
  set_tests_properties(server_models server_diagnoses PROPERTIES TIMEOUT 180)
  set_tests_properties(server_gap PROPERTIES TIMEOUT 300)
  # Size distributions (issue 22): 4 short runs, then POST /v1/grinding.
  set_tests_properties(server_gap_size PROPERTIES TIMEOUT 300)
  # A report computed outside every transaction (issue 22's defect): nine
  # short runs, their kinetics, a 15 s report, two restarts.
  set_tests_properties(server_gap_report PROPERTIES TIMEOUT 400)
  # POST /v1/plans (issue 14): test_gap.py's set and lab, 18 short runs.
  set_tests_properties(server_plans PROPERTIES TIMEOUT 300)
  # The DEM is ~3x slower under sanitizers; the tests pick smaller work.
  if(MS_SANITIZE)
    set_tests_properties(server_api server_models server_gap server_plans
                         server_busy
                         server_diagnoses server_lock server_cost
                         server_diskfull server_diskfull_writes
                         server_edges server_threads server_cancel
                         server_mesh_upload
                         PROPERTIES ENVIRONMENT MS_SANITIZED=1)
  endif()
  # ThreadSanitizer runs the DEM ~10x slower still, and needs tsan.supp
  # (one false report, explained there).
  if(MS_SANITIZE MATCHES "thread")
    set_tests_properties(server_api server_crash server_concurrency
                         server_bad_requests server_models server_gap
                         server_busy server_diagnoses server_doors
                         server_dashboard_api
                         server_lock server_cost server_diskfull
                         server_diskfull_writes server_edges server_threads
                         server_outputs
                         PROPERTIES TIMEOUT 900 ENVIRONMENT
      "MS_SANITIZED=1;TSAN_OPTIONS=halt_on_error=1 second_deadlock_stack=1 suppressions=${CMAKE_CURRENT_SOURCE_DIR}/tsan.supp")
  endif()
endif()
set_tests_properties(${MS_SERVER_TESTS} PROPERTIES LABELS server)
# What scripts/test.sh's ThreadSanitizer stage runs (ctest -L tsan): the
# tests whose point is concurrency, with DEM jobs too short to dominate
# (the DEM under TSan is 10-30x slower) — the store's unit test,
# concurrent submissions, every thread at once with cancels and a
# shutdown, two daemons on one file, connection limits and pooled
# connections, the retention sweeper's thread beside the workers, the
# diagnosis report worker (settled after its jobs, recomputed at start,
# cancels; 14 s under TSan).
if(MS_PYTHON3 AND MS_SANITIZE MATCHES "thread")
  set_property(TEST server_store server_conn_limit server_concurrency
               server_threads server_lock server_edges server_outputs
               server_diagnoses
               APPEND PROPERTY LABELS tsan)
endif()
