#!/usr/bin/env bash
# Print the link-dependency graph of millsim's libraries and programs, and
# fail on an arrow that runs back up. The layers, lowest first
# (docs/architecture.md#layers-and-link-targets):
#
#   millsim_util                      below every layer (atomic write,
#                                     SHA-256 hex, spec hash, path limits)
#   millsim_dem <- millsim_models <- millsim_grind <- millsim_gap  the core
#   millsim_codec (core + jansson),  millsim_io (core)    siblings
#   millsim_job (codec + core)        one job run for every door
#   millsim_web <- millsim_srvbase <- millsim_store <- millsim_exec
#               <- millsim_http <- millsim_api <- millsimd  the daemon
#   millsim (CLI)                     job, codec, io, core, util; never a
#                                     server layer, MHD or SQLite
#                                     (libcrypto only through util)
#
# Each library may link only libraries of lower rank (and the external
# libraries listed for it). Exit status 1 when a rule is broken.
# It configures a throw-away build tree (no compiling), so it never touches
# ./build and can run while tests run. The file-level check (no file calls
# a file that calls it back, no call up a layer) is
# tests/lint/check_file_cycles.py on a built tree (ctest -R lint.file_cycles).
#   scripts/deps.sh
set -euo pipefail
src=$(cd "$(dirname "$0")/.." && pwd)
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT
cmake -S "$src" -B "$tmp/build" --graphviz="$tmp/deps.dot" >/dev/null
python3 - "$tmp/deps.dot" <<'PY'
import re, sys
edges = {}
for line in open(sys.argv[1]):
    m = re.search(r'// (\S+) -> (\S+)\s*$', line)
    if m:
        edges.setdefault(m.group(1), []).append(m.group(2))
def name(t):
    t = t.split('/')[-1]
    return re.sub(r'^lib|\.(so|a)(\..*)?$', '', t)
# rank: a library may link only lower ranks; ext: the outside libraries it
# may link.
RULES = [
    ("millsim_util",    0, {"OpenSSL::Crypto"}),
    ("millsim_dem",     1, {"m", "Threads::Threads"}),
    ("millsim_models",  2, {"m"}),
    ("millsim_grind", 2.5, {"m"}),
    ("millsim_gap",     3, {"m"}),
    ("millsim_core",    4, set()),
    ("millsim_codec",   5, {"PkgConfig::JANSSON"}),
    ("millsim_io",      5, set()),
    ("millsim_job",     6, set()),
    ("millsim_web",     7, set()),
    ("millsim_srvbase", 8, {"PkgConfig::JANSSON", "Threads::Threads"}),
    ("millsim_store",   9, {"SQLite::SQLite3"}),
    ("millsim_exec",   10, set()),
    ("millsim_http",   11, {"PkgConfig::MHD"}),
    ("millsim_api",    12, {"PkgConfig::LIBARCHIVE"}),
    ("millsim_server", 13, set()),
    ("millsimd",       14, set()),
    ("millsim",        14, {"Threads::Threads"}),
]
rank = {n: r for n, r, _ in RULES}
bad = []
for n, r, ext in RULES:
    if n not in edges and n not in ("millsim_util",):
        # an INTERFACE or missing target still prints its line
        pass
    deps = sorted(set(edges.get(n, [])))
    print("%-15s -> %s" % (n, ", ".join(name(d) for d in deps) or "(nothing)"))
    for d in deps:
        if d in rank:
            if rank[d] >= r:
                bad.append("%s links %s, which is not below it" % (n, d))
        elif d not in ext:
            bad.append("%s links %s (allowed outside: %s)"
                       % (n, d, ", ".join(sorted(ext)) or "none"))
def closure(t, seen=None):
    seen = set() if seen is None else seen
    for d in edges.get(t, []):
        if d not in seen:
            seen.add(d)
            closure(d, seen)
    return seen
cli = closure("millsim")
for forbidden in ("millsim_srvbase", "millsim_store", "millsim_exec",
                  "millsim_http", "millsim_api", "millsim_web",
                  "PkgConfig::MHD", "SQLite::SQLite3"):
    if forbidden in cli:
        bad.append("the CLI (millsim) reaches %s" % forbidden)
for lib in ("millsim_dem",):
    for up in ("millsim_models", "millsim_grind", "millsim_gap"):
        if up in closure(lib):
            bad.append("%s reaches %s" % (lib, up))
for b in bad:
    print("deps: FAIL " + b, file=sys.stderr)
if not bad:
    print("ok   every arrow runs down: util <- dem <- models <- grind <- gap <- "
          "{codec, io} <- job <- {cli, web <- base <- store <- exec <- http <- api "
          "<- millsimd}")
sys.exit(1 if bad else 0)
PY
