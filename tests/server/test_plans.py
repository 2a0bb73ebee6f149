"""POST /v1/plans and GET /v1/plans/{id} (issue 14) against a live daemon.

usage: test_plans.py MILLSIMD

1. Bad plan requests: 400 problem+json naming the field (budget, its type
   and range, new_conditions, options.next, unknown members, the set), 404
   for an unknown experiment set or plan.
2. A plan whose DEM runs do not exist yet: 202 + Location, the jobs it
   queued, no measurements yet; polled until done, it lists at most
   `budget` measurements, each with its conditions and whether its DEM is
   planned or interpolated, and the DEM runs the new conditions need. It is
   the diagnosis of the set with options.next = {budget, new_conditions}:
   that diagnosis's report has the same list.
3. A virtual lab over the daemon (test_gap.py's: the DEM's own power plus
   a hidden drive loss and noise, power only): every run exists, so plans
   queue no job and are done without one (202, then done); budgets 2 and 4 give lists whose first two items
   agree (the search is greedy), new_conditions 0 keeps every item at
   planned conditions, and the heat effects power cannot show are what the
   list asks about.
"""
import os
import sys
import time

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, HERE)
import msd  # noqa: E402
import test_gap as tg  # noqa: E402

ITEM_KEYS = {"rank", "observable", "conditions", "sigma", "question",
             "separates", "expected_chi2_separation",
             "cumulative_chi2_separation", "dem"}
PLAN_KEYS = {"id", "experiment_id", "state", "progress", "budget",
             "new_conditions", "options", "jobs", "job_ids", "cause",
             "causes", "significant", "next_experiments", "next_questions",
             "next_dem_runs", "error", "created_at", "finished_at", "links"}


def bad_requests(f, d):
    good = tg.placeholder_set()
    cases = [
        ({"experiment": good}, "budget"),
        ({"experiment": good, "budget": 0}, "budget"),
        ({"experiment": good, "budget": 17}, "budget"),
        ({"experiment": good, "budget": "4"}, "budget"),
        ({"experiment": good, "budget": 2.5}, "budget"),
        ({"experiment": good, "budget": None}, "budget"),
        ({"experiment": good, "budget": 2, "new_conditions": -1},
         "new_conditions"),
        ({"experiment": good, "budget": 2, "new_conditions": 17},
         "new_conditions"),
        ({"experiment": good, "budget": 2, "new_conditions": True},
         "new_conditions"),
        ({"experiment": good, "budget": 2,
          "options": {"next": {"budget": 3}}}, "options.next"),
        ({"experiment": good, "budget": 2,
          "options": {"windows": {"measure_s": -1}}},
         "options.windows.measure_s"),
        ({"experiment": good, "budget": 2, "seed": 1}, "seed"),
        ({"budget": 2}, "experiment_id"),
        ({"experiment": good, "experiment_id": 1, "budget": 2},
         "experiment_id"),
        ({"experiment_id": 0, "budget": 2}, "experiment_id"),
        ({"experiment_id": "1", "budget": 2}, "experiment_id"),
    ]
    bad_sigma = tg.placeholder_set()
    bad_sigma["measurements"][1]["sigma"] = -1
    cases.append(({"experiment": bad_sigma, "budget": 2},
                  "experiment.measurements[1].sigma"))
    for body, field in cases:
        st, _, b = d.request("POST", "/v1/plans", body)
        f.check(st == 400 and b.get("field") == field and
                field.split(".")[0].split("[")[0] in b.get("detail", ""),
                "POST /v1/plans %s -> 400 naming %s: %s %s" %
                (sorted(body), field, st, b))
    st, _, b = d.request("POST", "/v1/plans",
                         {"experiment_id": 999999, "budget": 2})
    f.check(st == 404 and b.get("field") == "experiment_id",
            "unknown experiment set -> 404 naming experiment_id: %s %s" %
            (st, b))
    st, _, b = d.request("GET", "/v1/plans/999999")
    f.check(st == 404 and b.get("field") == "id", "unknown plan -> 404")
    st, _, b = d.request("DELETE", "/v1/plans/1")
    f.check(st == 405, "DELETE /v1/plans/{id} -> 405: %s" % st)


def check_items(f, name, p, budget, new_max):
    items = p["next_experiments"]
    f.check(isinstance(items, list) and 1 <= len(items) <= budget,
            "%s: 1..%d measurements proposed: %s" %
            (name, budget, None if items is None else len(items)))
    if not isinstance(items, list):
        return []
    f.check(all(ITEM_KEYS <= set(x) for x in items),
            "%s: item keys" % name)
    f.check([x["rank"] for x in items] == list(range(1, len(items) + 1)),
            "%s: ranks 1..n" % name)
    f.check(all(x["observable"] in ("power_w", "power_heat_w",
                                    "temperature_series",
                                    "collision_frequency_hz") and
                x["conditions"]["mill"] == "emax" and
                x["conditions"]["chambers"] >= 1 and
                x["dem"] in ("planned", "interpolated") for x in items),
            "%s: each item an observable at emax conditions" % name)
    f.check(all(0 <= x["question"] < len(p["next_questions"])
                for x in items), "%s: each item serves a question" % name)
    new = {(x["conditions"]["speed_rpm"], x["conditions"]["media_diameter_mm"],
            x["conditions"]["filling_ratio"])
           for x in items if x["dem"] == "interpolated"}
    f.check(len(new) <= new_max,
            "%s: at most %d new conditions: %d" % (name, new_max, len(new)))
    f.check((len(new) == 0) == (p["next_dem_runs"] == []),
            "%s: DEM runs listed exactly for new conditions (%d, %d runs)" %
            (name, len(new), len(p["next_dem_runs"] or [])))
    return items


def wait_plan(f, d, pid, timeout):
    deadline = time.time() + timeout
    while time.time() < deadline:
        st, _, p = d.request("GET", "/v1/plans/%d" % pid)
        if st != 200:
            f.check(False, "GET plan: %s %s" % (st, p))
            return None
        if p["state"] in ("done", "failed", "cancelled"):
            return p
        f.check(p["next_experiments"] is None,
                "no measurements while %s" % p["state"])
        time.sleep(0.2)
    f.check(False, "plan %d did not finish in %d s" % (pid, timeout))
    return None


def pending_plan(f, d):
    """Step 2: 202, poll, done; -> the done plan."""
    s0 = tg.placeholder_set()
    body = {"experiment": s0, "budget": 3, "new_conditions": 1,
            "options": tg.OPTIONS}
    st, h, p = d.request("POST", "/v1/plans", body)
    n_runs = len(tg.CONDITIONS) * (tg.REPLICATES + len(tg.FRICTION))
    f.check(st == 202 and h.get("location") == "/v1/plans/%d" % p.get("id"),
            "new plan -> 202 + Location: %s %s" % (st, h.get("location")))
    f.check(PLAN_KEYS <= set(p), "plan keys: %s" % sorted(p))
    f.check(p["state"] in ("queued", "running") and
            p["next_experiments"] is None and p["budget"] == 3 and
            p["new_conditions"] == 1 and p["jobs"]["total"] == n_runs and
            len(p["job_ids"]) == n_runs,
            "pending: %d jobs queued, no measurements yet (%s)" %
            (n_runs, p["state"]))
    st, _, again = d.request("POST", "/v1/plans", body)
    f.check(st == 202 and again["id"] == p["id"],
            "the same request while pending -> the same plan: %s" % st)
    done = wait_plan(f, d, p["id"], 240)
    f.check(done is not None and done["state"] == "done" and
            done["progress"] == 1 and done["error"] is None,
            "plan done: %s" % (done and done.get("error")))
    if done is None or done["state"] != "done":
        return None
    check_items(f, "placeholder", done, 3, 1)
    st, _, g = d.request("GET", done["links"]["diagnosis"])
    f.check(st == 200 and g["options"]["next"] ==
            {"budget": 3, "new_conditions": 1} and
            g["report"]["next_experiments"] == done["next_experiments"] and
            g["report"]["next_dem_runs"] == done["next_dem_runs"],
            "the plan is its diagnosis's next experiments")
    st, _, p2 = d.request("POST", "/v1/plans", body)
    f.check(st == 200 and p2["id"] == p["id"] and
            p2["next_experiments"] == done["next_experiments"],
            "the same request once done -> 200, the same list: %s" % st)
    return g


def lab_plans(f, d, diag):
    """Step 3: every run exists; plans queue nothing and get done."""
    lab = tg.lab_set(d, diag["runs"])
    lists = {}
    for budget in (2, 4):
        t0 = time.time()
        st, h, p = d.post_settled(f, "/v1/plans",
                                  {"experiment": lab, "budget": budget,
                                   "new_conditions": 0, "options": tg.OPTIONS},
                                  60)
        f.check(st == 202 and p.get("state") == "done" and
                h.get("location") == "/v1/plans/%d" % p["id"],
                "lab, budget %d: every run done -> 202, then done (%s, %.2f s)"
                % (budget, st, time.time() - t0))
        if p.get("state") != "done":
            return
        f.check(sorted(p["job_ids"]) == sorted(diag["job_ids"]),
                "lab, budget %d: the stored jobs reused" % budget)
        items = check_items(f, "lab budget %d" % budget, p, budget, 0)
        f.check(all(x["dem"] == "planned" for x in items),
                "lab budget %d: new_conditions 0 -> all planned" % budget)
        f.check(p["cause"] == "drive_losses" and
                p["causes"][0] == "drive_losses" and
                p["significant"] is True,
                "lab budget %d: cause drive_losses (%s, %s)" %
                (budget, p["cause"], p["causes"]))
        asked = {e for q in p["next_questions"] for e in q["a"] + q["b"]}
        f.check(bool(asked & {"calorimetry_heat_loss", "coolant_pump_heat",
                              "powder_damping"}),
                "lab budget %d: asks about what power cannot show: %s" %
                (budget, sorted(asked)))
        print("lab, budget %d: %s" % (budget, ", ".join(
            "%s at %g rpm %g mm %g" % (x["observable"],
                                       x["conditions"]["speed_rpm"],
                                       x["conditions"]["media_diameter_mm"],
                                       x["conditions"]["filling_ratio"])
            for x in items)))
        lists[budget] = items
    key = [(x["observable"], x["conditions"]) for x in lists[2]]
    f.check(key == [(x["observable"], x["conditions"])
                    for x in lists[4]][:len(key)],
            "budget 4 begins with budget 2's list (greedy search)")
    opts = dict(tg.OPTIONS, next={"budget": 2, "new_conditions": 0})
    st, _, g = d.request("POST", "/v1/diagnoses",
                         {"experiment": lab, "options": opts})
    st2, _, p = d.request("POST", "/v1/plans",
                          {"experiment": lab, "budget": 2,
                           "new_conditions": 0, "options": tg.OPTIONS})
    f.check(st == 200 and st2 == 200 and g["id"] == p["id"],
            "a diagnosis with options.next = the plan's: one row (%s, %s)" %
            (g.get("id"), p.get("id")))


def run(f, binary):
    d = msd.Daemon(binary, ["--workers", "2"]).start()
    try:
        bad_requests(f, d)
        diag = pending_plan(f, d)
        if diag is not None:
            lab_plans(f, d, diag)
    finally:
        rc = d.stop()
        f.check(rc == 0, "daemon exits 0 on SIGTERM: %s" % rc)


if __name__ == "__main__":
    msd.main(run, sys.argv)
