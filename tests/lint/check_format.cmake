# cmake -DCLANG_FORMAT=... -DROOT=... -P check_format.cmake
file(GLOB_RECURSE files RELATIVE ${ROOT}
     ${ROOT}/core/*.c ${ROOT}/core/*.h ${ROOT}/server/*.c ${ROOT}/server/*.h
     ${ROOT}/cli/*.c ${ROOT}/cli/*.h ${ROOT}/tests/*.c ${ROOT}/tests/*.h)
set(bad "")
foreach(f ${files})
  if(IS_SYMLINK ${ROOT}/${f})
    continue()
  endif()
  execute_process(COMMAND ${CLANG_FORMAT} --dry-run --Werror ${ROOT}/${f}
                  RESULT_VARIABLE rc OUTPUT_QUIET ERROR_QUIET)
  if(NOT rc EQUAL 0)
    list(APPEND bad ${f})
  endif()
endforeach()
if(bad)
  string(REPLACE ";" "\n  " list "${bad}")
  message(FATAL_ERROR "not clang-formatted (run clang-format -i):\n  ${list}")
endif()
list(LENGTH files n)
message(STATUS "${n} files formatted")
