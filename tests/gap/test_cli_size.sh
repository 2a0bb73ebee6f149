#!/bin/sh
# Size distributions through the command (issue 22): `millsim grind` gives
# the kinetics of four Emax conditions (the very runs the diagnosis will
# read from the run cache), the script reads them as an instrument whose
# sizes are 1.25 x too large would, with 2 % noise in passing, and
# `millsim diagnose` must name sizing_offset, place it in the
# measurement, shrink the held-out gap >= 0.7 and say the material was
# given; the same set read without the offset names nothing.
# usage: test_cli_size.sh MILLSIM WORKDIR
set -eu
ms=$1
dir=$2
rm -rf "$dir" && mkdir -p "$dir" && cd "$dir"
win="--settle 0.01 --warmup 0.05 --measure 0.1 --floors 0,0,0"
cat > powder.json <<'JSON'
{"mass_g": 5, "density_kg_m3": 2700, "bulk_porosity": 0.5,
 "feed": {"sizes_um": [100, 200, 400], "passing": [0, 0.3, 1]},
 "min_size_um": 0.5,
 "breakage": {"model": "vogel_peukert", "f_mat_kg_per_j_m": 0.02,
              "x_wmin_j_m_per_kg": 0.002}}
JSON
for c in "800 0.3" "1000 0.2" "1200 0.3" "1200 0.1"; do
    set -- $c
    printf '{"mill": "emax", "speed_rpm": %s, "media_diameter_mm": 10, "filling_ratio": %s, "time": {"settle_s": 0.01, "warmup_s": 0.05, "measure_s": 0.1}}\n' "$1" "$2" > "job-$1-$2.json"
    "$ms" grind --job "job-$1-$2.json" --powder powder.json \
        --times 60,300,1200 --json > "grind-$1-$2.json"
done
python3 - <<'PY'
import glob, json, math, random
rng = random.Random(22)
sizes = [5, 10, 20, 40, 70, 100, 150, 200, 300]
def passing_at(psd, x):
    xs, qs = psd["sizes_um"], psd["passing"]   # decreasing sizes
    if x >= xs[0]:
        return 1.0
    for k in range(len(xs) - 1):
        if x >= xs[k + 1]:
            f = math.log(x / xs[k + 1]) / math.log(xs[k] / xs[k + 1])
            return qs[k + 1] + f * (qs[k] - qs[k + 1])
    return 0.0
for factor, name in ((1.25, "set.json"), (1.0, "null.json")):
    ms = []
    for g in sorted(glob.glob("grind-*.json")):
        n, phi = g[6:-5].split("-")
        for psd in json.load(open(g))["psd"]:
            q, s = [], []
            for x in sizes:
                v = passing_at(psd, x / factor)
                sg = max(0.02 * v, 0.002)
                q.append(min(1.0, max(0.0, v + sg * rng.gauss(0, 1))))
                s.append(sg)
            ms.append({"id": "s%s-%s-t%.0f" % (n, phi, psd["t_s"]),
                       "observable": "psd", "t_s": psd["t_s"],
                       "sizes_um": sizes, "passing": q, "sigma": s,
                       "conditions": {"mill": "emax", "speed_rpm": float(n),
                                      "media_diameter_mm": 10,
                                      "filling_ratio": float(phi)}})
    json.dump({"name": "size door", "powder": json.load(open("powder.json")),
               "measurements": ms}, open(name, "w"), indent=1)
PY
if grep -q sizing set.json; then
    echo "FAIL: the set names its hidden effect"; exit 1
fi
"$ms" diagnose set.json --json --replicates 1,1,1 $win > report.json
"$ms" diagnose set.json --replicates 1,1,1 $win > report.txt
"$ms" diagnose null.json --json --replicates 1,1,1 $win > null.json.out
python3 - <<'PY'
import json, sys
r = json.load(open("report.json"))
z = json.load(open("null.json.out"))
fails = []
def need(ok, what):
    print(("ok   " if ok else "FAIL ") + what)
    if not ok:
        fails.append(what)
need(r.get("material", {}).get("source") == "given", "material given")
need(len(r["gap"]["per_measurement"]) == 12, "12 size measurements")
need(r["gap"]["significant"] is True, "gap significant")
need(r["cause"] == "sizing_offset", "cause %s" % r["cause"])
need(r["where"]["location"] == "measurement",
     "location %s" % r["where"]["location"])
need(r["holdout"]["shrink"] >= 0.7, "shrink %.2f" % r["holdout"]["shrink"])
fit = [c for c in r["candidates"] if c["effect"] == "sizing_offset"][0]
need(abs(fit["params"]["factor"] - 1.25) < 0.05,
     "factor %.3f (1.25 hidden)" % fit["params"]["factor"])
need(z["cause"] in (None, "none", "scale_factor"),
     "null set: cause %s" % z["cause"])
need("cause: sizing_offset" in open("report.txt").read(),
     "readable report names the cause")
sys.exit(1 if fails else 0)
PY
