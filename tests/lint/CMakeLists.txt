# Formatting is checked by the tool, not by reviewers: every C file of the
# project must be what clang-format makes of it (the committed .clang-format).
find_program(MS_CLANG_FORMAT NAMES clang-format)
if(MS_CLANG_FORMAT)
  add_test(NAME lint.clang_format
           COMMAND ${CMAKE_COMMAND} -DCLANG_FORMAT=${MS_CLANG_FORMAT}
                   -DROOT=${PROJECT_SOURCE_DIR}
                   -P ${CMAKE_CURRENT_SOURCE_DIR}/check_format.cmake)
  set_tests_properties(lint.clang_format PROPERTIES LABELS lint)
endif()
