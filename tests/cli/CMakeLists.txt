# Tests of the codec (JSON <-> core structs) and of the `millsim` command.
add_executable(test_codec test_codec.c)
target_link_libraries(test_codec PRIVATE millsim_codec ms_check)
add_test(NAME cli_codec COMMAND test_codec)
set_tests_properties(cli_codec PROPERTIES LABELS "cli" TIMEOUT 60)

# json_same A B: the two result files are equal once "performance" is
# dropped (the determinism check; no python needed on the test machine).
add_executable(json_same json_same.c)
target_link_libraries(json_same PRIVATE millsim_codec)

if(TARGET millsim)
  add_test(NAME cli_args
    COMMAND sh ${CMAKE_CURRENT_SOURCE_DIR}/test_args.sh
            $<TARGET_FILE:millsim>)
  set_tests_properties(cli_args PROPERTIES LABELS "cli" TIMEOUT 120)

  add_test(NAME cli_determinism
    COMMAND sh ${CMAKE_CURRENT_SOURCE_DIR}/test_determinism.sh
            $<TARGET_FILE:millsim> $<TARGET_FILE:json_same>)
  set_tests_properties(cli_determinism PROPERTIES LABELS "cli" TIMEOUT 300)
endif()
