# Slurm executor tests (issue 13): each starts a private single-node
# cluster on 127.0.0.1 (tests/slurm/cluster.sh: its own munged socket,
# ports checked free, state in a fresh directory) and stops it by PID.
# Where Slurm cannot start (not root, packages missing) they exit 77 and
# CTest shows them as skipped; MS_REQUIRE_SLURM=1 (scripts/test.sh) turns
# that into a failure. They run one at a time (the node has 2 CPUs) and
# only in scripts/test.sh's Slurm stage (label slurm; the other stages run
# ctest -LE slurm).
find_program(MS_PYTHON3_SLURM NAMES python3)
if(MS_PYTHON3_SLURM AND TARGET millsim)
  set(MS_SLURM_TESTS)
  foreach(t sweep crash cancel faults diskfull mesh)
    add_test(NAME slurm_${t}
             COMMAND ${MS_PYTHON3_SLURM}
                     ${CMAKE_CURRENT_SOURCE_DIR}/test_slurm_${t}.py
                     $<TARGET_FILE:millsimd> $<TARGET_FILE:millsim>)
    list(APPEND MS_SLURM_TESTS slurm_${t})
  endforeach()
  set_tests_properties(${MS_SLURM_TESTS} PROPERTIES
    LABELS slurm RUN_SERIAL TRUE SKIP_RETURN_CODE 77 TIMEOUT 300)
endif()
