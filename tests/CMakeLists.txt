# Each area owns one subdirectory; a subdirectory registers its own tests
# with add_test() and a LABELS property (core, cli, server, ...).
add_library(ms_check INTERFACE)
target_include_directories(ms_check INTERFACE ${CMAKE_CURRENT_SOURCE_DIR})
file(GLOB MS_TEST_DIRS LIST_DIRECTORIES true ${CMAKE_CURRENT_SOURCE_DIR}/*)
foreach(dir ${MS_TEST_DIRS})
  if(IS_DIRECTORY ${dir} AND EXISTS ${dir}/CMakeLists.txt)
    add_subdirectory(${dir})
  endif()
endforeach()
