"""The size effects of issue 22 through both doors, on the real DEM:
`millsim diagnose` and POST /v1/diagnoses of a live daemon, on the same
virtual-lab sets (docs/gap.md#size-effects-through-both-doors).

usage: test_size_doors.py MILLSIMD MILLSIM MILL WORKDIR

The virtual lab (`millsim virtual-lab`, seed 7: DEM seeds other than the
diagnosis' own, 2 % noise in passing) measures psd at 3 grinding times on
6 conditions of MILL (emax or planetary) with one hidden effect, or none,
or two. Each set is diagnosed by the command and by the daemon with the
same windows and replicates; the two reports must agree (the daemon's
jobs are the command's cached runs, by spec hash), and each must:

- sizing_offset, layer_cushioning, grinding_limit (x_lim 20 um, ground
  300-3600 s so that the fines carry weight), capture_mismatch (factor
  0.3, a material 25 x as easy to break, 2 g of it instead of 5, ground
  1, 5 and 20 s, so that the coarse classes' breakage moves towards
  saturation: far from it the captured mass cancels out of the rate,
  docs/gap.md#size-distributions): be named and placed, and shrink the
  held-out gap >= 0.70 outright, issue 22's rule (the method's noise-floor
  rule, docs/gap.md#noise-floor, is not used here: every set's gap is
  well above its floor);
- no hidden effect: name nothing;
- capture_mismatch (the nominal 0.5) with the material fitted, the slow
  material far from saturation: say that the size data cannot tell it
  from the material, name nothing, and keep its question open;
- grinding_limit with drive_losses, psd and power at the method's window
  floors (power needs them: at 0.1 s its standard error is ~15 %): name
  both, and shrink >= 0.70 outright.
"""
import json
import os
import shutil
import subprocess
import sys
import time

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)),
                                "..", "server"))
import msd  # noqa: E402

SHORT = ["--settle", "0.01", "--warmup", "0.05", "--measure", "0.1"]
NOFLOORS = ["--floors", "0,0,0"]
POWDER = {"mass_g": 5, "density_kg_m3": 2700, "bulk_porosity": 0.5,
          "feed": {"sizes_um": [100, 200, 400], "passing": [0, 0.3, 1]},
          "min_size_um": 0.5,
          "breakage": {"model": "vogel_peukert", "f_mat_kg_per_j_m": 0.02,
                       "x_wmin_j_m_per_kg": 0.002}}
# The capture set's powder: a material 25 x as easy to break (f_mat x 25),
# and 2 g of it instead of 5 g. The captured mass per event is
# m_A = 8 pi rho_bulk L^2 R* with the layer L proportional to the powder
# mass, so the stressing intensity SE / m_A rises 6.25 x: the coarsest
# class's breakage probability per capture rises from 0.6-3 % to 3-11 %
# on the Emax (0.1-2 % to 0.5-7 % on the planetary mill), where c no
# longer cancels out of the rate. At 1 g (8-22 %) the planetary set also
# named powder_damping beside it (docs/gap.md, "through both doors").
FAST_K = 25.0
CAPTURE_MASS_G = 2.0
LONG_TIMES = "300,1200,3600"
CAPTURE_TIMES = "1,5,20"  # mid-grind on both mills
# Baseline replicates of the diagnosis (both doors): their spread is the
# DEM's shape error on the size rows (core/gap/gap_shape.c).
BASE_REPS = int(os.environ.get("MS_DOORS_BASELINE_REPLICATES", "2"))


def capture_powder():
    p = json.loads(json.dumps(POWDER))
    p["breakage"]["f_mat_kg_per_j_m"] *= FAST_K
    p["mass_g"] = CAPTURE_MASS_G
    return p


# name: (effects, params, powder, times, material, observables, floors,
#        expected cause(s) and location, or None)
CASES = [
    ("sizing_offset", "sizing_offset", None, "slow", None, "given", "psd",
     False, (["sizing_offset"], "measurement")),
    ("layer_cushioning", "layer_cushioning", None, "slow", None, "given",
     "psd", False, (["layer_cushioning"], "inside_chamber")),
    ("grinding_limit", "grinding_limit", "x_lim_um=20", "slow", LONG_TIMES,
     "given", "psd", False, (["grinding_limit"], "material")),
    ("capture_mismatch", "capture_mismatch", "factor=0.3", "capture",
     CAPTURE_TIMES, "given", "psd", False,
     (["capture_mismatch"], "inside_chamber")),
    ("none", "scale_factor", "factor=1", "slow", None, "given", "psd",
     False, None),
    ("fitted", "capture_mismatch", None, "slow", None, "fitted", "psd",
     False, None),
    ("compound", "grinding_limit,drive_losses", "x_lim_um=20", "slow",
     LONG_TIMES, "given", "psd,power_w", True,
     (["grinding_limit", "drive_losses"], None)),
]


def sh(args, out=None):
    """Run a command; its stdout to the file out (or returned)."""
    t0 = time.time()
    p = subprocess.run(args, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                       text=True)
    if p.returncode != 0:
        raise RuntimeError("%s: exit %d: %s" % (" ".join(args), p.returncode,
                                                p.stderr.strip()[-500:]))
    if out:
        with open(out, "w") as fh:
            fh.write(p.stdout)
    return p.stdout, time.time() - t0


def windows_args(floors):
    return SHORT + ([] if floors else NOFLOORS)


def service_options(floors):
    w = {"settle_s": 0.01, "warmup_s": 0.05, "measure_s": 0.1}
    if not floors:
        w.update(warmup_rev=0.0, measure_media_s=0.0, measure_rev=0.0)
    return {"windows": w,
            "replicates": {"baseline": BASE_REPS, "friction": 1,
                           "restitution": 1}}


def shrink_ok(r):
    """Issue 22's shrink rule: >= 0.70 of the held-out gap, outright."""
    h = r["holdout"]
    return h["shrink"] >= 0.70, "shrink %.3f >= 0.70 (floor %.4f)" % (
        h["shrink"], h["noise_floor"])


def summary(r):
    h = r["holdout"]
    causes = ["%s %s" % (c["effect"], {k: round(v, 4) for k, v in
                                       c["params"].items()})
              for c in r.get("causes", [])]
    return ("cause %s (%s), causes [%s], before %.4f after %.4f floor %.4f "
            "shrink %.3f explainable %s" %
            (r["cause"], r["where"]["location"], "; ".join(causes),
             h["rms_log_before"], h["rms_log_after"], h["noise_floor"],
             h["shrink"], h.get("shrink_explainable")))


def check_report(f, door, name, r, expect):
    what = "%s, %s: " % (door, name)
    named = [c["effect"] for c in r.get("causes", [])]
    if name == "none":
        f.check(r["cause"] in (None, "none"), what + "names nothing: %s" %
                r["cause"])
        return
    if name == "fitted":
        cap = [c for c in r["candidates"]
               if c["effect"] == "capture_mismatch"]
        f.check(r["material"]["source"] == "fitted", what + "material fitted")
        f.check(len(cap) == 1 and not cap[0]["identifiable"] and
                "material fitted" in cap[0]["note"],
                what + "capture_mismatch not identifiable, and says why: %s"
                % (cap and cap[0]["note"]))
        f.check(r["cause"] != "capture_mismatch",
                what + "capture_mismatch not named")
        q = [x for x in r.get("next_questions", [])
             if x["kind"] == "identify" and x["a"] == ["capture_mismatch"]]
        f.check(len(q) == 1 and q[0]["now"] < q[0]["threshold"],
                what + "its question stays open: %s" % q)
        return
    effects, where = expect
    f.check(r["gap"]["significant"], what + "gap significant")
    # The first cause is the truth, and the causes are exactly the truth
    # (single or compound): with two baseline replicates their spread is
    # the DEM's shape error (docs/gap.md, "through both doors"), and no
    # further effect is named beside the truth.
    f.check(named[:1] == effects[:1] and sorted(effects) == sorted(named),
            what + "names exactly %s: %s" % (effects, named))
    if where:
        f.check(r["where"]["location"] == where,
                what + "placed %s: %s" % (where, r["where"]["location"]))
    ok, why = shrink_ok(r)
    f.check(ok, what + why)
    f.check(r["material"]["source"] == "given", what + "material given")


def make_set(ms, d, name, case):
    _, effects, params, pw, times, material, obs, floors, _ = case
    with open(os.path.join(d, "powder-%s.json" % pw), "w") as fh:
        json.dump(capture_powder() if pw == "capture" else POWDER, fh)
    args = [ms, "virtual-lab", "--effect", effects, "--seed", "7",
            "--mill", MILL, "--conditions", "6", "--observables", obs,
            "--powder", os.path.join(d, "powder-%s.json" % pw),
            "--material", material,
            "--out", os.path.join(d, name + ".json"),
            "--truth", os.path.join(d, name + ".truth.json")]
    if params:
        args += ["--params", params]
    if times:
        args += ["--times", times]
    sh(args + windows_args(floors))
    with open(os.path.join(d, name + ".json")) as fh:
        return json.load(fh)


def run(f, millsimd):
    ms, d = sys.argv[2], os.path.abspath(sys.argv[4])
    shutil.rmtree(d, ignore_errors=True)
    os.makedirs(d)
    os.environ["XDG_CACHE_HOME"] = os.path.join(d, "cache")
    sets = {}
    for case in CASES:
        name = case[0]
        sets[name] = make_set(ms, d, name, case)
        s = json.dumps(sets[name])
        f.check(case[1].split(",")[0] not in s,
                "%s: the set carries no trace of its effect" % name)
    dmn = msd.Daemon(millsimd, ["--workers", "2", "--sim-threads", "1"])
    dmn.start()
    try:
        for case in CASES:
            name, floors, expect = case[0], case[7], case[8]
            out, secs = sh([ms, "diagnose", os.path.join(d, name + ".json"),
                            "--json", "--replicates",
                            "%d,1,1" % BASE_REPS] +
                           windows_args(floors),
                           os.path.join(d, name + ".cli.json"))
            cli = json.loads(out)
            print("%s %s, command (%.0f s): %s" % (MILL, name, secs,
                                                   summary(cli)))
            check_report(f, "command", name, cli, expect)
            t0 = time.time()
            # The POST answers at once; the report worker computes the
            # report after it, and a size fit can take minutes
            # (docs/gap.md#in-the-service): the wait below allows that.
            st, _, g = dmn.request("POST", "/v1/diagnoses",
                                   {"experiment": sets[name],
                                    "options": service_options(floors)})
            f.check(st in (200, 202), "%s: POST /v1/diagnoses: %s %s" %
                    (name, st, g))
            if g.get("state") not in ("done", "failed"):
                g = dmn.wait_state(f, "/v1/diagnoses/%d" % g.get("id", 0), 900)
            if not g or g.get("state") != "done":
                f.check(False, "%s: service diagnosis done: %s" %
                        (name, g and g.get("error")))
                continue
            svc = g["report"]
            with open(os.path.join(d, name + ".svc.json"), "w") as fh:
                json.dump(svc, fh, indent=1)
            print("%s %s, service (%.0f s): %s" % (MILL, name,
                                                   time.time() - t0,
                                                   summary(svc)))
            check_report(f, "service", name, svc, expect)
            f.check(svc["cause"] == cli["cause"] and
                    abs(svc["holdout"]["shrink"] -
                        cli["holdout"]["shrink"]) < 1e-9,
                    "%s: the doors agree (cause %s/%s, shrink %.6f/%.6f)" %
                    (name, cli["cause"], svc["cause"],
                     cli["holdout"]["shrink"], svc["holdout"]["shrink"]))
    finally:
        rc = dmn.stop()
        f.check(rc == 0, "daemon exits 0 on SIGTERM: %s" % rc)


if __name__ == "__main__":
    MILL = sys.argv[3]
    msd.main(run, sys.argv)
