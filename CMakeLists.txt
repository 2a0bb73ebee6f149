cmake_minimum_required(VERSION 3.18)
project(millsim VERSION 0.1.0 LANGUAGES C)

# One build for everything: the DEM core (static library, no HTTP/SQL/JSON),
# the `millsim` command, the `millsimd` daemon and the tests.

set(CMAKE_C_STANDARD 11)
set(CMAKE_C_STANDARD_REQUIRED ON)
set(CMAKE_C_EXTENSIONS OFF)
set(CMAKE_EXPORT_COMPILE_COMMANDS ON)
if(NOT CMAKE_BUILD_TYPE)
  set(CMAKE_BUILD_TYPE Release CACHE STRING "Build type" FORCE)
endif()

option(MS_WERROR "Treat warnings as errors" ON)
set(MS_SANITIZE "" CACHE STRING "Sanitizers, e.g. address,undefined")
# libFuzzer targets (tests/fuzz): clang, every library instrumented for
# coverage and built with ASan + UBSan. Build only what they need:
#   cmake -S . -B build-fuzz -DCMAKE_C_COMPILER=clang -DMS_FUZZ=ON
#         && cmake --build build-fuzz --target fuzz_targets
option(MS_FUZZ "Build the libFuzzer targets (needs clang)" OFF)

add_compile_definitions(_POSIX_C_SOURCE=200809L)
# -Wmissing-prototypes: a non-static function is declared in its header
# (or made static); -Wstrict-prototypes: f(void), not f(); -Wformat=2: no
# format string built at run time; -Wvla: no stack arrays sized at run time.
add_compile_options(-Wall -Wextra -Wshadow -Wmissing-prototypes
                    -Wstrict-prototypes -Wformat=2 -Wvla)
if(MS_WERROR)
  add_compile_options(-Werror)
endif()
if(MS_SANITIZE)
  add_compile_options(-fsanitize=${MS_SANITIZE} -fno-omit-frame-pointer
                      -fno-sanitize-recover=all)
  add_link_options(-fsanitize=${MS_SANITIZE})
endif()
if(MS_FUZZ)
  if(NOT CMAKE_C_COMPILER_ID MATCHES "Clang")
    message(FATAL_ERROR "MS_FUZZ needs clang (-DCMAKE_C_COMPILER=clang)")
  endif()
  add_compile_options(-fsanitize=fuzzer-no-link,address,undefined
                      -fno-omit-frame-pointer -fno-sanitize-recover=all -g)
  add_link_options(-fsanitize=address,undefined)
endif()

find_package(Threads REQUIRED)
find_package(PkgConfig REQUIRED)

include(CTest)

# The sources a DEM result depends on: the DEM library (core/dem/) and its
# public headers (include/millsim/dem/); the models and the gap method
# never enter ms_run(). Their hash (scripts/dem_tag.cmake) names the DEM caches of
# the command (cli/runcache.c) and of the gap tests, so a build with
# changed physics never reads results of the old one.
file(GLOB MS_DEM_SOURCES CONFIGURE_DEPENDS
     ${PROJECT_SOURCE_DIR}/core/dem/*.c ${PROJECT_SOURCE_DIR}/core/dem/*.h
     ${PROJECT_SOURCE_DIR}/include/millsim/dem/*.h)
list(SORT MS_DEM_SOURCES)

add_subdirectory(util)
add_subdirectory(core)
add_subdirectory(codec)
add_subdirectory(io)
add_subdirectory(job)
add_subdirectory(server)
add_subdirectory(cli)
if(BUILD_TESTING)
  add_subdirectory(tests)
endif()

# `cmake --build build --target bench` prints the throughput figures.
add_custom_target(bench
  COMMAND millsim bench
  DEPENDS millsim
  USES_TERMINAL)
