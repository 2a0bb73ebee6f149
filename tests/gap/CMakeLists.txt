# Gap diagnosis (issue 5). test_gap_method: the method on a synthetic
# simulator, no DEM, seconds.
add_executable(test_gap_method test_gap_method.c)
target_include_directories(test_gap_method PRIVATE
  ${CMAKE_CURRENT_SOURCE_DIR} ${MS_CORE_PRIVATE_INCLUDES})
target_link_libraries(test_gap_method PRIVATE millsim_core ms_check)
add_test(NAME gap_method COMMAND test_gap_method)
set_tests_properties(gap_method PROPERTIES LABELS "gap;core" TIMEOUT 120)

# test_gap_compound: compound causes, next experiments, the noise floor and
# the planetary design on the synthetic simulator, no DEM, seconds.
add_executable(test_gap_compound test_gap_compound.c)
target_include_directories(test_gap_compound PRIVATE
  ${CMAKE_CURRENT_SOURCE_DIR} ${MS_CORE_PRIVATE_INCLUDES})
target_link_libraries(test_gap_compound PRIVATE millsim_core ms_check)
add_test(NAME gap_compound COMMAND test_gap_compound)
set_tests_properties(gap_compound PROPERTIES LABELS "gap;core" TIMEOUT 120)

# test_gap_size: size distributions (issue 22) on the synthetic simulator
# with a synthetic stressing-energy spectrum and core/grind's kinetics.
add_executable(test_gap_size test_gap_size.c)
target_include_directories(test_gap_size PRIVATE
  ${CMAKE_CURRENT_SOURCE_DIR} ${MS_CORE_PRIVATE_INCLUDES})
target_link_libraries(test_gap_size PRIVATE millsim_core ms_check)
# One ctest per mill, so the two run side by side: about 60 s of CPU each
# in Release (114 s both, 2026-12-23); TIMEOUT is a liveness bound for a
# sanitizer build on a loaded machine.
foreach(mill emax planetary)
  add_test(NAME gap_size_${mill} COMMAND test_gap_size ${mill})
  set_tests_properties(gap_size_${mill} PROPERTIES LABELS "gap;core"
                       TIMEOUT 900)
endforeach()

# test_gap_json: the JSON of issue 14 (options, report, next experiments).
add_executable(test_gap_json test_gap_json.c)
target_include_directories(test_gap_json PRIVATE
  ${CMAKE_CURRENT_SOURCE_DIR} ${MS_CORE_PRIVATE_INCLUDES})
target_link_libraries(test_gap_json PRIVATE millsim_codec millsim_core
                      ms_check)
add_test(NAME gap_json COMMAND test_gap_json)
set_tests_properties(gap_json PROPERTIES LABELS "gap;codec" TIMEOUT 60)

# test_gap_dem: virtual-lab sets from the real DEM, one CTest per case.
# Two fixtures run every DEM job of every case once into two cache files
# in the build directory (shared realities and plans are run once; the
# jobs are split by estimated cost, so ctest -j2 keeps both cores busy);
# the cases only read them. Sanitizer builds (MS_SANITIZE, ~3x slower DEM)
# with a cache of their own get the reduced list (drive losses and noise
# alone).
# The cache files carry the hash of the sources a DEM result depends on
# (MS_DEM_SOURCES, top-level CMakeLists.txt; scripts/dem_tag.cmake), so a
# build with changed physics runs its DEM jobs afresh, while a change of
# the diagnosis' own code reuses them.
set(MS_GAP_TAG_H ${CMAKE_CURRENT_BINARY_DIR}/gap_cache_tag.h)
add_custom_command(
  OUTPUT ${MS_GAP_TAG_H}
  COMMAND ${CMAKE_COMMAND} -DOUT=${MS_GAP_TAG_H} -DNAME=GAP_CACHE_TAG
          "-DSOURCES=${MS_DEM_SOURCES}"
          -P ${PROJECT_SOURCE_DIR}/scripts/dem_tag.cmake
  DEPENDS ${MS_DEM_SOURCES} ${PROJECT_SOURCE_DIR}/scripts/dem_tag.cmake
  COMMENT "Hashing the DEM sources for the gap DEM cache"
  VERBATIM)
add_executable(test_gap_dem test_gap_dem.c ${MS_GAP_TAG_H})
target_include_directories(test_gap_dem PRIVATE ${MS_CORE_PRIVATE_INCLUDES}
                           ${CMAKE_CURRENT_BINARY_DIR})
target_link_libraries(test_gap_dem PRIVATE millsim_core ms_check)
# MS_GAP_SHARED_CACHE: read (and fill) another build's cache instead of
# this build's own. scripts/test.sh points the sanitizer build at the
# Release build's cache: the entries are keyed by the resolved spec and the
# files by the hash of the DEM sources, so both builds of one checkout
# share them, and the sanitizer build then runs every case's diagnosis
# (the code under test there) on DEM results it need not recompute 3x
# slower. The DEM itself runs under the sanitizers in the core, CLI and
# server tests.
set(MS_GAP_SHARED_CACHE "" CACHE PATH
    "prefix of another build's gap DEM cache files to share")
set(MS_GAP_CACHE ${CMAKE_CURRENT_BINARY_DIR}/gap_dem_cache)
if(MS_GAP_SHARED_CACHE)
  set(MS_GAP_CACHE ${MS_GAP_SHARED_CACHE})
endif()
set(MS_GAP_PARTS 2)
if(MS_SANITIZE AND NOT MS_GAP_SHARED_CACHE)
  set(MS_GAP_REDUCED reduced)
  # pair_drive_heat reads the same runs as drive_losses: no DEM of its own
  set(MS_GAP_CASES drive_losses noise_only pair_drive_heat)
else()
  set(MS_GAP_REDUCED "")
  # The Emax cases of issue 14 (pairs, the next-experiments loop) read the
  # runs of the single-effect cases (the same conditions, plans and
  # realities): no DEM of their own.
  set(MS_GAP_CASES drive_losses calorimetry_heat_loss coolant_pump_heat
      friction_mismatch powder_damping powder_damping_power_only noise_only
      pair_drive_heat pair_drive_pump pair_friction_heat
      pair_drive_damping_power_only next_damping_power_only)
  # The planetary cases (issue 14, part 3): 8 conditions, a lighter plan,
  # their own DEM runs (docs/gap.md#the-planetary-mill).
  list(APPEND MS_GAP_CASES planetary_drive_losses
       planetary_calorimetry_heat_loss planetary_coolant_pump_heat
       planetary_friction_mismatch planetary_powder_damping
       planetary_powder_damping_power_only planetary_noise_only)
endif()
math(EXPR MS_GAP_LAST "${MS_GAP_PARTS} - 1")
# TIMEOUT is a liveness bound, not a speed target: a part took over 900 s
# beside other DEM work on 2 cores.
foreach(part RANGE ${MS_GAP_LAST})
  add_test(NAME gap_dem_cache_${part}
           COMMAND test_gap_dem fill ${MS_GAP_CACHE} ${part} ${MS_GAP_PARTS}
                   ${MS_GAP_REDUCED})
  set_tests_properties(gap_dem_cache_${part} PROPERTIES
                       FIXTURES_SETUP gap_dem LABELS "gap;dem" TIMEOUT 2400)
endforeach()
foreach(c ${MS_GAP_CASES})
  add_test(NAME gap_dem_${c} COMMAND test_gap_dem check ${MS_GAP_CACHE} ${c}
                                     ${MS_GAP_REDUCED})
  set_tests_properties(gap_dem_${c} PROPERTIES FIXTURES_REQUIRED gap_dem
                       LABELS "gap;dem" TIMEOUT 120)
endforeach()

# Malformed sets through the command: the message names the field. (The
# exit status is 2; PASS_REGULAR_EXPRESSION checks the text.)
function(ms_gap_cli_bad name regex)
  add_test(NAME gap_cli_${name}
           COMMAND millsim diagnose ${CMAKE_CURRENT_SOURCE_DIR}/data/${name}.json)
  set_tests_properties(gap_cli_${name} PROPERTIES LABELS "gap;cli"
                       PASS_REGULAR_EXPRESSION "${regex}")
endfunction()
# The commands end to end: virtual-lab, then diagnose (JSON and report).
# 40 s of DEM with short windows; Release builds only.
if(TARGET millsim AND NOT MS_SANITIZE)
  add_test(NAME gap_cli_end_to_end
           COMMAND sh ${CMAKE_CURRENT_SOURCE_DIR}/test_cli_e2e.sh
                   $<TARGET_FILE:millsim> ${CMAKE_CURRENT_BINARY_DIR}/e2e)
  # The command's run cache goes to the build tree, not the user's home.
  # TIMEOUT is a liveness bound: ~190 s alone on 2 cores, 813 s measured
  # beside other DEM work.
  set_tests_properties(gap_cli_end_to_end PROPERTIES LABELS "gap;cli"
                       TIMEOUT 1200 ENVIRONMENT
                       "XDG_CACHE_HOME=${CMAKE_CURRENT_BINARY_DIR}/e2e-cache")
endif()
# Size distributions through the commands (issue 22): millsim grind makes
# the lab's data, millsim diagnose names a hidden sizing offset. 20 short
# DEM runs (~20 s on a loaded machine), the grind runs read from the cache.
if(TARGET millsim AND NOT MS_SANITIZE)
  add_test(NAME gap_cli_size
           COMMAND sh ${CMAKE_CURRENT_SOURCE_DIR}/test_cli_size.sh
                   $<TARGET_FILE:millsim> ${CMAKE_CURRENT_BINARY_DIR}/size)
  set_tests_properties(gap_cli_size PROPERTIES LABELS "gap;cli" TIMEOUT 600
                       ENVIRONMENT
                       "XDG_CACHE_HOME=${CMAKE_CURRENT_BINARY_DIR}/size-cache")
endif()
# The virtual lab's size options and the robustness case through the
# commands (issue 22): five four-condition sets, 0.1 s windows; the
# diagnosis' 20 runs are shared through the run cache.
if(TARGET millsim AND NOT MS_SANITIZE)
  add_test(NAME gap_cli_vlab_size
           COMMAND sh ${CMAKE_CURRENT_SOURCE_DIR}/test_cli_vlab_size.sh
                   $<TARGET_FILE:millsim> ${CMAKE_CURRENT_BINARY_DIR}/vlab-size)
  set_tests_properties(gap_cli_vlab_size PROPERTIES LABELS "gap;cli"
                       TIMEOUT 600 ENVIRONMENT
                       "XDG_CACHE_HOME=${CMAKE_CURRENT_BINARY_DIR}/vlab-size-cache")
endif()
# Every size effect of issue 22 through both doors on the real DEM:
# millsim virtual-lab makes the sets, millsim diagnose and POST
# /v1/diagnoses of a live daemon diagnose each (tests/gap/test_size_doors.py,
# docs/gap.md#size-effects-through-both-doors). One ctest per mill; the
# compound set's window floors and the planetary cushioning fit cost the
# most. Release builds only.
find_program(MS_GAP_PYTHON3 NAMES python3 PATHS /usr/bin NO_DEFAULT_PATH)
if(TARGET millsim AND TARGET millsimd AND MS_GAP_PYTHON3 AND NOT MS_SANITIZE)
  foreach(mill emax planetary)
    add_test(NAME gap_size_doors_${mill}
             COMMAND ${MS_GAP_PYTHON3}
                     ${CMAKE_CURRENT_SOURCE_DIR}/test_size_doors.py
                     $<TARGET_FILE:millsimd> $<TARGET_FILE:millsim> ${mill}
                     ${CMAKE_CURRENT_BINARY_DIR}/size-doors-${mill})
    # TIMEOUT is a liveness bound (about 10 min measured beside other work).
    set_tests_properties(gap_size_doors_${mill} PROPERTIES
                         LABELS "gap;cli;server" TIMEOUT 1800)
  endforeach()
endif()
# Issue 14 through the commands: two hidden effects named, the cache
# (a warm cache gives the report byte for byte, cached results equal
# serial runs, a killed run leaves whole entries) and the next experiments
# measured by the virtual lab. It reads the cache gap_cli_end_to_end fills
# (same conditions, windows and seeds): a few seconds of DEM of its own.
if(TARGET millsim AND NOT MS_SANITIZE)
  add_test(NAME gap_cli_compound
           COMMAND sh ${CMAKE_CURRENT_SOURCE_DIR}/test_cli_compound.sh
                   $<TARGET_FILE:millsim> ${CMAKE_CURRENT_BINARY_DIR}/compound
                   ${CMAKE_CURRENT_BINARY_DIR}/e2e-cache/millsim)
  set_tests_properties(gap_cli_compound PROPERTIES LABELS "gap;cli"
                       TIMEOUT 600 DEPENDS gap_cli_end_to_end)
endif()
if(TARGET millsim)
  add_test(NAME gap_cli_bad_replicates
           COMMAND millsim diagnose ${CMAKE_CURRENT_SOURCE_DIR}/data/bad_sigma.json
                   --replicates 2,0)
  set_tests_properties(gap_cli_bad_replicates PROPERTIES LABELS "gap;cli"
                       PASS_REGULAR_EXPRESSION
                       "--replicates: expected 1 to 3 comma-separated integers")
  add_test(NAME gap_cli_bad_floors
           COMMAND millsim virtual-lab --effect drive_losses --seed 1
                   --out x.json --truth y.json --floors 5,48)
  set_tests_properties(gap_cli_bad_floors PROPERTIES LABELS "gap;cli"
                       PASS_REGULAR_EXPRESSION
                       "--floors: expected WARMUP_REV,MEDIA_S,MEASURE_REV")
  add_test(NAME gap_cli_bad_effects
           COMMAND millsim virtual-lab --effect drive_losses,drive_losses
                   --seed 1 --out x.json --truth y.json)
  set_tests_properties(gap_cli_bad_effects PROPERTIES LABELS "gap;cli"
                       PASS_REGULAR_EXPRESSION "drive_losses given twice")
  add_test(NAME gap_cli_bad_params
           COMMAND millsim virtual-lab --effect drive_losses,coolant_pump_heat
                   --params h_w_per_k=3 --seed 1 --out x.json --truth y.json)
  set_tests_properties(gap_cli_bad_params PROPERTIES LABELS "gap;cli"
                       PASS_REGULAR_EXPRESSION
                       "no effect given has a parameter 'h_w_per_k'")
  add_test(NAME gap_cli_bad_next
           COMMAND millsim diagnose ${CMAKE_CURRENT_SOURCE_DIR}/data/bad_sigma.json
                   --next 40)
  set_tests_properties(gap_cli_bad_next PROPERTIES LABELS "gap;cli"
                       PASS_REGULAR_EXPRESSION "--next: expected BUDGET")
  ms_gap_cli_bad(bad_sigma "measurements\\[0\\]\\.sigma: must be a number > 0")
  ms_gap_cli_bad(bad_conditions
                 "measurements\\[0\\]\\.conditions\\.contact\\.restitution")
  ms_gap_cli_bad(bad_series "measurements\\[0\\]\\.series\\.t_s\\[2\\]: expected")
  ms_gap_cli_bad(bad_observable
                 "measurements\\[0\\]\\.observable: expected one of")
  # Size observables (issue 22): the field named through the command.
  ms_gap_cli_bad(bad_psd "measurements\\[0\\]\\.passing: has 2 entries")
  ms_gap_cli_bad(bad_x50
                 "measurements\\[0\\]\\.observable: x50_um needs the set's powder")
endif()

# core/gap/stats.c (chi-square survival, incomplete gamma, weighted least
# squares) against tabulated values and closed forms.
add_executable(test_stats test_stats.c)
target_include_directories(test_stats PRIVATE ${MS_CORE_PRIVATE_INCLUDES})
target_link_libraries(test_stats PRIVATE millsim_core ms_check)
add_test(NAME gap_stats COMMAND test_stats)
set_tests_properties(gap_stats PROPERTIES LABELS "gap;core" TIMEOUT 60)

# core/gap/gap_white.c (the DEM's mode per condition whitened, issue 22)
# against a direct solve of D + u u^T; milliseconds.
add_executable(test_gap_white test_gap_white.c)
target_include_directories(test_gap_white PRIVATE ${MS_CORE_PRIVATE_INCLUDES})
target_link_libraries(test_gap_white PRIVATE millsim_core ms_check)
add_test(NAME gap_stats_white COMMAND test_gap_white)
set_tests_properties(gap_stats_white PROPERTIES LABELS "gap;core" TIMEOUT 60)
