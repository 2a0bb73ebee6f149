"""Size distributions through POST /v1/diagnoses (issue 22) against a live
daemon.

usage: test_gap_size.py MILLSIMD

1. A size set with a bad psd is refused naming the field.
2. A set of four Emax conditions x three grinding times, its passing a
   placeholder, is diagnosed with very short DEM windows (its runs queue).
3. The "lab": for each baseline job, POST /v1/grinding gives the kinetics
   of the set's powder at the three times (the same jobs), read by an
   instrument whose sizes are 1.25 x too large, with 2 % noise in passing.
   Its diagnosis reuses every job, and must name sizing_offset, place it
   in the measurement, shrink the held-out gap >= 0.7, fit the factor and
   say the material was given.
4. POST /v1/plans of the same lab set with the material not given (so
   fitted): capture_mismatch is absorbed by the material, its identify
   question open (now < 16), and the plan proposes size measurements
   (psd, which condition, which grinding time, its sizes); on these four
   conditions' real spectra none settles capture_mismatch (the breakage
   stays far from saturation: tests/gap/test_gap_size.c has the case that
   does); every DEM run exists, so the plan is done at once (issue 22
   part 5).
"""
import math
import os
import random
import sys

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import msd  # noqa: E402

WINDOWS = {"settle_s": 0.01, "warmup_s": 0.03, "measure_s": 0.1}
OPTIONS = {"windows": dict(WINDOWS, warmup_rev=5.0, measure_media_s=24.0,
                           measure_rev=None),
           "friction_grid": [], "restitution_grid": [],
           "replicates": {"baseline": 1}}
CONDITIONS = [(800, 0.3), (1000, 0.2), (1200, 0.3), (1200, 0.1)]
TIMES = [60.0, 300.0, 1200.0]
SIZES = [5, 10, 20, 40, 70, 100, 150, 200, 300]
FACTOR = 1.25
POWDER = {"mass_g": 5, "density_kg_m3": 2700, "bulk_porosity": 0.5,
          "feed": {"sizes_um": [100, 200, 400], "passing": [0, 0.3, 1]},
          "min_size_um": 0.5,
          "breakage": {"model": "vogel_peukert", "f_mat_kg_per_j_m": 0.02,
                       "x_wmin_j_m_per_kg": 0.002}}


def conditions(n, phi):
    return {"mill": "emax", "speed_rpm": n, "media_diameter_mm": 10,
            "filling_ratio": phi, "time": dict(WINDOWS)}


def size_set(passing_of):
    meas = []
    for i, (n, phi) in enumerate(CONDITIONS):
        for t in TIMES:
            q, s = passing_of(i, t)
            meas.append({"id": "s%d-t%.0f" % (i, t), "observable": "psd",
                         "t_s": t, "sizes_um": SIZES, "passing": q,
                         "sigma": s, "conditions": conditions(n, phi)})
    return {"name": "server test: sizes", "powder": POWDER,
            "measurements": meas}


def placeholder(i, t):
    return [0.1 + 0.09 * k for k in range(len(SIZES))], [0.01] * len(SIZES)


def passing_at(psd, x):
    xs, qs = psd["sizes_um"], psd["passing"]  # decreasing sizes
    if x >= xs[0]:
        return 1.0
    for k in range(len(xs) - 1):
        if x >= xs[k + 1]:
            f = math.log(x / xs[k + 1]) / math.log(xs[k] / xs[k + 1])
            return qs[k + 1] + f * (qs[k] - qs[k + 1])
    return 0.0


def base_kinetics(f, d, done, n_conditions):
    """The kinetics of each baseline run of a done diagnosis: POST
    /v1/grinding on its job with POWDER at TIMES -> ({condition: job id},
    {condition: {t_s: psd}}), or (base, None) and a failed check on f when
    one does not finish."""
    base = {r["condition"]: r["job_id"] for r in done["runs"]
            if r["kind"] == "base"}
    psds = {}
    for i in range(n_conditions):
        st, _, gr = d.request("POST", "/v1/grinding",
                              {"job": base[i], "powder": POWDER,
                               "times_s": TIMES})
        f.check(st in (200, 201, 202), "grinding of job %d: %s %s" %
                (base[i], st, gr))
        if st in (200, 201, 202) and gr.get("state") != "done":
            gr = d.wait_state(f, "/v1/grinding/%d" % gr["id"], 60)
        if not gr or gr.get("state") != "done":
            f.check(False, "grinding of job %d done: %s" % (base[i], gr))
            return base, None
        psds[i] = {p["t_s"]: p for p in gr["kinetics"]["psd"]}
    return base, psds


def lab_passing(psds, seed):
    """The "lab" that reads those kinetics through an instrument whose
    sizes are FACTOR too large, with 2 % noise in passing (at least 0.002)
    from random.Random(seed): a passing_of for size_set."""
    rng = random.Random(seed)

    def lab(i, t):
        q, s = [], []
        for x in SIZES:
            v = passing_at(psds[i][t], x / FACTOR)
            sg = max(0.02 * v, 0.002)
            q.append(min(1.0, max(0.0, v + sg * rng.gauss(0, 1))))
            s.append(sg)
        return q, s
    return lab


def run(f, binary):
    d = msd.Daemon(binary, ["--workers", "2"]).start()
    try:
        bad = size_set(placeholder)
        bad["measurements"][1]["passing"] = [0.1, 0.2]
        st, h, b = d.request("POST", "/v1/diagnoses", {"experiment": bad})
        f.check(st == 400 and b.get("field") ==
                "experiment.measurements[1].passing",
                "bad psd named: %s %s" % (st, b))

        st, h, g = d.request("POST", "/v1/diagnoses",
                             {"experiment": size_set(placeholder),
                              "options": OPTIONS})
        f.check(st == 202, "size diagnosis queued: %s %s" % (st, g))
        done = d.wait_state(f, "/v1/diagnoses/%d" % g["id"], 240)
        f.check(done is not None and done["state"] == "done",
                "placeholder diagnosis done: %s" %
                (done and done.get("error")))
        if done is None or done["state"] != "done":
            return
        f.check(done["report"]["material"]["source"] == "given",
                "material given")
        _, psds = base_kinetics(f, d, done, len(CONDITIONS))
        if psds is None:
            return
        lab = lab_passing(psds, 22)

        st, _, g2 = d.post_settled(f, "/v1/diagnoses",
                                   {"experiment": size_set(lab),
                                    "options": OPTIONS}, 240)
        f.check(g2.get("state") == "done" and
                sorted(g2["job_ids"]) == sorted(done["job_ids"]),
                "the lab set reuses every job: %s" % g2.get("state"))
        r = g2.get("report") or {}
        cands = {c["effect"]: c for c in r.get("candidates", [])}
        so = cands.get("sizing_offset", {"params": {"factor": float("nan")}})
        print("lab: cause %s, location %s, shrink %.2f, factor %.3f" %
              (r.get("cause"), r.get("where", {}).get("location"),
               r.get("holdout", {}).get("shrink", float("nan")),
               so["params"]["factor"]))
        f.check(r.get("cause") == "sizing_offset",
                "cause sizing_offset: %s" % r.get("cause"))
        f.check(r["where"]["location"] == "measurement", "in the measurement")
        f.check(r["holdout"]["shrink"] >= 0.7,
                "held-out gap shrinks >= 70 %%: %.2f" % r["holdout"]["shrink"])
        f.check(abs(so["params"]["factor"] - FACTOR) < 0.05,
                "factor %.3f" % so["params"]["factor"])
        f.check(r["material"]["source"] == "given", "lab: material given")
        f.check(all(m["observable"] == "psd"
                    for m in r["gap"]["per_measurement"]) and
                len(r["gap"]["per_measurement"]) == 12,
                "12 psd measurements in the report")

        fitted = size_set(lab)
        fitted["powder"] = {k: v for k, v in POWDER.items()
                            if k != "breakage"}
        st, _, p = d.request("POST", "/v1/plans",
                             {"experiment": fitted, "budget": 16,
                              "new_conditions": 0, "options": OPTIONS})
        f.check(st in (200, 202), "plan of the fitted set: %s %s" % (st, p))
        if p.get("state") not in ("done", "failed"):
            p = d.wait_state(f, "/v1/plans/%d" % p.get("id", 0), 120) or {}
        f.check(p.get("state") == "done", "plan done: %s" % p.get("error"))
        qs = p.get("next_questions") or []
        cap = [k for k, q in enumerate(qs) if q["kind"] == "identify" and
               q["a"] == ["capture_mismatch"]]
        f.check(len(cap) == 1 and qs[cap[0]]["now"] < 16,
                "capture_mismatch's question open with the material "
                "fitted: %s" % [qs[k] for k in cap])
        sizes = [x for x in p.get("next_experiments") or []
                 if x["observable"] == "psd"]
        for x in sizes:
            print("plan: psd at %g rpm, filling %g, t %g s: %s vs %s, "
                  "alone %.2f" % (x["conditions"]["speed_rpm"],
                                  x["conditions"]["filling_ratio"], x["t_s"],
                                  x["separates"]["a"], x["separates"]["b"],
                                  x["expected_chi2_separation"]))
        f.check(len(sizes) >= 1, "size measurements proposed")
        f.check(all(x["t_s"] >= 0 and x["sizes_um"] == SIZES and
                    "passing_relative" in x["sigma"] for x in sizes),
                "each with its grinding time, sizes and sigma")
        f.check(all(x["t_s"] not in TIMES or
                    (x["conditions"]["speed_rpm"], x["conditions"][
                        "filling_ratio"]) not in CONDITIONS
                    for x in sizes),
                "none the set already has")
    finally:
        rc = d.stop()
        f.check(rc == 0, "daemon exits 0 on SIGTERM: %s" % rc)


if __name__ == "__main__":
    msd.main(run, sys.argv)
