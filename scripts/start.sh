#!/usr/bin/env bash
# Quick start, command 1: set up, build and start the daemon on the embedded
# default (SQLite file ./millsim.db, loopback 127.0.0.1:8080).
#   scripts/start.sh [millsimd flags...]
set -euo pipefail
cd "$(dirname "$0")/.."
scripts/setup.sh
exec build/server/millsimd --listen 127.0.0.1:8080 --db ./millsim.db "$@"
