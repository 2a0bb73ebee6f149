"""A diagnosis report is computed outside every transaction (server/api/
gap_settle.h), against a live daemon, and survives a kill while it is.

usage: test_gap_report.py MILLSIMD

The daemon runs with --busy-timeout 1000: a writer waits at most 1 s for
the database's write lock.

1. test_gap_size.py's Emax size set on nine conditions, its passing a
   placeholder, is diagnosed with short DEM windows; POST /v1/grinding of
   each baseline job gives the "lab" (sizes read 1.25 x too large, 2 %
   noise). The lab set with its material not given (fitted as nuisance
   parameters) and compound causes: a report that takes seconds (15 s on
   this 2-core machine), over every job already done.
2. Its POST answers 202 with state running at progress 1: the report was
   not computed in the request; the gauge millsim_diagnosis_reports_computing
   says 1 (and 0 once the reports are done, with their count).
3. While the report is computed: POST /v1/jobs of a new job and POST
   /v1/experiments are answered 202 and 201, so neither waited more than
   the 1 s busy timeout for the lock; the diagnosis must still be running
   after both (else the set was too cheap to test anything, and the test
   fails saying so).
4. kill -9 while it is still running, restart on the same file: the
   diagnosis is done, with the lab set's 27 psd measurements and the
   material fitted.
5. The same lab set with other options (max_causes 2): once the log says
   its report is being computed, DELETE cancels it (200), and the
   computation gives up at its next fit (gap_diagnose_until): the log says
   the report was abandoned and has no line of it done, the GET still says
   cancelled, the gauge is back at 0 and only finished reports are counted;
   a SIGTERM then exits 0, and after a restart the first diagnosis is still
   done and the second still cancelled.
6. A third (other options) whose report is being computed when SIGTERM
   comes: the daemon exits 0 without waiting for it (the log says so, and
   has no line of that report done), and the next start computes it.
"""
import os
import sys
import time

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import msd  # noqa: E402
import test_gap_size as tgs  # noqa: E402

CONDITIONS = [(n, phi) for n in (800, 1000, 1200) for phi in (0.1, 0.2, 0.3)]
ARGS = ["--workers", "2", "--busy-timeout", "1000", "--log-level", "info"]


def lab_set(f, d):
    """Steps 1: the placeholder diagnosis, its kinetics, the lab set."""
    st, h, g = d.request("POST", "/v1/diagnoses",
                         {"experiment": tgs.size_set(tgs.placeholder),
                          "options": tgs.OPTIONS})
    f.check(st == 202, "placeholder diagnosis queued: %s %s" % (st, g))
    done = d.wait_state(f, h.get("location", "/v1/diagnoses/0"), 240)
    if done is None or done["state"] != "done":
        f.check(False, "placeholder diagnosis done: %s" %
                (done and done.get("error")))
        return None
    _, psds = tgs.base_kinetics(f, d, done, len(CONDITIONS))
    if psds is None:
        return None
    s = tgs.size_set(tgs.lab_passing(psds, 24))
    s["powder"] = {k: v for k, v in tgs.POWDER.items() if k != "breakage"}
    return s


def state_of(d, diag_id):
    st, _, g = d.request("GET", "/v1/diagnoses/%d" % diag_id)
    return g if st == 200 else {}


def writes_meanwhile(f, d, diag_id):
    """Step 3: two writers while the report is computed."""
    spec = msd.emax(speed_rpm=777, time={"settle_s": 0.01, "warmup_s": 0.01,
                                         "measure_s": 0.01})
    st, _, j = d.request("POST", "/v1/jobs", spec)
    f.check(st == 202, "a job POSTed while the report is computed: %s %s" %
            (st, j))
    st, _, e = d.request("POST", "/v1/experiments",
                         {"name": "meanwhile", "measurements": [
                             {"id": "p%d" % n, "observable": "power_w",
                              "value": 0.02 * n, "sigma": 0.5,
                              "conditions": tgs.conditions(n, 0.2)}
                             for n in (900, 1100)]})
    f.check(st == 201, "a set POSTed while the report is computed: %s %s" %
            (st, e))
    g = state_of(d, diag_id)
    f.check(g.get("state") == "running",
            "the report is still being computed after both writes (%s): "
            "otherwise this test proves nothing" % g.get("state"))


def run(f, binary):
    tgs.CONDITIONS = CONDITIONS
    d = msd.Daemon(binary, ARGS).start()
    first = second = None
    try:
        lab = lab_set(f, d)
        if lab is None:
            return
        opts = dict(tgs.OPTIONS, max_causes=3)
        st, h, g = d.request("POST", "/v1/diagnoses",
                             {"experiment": lab, "options": opts})
        first = g.get("id")
        f.check(st == 202 and g.get("state") == "running" and
                g.get("progress") == 1 and g.get("report") is None,
                "every job done: 202, running at progress 1, no report yet "
                "(%s %s %s)" % (st, g.get("state"), g.get("progress")))
        if first is None:
            return
        f.check(msd.eventually(lambda: msd.metric(
            d, "millsim_diagnosis_reports_computing") == 1, 30),
            "the gauge of reports being computed is 1")
        writes_meanwhile(f, d, first)
        g = state_of(d, first)
        f.check(g.get("state") == "running",
                "still running just before the kill: %s" % g.get("state"))
        d.kill9()
    finally:
        if d.proc is not None:
            d.stop()
    d.start()
    try:
        g = d.wait_state(f, "/v1/diagnoses/%d" % first, 240) or {}
        r = g.get("report") or {}
        f.check(g.get("state") == "done" and
                len(r.get("gap", {}).get("per_measurement", [])) == 27 and
                r.get("material", {}).get("source") == "fitted",
                "after kill -9 and a restart the report is computed again: "
                "%s, material %s" % (g.get("state"),
                                     r.get("material", {}).get("source")))
        opts = dict(tgs.OPTIONS, max_causes=2)
        st, h, g2 = d.request("POST", "/v1/diagnoses",
                              {"experiment": lab, "options": opts})
        second = g2.get("id")
        f.check(st == 202 and g2.get("state") == "running" and
                second != first,
                "other options: a second diagnosis, running (%s %s)" %
                (st, g2.get("state")))
        msd.wait_for(lambda: "diagnosis %d: computing" % (second or 0) in
                     msd.log_text(d), 60,
                     "the worker to start the second diagnosis's report")
        st, _, c = d.request("DELETE", "/v1/diagnoses/%d" % (second or 0))
        f.check(st == 200 and c.get("state") == "cancelled",
                "DELETE while its report is computed -> cancelled: %s %s" %
                (st, c))
        gone = "diagnosis %d: report abandoned" % (second or 0)
        f.check(msd.wait_for(lambda: gone in msd.log_text(d), 240,
                             "the worker to abandon the cancelled report"),
                "DELETE: the report being computed is abandoned")
        print("".join(ln for ln in msd.log_text(d).splitlines(True)
                      if "report abandoned" in ln or "computed in" in ln))
        f.check("diagnosis %d: 9 runs" % (second or 0) not in
                msd.log_text(d),
                "the cancelled report was not finished")
        f.check(state_of(d, second or 0).get("state") == "cancelled",
                "still cancelled after the worker gave up")
        f.check(msd.metric(d, "millsim_diagnosis_reports_computing") == 0 and
                msd.metric(d, "millsim_diagnosis_report_seconds_count") == 1,
                "after the reports: the gauge 0, the one finished report "
                "counted (since the restart), not the abandoned one")
    finally:
        f.check(d.stop() == 0, "SIGTERM: exit 0")
    d.start()
    third = None
    try:
        f.check(state_of(d, first).get("state") == "done" and
                state_of(d, second or 0).get("state") == "cancelled",
                "after a restart: the first done, the second cancelled")
        opts = dict(tgs.OPTIONS, max_causes=3, next={"budget": 2})
        st, h, g3 = d.request("POST", "/v1/diagnoses",
                              {"experiment": lab, "options": opts})
        third = g3.get("id", 0)
        msd.wait_for(lambda: "diagnosis %d: computing" % third in
                     msd.log_text(d), 60,
                     "the worker to start the third diagnosis's report")
    finally:
        f.check(d.stop() == 0, "SIGTERM while a report is computed: exit 0")
    f.check("stopped while a report was being computed" in msd.log_text(d) and
            "diagnosis %d: 9 runs" % third not in msd.log_text(d),
            "the stop did not wait for the report")
    d.start()
    try:
        g = d.wait_state(f, "/v1/diagnoses/%d" % third, 240) or {}
        f.check(g.get("state") == "done" and g.get("report"),
                "the report the stop left is computed at the next start: %s"
                % g.get("state"))
    finally:
        f.check(d.stop() == 0, "exit 0 after the last restart")


if __name__ == "__main__":
    msd.main(run, sys.argv)
