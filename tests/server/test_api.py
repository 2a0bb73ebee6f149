"""Round trip of the whole API against a live millsimd.

usage: test_api.py MILLSIMD
"""
import json
import os
import re
import signal
import sqlite3
import sys
import time

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import msd  # noqa: E402

JOB_KEYS = {"id", "state", "progress", "spec", "created_at", "started_at",
            "finished_at", "error", "result"}
# Timing bounds: the issue asks start < 50 ms (measured by bench/ and
# printed here; asserted with room for a loaded CI machine) and cancel
# within 1 s; the sanitizer build gets twice that.
SANITIZED = bool(os.environ.get("MS_SANITIZED"))
START_MS = 1000 if SANITIZED else 250
CANCEL_S = 2.0 if SANITIZED else 1.0
RESULT_KEYS = {"media_count", "timestep_s", "collision_frequency_hz",
               "stressing_energy_j", "power_w", "spectrum", "energy_balance",
               "performance"}


def round_trip(f, d, spec, name):
    st, h, job = d.request("POST", "/v1/jobs", spec)
    f.check(st == 202, "%s: POST 202, got %s %s" % (name, st, job))
    f.check(h.get("location") == "/v1/jobs/%d" % job["id"],
            "%s: Location header" % name)
    f.check(JOB_KEYS <= set(job), "%s: job keys %s" % (name, sorted(job)))
    f.check(job["state"] in ("queued", "running"), "%s: new state" % name)
    f.check(job["spec"]["mill"] == spec["mill"] and
            "material" in job["spec"] and "contact" in job["spec"],
            "%s: spec has defaults" % name)
    done = d.wait_job(job["id"])
    f.check(done["state"] == "done", "%s: done, got %s (%s)" %
            (name, done["state"], done.get("error")))
    f.check(done["progress"] == 1, "%s: progress 1" % name)
    f.check(isinstance(done["result"], dict) and
            RESULT_KEYS <= set(done["result"]),
            "%s: result keys" % name)
    f.check(done["started_at"] and done["finished_at"], "%s: times" % name)
    return done


def metrics_parse(text):
    """Prometheus text -> {(name, labels): value}; raises on a bad line."""
    out = {}
    label = r'[a-zA-Z_][a-zA-Z0-9_]*="(?:[^"\\\n]|\\.)*"'
    line_re = re.compile(r'^([a-zA-Z_:][a-zA-Z0-9_:]*)'
                         r'(\{((?:%s)(?:,%s)*)\})? '
                         r'([-+0-9.eE]+|\+Inf|NaN)$' % (label, label))
    for line in text.splitlines():
        if not line or line.startswith("#"):
            if line.startswith("#"):
                assert re.match(r"^# (HELP|TYPE) [a-zA-Z_:][a-zA-Z0-9_:]* ",
                                line), line
            continue
        m = line_re.match(line)
        assert m, "bad metrics line: %r" % line
        out[(m.group(1), m.group(3) or "")] = float(m.group(4))
    return out


def run(f, binary):
    d = msd.Daemon(binary, ["--workers", "1"]).start()
    try:
        st, _, body = d.request("GET", "/healthz")
        f.check(st == 200 and body["status"] == "ok", "healthz")
        st, h, page = d.request("GET", "/")
        # The page's script is its own embedded file since issue 11 (a
        # strict CSP allows no inline script): /v1/jobs is read there.
        script = re.search(r'src="(/static/app-[0-9a-f]{12}\.js)"', page)
        st2, _, js = d.request("GET", script.group(1)) if script else (0, 0, "")
        f.check(st == 200 and h.get("content-type", "").startswith("text/html")
                and st2 == 200 and "/v1/jobs" in js, "dashboard at /")
        st, h, doc = d.request("GET", "/openapi.json")
        f.check(st == 200 and doc.get("openapi", "").startswith("3.1"),
                "openapi 3.1")
        for p in ("/v1/jobs", "/v1/jobs/{id}", "/v1/jobs/{id}/spectrum",
                  "/v1/sweeps", "/v1/sweeps/{id}", "/healthz", "/metrics",
                  "/openapi.json", "/v1/models", "/v1/predict", "/v1/fits",
                  "/v1/fits/{id}", "/v1/transfer", "/v1/transfer/{id}",
                  "/v1/experiments", "/v1/experiments/{id}",
                  "/v1/diagnoses", "/v1/diagnoses/{id}", "/v1/plans",
                  "/v1/plans/{id}", "/v1/jobs/{id}/frames/{file}",
                  "/v1/jobs/{id}/frames.tar", "/v1/jobs/{id}/collisions.csv"):
            f.check(p in doc.get("paths", {}), "openapi documents %s" % p)
        # Every $ref resolves inside the document.
        text = json.dumps(doc)
        for kind, name in set(re.findall(r'"#/components/(\w+)/(\w+)"',
                                         text)):
            f.check(name in doc.get("components", {}).get(kind, {}),
                    "openapi: #/components/%s/%s resolves" % (kind, name))

        # Round trip, both mills.
        e = round_trip(f, d, msd.emax(), "emax")
        p = round_trip(f, d, msd.planetary(), "planetary")

        # Start latency on an idle worker.
        st, _, j = d.request("POST", "/v1/jobs", msd.emax(seed=99))
        jj = d.wait_job(j["id"])
        con = sqlite3.connect(d.db)
        (lat,) = con.execute("SELECT started_at - created_at FROM jobs "
                             "WHERE id = ?", (j["id"],)).fetchone()
        con.close()
        print("start latency on an idle worker: %d ms" % lat)
        f.check(lat < START_MS, "job started within %d ms (%d ms)" %
                (START_MS, lat))

        # ETag: a conditional GET of an unchanged job is 304.
        st, h, _ = d.request("GET", "/v1/jobs/%d" % e["id"])
        etag = h.get("etag", "")
        st, h2, body = d.request("GET", "/v1/jobs/%d" % e["id"], raw=True,
                                 headers={"If-None-Match": etag})
        f.check(etag.startswith('"') and st == 304 and body == b"",
                "If-None-Match -> 304 (%s, %r)" % (st, etag))
        st, _, _ = d.request("GET", "/v1/jobs/%d" % e["id"],
                             headers={"If-None-Match": '"other"'})
        f.check(st == 200, "other ETag -> 200")

        # Dedup: identical canonical spec -> the done job, 200.
        st, h, dup = d.request("POST", "/v1/jobs", msd.emax())
        f.check(st == 200 and dup["id"] == e["id"], "dedup 200 same id")
        f.check(dup["state"] == "done" and dup["result"] is not None,
                "dedup answers the stored result")
        st, _, dup2 = d.request("POST", "/v1/jobs", msd.emax(seed=1))
        f.check(st == 200 and dup2["id"] == e["id"],
                "dedup with a default spelled out")

        # Idempotency-Key.
        hk = {"Idempotency-Key": "key-1"}
        st1, h1, a = d.request("POST", "/v1/jobs", msd.emax(seed=11),
                               headers=hk)
        st2, h2, b = d.request("POST", "/v1/jobs", msd.emax(seed=11),
                               headers={"Idempotency-Key": '"key-1"'})
        f.check(st1 == 202 and st2 == 202 and a["id"] == b["id"],
                "idempotent replay: %s %s" % (st1, st2))
        f.check(h2.get("idempotent-replayed") == "true", "replay header")
        st3, h3, c = d.request("POST", "/v1/jobs", msd.emax(seed=12),
                               headers=hk)
        f.check(st3 == 422 and c.get("field") == "Idempotency-Key" and
                h3["content-type"] == "application/problem+json",
                "same key, other body: 422")

        # Same spec queued twice -> one job.
        slow = msd.emax(seed=21, time={"settle_s": 0.01, "warmup_s": 0.01,
                                       "measure_s": 0.3})
        st, _, s1 = d.request("POST", "/v1/jobs", slow)
        st_b, _, s2 = d.request("POST", "/v1/jobs", slow)
        f.check(st == 202 and st_b == 200 and s1["id"] == s2["id"],
                "live duplicate answered with the same job")

        # Pagination: walk everything with limit 2, newest first.
        ids = []
        for seed in range(30, 35):
            st, _, j = d.request("POST", "/v1/jobs", msd.planetary(seed=seed))
            ids.append(j["id"])
        con = sqlite3.connect(d.db)
        all_ids = [r[0] for r in con.execute(
            "SELECT id FROM jobs ORDER BY id DESC")]
        con.close()
        seen, cursor, pages = [], None, 0
        while True:
            q = "/v1/jobs?limit=2" + ("&cursor=" + cursor if cursor else "")
            st, h, page = d.request("GET", q)
            f.check(st == 200 and len(page["items"]) <= 2, "page %d" % pages)
            seen += [it["id"] for it in page["items"]]
            pages += 1
            cursor = page["next_cursor"]
            if cursor is None:
                break
            f.check('rel="next"' in h.get("link", ""), "Link rel=next")
            if pages > 100:
                break
        f.check(seen == all_ids, "pagination walks every job once, newest "
                "first: %s vs %s" % (seen, all_ids))
        st, _, page = d.request("GET", "/v1/jobs?mill=planetary&limit=500")
        f.check(all(it["spec"]["mill"] == "planetary"
                    for it in page["items"]) and
                len(page["items"]) == 6, "mill filter")
        for j in ids:
            d.wait_job(j)
        st, _, page = d.request("GET", "/v1/jobs?state=done&mill=planetary")
        f.check(len(page["items"]) == 6 and
                all(it["state"] == "done" for it in page["items"]),
                "state filter")

        # Sweep: 2 speeds x 1 size x 2 fillings.
        sweep = {"mill": "emax", "speeds_rpm": [600, 900],
                 "media_diameters_mm": [10], "filling_ratios": [0.2, 0.3],
                 "time": msd.SHORT, "seed": 5}
        st, h, sw = d.request("POST", "/v1/sweeps", sweep)
        f.check(st == 202 and sw["points"] == 4 and len(sw["jobs"]) == 4,
                "sweep created: %s" % st)
        f.check(h.get("location") == "/v1/sweeps/%d" % sw["id"],
                "sweep Location")
        speeds = [j["spec"]["speed_rpm"] for j in sw["jobs"]]
        f.check(speeds == [600, 600, 900, 900], "sweep order speed-major")
        deadline = time.time() + 120
        while time.time() < deadline:
            st, _, sw2 = d.request("GET", "/v1/sweeps/%d" % sw["id"])
            if sw2["state"] not in ("queued", "running"):
                break
            time.sleep(0.05)
        f.check(sw2["state"] == "done" and
                all(j["result"] for j in sw2["jobs"]),
                "sweep done with results")
        con = sqlite3.connect(d.db)
        (njobs,) = con.execute("SELECT count(*) FROM jobs").fetchone()
        con.close()
        bad = dict(sweep, speeds_rpm=[700, 99999])
        st, _, prob = d.request("POST", "/v1/sweeps", bad)
        f.check(st == 400 and prob.get("field") == "speeds_rpm[1]",
                "invalid sweep point names its field: %s" % prob)
        con = sqlite3.connect(d.db)
        (njobs2,) = con.execute("SELECT count(*) FROM jobs").fetchone()
        (nsw,) = con.execute("SELECT count(*) FROM sweeps").fetchone()
        con.close()
        f.check(njobs2 == njobs and nsw == 1, "a bad sweep stores nothing")

        # Spectrum: JSON and CSV.
        st, h, spec = d.request("GET", "/v1/jobs/%d/spectrum" % e["id"])
        f.check(st == 200 and
                len(spec["bin_edges_j"]) == len(spec["collisions_per_s"]) + 1,
                "spectrum JSON")
        st, h, csv = d.request("GET", "/v1/jobs/%d/spectrum" % e["id"],
                               headers={"Accept": "text/csv"})
        lines = csv.strip().splitlines()
        f.check(st == 200 and h["content-type"].startswith("text/csv") and
                lines[0] == "bin_low_j,bin_high_j,collisions_per_s,media_media_per_s,media_wall_per_s" and
                len(lines) == len(spec["collisions_per_s"]) + 1,
                "spectrum CSV")

        # Cancel: a running long job and a queued one (one worker).
        longj = msd.emax(seed=77, time={"settle_s": 0.01, "warmup_s": 0.01,
                                        "measure_s": 60})
        st, _, run_j = d.request("POST", "/v1/jobs", longj)
        st, _, q_j = d.request("POST", "/v1/jobs", dict(longj, seed=78))
        d.wait_job(run_j["id"], states=("running",), timeout=30)
        st, _, cj = d.request("DELETE", "/v1/jobs/%d" % q_j["id"])
        f.check(st == 200 and cj["state"] == "cancelled", "cancel queued")
        st, _, spc = d.request("GET", "/v1/jobs/%d/spectrum" % q_j["id"])
        f.check(st == 409 and spc.get("field") == "state",
                "no spectrum for a cancelled job")
        t0 = time.time()
        st, _, cj = d.request("DELETE", "/v1/jobs/%d" % run_j["id"])
        f.check(st == 202 and cj["cancel_requested"] is True,
                "cancel running: 202")
        cj = d.wait_job(run_j["id"], timeout=10)
        dt = time.time() - t0
        print("running job cancelled in %.3f s" % dt)
        f.check(cj["state"] == "cancelled" and dt < CANCEL_S,
                "worker stopped within %.0f s (%.3f s)" % (CANCEL_S, dt))
        st, _, again = d.request("DELETE", "/v1/jobs/%d" % run_j["id"])
        f.check(st == 409, "cancel a cancelled job: 409")

        # Metrics parse and carry the expected series.
        st, h, text = d.request("GET", "/metrics")
        f.check(st == 200 and h["content-type"].startswith("text/plain"),
                "metrics content type")
        try:
            m = metrics_parse(text)
        except AssertionError as ex:
            f.check(False, str(ex))
            m = {}
        f.check(m.get(("millsim_jobs", 'state="done"'), 0) >= 10,
                "jobs gauge")
        f.check(("millsim_queue_depth", "") in m, "queue depth")
        f.check(m.get(("millsim_particle_steps_total", ""), 0) > 0,
                "particle steps")
        f.check(any(k[0] == "millsim_http_requests_total" and
                    'route="/v1/jobs/{id}"' in k[1] and 'code="200"' in k[1]
                    for k in m), "requests by route template")
        f.check(any(k[0] == "millsim_http_request_duration_seconds_bucket"
                    for k in m), "latency histogram")

        # Graceful stop with a running job: back to queued, exit 0.
        st, _, lj = d.request("POST", "/v1/jobs", dict(longj, seed=79))
        d.wait_job(lj["id"], states=("running",), timeout=30)
        rc = d.stop()
        f.check(rc == 0, "SIGTERM exits 0 (got %s)" % rc)
        con = sqlite3.connect(d.db)
        row = con.execute("SELECT state, attempts FROM jobs WHERE id = ?",
                          (lj["id"],)).fetchone()
        f.check(row == ("queued", 0), "interrupted job back to queued: %s"
                % (row,))
        f.check(con.execute("PRAGMA integrity_check").fetchone()[0] == "ok",
                "integrity")
        con.close()
    finally:
        d.stop(signal.SIGKILL)

    # Bearer token for writes.
    tok = os.path.join(d.tmp, "token")
    with open(tok, "w") as fh:
        fh.write("s3cret-token-0123456789\n")
    os.chmod(tok, 0o600)
    d2 = msd.Daemon(binary, ["--token-file", tok, "--workers", "1"],
                    db=os.path.join(d.tmp, "auth.db"), tmp=d.tmp).start()
    try:
        st, h, prob = d2.request("POST", "/v1/jobs", msd.emax())
        f.check(st == 401 and h.get("www-authenticate", "").startswith(
            "Bearer") and prob.get("field") == "Authorization",
            "401 without token")
        st, h, prob = d2.request("POST", "/v1/jobs", msd.emax(),
                                 headers={"Authorization": "Bearer nope"})
        f.check(st == 401 and "invalid_token" in h.get("www-authenticate",
                                                        ""), "401 bad token")
        st, _, j = d2.request("POST", "/v1/jobs", msd.emax(), headers={
            "Authorization": "Bearer s3cret-token-0123456789"})
        f.check(st == 202, "202 with token")
        st, _, _ = d2.request("GET", "/v1/jobs/%d" % j["id"])
        f.check(st == 200, "reads need no token")
        st, _, _ = d2.request("DELETE", "/v1/jobs/%d" % j["id"])
        f.check(st == 401, "DELETE needs the token")
        f.check(d2.stop() == 0, "exit 0")
    finally:
        d2.stop(signal.SIGKILL)

    # Queue full -> 429; shutting down -> 503 on a kept-alive connection.
    d3 = msd.Daemon(binary, ["--workers", "1", "--max-queue", "2"],
                    db=os.path.join(d.tmp, "full.db"), tmp=d.tmp).start()
    try:
        longj = msd.emax(time={"settle_s": 0.01, "warmup_s": 0.01,
                               "measure_s": 60})
        st, _, j = d3.request("POST", "/v1/jobs", dict(longj, seed=1))
        d3.wait_job(j["id"], states=("running",), timeout=30)
        for seed in (2, 3):
            st, _, _ = d3.request("POST", "/v1/jobs", dict(longj, seed=seed))
            f.check(st == 202, "fills the queue")
        st, h, prob = d3.request("POST", "/v1/jobs", dict(longj, seed=4))
        f.check(st == 429 and h.get("retry-after") and
                h.get("content-type") == "application/problem+json",
                "queue full: 429 + Retry-After (%s)" % st)
        st, _, _ = d3.request("POST", "/v1/jobs", dict(longj, seed=1))
        f.check(st == 200, "a duplicate still answers when full")
        conn, conn2 = d3.conn(), d3.conn()
        for cn in (conn, conn2):  # two kept-alive connections
            cn.request("GET", "/healthz")
            cn.getresponse().read()
        d3.proc.send_signal(signal.SIGTERM)

        def draining():  # the signal is handled by another thread, later
            conn2.request("GET", "/healthz")
            r2 = conn2.getresponse()
            r2.read()
            return r2.status == 503

        msd.eventually(draining, 10, interval=0.05)
        conn.request("POST", "/v1/jobs", body=json.dumps(msd.emax(seed=5)),
                     headers={"Content-Type": "application/json"})
        r = conn.getresponse()
        body = json.loads(r.read())
        f.check(r.status == 503 and r.getheader("Retry-After") and
                body.get("type") == "/problems/shutting-down",
                "503 while shutting down (%s)" % r.status)
        conn.close()  # an early answer closes a connection with a body
        conn2.request("GET", "/healthz")
        r = conn2.getresponse()
        r.read()
        f.check(r.status == 503, "healthz says draining")
        conn2.close()
        rc = d3.proc.wait(30)
        d3.proc = None
        d3.log.close()
        f.check(rc == 0, "exit 0 after draining (%s)" % rc)
        con = sqlite3.connect(d3.db)
        states = sorted(r[0] for r in con.execute("SELECT state FROM jobs"))
        con.close()
        f.check(states == ["queued"] * 3, "all jobs queued after stop: %s" %
                states)
    finally:
        d3.stop(signal.SIGKILL)


if __name__ == "__main__":
    msd.main(run, sys.argv)
