#!/bin/sh
# test_args.sh MILLSIM — every malformed `millsim` command line exits 2
# with exactly one line on stderr that names the field or flag; --help and
# --version exit 0. Usage errors are caught before any simulation starts,
# so this test is fast whatever the core costs.
set -u
ms=$1
tmp=$(mktemp -d "${TMPDIR:-/tmp}/ms_cli_args.XXXXXX") || exit 1
trap 'rm -rf "$tmp"' EXIT INT TERM
fails=0
base="--mill emax --speed 800 --media 10 --filling 0.3"

# expect_usage NAME NEEDLE ARGS...: status 2, one stderr line containing
# NEEDLE (fixed string), nothing on stdout.
expect_usage() {
    name=$1 needle=$2
    shift 2
    "$ms" "$@" >"$tmp/out" 2>"$tmp/err" </dev/null
    rc=$?
    lines=$(wc -l <"$tmp/err")
    if [ "$rc" -ne 2 ]; then
        echo "FAIL $name: exit $rc, want 2 ($*)"; fails=$((fails + 1))
    elif [ "$lines" -ne 1 ]; then
        echo "FAIL $name: $lines stderr lines, want 1:"; cat "$tmp/err"
        fails=$((fails + 1))
    elif ! grep -qF -- "$needle" "$tmp/err"; then
        echo "FAIL $name: stderr lacks '$needle':"; cat "$tmp/err"
        fails=$((fails + 1))
    elif [ -s "$tmp/out" ]; then
        echo "FAIL $name: wrote to stdout"; fails=$((fails + 1))
    else
        echo "ok   $name: $(cat "$tmp/err")"
    fi
}

expect_ok() {
    name=$1
    shift
    if "$ms" "$@" >"$tmp/out" 2>"$tmp/err" </dev/null && [ -s "$tmp/out" ]
    then
        echo "ok   $name"
    else
        echo "FAIL $name: exit $? ($*)"; cat "$tmp/err"; fails=$((fails + 1))
    fi
}

expect_ok help --help
expect_ok run-help run --help
expect_ok bench-help bench --help
expect_ok version --version

# shellcheck disable=SC2086 # $base is a word list on purpose
{
expect_usage no-command "missing command"
expect_usage unknown-command "frobnicate" frobnicate
expect_usage unknown-flag "--bogus" run $base --bogus
expect_usage unknown-flag-eq "--bogus" run $base --bogus=3
expect_usage stray-argument "stray" run $base stray
expect_usage missing-value "--filling" run --mill emax --speed 800 --media 10 --filling
expect_usage missing-value-flag "--speed" run --mill emax --speed --media 10 --filling 0.3
expect_usage speed-negative "speed_rpm" run --mill emax --speed -5 --media 10 --filling 0.3
expect_usage speed-zero "speed_rpm" run --mill emax --speed 0 --media 10 --filling 0.3
expect_usage speed-huge "speed_rpm" run --mill emax --speed 1e6 --media 10 --filling 0.3
expect_usage speed-abc "--speed" run --mill emax --speed abc --media 10 --filling 0.3
expect_usage speed-nan "--speed" run --mill emax --speed nan --media 10 --filling 0.3
expect_usage speed-inf "--speed" run --mill emax --speed inf --media 10 --filling 0.3
expect_usage filling-one "filling_ratio" run --mill emax --speed 800 --media 10 --filling 1.0
expect_usage filling-negative "filling_ratio" run --mill emax --speed 800 --media 10 --filling -0.1
expect_usage media-too-large "media_diameter_mm" run --mill emax --speed 800 --media 200 --filling 0.3
expect_usage media-larger-than-jar "media_diameter_mm" run --mill emax --speed 800 --media 60 --filling 0.3
expect_usage media-negative "media_diameter_mm" run --mill emax --speed 800 --media -1 --filling 0.3
expect_usage too-many-media "media_count" run --mill emax --speed 800 --media 10 --media-count 100000
expect_usage media-count-real "--media-count" run --mill emax --speed 800 --media 10 --media-count 4.5
expect_usage media-count-zero "media_count" run --mill emax --speed 800 --media 10 --media-count 0
expect_usage no-mill "mill" run --speed 800 --media 10 --filling 0.3
expect_usage unknown-mill "mill" run --mill rocket --speed 800 --media 10 --filling 0.3
expect_usage no-speed "speed_rpm" run --mill emax --media 10 --filling 0.3
expect_usage seed-negative "seed" run $base --seed -1
expect_usage seed-abc "--seed" run $base --seed x1
expect_usage threads-bad "--threads" run $base --threads two
expect_usage simd-bad "--simd" run $base --simd sse9
expect_usage simd-case "--simd" run $base --simd AVX2
expect_usage json-with-value "--json" run $base --json=yes
expect_usage job-missing "missing.json" run $base --job "$tmp/missing.json"
expect_usage job-no-value "--job" run $base --job
}

printf '{"mill": "emax", "speed_rpm": 800, "media_diameter_mm": 10,\n "filling_ratio": 0.3, "colour": "red"}\n' >"$tmp/unknown.json"
expect_usage job-unknown-field "colour" run --job "$tmp/unknown.json"
printf '{"mill": "emax", "speed_rpm": 800, "media_diameter_mm": 10,\n "filling_ratio": 0.3, "chamber": {"shape": "cylinder", "width_mm": 40}}\n' >"$tmp/shape.json"
expect_usage job-field-for-other-shape "chamber.width_mm" run --job "$tmp/shape.json"
printf '{"mill": "emax", "speed_rpm": "fast", "media_diameter_mm": 10, "filling_ratio": 0.3}\n' >"$tmp/type.json"
expect_usage job-wrong-type "speed_rpm" run --job "$tmp/type.json"
printf '{"mill": "emax", "speed_rpm": 800, "speed_rpm": 900}\n' >"$tmp/dup.json"
expect_usage job-duplicate-key "speed_rpm" run --job "$tmp/dup.json"
printf '{"mill": "emax", "speed_rpm": 800,' >"$tmp/broken.json"
expect_usage job-broken "broken.json" run --job "$tmp/broken.json"
printf '[1, 2]\n' >"$tmp/array.json"
expect_usage job-not-object "array.json" run --job "$tmp/array.json"
printf '{"mill": "emax", "speed_rpm": 800, "media_diameter_mm": 10, "filling_ratio": 0.3, "time": {"warmup_s": -1}}\n' >"$tmp/warm.json"
expect_usage job-bad-range "time.warmup_s" run --job "$tmp/warm.json"
# A flag overrides the file: the file's bad speed is replaced by a good
# one, so the error is now the flag's bad filling.
printf '{"mill": "emax", "speed_rpm": -1, "media_diameter_mm": 10, "filling_ratio": 0.3}\n' >"$tmp/override.json"
expect_usage flag-overrides-job "filling_ratio" run --job "$tmp/override.json" --speed 800 --filling 2

expect_usage bench-unknown-flag "--fast" bench --fast
expect_usage bench-bad-simd "--simd" bench --simd avx512
expect_usage bench-bad-case "--case" bench --case emax-7mm
expect_usage bench-bad-rounds "--rounds" bench --rounds 0
expect_usage bench-bad-baseline "--baseline" bench --baseline "$tmp/no-such-millsim"

# An unknown MILLSIM_SIMD (the default of --simd auto) is an error too,
# named, before the run starts; an explicit --simd does not read it.
MILLSIM_SIMD=sse9 "$ms" run $base >"$tmp/out" 2>"$tmp/err" </dev/null
rc=$?
if [ "$rc" -ne 2 ] || ! grep -qF "MILLSIM_SIMD: unknown path 'sse9'" "$tmp/err" ||
    [ -s "$tmp/out" ]; then
    echo "FAIL simd-env: exit $rc:"; cat "$tmp/err"; fails=$((fails + 1))
else
    echo "ok   simd-env: $(cat "$tmp/err")"
fi

if [ "$fails" -ne 0 ]; then
    echo "$fails failed"
    exit 1
fi
echo "all passed"
