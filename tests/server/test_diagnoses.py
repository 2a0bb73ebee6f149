"""How a diagnosis is settled and cancelled (issue 9), against a live daemon.

usage: test_diagnoses.py MILLSIMD

1. Settled after its last job: a small diagnosis of short DEM runs is
   watched through GET /v1/diagnoses only (never GET /v1/diagnoses/{id},
   which used to be what computed the report): no page may list it queued
   once all its jobs are done, and one that lists it running with every
   job done (the report being computed, server/api/gap_settle.h) says
   progress 1; it must end done with its cause. DELETE of the done
   diagnosis is 409.
2. Settled at start: the stored diagnosis is put back to pending without
   its report (as a daemon killed while the report was being computed
   would have left it); after a restart, with no other request but GETs,
   it is done with the same report.
3. DELETE /v1/diagnoses/{id} with one worker held by a long job of the
   diagnosis (so its other jobs stay queued): of its six jobs one is also
   a sweep's point, one was POSTed to /v1/jobs by a client (the identical
   live job answers 200), one is a run of a second pending diagnosis; the
   DELETE cancels the running one (stopping) and the two nobody else
   wants, keeps the three others, and says so. A second DELETE is 409, an
   unknown id 404. Cancelling a queued job of the second diagnosis
   (DELETE /v1/jobs/{id}) fails that diagnosis at once; the shared job,
   now wanted by no pending diagnosis, is cancelled by the DELETE of a
   third diagnosis that links it.
"""
import os
import sqlite3
import sys
import time

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import msd  # noqa: E402

SANITIZED = bool(os.environ.get("MS_SANITIZED"))
SHORT = {"settle_s": 0.01, "warmup_s": 0.02, "measure_s": 0.05}
LONG = {"settle_s": 0.01, "warmup_s": 0.01, "measure_s": 30}
NO_FLOORS = {"warmup_rev": None, "measure_media_s": None, "measure_rev": None}


def options(windows):
    return {"windows": dict(windows, **NO_FLOORS), "friction_grid": [],
            "restitution_grid": [], "replicates": {"baseline": 1}}


def gap_set(name, speeds, windows, value=lambda n: 0.02 * n):
    return {"name": name, "measurements": [
        {"id": "%s-%d" % (name, n),
         "conditions": {"mill": "emax", "speed_rpm": n,
                        "media_diameter_mm": 10, "filling_ratio": 0.3,
                        "time": dict(windows)},
         "observable": "power_w", "value": value(n), "sigma": 0.5}
        for n in speeds]}


def settle_by_list(f, binary):
    d = msd.Daemon(binary, ["--workers", "2"]).start()
    try:
        s = gap_set("settle", [600, 700, 800, 900, 1000, 1100], SHORT)
        st, _, g = d.request("POST", "/v1/diagnoses",
                             {"experiment": s, "options": options(SHORT)})
        f.check(st == 202 and g["jobs"]["total"] == 6,
                "diagnosis of 6 runs queued: %s" % st)
        path = "/v1/diagnoses?experiment_id=%d" % g["experiment_id"]
        states, bad = [], []
        deadline = time.time() + (300 if SANITIZED else 150)
        item = None
        while time.time() < deadline:
            st, _, page = d.request("GET", path)
            item = page["items"][0] if st == 200 and page["items"] else None
            if item is None:
                f.check(False, "the list has the diagnosis: %s" % st)
                break
            if not states or states[-1] != item["state"]:
                states.append(item["state"])
            if (item["jobs"]["done"] == item["jobs"]["total"] and
                    (item["state"] == "queued" or
                     (item["state"] == "running" and item["progress"] != 1))):
                bad.append(item)
            if item["state"] not in ("queued", "running"):
                break
            time.sleep(0.02)
        print("list states: %s" % " -> ".join(states))
        f.check(not bad, "never listed queued, nor running below progress "
                "1, with every job done (%d such pages: %s)" %
                (len(bad), bad[:1]))
        f.check(item is not None and item["state"] == "done" and
                item["progress"] == 1 and item["cause"] is not None,
                "ends done with a cause: %s" % item)
        st, _, b = d.request("DELETE", "/v1/diagnoses/%d" % g["id"])
        f.check(st == 409 and b.get("state") == "done" and
                b.get("type") == "/problems/conflict",
                "DELETE of a done diagnosis -> 409 state done (%s %s)" %
                (st, b))
        st, _, done = d.request("GET", "/v1/diagnoses/%d" % g["id"])
        f.check(st == 200 and done["state"] == "done" and done["report"],
                "GET reads the stored report")
    finally:
        f.check(d.stop() == 0, "daemon exits 0")
    return d, g["id"], done


def settle_at_start(f, d, diag_id, done):
    con = sqlite3.connect(d.db)
    con.execute("UPDATE diagnoses SET state = 'pending', report = NULL, "
                "finished_at = NULL WHERE id = ?", (diag_id,))
    con.commit()
    con.close()
    d.start()
    try:
        g = d.wait_state(f, "/v1/diagnoses/%d" % diag_id, 60) or {}
        f.check(g.get("state") == "done" and g["report"] == done["report"],
                "a pending diagnosis whose jobs are done is settled at start "
                "with the same report (%s)" % g.get("state"))
    finally:
        f.check(d.stop() == 0, "daemon exits 0 after the restart")


def job(d, job_id):
    st, _, j = d.request("GET", "/v1/jobs/%d" % job_id)
    return j


def cancel(f, binary):
    d = msd.Daemon(binary, ["--workers", "1"]).start()
    try:
        speeds = [600, 700, 800, 900, 1000, 1100]
        st, _, d1 = d.request("POST", "/v1/diagnoses", {
            "experiment": gap_set("cancel-1", speeds, LONG),
            "options": options(LONG)})
        f.check(st == 202 and len(d1["job_ids"]) == 6,
                "diagnosis 1 queued: %s" % st)
        j = dict(zip(speeds, [r["job_id"] for r in d1["runs"]]))
        # The one worker takes the oldest job: the 600 rpm run.
        deadline = time.time() + 30
        while job(d, j[600])["state"] != "running" and time.time() < deadline:
            time.sleep(0.05)
        f.check(job(d, j[600])["state"] == "running", "600 rpm run running")
        # 700: also a sweep's point.
        spec = job(d, j[700])["spec"]
        sw = {k: v for k, v in spec.items()
              if k not in ("speed_rpm", "media_diameter_mm", "filling_ratio",
                           "media_count")}
        sw.update(speeds_rpm=[spec["speed_rpm"]],
                  media_diameters_mm=[spec["media_diameter_mm"]],
                  filling_ratios=[spec["filling_ratio"]])
        st, _, s = d.request("POST", "/v1/sweeps", sw)
        f.check(st == 202 and s["jobs"][0]["id"] == j[700],
                "the sweep's point is the 700 rpm run (%s)" % st)
        # 800: asked for by a client.
        st, _, c = d.request("POST", "/v1/jobs", job(d, j[800])["spec"])
        f.check(st == 200 and c["id"] == j[800],
                "POST /v1/jobs of the 800 rpm spec -> that job, 200 (%s)" % st)
        # 900: a run of a second pending diagnosis too.
        st, _, d2 = d.request("POST", "/v1/diagnoses", {
            "experiment": gap_set("cancel-2", [900, 1150, 1250], LONG),
            "options": options(LONG)})
        f.check(st == 202 and j[900] in d2["job_ids"],
                "diagnosis 2 shares the 900 rpm run (%s %s)" %
                (st, d2.get("job_ids")))

        st, _, x = d.request("DELETE", "/v1/diagnoses/%d" % d1["id"])
        f.check(st == 200 and x["state"] == "cancelled" and
                x["finished_at"] is not None,
                "DELETE -> 200, cancelled (%s %s)" % (st, x.get("state")))
        f.check(sorted(x.get("cancelled_jobs", [])) == [j[1000], j[1100]] and
                x.get("stopping_jobs") == [j[600]] and
                sorted(x.get("kept_jobs", [])) ==
                sorted([j[700], j[800], j[900]]),
                "cancelled its own two queued jobs, stops the running one, "
                "keeps the sweep's, the client's and diagnosis 2's: %s" %
                {k: x.get(k) for k in ("cancelled_jobs", "stopping_jobs",
                                       "kept_jobs")})
        states = {n: job(d, j[n])["state"] for n in speeds}
        # The kept jobs are not cancelled: still queued, or one of them
        # already running on the worker the stopped 600 rpm run freed
        # (a cancel stops a job within a slice of compute).
        kept = [states[700], states[800], states[900]]
        f.check(states[1000] == states[1100] == "cancelled" and
                all(k in ("queued", "running") for k in kept) and
                kept.count("running") <= 1,
                "job states after the DELETE: %s" % states)
        last = d.wait_job(j[600], timeout=30)
        f.check(last["state"] == "cancelled",
                "the running one is stopped by its worker: %s" % last["state"])
        st, _, g = d.request("GET", "/v1/diagnoses/%d" % d1["id"])
        f.check(st == 200 and g["state"] == "cancelled" and
                g["report"] is None, "GET: cancelled, no report")
        st, _, g2 = d.request("GET", "/v1/diagnoses/%d" % d2["id"])
        f.check(g2["state"] in ("queued", "running"),
                "diagnosis 2 still pending: %s" % g2["state"])
        st, _, lst = d.request("GET", "/v1/diagnoses?state=cancelled")
        f.check(st == 200 and [i["id"] for i in lst["items"]] == [d1["id"]],
                "listed under state=cancelled")
        st, _, b = d.request("DELETE", "/v1/diagnoses/%d" % d1["id"])
        f.check(st == 409 and b.get("state") == "cancelled",
                "second DELETE -> 409 state cancelled (%s)" % st)
        st, _, b = d.request("DELETE", "/v1/diagnoses/999999")
        f.check(st == 404 and b.get("field") == "id", "unknown id -> 404")

        # A cancelled job fails its pending diagnosis in the same
        # transaction.
        own2 = [i for i in d2["job_ids"] if i != j[900]][0]
        st, _, _ = d.request("DELETE", "/v1/jobs/%d" % own2)
        f.check(st == 200, "DELETE /v1/jobs of a queued run of diagnosis 2")
        st, _, g2 = d.request("GET", "/v1/diagnoses/%d" % d2["id"])
        f.check(g2["state"] == "failed" and
                "job %d cancelled" % own2 in (g2["error"] or ""),
                "diagnosis 2 failed at once: %s %s" %
                (g2["state"], g2["error"]))
        st, _, b = d.request("DELETE", "/v1/diagnoses/%d" % d2["id"])
        f.check(st == 409 and b.get("state") == "failed",
                "DELETE of a failed diagnosis -> 409")
        # Nobody pending wants the 900 rpm run now: a third diagnosis that
        # links it cancels it.
        st, _, d3 = d.request("POST", "/v1/diagnoses", {
            "experiment": gap_set("cancel-3", [900, 1175], LONG),
            "options": options(LONG)})
        f.check(st == 202 and j[900] in d3["job_ids"],
                "diagnosis 3 shares the 900 rpm run")
        st, _, x3 = d.request("DELETE", "/v1/diagnoses/%d" % d3["id"])
        f.check(st == 200 and j[900] in x3.get("cancelled_jobs", []) and
                x3.get("kept_jobs") == [],
                "a failed or cancelled diagnosis protects no job: %s" %
                {k: x3.get(k) for k in ("cancelled_jobs", "kept_jobs")})
        kept = {n: job(d, j[n])["state"] for n in (700, 800)}
        f.check(all(s in ("queued", "running") for s in kept.values()),
                "the sweep's and the client's jobs are untouched (the "
                "worker runs them in turn): %s" % kept)
    finally:
        f.check(d.stop() == 0, "daemon exits 0")


def run(f, binary):
    d, diag_id, done = settle_by_list(f, binary)
    if done and done.get("state") == "done":
        settle_at_start(f, d, diag_id, done)
    cancel(f, binary)


if __name__ == "__main__":
    msd.main(run, sys.argv)
