"""What the dashboard rests on (issue 11), against a live daemon.

usage: test_dashboard_api.py MILLSIMD

1. The page and its assets: a strict CSP (script-src 'self', nothing
   inline, nothing from elsewhere in page, script or styles), content-
   hashed /static/ names kept a year, Chart.js byte for byte Debian's,
   ETag and 304 on each, /favicon.ico, 404 for a name that is no asset.
2. The summary view of /v1/jobs: no spectrum, per-contact split or
   performance, under half the bytes of the full list; ETag and 304 while
   nothing changes, a new tag once something does.
3. warned=true lists the jobs whose result has warnings, and only them;
   sweep= the points of a sweep; bad values of view, warned, sweep,
   format answered 400 naming the parameter.
4. queue_position counts the queued jobs up to a job (the claim order);
   eta_s of a running job in its summary.
5. GET /v1/sweeps (state, counts, warned, links, pages) and a sweep's
   summary view; the spectrum as CSV through ?format=csv.
6. Migration 0007 counts the warnings of results stored before it.
7. The outputs a job keeps are linked from it (issue 20): links.frames
   (frames.tar) exactly when the spec asks for output.frames,
   links.collisions exactly when it asks for output.collisions, in the
   full object and in the summary view.
8. POST /v1/jobs?dry_run=true prices a spec with a submit's checks and
   stores nothing.
"""
import os
import re
import sqlite3
import sys
import time

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import msd  # noqa: E402

CHARTJS = "/usr/share/javascript/chart.js/chart.min.js"
LONG = {"settle_s": 0.01, "warmup_s": 0.01, "measure_s": 10}
SOUND = {"settle_s": 0.02, "warmup_s": 0.1, "measure_s": 0.26}


def page_and_assets(f, d):
    st, h, page = d.request("GET", "/")
    csp = h.get("content-security-policy", "")
    f.check(st == 200 and "script-src 'self';" in csp and
            "default-src 'none'" in csp and "unsafe" not in csp and
            "connect-src 'self'" in csp, "strict CSP: %s" % csp)
    st2, _, _ = d.request("GET", "/", headers={"If-None-Match": h["etag"]},
                          raw=True)
    f.check(st2 == 304, "the page revalidates: %s" % st2)
    f.check(not re.search(r"<script(?![^>]*\bsrc=)", page) and
            "style=" not in page and "<style" not in page,
            "no inline script or style in the page")
    urls = re.findall(r'(?:src|href)="(/static/[^"]+)"', page)
    kinds = {os.path.splitext(u)[1] for u in urls}
    stems = sorted(re.sub(r"-[0-9a-f]{12}\.\w+$", "", u[len("/static/"):])
                   + os.path.splitext(u)[1] for u in urls)
    f.check(kinds == {".js", ".css", ".svg"} and stems == sorted([
        "favicon.svg", "app.css", "chart.js", "plot.js", "app.js",
        "gap.js", "gapsize.js", "compare.js", "grind.js"]),
            "the page names its nine assets, each by its content hash: %s" %
            urls)
    types = {".js": "text/javascript", ".css": "text/css",
             ".svg": "image/svg+xml"}
    for u in urls:
        st, h, body = d.request("GET", u, raw=True)
        ext = os.path.splitext(u)[1]
        f.check(st == 200 and h["content-type"].startswith(types[ext]) and
                h.get("cache-control") ==
                "public, max-age=31536000, immutable" and h.get("etag"),
                "%s: %s %s %s" % (u, st, h.get("content-type"),
                                  h.get("cache-control")))
        f.check(re.match(r"/static/[a-z]+-[0-9a-f]{12}\.[a-z]+$", u) and
                h["etag"].strip('"') in u, "%s is named by its hash" % u)
        st, _, _ = d.request("GET", u, headers={"If-None-Match": h["etag"]},
                             raw=True)
        f.check(st == 304, "%s revalidates with 304" % u)
        if "/chart-" in u:
            with open(CHARTJS, "rb") as fh:
                f.check(body == fh.read(), "Chart.js is Debian's, byte for byte")
        else:
            # An SVG names its namespace with a URL that is never fetched.
            text = body.decode().replace('xmlns="http://www.w3.org/2000/svg"', "")
            f.check("http://" not in text and "https://" not in text and
                    "//cdn" not in text, "%s names nothing outside" % u)
    st, h, _ = d.request("GET", "/favicon.ico", raw=True)
    f.check(st == 200 and h["content-type"] == "image/svg+xml", "favicon")
    st, _, p = d.request("GET", "/static/app-000000000000.js")
    f.check(st == 404 and p["type"] == "/problems/not-found", "no such asset")


def summary_and_filters(f, d):
    ids = {}
    for name, spec in (("sound", msd.emax(speed_rpm=1600, filling_ratio=0.05,
                                          time=dict(SOUND))),
                       ("warned", msd.emax(time=dict(msd.SHORT,
                                                     timestep_fraction=1)))):
        st, _, j = d.request("POST", "/v1/jobs", spec)
        ids[name] = j["id"]
        d.wait_job(j["id"])
    st, _, sw = d.request("POST", "/v1/sweeps", {
        "mill": "emax", "speeds_rpm": [700, 900], "media_diameters_mm": [10],
        "filling_ratios": [0.3], "time": dict(msd.SHORT)})
    sweep_ids = [j["id"] for j in sw["jobs"]]
    for i in sweep_ids:
        d.wait_job(i)
    st, h, full = d.request("GET", "/v1/jobs", raw=True)
    st, h, summ = d.request("GET", "/v1/jobs?view=summary", raw=True)
    f.check(len(summ) * 2 < len(full), "summary %d bytes, full %d" %
            (len(summ), len(full)))
    st, h, page = d.request("GET", "/v1/jobs?view=summary")
    etag = h.get("etag", "")
    for j in page["items"]:
        r = j["result"]
        f.check(r is not None and "spectrum" not in r and "by_contact" not in r
                and "performance" not in r and isinstance(r["warnings"], list)
                and "stderr" in r and set(r["energy_balance"]) == {"residual_rel"}
                and j["warned"] == bool(r["warnings"]) and "eta_s" in j,
                "summary of job %d" % j["id"])
        st, _, one = d.request("GET", "/v1/jobs/%d?view=summary" % j["id"])
        f.check(st == 200 and one == j, "one job's summary = its list entry")
    st, h2, body = d.request("GET", "/v1/jobs?view=summary",
                             headers={"If-None-Match": etag}, raw=True)
    f.check(etag.startswith('"') and st == 304 and body == b"",
            "an unchanged list is a 304: %s" % st)
    st, _, j = d.request("POST", "/v1/jobs", msd.emax(seed=77))
    d.wait_job(j["id"])
    st, h3, _ = d.request("GET", "/v1/jobs?view=summary",
                          headers={"If-None-Match": etag}, raw=True)
    f.check(st == 200 and h3.get("etag") != etag, "a changed list: new tag")

    st, _, allj = d.request("GET", "/v1/jobs")
    warned = sorted(x["id"] for x in allj["items"]
                    if x["result"] and x["result"]["warnings"])
    st, _, wl = d.request("GET", "/v1/jobs?warned=true")
    st, _, nl = d.request("GET", "/v1/jobs?warned=false&view=summary")
    f.check(ids["warned"] in warned and ids["sound"] not in warned and
            sorted(x["id"] for x in wl["items"]) == warned and
            sorted(x["id"] for x in nl["items"]) ==
            sorted(x["id"] for x in allj["items"] if x["id"] not in warned),
            "warned filter: %s" % warned)
    codes = [w["code"] for x in wl["items"] if x["id"] == ids["warned"]
             for w in x["result"]["warnings"]]
    f.check("energy_balance" in codes and "large_timestep" in codes,
            "the whole Rayleigh step: %s" % codes)
    st, _, sl = d.request("GET", "/v1/jobs?sweep=%d&view=summary" % sw["id"])
    f.check(sorted(x["id"] for x in sl["items"]) == sorted(sweep_ids),
            "sweep filter: the sweep's points")
    st, h, p = d.request("GET", "/v1/jobs?sweep=%d&limit=1" % sw["id"])
    f.check("sweep=%d" % sw["id"] in h.get("link", "") and p["next_cursor"],
            "the next page keeps the filter: %s" % h.get("link"))
    for q, field in (("view=spectra", "view"), ("warned=yes", "warned"),
                     ("sweep=abc", "sweep"), ("sweep=0", "sweep")):
        st, _, p = d.request("GET", "/v1/jobs?" + q)
        f.check(st == 400 and p["field"] == field, "%s -> 400 %s" % (q, field))
    st, _, p = d.request("GET", "/v1/jobs/%d?bogus=1" % ids["sound"])
    f.check(st == 400 and p["field"] == "bogus", "unknown query on a job")
    return ids, sw["id"]


def sweeps(f, d, sweep_id):
    st, _, sw2 = d.request("POST", "/v1/sweeps", {
        "mill": "emax", "speeds_rpm": [650], "media_diameters_mm": [10],
        "filling_ratios": [0.3], "time": dict(msd.SHORT)})
    d.wait_job(sw2["jobs"][0]["id"])
    st, h, lst = d.request("GET", "/v1/sweeps")
    items = {s["id"]: s for s in lst["items"]}
    s = items.get(sweep_id, {})
    f.check(st == 200 and [x["id"] for x in lst["items"]][:2] ==
            [sw2["id"], sweep_id] and s.get("state") == "done" and
            s.get("points") == 2 and s["counts"]["done"] == 2 and
            s["links"]["jobs"] == "/v1/jobs?sweep=%d" % sweep_id and
            s["grid"]["speeds_rpm"] == [700, 900] and "jobs" not in s,
            "sweep list: %s" % s)
    st, _, one = d.request("GET", "/v1/sweeps/%d" % sweep_id)
    warned = sum(1 for j in one["jobs"] if j["result"]["warnings"])
    f.check(s.get("warned") == warned, "sweep's warned count %s" % warned)
    st, h1, p1 = d.request("GET", "/v1/sweeps?limit=1")
    f.check(len(p1["items"]) == 1 and p1["next_cursor"] and
            'rel="next"' in h1.get("link", ""), "sweep pages")
    st, _, _ = d.request("GET", "/v1/sweeps", headers={"If-None-Match": h["etag"]},
                         raw=True)
    f.check(st == 304, "sweep list 304")
    st, h, summ = d.request("GET", "/v1/sweeps/%d?view=summary" % sweep_id)
    f.check(st == 200 and all("spectrum" not in j["result"] and "eta_s" in j
                              for j in summ["jobs"]), "sweep's summary view")
    st, _, _ = d.request("GET", "/v1/sweeps/%d?view=summary" % sweep_id,
                         headers={"If-None-Match": h["etag"]}, raw=True)
    f.check(st == 304, "sweep summary 304")
    st, _, p = d.request("GET", "/v1/sweeps/%d?view=x" % sweep_id)
    f.check(st == 400 and p["field"] == "view", "sweep view=x -> 400")
    jid = one["jobs"][0]["id"]
    st, h, csv = d.request("GET", "/v1/jobs/%d/spectrum?format=csv" % jid)
    rows = csv.strip().split("\r\n")
    f.check(st == 200 and h["content-type"].startswith("text/csv") and
            len(rows) == 61 and rows[0] == "bin_low_j,bin_high_j,collisions_per_s,media_media_per_s,media_wall_per_s",
            "spectrum ?format=csv")
    st, h, js = d.request("GET", "/v1/jobs/%d/spectrum?format=json" % jid)
    f.check(st == 200 and len(js["collisions_per_s"]) == 60, "format=json")
    st, _, p = d.request("GET", "/v1/jobs/%d/spectrum?format=xml" % jid)
    f.check(st == 400 and p["field"] == "format", "format=xml -> 400")


def queue(f, binary):
    d = msd.Daemon(binary, ["--workers", "1"]).start()
    try:
        ids = []
        for seed in (1, 2, 3):
            st, _, j = d.request("POST", "/v1/jobs",
                                 msd.emax(seed=seed, time=dict(LONG)))
            ids.append(j["id"])
        deadline = time.time() + (120 if os.environ.get("MS_SANITIZED") else 40)
        while time.time() < deadline:
            st, _, run = d.request("GET", "/v1/jobs/%d?view=summary" % ids[0])
            if run["state"] == "running" and run["progress"] >= 0.01:
                break
            time.sleep(0.05)
        f.check(run["state"] == "running" and run["queue_position"] is None and
                isinstance(run["eta_s"], float) and run["eta_s"] > 0,
                "running: eta_s %s" % run.get("eta_s"))
        st, _, full = d.request("GET", "/v1/jobs/%d" % ids[0])
        f.check("eta_s" not in full, "eta_s only in the summary")
        pos = [d.request("GET", "/v1/jobs/%d" % i)[2]["queue_position"]
               for i in ids[1:]]
        f.check(pos == [1, 2], "queue positions %s" % pos)
        st, _, lst = d.request("GET", "/v1/jobs?state=queued&view=summary")
        f.check([x["queue_position"] for x in lst["items"]] == [2, 1],
                "positions in the list (newest first)")
        d.request("DELETE", "/v1/jobs/%d" % ids[1])
        st, _, j3 = d.request("GET", "/v1/jobs/%d" % ids[2])
        f.check(j3["queue_position"] == 1, "moves up when one ahead leaves")
        for i in (ids[2], ids[0]):
            d.request("DELETE", "/v1/jobs/%d" % i)
    finally:
        d.stop()


def migration(f, binary, d, warned_id):
    """Drop what 0007 made and run its text again on the stored results.

    The text is run here rather than by lowering user_version, which would
    make the daemon re-apply every later migration as well (0009 would find
    its tables already there). That the daemon applies pending migrations
    in order is tested with every fresh database."""
    st, _, j = d.request("GET", "/v1/jobs/%d" % warned_id)
    n = len(j["result"]["warnings"])
    d.stop()
    con = sqlite3.connect(d.db)
    con.execute("DROP INDEX results_warned")
    con.execute("ALTER TABLE results DROP COLUMN warnings")
    con.commit()
    with open(os.path.join(os.path.dirname(os.path.abspath(__file__)), "..",
                           "..", "schema", "0007_warnings.sql")) as sql:
        con.executescript(sql.read())
    con.close()
    d.start()
    con = sqlite3.connect(d.db)
    got = con.execute("SELECT warnings FROM results WHERE job_id = ?",
                      (warned_id,)).fetchone()
    con.close()
    f.check(got == (n,) and n >= 2, "0007 counted %s warnings (%d)" % (got, n))
    st, _, wl = d.request("GET", "/v1/jobs?warned=true")
    f.check(warned_id in [x["id"] for x in wl["items"]], "warned after it")


def output_links(f, d):
    """links.frames and links.collisions follow the spec's output (the
    collision link once the run has begun its log: checked when done)."""
    tiny = {"settle_s": 0.01, "warmup_s": 0.01, "measure_s": 0.02}
    outs = {"both": {"frames": {"every_s": 0.01},
                     "collisions": {"max_events": 10}},
            "frames": {"frames": {"every_s": 0.01}},
            "collisions": {"collisions": {"max_events": 10}},
            "none": None}
    ids = {}
    for name, out in outs.items():
        spec = msd.emax(filling_ratio=0.05, speed_rpm=1300 + len(name),
                        time=dict(tiny))
        if out is not None:
            spec["output"] = out
        st, _, j = d.request("POST", "/v1/jobs", spec)
        f.check(st == 202, "%s: queued (%s)" % (name, st))
        ids[name] = j["id"]
        # frames.tar is linked from the start: the spec alone says so
        f.check((j["links"].get("frames") is not None) == bool(out and "frames" in out),
                "%s: frames link at the submit: %s" % (name, j["links"]))
    for name, out in outs.items():
        j = d.wait_job(ids[name], timeout=90)
        f.check(j["state"] == "done", "%s: done (%s)" % (name, j["state"]))
        want_f = "/v1/jobs/%d/frames.tar" % j["id"]
        want_c = "/v1/jobs/%d/collisions.csv" % j["id"]
        for view in ("", "?view=summary"):
            links = d.request("GET", "/v1/jobs/%d%s" % (j["id"], view))[2]["links"]
            f.check(links.get("frames") == (want_f if out and "frames" in out else None)
                    and links.get("collisions") ==
                    (want_c if out and "collisions" in out else None),
                    "%s%s: links %s" % (name, view, links))
    # The frames link answers a tar.
    j = d.request("GET", "/v1/jobs/%d" % ids["both"])[2]
    st, h, _ = d.request("GET", j["links"]["frames"], raw=True)
    f.check(st == 200 and h["content-type"] == "application/x-tar",
            "frames link of job %d answers a tar: %s %s"
            % (j["id"], st, h.get("content-type")))


def dry_run(f, d):
    """POST /v1/jobs?dry_run=true: a submit's checks and its cost, nothing
    stored; the cost is the one the job then carries."""
    spec = msd.emax(filling_ratio=0.05, speed_rpm=1234, seed=77)
    before = d.request("GET", "/v1/jobs?limit=200&view=summary")[2]["items"]
    st, _, dry = d.request("POST", "/v1/jobs?dry_run=true", spec)
    after = d.request("GET", "/v1/jobs?limit=200&view=summary")[2]["items"]
    f.check(st == 200 and dry["dry_run"] is True and dry["spec"]["seed"] == 77 and
            dry["spec"]["media_count"] == 7 and len(after) == len(before),
            "a dry run answers the resolved spec and stores nothing: %s" % st)
    st, _, p = d.request("POST", "/v1/jobs?dry_run=true",
                         msd.emax(contact={"restitution": 2}))
    f.check(st == 400 and p["field"] == "contact.restitution",
            "a dry run refuses what a submit refuses: %s %s" % (st, p.get("field")))
    st, _, p = d.request("POST", "/v1/jobs?dry_run=yes", spec)
    f.check(st == 400 and p["field"] == "dry_run", "dry_run=yes is 400: %s" % st)
    st, _, j = d.request("POST", "/v1/jobs?dry_run=false", spec)
    f.check(st == 202 and j["cost"]["particle_steps"] == dry["cost"]["particle_steps"],
            "the submitted job costs what the dry run said: %s vs %s"
            % (j.get("cost"), dry["cost"]))
    d.request("DELETE", "/v1/jobs/%d" % j["id"])


def run(f, binary):
    d = msd.Daemon(binary, ["--workers", "2"]).start()
    try:
        page_and_assets(f, d)
        ids, sweep_id = summary_and_filters(f, d)
        sweeps(f, d, sweep_id)
        migration(f, binary, d, ids["warned"])
        output_links(f, d)
        dry_run(f, d)
    finally:
        d.stop()
    queue(f, binary)


if __name__ == "__main__":
    msd.main(run, sys.argv)
