#!/bin/sh
# End to end through the commands: `millsim virtual-lab` makes a set with a
# hidden drive loss (short windows, no floors: seconds, not minutes), and
# `millsim diagnose` finds it, as JSON with the fixed names and as the
# readable report. The set must not mention the effect.
# usage: test_cli_e2e.sh MILLSIM WORKDIR
set -eu
ms=$1
dir=$2
rm -rf "$dir" && mkdir -p "$dir" && cd "$dir"
win="--settle 0.01 --warmup 0.05 --measure 0.1 --floors 0,0,0"
"$ms" virtual-lab --effect drive_losses --seed 3 --out set.json \
    --truth truth.json $win
if grep -q drive set.json; then
    echo "FAIL: the set names its hidden effect"; exit 1
fi
"$ms" diagnose set.json --json --replicates 2,1,1 $win > report.json
"$ms" diagnose set.json --replicates 2,1,1 $win > report.txt
python3 - <<'PY'
import json, sys
r = json.load(open("report.json"))
truth = json.load(open("truth.json"))
fails = []
def need(ok, what):
    print(("ok   " if ok else "FAIL ") + what)
    if not ok:
        fails.append(what)
need(set(r) >= {"gap", "where", "candidates", "cause", "holdout"},
     "report keys %s" % sorted(r))
need(set(r["gap"]) >= {"rms_log", "bias_log", "significant",
                       "per_measurement"}, "gap keys")
need(set(r["where"]["dependence"]) == {"speed_rpm", "media_diameter_mm",
                                       "filling_ratio", "chambers", "time_s"},
     "dependence keys")
need(r["where"]["dependence"]["chambers"]["slope"] is None,
     "no chamber-count slope when every measurement ran two")
need(r["gap"]["significant"] is True, "gap significant")
need(r["cause"] == truth["effect"] == "drive_losses",
     "cause %s (truth %s)" % (r["cause"], truth["effect"]))
need(r["where"]["location"] == "outside_chamber",
     "location %s" % r["where"]["location"])
need(r["holdout"]["shrink"] >= 0.7, "shrink %.2f" % r["holdout"]["shrink"])
need(len(r["gap"]["per_measurement"]) == 12, "12 measurements")
txt = open("report.txt").read()
need("cause: drive_losses" in txt, "readable report names the cause")
sys.exit(1 if fails else 0)
PY
