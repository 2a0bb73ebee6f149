#!/usr/bin/env bash
# Quick start, command 2 (and what CI runs through .ci/run): set up, build
# and run the whole test suite twice — a Release build, then a build under
# AddressSanitizer + UndefinedBehaviorSanitizer (leak checking on) — with
# the dashboard's browser tests and the Slurm executor's tests (a real
# cluster) once, between; then the libFuzzer targets and the threaded
# server tests under ThreadSanitizer, each in a build of its own.
set -euo pipefail
cd "$(dirname "$0")/.."
JOBS=${MS_JOBS:-$(nproc)}

echo "== frames: the VTK reader check must run, not skip (python3-vtk9)" >&2
export MS_REQUIRE_VTK=1

echo "== Release build and tests" >&2
# --test: the packages only the tests need (browser, Slurm, clang, VTK,
# Node); then Redocly's CLI for lint.openapi into the cache dir.
BUILD_DIR=build scripts/setup.sh --test
scripts/openapi_lint.sh --install
ctest --test-dir build --output-on-failure -j "$JOBS" -LE "browser|slurm"

echo "== Browser tests of the dashboard (Release)" >&2
# One headless Chromium against a live daemon, alone on the machine: about
# a minute and a half. The test starts and stops its daemon and browser.
ctest --test-dir build --output-on-failure -L browser
echo "== Slurm executor on a private single-node cluster (tests/slurm)" >&2
# Each test starts its own munged, slurmctld and slurmd on 127.0.0.1 and
# stops them by PID. MS_REQUIRE_SLURM=1: a cluster that cannot start is a
# failure here, never a skip.
MS_REQUIRE_SLURM=1 ctest --test-dir build --output-on-failure -L slurm

echo "== ASan + UBSan build and tests" >&2
# The gap DEM cases read the Release build's DEM cache (docs/gap.md): the
# diagnosis runs under the sanitizers on every case without a second,
# 3x slower DEM fill (22 min of this stage before).
BUILD_DIR=build-asan scripts/setup.sh --test -DCMAKE_BUILD_TYPE=RelWithDebInfo \
  -DMS_SANITIZE=address,undefined \
  -DMS_GAP_SHARED_CACHE="$PWD/build/tests/gap/gap_dem_cache"
export ASAN_OPTIONS=detect_leaks=1:abort_on_error=1:strict_string_checks=1
export UBSAN_OPTIONS=print_stacktrace=1:halt_on_error=1
export MS_SANITIZED=1
ctest --test-dir build-asan --output-on-failure -j "$JOBS" -LE "browser|slurm"

# Issue 10. Fuzzing: each libFuzzer target of tests/fuzz (clang, ASan +
# UBSan, leaks checked) for 60 s from its committed seed corpus; a crash,
# leak or timeout fails it and leaves the input in build-fuzz/tests/fuzz/.
# Only the fuzz targets are built with libFuzzer's instrumentation.
echo "== libFuzzer targets (60 s each)" >&2
cmake -S . -B build-fuzz -DCMAKE_BUILD_TYPE=RelWithDebInfo \
  -DCMAKE_C_COMPILER=clang-14 -DMS_FUZZ=ON \
  -DMS_FUZZ_SECONDS=60 >/dev/null
cmake --build build-fuzz -j "$JOBS" --target fuzz_targets
ctest --test-dir build-fuzz --output-on-failure -j "$JOBS" -L '^fuzz$'

# Issue 10. ThreadSanitizer: the daemon, the store's unit test and the DEM
# worker team's test built with -fsanitize=thread, and the tests labelled
# tsan (concurrency, every thread at once with cancels and a shutdown, two
# daemons on one file, connection limits, the diagnosis report worker, the
# team's barriers on both pair-law paths); any report fails. Budget: ~7 min
# on 2 cores.
echo "== ThreadSanitizer build and the threaded server tests" >&2
cmake -S . -B build-tsan -DCMAKE_BUILD_TYPE=RelWithDebInfo \
  -DMS_SANITIZE=thread >/dev/null
cmake --build build-tsan -j "$JOBS" --target millsimd test_server_store \
  test_server_conn_limit test_threads
ctest --test-dir build-tsan --output-on-failure -j "$JOBS" -L '^tsan$'
