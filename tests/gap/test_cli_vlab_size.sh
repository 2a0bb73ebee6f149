#!/bin/sh
# The virtual lab's size measurements and the robustness case through the
# command (issue 22, parts 4; docs/gap.md#virtual-lab and
# #robustness-another-breakage-form). Four Emax conditions, psd at 60, 300
# and 1200 s over 10 sizes, 2 % noise, 0.1 s DEM windows; the diagnosis'
# runs are the same for every set (run cache).
#   - bad size options are refused naming the option;
#   - a hidden sizing_offset with the material given is named, placed in
#     the measurement, shrunk >= 0.7, factor within 0.05 of 1.25 (the
#     reality's DEM is another seed than the diagnosis': 1.268 measured);
#   - no hidden effect, the material fitted in the diagnosis' own form:
#     nothing named, the material fit "ok";
#   - no hidden effect, the reality breaking otherwise (Austin's breakage
#     function phi 0.3, gamma 0.7, beta 3; or Cho and Austin's selection):
#     no false effect named, and the report flags the material fit poor.
#     The null sets must name nothing (issue 22: noise alone names
#     nothing), and p < 1e-3 is the flag's own threshold.
# usage: test_cli_vlab_size.sh MILLSIM WORKDIR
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
python3 - <<'PY'
import json
p = json.load(open("powder.json"))
p["breakage_function"] = {"phi": 0.3, "gamma": 0.7, "beta": 3.0}
json.dump(p, open("bfun.json", "w"))
p = json.load(open("powder.json"))
# Cho and Austin's form (Powder Technol. 132 (2003) 161) with limestone's
# A and m, C raised from 0.13 to 6 J/g so that the Emax's products span
# the sieves over 20 min (at 0.13 J/g all is below 2 um in a minute).
p["breakage"] = {"model": "cho_austin", "a": 0.235, "m": 0.58,
                 "c_j_per_g": 6.0}
json.dump(p, open("cho.json", "w"))
PY
vlab() { # out powder material effect...
    out=$1 pw=$2 mat=$3
    shift 3
    "$ms" virtual-lab --effect "$@" --seed 7 --observables psd \
        --powder "$pw" --material "$mat" --conditions 4 \
        --out "$out.json" --truth "$out.truth.json" $win
    "$ms" diagnose "$out.json" --json --replicates 1,1,1 $win > "$out.rep.json"
}
bad() { # expected-text args...
    want=$1
    shift
    if "$ms" virtual-lab --effect sizing_offset --seed 7 --out b.json \
        --truth bt.json "$@" $win 2> err.txt; then
        echo "FAIL: accepted $*"; exit 1
    fi
    grep -q -- "$want" err.txt || { echo "FAIL: $*: $(cat err.txt)"; exit 1; }
    echo "ok   refused $* ($want)"
}
bad "^millsim: --powder: required" --observables psd
bad "^millsim: --sizes: increasing" --powder powder.json --sizes 5,3
bad "^millsim: --times:" --powder powder.json --times -5
bad "^millsim: --material: expected given or fitted" --powder powder.json \
    --material guessed
bad "^millsim: --passing-noise:" --powder powder.json --passing-noise 0,0
bad "^millsim: --x50-noise:" --powder powder.json --observables x50_um \
    --x50-noise 0
bad "^millsim: --conditions:" --powder powder.json --conditions 0
bad "only with psd or x50_um" --observables power_w --powder powder.json
bad "^millsim: --powder: bad.json" --powder bad.json
vlab given powder.json given sizing_offset
vlab null powder.json fitted scale_factor --params factor=1
vlab bfun bfun.json fitted scale_factor --params factor=1
vlab cho cho.json fitted scale_factor --params factor=1
"$ms" diagnose cho.json --replicates 1,1,1 $win > cho.rep.txt
python3 - <<'PY'
import json, sys
fails = []
def need(ok, what):
    print(("ok   " if ok else "FAIL ") + what)
    if not ok:
        fails.append(what)
s = json.load(open("given.json"))
t = json.load(open("given.truth.json"))
need(len(s["measurements"]) == 12 and
     all(m["observable"] == "psd" for m in s["measurements"]),
     "12 psd measurements (4 conditions x 3 times)")
need("sizing" not in json.dumps(s), "the set carries no trace of the effect")
need(t["effect"] == "sizing_offset" and t["material"]["source"] == "given",
     "truth.json names the effect and the material")
r = json.load(open("given.rep.json"))
fit = [c for c in r["candidates"] if c["effect"] == "sizing_offset"][0]
need(r["cause"] == "sizing_offset", "given: cause %s" % r["cause"])
need(r["where"]["location"] == "measurement",
     "given: location %s" % r["where"]["location"])
need(r["holdout"]["shrink"] >= 0.7,
     "given: shrink %.2f" % r["holdout"]["shrink"])
need(abs(fit["params"]["factor"] - 1.25) < 0.05,
     "given: factor %.3f (1.25 hidden)" % fit["params"]["factor"])
for name, fit_want in (("null", "ok"), ("bfun", "poor"), ("cho", "poor")):
    r = json.load(open(name + ".rep.json"))
    s = json.load(open(name + ".json"))
    t = json.load(open(name + ".truth.json"))
    need("breakage" not in s["powder"] and t["material"]["source"] == "fitted",
         "%s: the set states no material, truth.json has it" % name)
    need(r["cause"] in (None, "none"), "%s: cause %s" % (name, r["cause"]))
    m = r["material"]
    need(m["source"] == "fitted" and m["fit"] == fit_want,
         "%s: material fit %s (chi2 %.1f for %d dof, p %.2g)"
         % (name, m["fit"], m["chi2"], m["dof"], m["p"]))
t = json.load(open("cho.truth.json"))
need(t["material"]["powder"]["breakage"]["model"] == "cho_austin",
     "truth.json keeps the reality's breakage form")
need("material: fitted" in open("cho.rep.txt").read() and
     "-> poor" in open("cho.rep.txt").read(),
     "the readable report flags the poor material fit")
sys.exit(1 if fails else 0)
PY
