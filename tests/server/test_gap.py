"""The gap diagnosis routes of millsimd (issue 5) against a live daemon.

usage: test_gap.py MILLSIMD

1. Bad experiment sets and bad diagnosis requests: 400 (404 for an
   unknown set) as problem+json naming the JSON path of what is wrong.
2. A small diagnosis end to end: a set of six Emax conditions with very
   short DEM windows is posted, its diagnosis queued (202 + Location), its
   progress polled from 0 to 1 and the report's shape checked.
3. A virtual lab over the daemon: the "lab" is the DEM runs of step 2
   (read back from their jobs) plus a hidden drive loss P = c1 n + c3 n^3
   plus 2 % noise, so the DEM's own scatter cancels and short windows
   suffice. Its diagnosis reuses every job of step 2 (identical specs),
   queues none, is done once the report worker has computed it (the POST
   answers first: running at progress 1), and must name drive_losses, place it outside the chamber
   and shrink the held-out gap.

MS_SANITIZED=1 (the ASan+UBSan build, DEM ~3x slower) drops the friction
re-runs: 6 DEM runs instead of 12.
"""
import os
import random
import sys
import time

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import msd  # noqa: E402

SANITIZED = bool(os.environ.get("MS_SANITIZED"))
WINDOWS = {"settle_s": 0.01, "warmup_s": 0.03, "measure_s": 0.1}
# One friction re-run per condition (the default grids would triple the
# runs without adding to what is tested here); none in the sanitizer build.
FRICTION = [] if SANITIZED else [0.3]
# Two seeds per baseline (one in the sanitizer build), and the plan's
# window floors of the earlier defaults (short jobs).
REPLICATES = 1 if SANITIZED else 2
FLOORS = {"warmup_rev": 5.0, "measure_media_s": 24.0, "measure_rev": None}
OPTIONS = {"windows": dict(WINDOWS, **FLOORS), "friction_grid": FRICTION,
           "restitution_grid": [], "replicates": {"baseline": REPLICATES}}
CONDITIONS = [(600, 10, 0.3), (900, 10, 0.2), (1200, 10, 0.1),
              (600, 7, 0.1), (900, 7, 0.2), (1200, 7, 0.1)]
C1, C3 = 0.02, 2e-8  # hidden drive loss, W/rpm and W/rpm^3
REPORT_KEYS = {"gap", "where", "candidates", "cause", "holdout"}


def measurement(i, n, d, phi, value, sigma):
    return {"id": "m%02d-n%d-d%d-f%g" % (i, n, d, phi),
            "conditions": {"mill": "emax", "speed_rpm": n,
                           "media_diameter_mm": d, "filling_ratio": phi,
                           "chambers": 2, "time": dict(WINDOWS)},
            "observable": "power_w", "value": value, "sigma": sigma}


def placeholder_set():
    return {"name": "server test: placeholder values",
            "measurements": [measurement(i, n, d, phi, 20.0, 1.0)
                             for i, (n, d, phi) in enumerate(CONDITIONS)]}


def problem(f, d, name, method, path, body, want_status, want_field):
    st, h, b = d.request(method, path, body)
    ok = (st == want_status and
          h.get("content-type") == "application/problem+json" and
          isinstance(b, dict) and b.get("field") == want_field and
          want_field in b.get("detail", ""))
    f.check(ok, "%s: %s %s -> %s field %r (got %s %r)" %
            (name, method, path, want_status, want_field, st,
             b if not ok else ""))


def bad_requests(f, d):
    good = placeholder_set()

    def with_meas(**kw):
        s = placeholder_set()
        s["measurements"][1].update(kw)
        return s

    series_set = placeholder_set()
    m = series_set["measurements"][1]
    del m["value"], m["sigma"]
    m.update(observable="temperature_series",
             series={"t_s": [0, 60, "x"], "temperature_c": [20, 20.1, 20.2]},
             coolant={"mass_kg": 3.0, "cp_j_kg_k": 4182}, sigma_c=0.05)
    cases = [
        ("not an object", [1, 2], 400, "body"),
        ("unknown top-level field", dict(good, extra=1), 400, "extra"),
        ("no measurements", {"name": "x"}, 400, "measurements"),
        ("one measurement only",
         {"measurements": good["measurements"][:1]}, 400, "measurements"),
        ("sigma <= 0", with_meas(sigma=-1.0), 400, "measurements[1].sigma"),
        ("unknown observable", with_meas(observable="torque"), 400,
         "measurements[1].observable"),
        ("value not a number", with_meas(value="high"), 400,
         "measurements[1].value"),
        ("restitution out of range",
         with_meas(conditions={"mill": "emax", "speed_rpm": 800,
                               "media_diameter_mm": 10,
                               "filling_ratio": 0.3,
                               "contact": {"restitution": 7}}),
         400, "measurements[1].conditions.contact.restitution"),
        ("series point not a number", series_set, 400,
         "measurements[1].series.t_s[2]"),
        ("unknown measurement field", with_meas(colour="red"), 400,
         "measurements[1].colour"),
        ("series level sigma on a scalar", with_meas(sigma_level_rel=0.01),
         400, "measurements[1].sigma_level_rel"),
    ]
    for name, body, status, field in cases:
        problem(f, d, "experiments: " + name, "POST", "/v1/experiments",
                body, status, field)
    # The same set inline in a diagnosis: the path gains "experiment.".
    problem(f, d, "inline set", "POST", "/v1/diagnoses",
            {"experiment": with_meas(sigma=0)}, 400,
            "experiment.measurements[1].sigma")
    problem(f, d, "neither set nor id", "POST", "/v1/diagnoses",
            {"options": OPTIONS}, 400, "experiment_id")
    problem(f, d, "both set and id", "POST", "/v1/diagnoses",
            {"experiment_id": 1, "experiment": good}, 400, "experiment_id")
    problem(f, d, "bad id", "POST", "/v1/diagnoses",
            {"experiment_id": "one"}, 400, "experiment_id")
    problem(f, d, "unknown set", "POST", "/v1/diagnoses",
            {"experiment_id": 999}, 404, "experiment_id")
    problem(f, d, "unknown field", "POST", "/v1/diagnoses",
            {"experiment_id": 1, "priority": 1}, 400, "priority")
    problem(f, d, "negative window", "POST", "/v1/diagnoses",
            {"experiment": good, "options": {"windows": {"measure_s": -1}}},
            400, "options.windows.measure_s")
    problem(f, d, "unknown window", "POST", "/v1/diagnoses",
            {"experiment": good, "options": {"windows": {"settle": 1}}},
            400, "options.windows.settle")
    problem(f, d, "grid too long", "POST", "/v1/diagnoses",
            {"experiment": good,
             "options": {"friction_grid": [0.1, 0.2, 0.3, 0.4, 0.5]}},
            400, "options.friction_grid")
    problem(f, d, "grid value", "POST", "/v1/diagnoses",
            {"experiment": good, "options": {"restitution_grid": [0.2, "x"]}},
            400, "options.restitution_grid[1]")
    problem(f, d, "replicates", "POST", "/v1/diagnoses",
            {"experiment": good, "options": {"replicates": {"baseline": 0}}},
            400, "options.replicates.baseline")
    problem(f, d, "floor", "POST", "/v1/diagnoses",
            {"experiment": good, "options": {"windows": {"measure_rev": -2}}},
            400, "options.windows.measure_rev")
    problem(f, d, "unknown option", "POST", "/v1/diagnoses",
            {"experiment": good, "options": {"seed": 3}}, 400,
            "options.seed")
    # issue 14's options
    problem(f, d, "max_causes", "POST", "/v1/diagnoses",
            {"experiment": good, "options": {"max_causes": 4}}, 400,
            "options.max_causes")
    problem(f, d, "next budget", "POST", "/v1/diagnoses",
            {"experiment": good, "options": {"next": {"budget": 17}}}, 400,
            "options.next.budget")
    for path in ("/v1/experiments/999", "/v1/diagnoses/999"):
        st, h, b = d.request("GET", path)
        f.check(st == 404 and b.get("field") == "id", "GET %s -> 404" % path)


def wait_diagnosis(f, d, diag_id, timeout):
    """Poll until done or failed; -> (final object, progress values)."""
    seen = []
    deadline = time.time() + timeout
    while time.time() < deadline:
        st, _, g = d.request("GET", "/v1/diagnoses/%d" % diag_id)
        if st != 200:
            f.check(False, "GET diagnosis: %s %s" % (st, g))
            return g, seen
        seen.append(g["progress"])
        if g["state"] in ("done", "failed"):
            return g, seen
        f.check(g["state"] in ("queued", "running") and g["report"] is None,
                "pending diagnosis state %s" % g["state"])
        time.sleep(0.2)
    f.check(False, "diagnosis %d did not finish in %d s" % (diag_id, timeout))
    return None, seen


def check_report(f, name, r):
    f.check(isinstance(r, dict) and REPORT_KEYS <= set(r),
            "%s: report keys %s" % (name, sorted(r) if r else r))
    if not isinstance(r, dict):
        return
    g = r["gap"]
    f.check({"rms_log", "bias_log", "significant", "per_measurement"} <=
            set(g), "%s: gap keys" % name)
    f.check(len(g["per_measurement"]) == len(CONDITIONS) and
            all({"id", "measured", "simulated", "log_ratio", "sigma_log"} <=
                set(m) for m in g["per_measurement"]),
            "%s: one gap entry per measurement" % name)
    dep = r["where"]["dependence"]
    f.check(set(dep) == {"speed_rpm", "media_diameter_mm", "filling_ratio",
                         "chambers", "time_s"}
            and all({"slope", "stderr"} <= set(v) for v in dep.values()),
            "%s: where.dependence" % name)
    f.check(r["where"]["location"] in ("outside_chamber", "inside_chamber",
                                       "measurement", "none") and
            isinstance(r["where"]["summary"], str), "%s: location" % name)
    effects = {c["effect"] for c in r["candidates"]}
    f.check(effects == {"drive_losses", "calorimetry_heat_loss",
                        "coolant_pump_heat", "friction_mismatch",
                        "powder_damping", "scale_factor"},
            "%s: every effect is a candidate (%s)" % (name, sorted(effects)))
    f.check(all({"params", "param_stderr", "train_rms_log", "holdout_rms_log",
                 "score", "identifiable"} <= set(c) for c in r["candidates"]),
            "%s: candidate keys" % name)
    f.check({"ids", "rms_log_before", "rms_log_after", "shrink"} <=
            set(r["holdout"]), "%s: holdout keys" % name)


def lab_set(d, runs):
    """The placeholder set's conditions with the DEM's own power plus a
    drive loss and noise (the 'lab'), from the base runs' jobs."""
    rng = random.Random(5)
    base = {}
    for r in runs:
        if r["kind"] == "base":
            st, _, job = d.request("GET", "/v1/jobs/%d" % r["job_id"])
            base[r["condition"]] = job
    meas = []
    for i, (n, dm, phi) in enumerate(CONDITIONS):
        job = base[i]
        f_ok = (job["spec"]["speed_rpm"] == n and
                job["spec"]["media_diameter_mm"] == dm)
        assert f_ok, "condition %d is job %d" % (i, job["id"])
        p = 2 * job["result"]["power_w"]["drive"] + C1 * n + C3 * n ** 3
        sigma = 0.02 * p + 0.2
        meas.append(measurement(i, n, dm, phi, p + rng.gauss(0, sigma),
                                sigma))
    return {"name": "server test: virtual lab, drive losses",
            "measurements": meas}


def lists(f, d, exp1, diag1, diag2):
    """GET /v1/experiments and /v1/diagnoses: newest first, filters,
    cursor pages with a Link header, bad queries named."""
    st, _, el = d.request("GET", "/v1/experiments")
    ids = [x["id"] for x in el.get("items", [])] if st == 200 else []
    f.check(st == 200 and ids == sorted(ids, reverse=True) and
            {exp1, diag2["experiment_id"]} <= set(ids) and
            el["next_cursor"] is None and
            all("set" not in x and x["links"]["self"] ==
                "/v1/experiments/%d" % x["id"] for x in el["items"]),
            "experiments listed newest first, without their sets: %s" % ids)
    st, _, dl = d.request("GET", "/v1/diagnoses")
    items = {x["id"]: x for x in dl.get("items", [])} if st == 200 else {}
    f.check(st == 200 and list(items) == [diag2["id"], diag1] and
            all(x["state"] == "done" and x["progress"] == 1 and
                x["jobs"]["done"] == x["jobs"]["total"] > 0
                for x in items.values()),
            "diagnoses listed newest first, done: %s" % dl)
    f.check(items.get(diag2["id"], {}).get("cause") == "drive_losses" and
            abs(items[diag2["id"]]["shrink"] -
                diag2["report"]["holdout"]["shrink"]) < 1e-12,
            "the list carries cause and shrink")
    st, _, one = d.request("GET", "/v1/diagnoses?experiment_id=%d" % exp1)
    f.check(st == 200 and [x["id"] for x in one["items"]] == [diag1],
            "filter by experiment_id")
    st, _, none = d.request("GET", "/v1/diagnoses?state=failed")
    f.check(st == 200 and none["items"] == [], "filter by state")
    st, h, p1 = d.request("GET", "/v1/diagnoses?limit=1")
    f.check(st == 200 and len(p1["items"]) == 1 and
            p1["next_cursor"] == str(diag2["id"]) and
            "cursor=%d" % diag2["id"] in h.get("link", ""),
            "page 1 of 1 item: next_cursor and Link (%s)" % h.get("link"))
    st, _, p2 = d.request("GET", "/v1/diagnoses?limit=1&cursor=%s" %
                          p1.get("next_cursor"))
    f.check(st == 200 and [x["id"] for x in p2["items"]] == [diag1],
            "page 2 from the cursor")
    for path, field in (("/v1/diagnoses?state=pending", "state"),
                        ("/v1/diagnoses?limit=0", "limit"),
                        ("/v1/diagnoses?cursor=x", "cursor"),
                        ("/v1/diagnoses?experiment_id=-1", "experiment_id"),
                        ("/v1/experiments?limit=501", "limit"),
                        ("/v1/experiments?sort=id", "sort")):
        st, h, b = d.request("GET", path)
        f.check(st == 400 and b.get("field") == field,
                "GET %s -> 400 field %s (got %s %s)" % (path, field, st, b))


def compound_keys(f, r):
    """Issue 14's report keys on the lab (one hidden effect): causes is
    that effect alone with the candidate's parameters, the noise floor and
    the explainable shrink obey their definitions, the other effects say
    why they are out, and the unidentifiable ones get next experiments."""
    cands = {c["effect"]: c for c in r["candidates"]}
    causes = r.get("causes")
    f.check(isinstance(causes, list) and len(causes) == 1 and
            causes[0]["effect"] == r["cause"] and
            causes[0]["params"] == cands[r["cause"]]["params"],
            "causes: the single cause with its parameters: %s" % causes)
    h = r["holdout"]
    b, a, fl = h["rms_log_before"], h["rms_log_after"], h.get("noise_floor")
    f.check(isinstance(fl, float) and 0 < fl < b,
            "noise floor %s below the raw gap %.4f" % (fl, b))
    if isinstance(fl, float) and 0 < fl < b:
        want = min(1.0, max(0.0, 1 - (a * a - fl * fl) / (b * b - fl * fl)))
        f.check(abs(h["shrink_explainable"] - want) < 1e-9 and
                h["shrink_explainable"] >= h["shrink"],
                "shrink_explainable %.4f = 1 - (after^2 - floor^2)/"
                "(before^2 - floor^2) = %.4f >= shrink %.4f" %
                (h["shrink_explainable"], want, h["shrink"]))
    out = {x["effect"]: x["reason"] for x in r.get("causes_excluded", [])}
    f.check(set(out) == set(cands) - {r["cause"], "scale_factor"} and
            all(out.values()),
            "every other effect excluded with a reason: %s" % sorted(out))
    # restitution_grid [] (OPTIONS): damping has no re-runs to fit
    f.check("no DEM re-runs" in out.get("powder_damping", ""),
            "damping not evaluated without re-runs: %s" %
            out.get("powder_damping"))
    f.check(all("Not identifiable" in out.get(e, "")
                for e in ("calorimetry_heat_loss", "coolant_pump_heat")),
            "heat effects not identifiable from power alone")
    f.check(isinstance(r.get("param_correlations"), list),
            "param_correlations present")
    qs, items = r.get("next_questions", []), r.get("next_experiments", [])
    unid = {c["effect"] for c in r["candidates"] if not c["identifiable"]
            and "Not identifiable" in out.get(c["effect"], "")}
    asked = {tuple(q["a"]) for q in qs if q["kind"] == "identify"}
    f.check(unid and {(e,) for e in unid} <= asked,
            "an identify question for each unidentifiable effect %s: %s" %
            (sorted(unid), sorted(asked)))
    obs = {"power_w", "power_heat_w", "temperature_series",
           "collision_frequency_hz"}
    f.check(1 <= len(items) <= 4 and
            [x["rank"] for x in items] == list(range(1, len(items) + 1)) and
            all(x["observable"] in obs and
                0 <= x["question"] < len(qs) and
                x["separates"]["kind"] == qs[x["question"]]["kind"] and
                x["conditions"]["mill"] == "emax" and
                x["expected_chi2_separation"] > 0 and
                (x["observable"] != "temperature_series" or
                 x["duration_s"] > 0) for x in items),
            "next_experiments: ranked, within the default budget of 4, "
            "each for an open question: %s" %
            [(x["observable"], x["question"]) for x in items])
    f.check(any(x["observable"] != "power_w" for x in items),
            "a next experiment other than the power already measured")


def single_cause_options(f, d, lab, g2):
    """options.max_causes and options.next reach the core: a new diagnosis
    of the same set (other options), every job reused, one cause and no
    next experiments; the stored options echo them."""
    opts = dict(OPTIONS, max_causes=1, next={"budget": 0})
    st, _, g = d.post_settled(f, "/v1/diagnoses",
                              {"experiment": lab, "options": opts}, 60)
    f.check(st == 202 and g["id"] != g2["id"] and g["state"] == "done" and
            sorted(g["job_ids"]) == sorted(g2["job_ids"]),
            "other options: a new diagnosis, done on the same jobs without "
            "a new one (%s %s)" % (st, g.get("state")))
    f.check(g["options"].get("max_causes") == 1 and
            g["options"].get("next") == {"budget": 0,
                                         "new_conditions": 2},
            "options echo max_causes and next: %s" % g["options"])
    r = g.get("report") or {}
    f.check(r.get("cause") == g2["report"]["cause"] and
            len(r.get("causes", [])) == 1 and
            r.get("next_experiments") == [],
            "max_causes 1, next budget 0: one cause, no next experiments")


def run(f, binary):
    d = msd.Daemon(binary, ["--workers", "2"]).start()
    try:
        bad_requests(f, d)

        # A stored set: 201 + Location, then 200 for the identical set.
        s0 = placeholder_set()
        st, h, e = d.request("POST", "/v1/experiments", s0)
        f.check(st == 201 and h.get("location") ==
                "/v1/experiments/%d" % e["id"], "experiment 201 + Location")
        f.check(e["measurements"] == 6 and e["conditions"] == 6 and
                e["set"]["measurements"][0]["id"] == "m00-n600-d10-f0.3",
                "experiment summary and set")
        st, _, e2 = d.request("POST", "/v1/experiments", s0)
        f.check(st == 200 and e2["id"] == e["id"], "identical set -> 200")
        st, _, e3 = d.request("GET", "/v1/experiments/%d" % e["id"])
        f.check(st == 200 and e3["set"] == e["set"], "GET experiment")

        # Step 2: queue, poll 0 -> 1, report shape.
        t0 = time.time()
        st, h, g = d.request("POST", "/v1/diagnoses",
                             {"experiment_id": e["id"], "options": OPTIONS})
        f.check(st == 202 and h.get("location") ==
                "/v1/diagnoses/%d" % g["id"], "diagnosis 202 + Location")
        n_runs = len(CONDITIONS) * (REPLICATES + len(FRICTION))
        f.check(len(g["runs"]) == n_runs and g["jobs"]["total"] == n_runs and
                len(g["job_ids"]) == n_runs and
                sum(r["kind"] == "friction" for r in g["runs"]) ==
                len(CONDITIONS) * len(FRICTION),
                "%d runs (base replicates + friction re-runs per "
                "condition): %d" %
                (n_runs, len(g["runs"])))
        f.check(g["progress"] == 0 and g["state"] in ("queued", "running"),
                "new diagnosis at progress 0 (%s, %s)" %
                (g["state"], g["progress"]))
        f.check(g["options"]["windows"] == dict(WINDOWS, warmup_rev=5.0,
                                                measure_media_s=24.0,
                                                measure_rev=0) and
                g["options"]["replicates"] == {"baseline": REPLICATES,
                                               "friction": 1,
                                               "restitution": 2} and
                g["options"]["restitution_grid"] == [],
                "options stored with defaults filled in: %s" % g["options"])
        st, _, again = d.request("POST", "/v1/diagnoses",
                                 {"experiment_id": e["id"], "options": OPTIONS})
        f.check(st == 200 and again["id"] == g["id"],
                "same set and options while pending -> the same diagnosis")
        # A liveness bound, not a speed target: it only has to end before
        # ctest's TIMEOUT (300 s) so that a hang fails with a message.
        done, seen = wait_diagnosis(f, d, g["id"], 240)
        print("diagnosis of %d runs: %.1f s, progress %s" %
              (n_runs, time.time() - t0,
               " ".join("%.2f" % p for p in sorted(set(seen)))))
        f.check(done is not None and done["state"] == "done" and
                done["progress"] == 1 and done["error"] is None,
                "diagnosis done (%s)" % (done and done.get("error")))
        f.check(all(a <= b for a, b in zip(seen, seen[1:])) and
                seen[-1] == 1, "progress never falls and ends at 1")
        if done is None or done["state"] != "done":
            return
        f.check(done["jobs"]["done"] == n_runs and
                all(r["job_state"] == "done" for r in done["runs"]),
                "every job done")
        check_report(f, "placeholder", done["report"])
        st, _, e4 = d.request("GET", "/v1/experiments/%d" % e["id"])
        f.check(e4["diagnoses"] == [g["id"]], "experiment lists its diagnosis")

        # Step 3: the lab set reuses every job and queues none; the report
        # worker computes it after the POST has answered.
        lab = lab_set(d, done["runs"])
        st, h, g2 = d.request("POST", "/v1/diagnoses",
                              {"experiment": lab, "options": OPTIONS})
        f.check(st == 202 and g2["experiment_id"] != e["id"],
                "inline set stored as a new experiment: %s" % st)
        f.check(sorted(g2["job_ids"]) == sorted(done["job_ids"]),
                "identical specs reuse the stored jobs")
        f.check(g2["state"] in ("running", "done") and g2["progress"] == 1,
                "all jobs done already -> running at progress 1, or done "
                "(%s %s)" % (g2["state"], g2["progress"]))
        if g2["state"] != "done":
            g2 = d.wait_state(f, h["location"], 60) or g2
        f.check(g2["state"] == "done", "lab diagnosis done: %s" % g2["state"])
        r = g2["report"]
        check_report(f, "lab", r)
        if not isinstance(r, dict):
            return
        cands = {c["effect"]: c for c in r["candidates"]}
        dl = cands["drive_losses"]
        print("lab: cause %s, location %s, shrink %.2f, c1 %.4g (%.4g), "
              "c3 %.3g (%.3g)" %
              (r["cause"], r["where"]["location"], r["holdout"]["shrink"],
               dl["params"]["c1_w_per_rpm"], C1,
               dl["params"]["c3_w_per_rpm3"], C3))
        f.check(r["gap"]["significant"] is True, "lab gap significant")
        f.check(r["cause"] == "drive_losses", "cause drive_losses: %s" %
                r["cause"])
        f.check(r["where"]["location"] == "outside_chamber",
                "outside the chamber: %s" % r["where"]["location"])
        f.check(dl["identifiable"] is True, "drive_losses identifiable")
        f.check(r["holdout"]["shrink"] >= 0.5,
                "held-out gap shrinks >= 50 %%: %.2f" %
                r["holdout"]["shrink"])
        f.check(r["candidates"][0]["effect"] == "drive_losses",
                "drive_losses ranked first")
        st, _, g3 = d.request("GET", "/v1/diagnoses/%d" % g2["id"])
        f.check(st == 200 and g3["report"] == r and
                g3["finished_at"] == g2["finished_at"],
                "the report is computed once and read back")
        compound_keys(f, r)
        lists(f, d, e["id"], g["id"], g2)
        single_cause_options(f, d, lab, g2)
    finally:
        rc = d.stop()
        f.check(rc == 0, "daemon exits 0 on SIGTERM: %s" % rc)


if __name__ == "__main__":
    msd.main(run, sys.argv)
