# Physics validation and unit tests of the DEM core (label: core).
foreach(t test_contact test_energy test_spec test_mill test_paths test_quality
          test_frames test_surface test_collisions test_simd test_threads)
  if(EXISTS ${CMAKE_CURRENT_SOURCE_DIR}/${t}.c)
    add_executable(${t} ${t}.c)
    # The physics tests drive the engine itself (dem.h, place.h, mill.h),
    # which is private to the core.
    target_include_directories(${t} PRIVATE ${MS_CORE_PRIVATE_INCLUDES})
    target_link_libraries(${t} PRIVATE millsim_core ms_check)
    add_test(NAME core.${t} COMMAND ${t})
    set_tests_properties(core.${t} PROPERTIES LABELS core TIMEOUT 600)
  endif()
endforeach()
# The mesh tests read meshes through millsim_io (docs/meshes.md).
foreach(t test_mesh test_mesh_dem test_mesh_near test_prepare test_mesh_refine
          test_mesh_prim test_mesh_grid)
  if(EXISTS ${CMAKE_CURRENT_SOURCE_DIR}/${t}.c)
    add_executable(${t} ${t}.c)
    target_include_directories(${t} PRIVATE ${MS_CORE_PRIVATE_INCLUDES})
    target_link_libraries(${t} PRIVATE millsim_io millsim_core ms_check)
    add_test(NAME core.${t} COMMAND ${t})
    set_tests_properties(core.${t} PROPERTIES LABELS core TIMEOUT 600)
  endif()
endforeach()
# test_mesh_refine checks the shared corner normals on the bench's evenly
# tessellated jar (cli/bench_mesh.c), the kind of mesh they are for.
target_sources(test_mesh_refine PRIVATE ${PROJECT_SOURCE_DIR}/cli/bench_mesh.c)
target_include_directories(test_mesh_refine PRIVATE ${PROJECT_SOURCE_DIR}/cli)
set_tests_properties(core.test_mesh_dem PROPERTIES RUN_SERIAL TRUE)
# Refined mesh jars against the analytic ones (docs/meshes.md#refinement):
# ~2 CPU-minutes in Release, so not in the sanitizer builds (3x slower;
# the contact code runs there in core.test_mesh_refine and test_mesh_dem).
if(NOT MS_SANITIZE)
  add_executable(test_mesh_converge test_mesh_converge.c)
  target_include_directories(test_mesh_converge PRIVATE
                             ${MS_CORE_PRIVATE_INCLUDES})
  target_link_libraries(test_mesh_converge PRIVATE millsim_io millsim_core
                                                   ms_check)
  add_test(NAME core.test_mesh_converge COMMAND test_mesh_converge)
  set_tests_properties(core.test_mesh_converge PROPERTIES LABELS core
                       TIMEOUT 900 RUN_SERIAL TRUE)
endif()
# test_mill runs the force loop on two threads: sharing a core with another
# test turns every barrier into a wait for a time slice.
set_tests_properties(core.test_mill core.test_paths core.test_frames
                     core.test_collisions core.test_simd
                     PROPERTIES RUN_SERIAL TRUE)
# The AVX2 pair law against the scalar one, bit for bit; 77: no AVX2 here.
set_tests_properties(core.test_simd PROPERTIES SKIP_RETURN_CODE 77)
# The physics tests on both paths of the pair law (docs/validation.md):
# without MILLSIM_SIMD they run the default, auto, which is AVX2 where the
# CPU has it (scalar elsewhere, which test_simd reports as skipped); the
# .scalar copies force the scalar path (test_threads: the team's blocks
# bit for bit on it too). test_mesh_dem has no copy: the mesh
# walls are not vectorised, and test_simd holds the pair law bit for bit.
foreach(t test_contact test_energy test_paths test_collisions test_threads)
  add_test(NAME core.${t}.scalar COMMAND ${t})
  set_tests_properties(core.${t}.scalar PROPERTIES LABELS "core;simd"
                       TIMEOUT 600 ENVIRONMENT MILLSIM_SIMD=scalar)
endforeach()
set_tests_properties(core.test_paths.scalar core.test_collisions.scalar
                     PROPERTIES RUN_SERIAL TRUE)
# The worker team's barriers and spans under ThreadSanitizer (scripts/
# test.sh's TSan stage, ctest -L tsan): 9 s on each path there. A race in
# dem_team_sync was found this way that no server test reached.
if(MS_SANITIZE MATCHES "thread")
  set_property(TEST core.test_threads core.test_threads.scalar
               APPEND PROPERTY LABELS tsan)
  set_tests_properties(core.test_threads core.test_threads.scalar PROPERTIES
                       ENVIRONMENT "TSAN_OPTIONS=halt_on_error=1 second_deadlock_stack=1")
endif()
