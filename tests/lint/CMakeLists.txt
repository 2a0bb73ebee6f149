# Formatting is checked by the tool, not by reviewers: every C file of the
# project must be what clang-format makes of it (the committed .clang-format).
# The test is always registered: where clang-format is missing it fails and
# says so (scripts/setup.sh installs it), so a CI machine without it cannot
# pass the lint silently.
find_program(MS_CLANG_FORMAT NAMES clang-format)
if(NOT MS_CLANG_FORMAT)
  set(MS_CLANG_FORMAT MS_CLANG_FORMAT-NOTFOUND)
endif()
add_test(NAME lint.clang_format
         COMMAND ${CMAKE_COMMAND} -DCLANG_FORMAT=${MS_CLANG_FORMAT}
                 -DROOT=${PROJECT_SOURCE_DIR}
                 -P ${CMAKE_CURRENT_SOURCE_DIR}/check_format.cmake)
set_tests_properties(lint.clang_format PROPERTIES LABELS lint)

# The public API (include/millsim/) is self-contained: each header compiles
# alone and twice in one translation unit.
add_test(NAME lint.public_headers
         COMMAND ${CMAKE_COMMAND} -DCC=${CMAKE_C_COMPILER}
                 -DROOT=${PROJECT_SOURCE_DIR}
                 -DWORK=${CMAKE_CURRENT_BINARY_DIR}/headers
                 -P ${CMAKE_CURRENT_SOURCE_DIR}/check_headers.cmake)
set_tests_properties(lint.public_headers PROPERTIES LABELS lint)

# The layering of the link targets (scripts/deps.sh prints the graph):
# core links only libm/OpenMP, codec only core + jansson, and the CLI
# never links the server.
find_program(MS_BASH NAMES bash)
if(MS_BASH)
  add_test(NAME lint.deps
           COMMAND ${MS_BASH} ${PROJECT_SOURCE_DIR}/scripts/deps.sh)
  set_tests_properties(lint.deps PROPERTIES LABELS lint)
endif()

# schema/openapi.json passes Redocly's recommended lint with no error
# (issue 20); scripts/test.sh installs the tool into a cache dir, and
# without it the test is skipped, except under CI=true.
if(MS_BASH)
  add_test(NAME lint.openapi
           COMMAND ${MS_BASH} ${PROJECT_SOURCE_DIR}/scripts/openapi_lint.sh)
  set_tests_properties(lint.openapi PROPERTIES LABELS lint
                       SKIP_RETURN_CODE 77 TIMEOUT 120)
endif()

# The Quick start's first command installs no test tool (issue 20).
if(MS_BASH)
  add_test(NAME lint.start_packages
           COMMAND ${MS_BASH}
                   ${CMAKE_CURRENT_SOURCE_DIR}/check_start_packages.sh
                   ${PROJECT_SOURCE_DIR})
  set_tests_properties(lint.start_packages PROPERTIES LABELS lint)
endif()

# Citations stay inside the repository: every docs/<file>.md#<anchor> in a
# tracked file names an existing heading, Markdown links resolve, and no
# file cites notes that are not part of the repository (check_citations.py
# lists them).
find_program(MS_PYTHON3 NAMES python3 PATHS /usr/bin NO_DEFAULT_PATH)
if(NOT MS_PYTHON3)
  find_program(MS_PYTHON3 NAMES python3)
endif()
if(MS_PYTHON3)
  add_test(NAME lint.citations
           COMMAND ${MS_PYTHON3} ${CMAKE_CURRENT_SOURCE_DIR}/check_citations.py
                   ${PROJECT_SOURCE_DIR})
  set_tests_properties(lint.citations PROPERTIES LABELS lint)
endif()

# No file calls into a file that calls it back, and no file calls a layer
# above its own (issue 17): read from the object files of this build with
# nm (check_file_cycles.py names each cycle and each call up).
if(MS_PYTHON3)
  add_test(NAME lint.file_cycles
           COMMAND ${MS_PYTHON3} ${CMAKE_CURRENT_SOURCE_DIR}/check_file_cycles.py
                   ${CMAKE_BINARY_DIR} ${PROJECT_SOURCE_DIR})
  set_tests_properties(lint.file_cycles PROPERTIES LABELS lint)
endif()
