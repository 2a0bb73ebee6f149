#!/bin/sh
# http_bench.sh — load figures of millsimd (issue 3):
#   1. GET /v1/jobs/{id} of a stored (done) job, 64 connections;
#   2. POST /v1/jobs of a duplicate spec (answered from the stored job);
#   3. how long a job submitted to an idle worker waits before it starts.
#
# usage: bench/http_bench.sh [MILLSIMD] [SECONDS]
#   MILLSIMD defaults to ./build/server/millsimd, SECONDS (per wrk run) to 10.
# Needs wrk (apt-get install wrk), curl and python3. Targets: >= 10,000
# GET/s with p99 < 10 ms, >= 2,000 duplicate POST/s, start < 50 ms.
set -eu

BIN=${1:-./build/server/millsimd}
DUR=${2:-10}
CONNS=${CONNS:-64}
THREADS=${THREADS:-2}
TMP=$(mktemp -d)
PID=

cleanup() {
    if [ -n "$PID" ]; then kill -TERM "$PID" 2>/dev/null || true; wait "$PID" 2>/dev/null || true; fi
    rm -rf "$TMP"
}
trap cleanup EXIT INT TERM

"$BIN" --listen 127.0.0.1:0 --port-file "$TMP/port" --db "$TMP/bench.db" \
    --log-level warn --per-ip-limit 0 >/dev/null 2>"$TMP/daemon.log" &
PID=$!
i=0
while [ ! -s "$TMP/port" ]; do
    i=$((i + 1)); [ $i -lt 200 ] || { echo "daemon did not start"; cat "$TMP/daemon.log"; exit 1; }
    sleep 0.05
done
PORT=$(cat "$TMP/port")
URL=http://127.0.0.1:$PORT
SPEC='{"mill":"emax","speed_rpm":800,"media_diameter_mm":10,"filling_ratio":0.3,"time":{"settle_s":0.01,"warmup_s":0.01,"measure_s":0.02}}'

job_field() { python3 -c "import json,sys; j=json.load(sys.stdin); print(j$1)"; }

ID=$(curl -sf -X POST -H 'Content-Type: application/json' -d "$SPEC" "$URL/v1/jobs" | job_field "['id']")
i=0
until [ "$(curl -sf "$URL/v1/jobs/$ID" | job_field "['state']")" = done ]; do
    i=$((i + 1)); [ $i -lt 600 ] || { echo "job $ID did not finish"; exit 1; }
    sleep 0.05
done
echo "stored job: $URL/v1/jobs/$ID ($(curl -sf "$URL/v1/jobs/$ID" | wc -c) bytes)"

echo
echo "== GET /v1/jobs/$ID, $CONNS connections, $THREADS wrk threads, ${DUR}s"
wrk -t"$THREADS" -c"$CONNS" -d"${DUR}s" --latency "$URL/v1/jobs/$ID"

cat >"$TMP/post.lua" <<LUA
wrk.method = "POST"
wrk.body = '$SPEC'
wrk.headers["Content-Type"] = "application/json"
LUA
echo
echo "== POST /v1/jobs (duplicate spec), $CONNS connections, ${DUR}s"
wrk -t"$THREADS" -c"$CONNS" -d"${DUR}s" --latency -s "$TMP/post.lua" "$URL/v1/jobs"

echo
echo "== start latency on an idle worker (created_at -> started_at), 10 jobs"
for seed in 1 2 3 4 5 6 7 8 9 10; do
    S=$(echo "$SPEC" | sed "s/}}\$/},\"seed\":$((seed + 1000))}/")
    JID=$(curl -sf -X POST -H 'Content-Type: application/json' -d "$S" "$URL/v1/jobs" | job_field "['id']")
    i=0
    until [ "$(curl -sf "$URL/v1/jobs/$JID" | job_field "['state']")" = done ]; do
        i=$((i + 1)); [ $i -lt 600 ] || { echo "job $JID did not finish"; exit 1; }
        sleep 0.02
    done
done
python3 - "$TMP/bench.db" <<'PY'
import sqlite3, sys
con = sqlite3.connect(sys.argv[1])
rows = [r[0] for r in con.execute(
    "SELECT started_at - created_at FROM jobs ORDER BY id DESC LIMIT 10")]
print("wait before start (ms): %s; max %d ms" % (rows, max(rows)))
PY
