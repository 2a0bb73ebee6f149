"""A diagnosis's size distributions in a real browser (issue 22), against a
live millsimd.

usage: test_dashboard_gap_size.py MILLSIMD SCREENSHOT_DIR

The browser, the refusing proxy and the daemon are those of
test_dashboard.py. The set is that of tests/server/test_gap_size.py: four
Emax conditions x three grinding times, psd at 9 sizes.

1. A placeholder set is diagnosed with very short DEM windows (its four
   baseline runs queue and run).
2. The "lab": POST /v1/grinding on each baseline job gives the kinetics of
   the set's powder at the three times, read by an instrument whose sizes
   are 1.25 x too large, with 2 % noise in passing. Its diagnosis reuses
   every job and names sizing_offset.
3. The report: every psd measurement carries t_s, sizes_um,
   simulated_passing equal to the grinding kinetics of its own job at its
   sizes, cause_passing, and cause_simulated = factor x simulated (the
   offset scales the x50 the instrument reads, docs/gap.md).
4. The page (#diagnosis/N): one psd chart per condition, each with one
   measured set, one raw-DEM curve and one cause curve per time (curves =
   conditions x times), every point the API's (measured passing and σ of
   the stored set as points and error bars, the curves the report's), the
   axes ranged to the data with units; x50(t): one measured set (bars:
   measured x sigma_log), one raw and one cause curve per condition, each
   point the report's; the cause's curves nearer the measured points than
   the raw DEM's (the χ² of each chart falls). Screenshots at 1400 and
   800 px; no console error; nothing through the proxy.
"""
import math
import os
import sys
import tempfile
import time

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, HERE)
sys.path.insert(0, os.path.join(HERE, "..", "server"))
import msd  # noqa: E402
import test_dashboard as td  # noqa: E402
import test_gap_size as gs  # noqa: E402  (the set, its powder, passing_at)


def wait_final(d, path, timeout):
    return d.wait(path, lambda g: g["state"] in ("done", "failed"), timeout,
                  path)


def make_diagnosis(f, d):
    """The lab's diagnosis (done) and its stored set."""
    st, _, g = d.request("POST", "/v1/diagnoses",
                         {"experiment": gs.size_set(gs.placeholder),
                          "options": gs.OPTIONS})
    f.check(st == 202, "placeholder size diagnosis queued: %s %s" % (st, g))
    done = wait_final(d, "/v1/diagnoses/%d" % g["id"], 240)
    if not f.check(done["state"] == "done",
                   "placeholder diagnosis done: %s" % done.get("error")):
        return None, None, None
    base, psds = gs.base_kinetics(f, d, done, len(gs.CONDITIONS))
    if psds is None:
        return None, None, None
    lab = gs.lab_passing(psds, 22)

    st, _, g2 = d.request("POST", "/v1/diagnoses",
                          {"experiment": gs.size_set(lab),
                           "options": gs.OPTIONS})
    f.check(st in (200, 202), "lab diagnosis accepted: %s" % st)
    g2 = wait_final(d, "/v1/diagnoses/%d" % g2["id"], 120)
    f.check(g2["state"] == "done" and g2["report"]["cause"] == "sizing_offset",
            "lab diagnosis names sizing_offset: %s" %
            (g2.get("report") or {}).get("cause"))
    st, _, s = d.request("GET", "/v1/experiments/%d" % g2["experiment_id"])
    f.check(st == 200, "the stored set: %s" % st)
    return g2, s["set"], (base, psds)


def check_report(f, rep, kin):
    """The report's size curves (3 above)."""
    base, psds = kin
    cond = {("s%d-t%.0f" % (i, t)): (i, t) for i in range(len(gs.CONDITIONS))
            for t in gs.TIMES}
    factor = [c for c in rep["candidates"]
              if c["effect"] == "sizing_offset"][0]["params"]["factor"]
    worst_q = worst_x = 0.0
    for p in rep["gap"]["per_measurement"]:
        i, t = cond[p["id"]]
        ok = (p["t_s"] == t and p["sizes_um"] == gs.SIZES and
              len(p["simulated_passing"]) == len(gs.SIZES) and
              len(p["cause_passing"]) == len(gs.SIZES))
        f.check(ok, "%s: t_s, sizes_um and both curves of 9 sizes" % p["id"])
        if not ok:
            continue
        for x, q in zip(gs.SIZES, p["simulated_passing"]):
            worst_q = max(worst_q, abs(q - gs.passing_at(psds[i][t], x)))
        worst_x = max(worst_x, abs(p["cause_simulated"] /
                                   (factor * p["simulated"]) - 1))
    # grind_passing_at and passing_at are the same log-linear reading of
    # the same sieves; the grinding reply rounds its passing.
    f.check(worst_q < 1e-4, "raw DEM curve = the job's grinding kinetics at "
            "the measured sizes (worst |dQ| %.2g)" % worst_q)
    f.check(worst_x < 1e-9, "cause x50 = factor %.4f x raw x50 (worst rel "
            "%.2g)" % (factor, worst_x))


def chi2(meas, curve):
    return sum(((m["y"] - c["y"]) / s) ** 2 for m, c, s in
               zip(meas["data"], curve["data"], meas["errorBars"]))


CHARTS_JS = """
    return [...document.querySelectorAll('#diagnosis-psd-charts canvas')].map(c => {
      const ch = Chart.getChart(c);
      return {id: c.id, condition: c.parentNode.dataset.condition,
              title: ch ? ch.options.plugins.title.text : null,
              sets: ch ? ch.data.datasets.map(d => ({label: d.label, kind: d.msKind,
                id: d.msId || null, t: d.msT ?? null, cond: d.msCond || null, data: d.data,
                errorBars: d.errorBars || null, dash: (d.borderDash || []).length > 0})) : null};
    });"""


def check_page(f, b, g2, theset, shots):
    rep = g2["report"]
    per = {p["id"]: p for p in rep["gap"]["per_measurement"]}
    meas = {m["id"]: m for m in theset["measurements"]}
    b.hash("#diagnosis/%d" % g2["id"])
    b.until("const c = Chart.getChart(document.getElementById('diagnosis-x50-chart'));"
            "return c && c.data.datasets.length > 0 && "
            "!document.getElementById('diagnosis-sizes').hidden", 30,
            "size charts drawn")
    charts = b.js(CHARTS_JS)
    nc, nt = len(gs.CONDITIONS), len(gs.TIMES)
    f.check(len(charts) == nc, "one psd chart per condition: %d" % len(charts))
    kinds = [s["kind"] for c in charts for s in c["sets"]]
    f.check(kinds.count("dem") == nc * nt and kinds.count("cause") == nc * nt
            and kinds.count("measured") == nc * nt,
            "curves = conditions x times: %d raw, %d cause, %d measured" %
            (kinds.count("dem"), kinds.count("cause"), kinds.count("measured")))
    bad, better = [], 0
    for c in charts:
        ids = set()
        for s in c["sets"]:
            p, m = per[s["id"]], meas[s["id"]]
            ids.add(s["id"])
            xs = [q["x"] for q in s["data"]]
            ys = [q["y"] for q in s["data"]]
            if s["kind"] == "measured":
                ok = (xs == m["sizes_um"] and ys == m["passing"] and
                      s["errorBars"] == m["sigma"] and
                      all(e > 0 for e in s["errorBars"]))
            else:
                want = p["simulated_passing" if s["kind"] == "dem"
                         else "cause_passing"]
                ok = xs == p["sizes_um"] and ys == want and \
                    s["dash"] == (s["kind"] == "cause")
            if not ok or s["t"] != p["t_s"] or "t = %g s" % p["t_s"] not in s["label"]:
                bad.append((c["id"], s["label"]))
        conds = {gs.conditions(*gs.CONDITIONS[int(i[1])])["speed_rpm"] for i in ids}
        f.check(len(conds) == 1 and ("%d rpm" % conds.pop()) in c["condition"]
                and c["condition"] in c["title"],
                "%s: one condition, named in its title: %r" % (c["id"], c["title"]))
        by_t = {}
        for s in c["sets"]:
            by_t.setdefault(s["t"], {})[s["kind"]] = s
        for t, k in by_t.items():
            better += chi2(k["measured"], k["cause"]) < chi2(k["measured"], k["dem"])
    f.check(not bad, "every psd point the API's (measured, σ, raw, cause): %s"
            % bad[:3])
    f.check(better == nc * nt, "the cause's curve nearer the measured points "
            "than the raw DEM's at %d of %d (condition, time)" % (better, nc * nt))
    for c in charts:
        td.check_axes(f, b, c["id"])
    xs = td.chart(b, "diagnosis-x50-chart")
    full = b.js(CHARTS_JS.replace("#diagnosis-psd-charts canvas",
                                  "#diagnosis-x50-chart"))[0]["sets"]
    f.check(len(full) == 3 * nc and
            [s["kind"] for s in full].count("measured") == nc,
            "x50(t): measured, raw and cause per condition: %d sets" % len(full))
    bad = []
    for s in full:
        rows = sorted((p for p in per.values()
                       if s["cond"] and meas[p["id"]]["conditions"]["speed_rpm"] ==
                       int(s["cond"].split(" ")[0]) and
                       meas[p["id"]]["conditions"]["filling_ratio"] ==
                       float(s["cond"].split("φ ")[1])), key=lambda p: p["t_s"])
        key = {"measured": "measured", "dem": "simulated",
               "cause": "cause_simulated"}[s["kind"]]
        ok = len(rows) == nt and [q["x"] for q in s["data"]] == \
            [p["t_s"] for p in rows] and \
            [q["y"] for q in s["data"]] == [p[key] for p in rows]
        if s["kind"] == "measured":
            ok = ok and all(td.close(e, p["measured"] * p["sigma_log"], 1e-12)
                            and e > 0 for e, p in zip(s["errorBars"], rows))
        if not ok:
            bad.append(s["label"])
    f.check(xs is not None and not bad,
            "every x50(t) point the report's (bars measured x sigma_log): %s" % bad[:3])
    td.check_axes(f, b, "diagnosis-x50-chart")
    shots("diagnosis-sizes")


def run(f, binary, shots_dir):
    os.makedirs(shots_dir, exist_ok=True)
    tmp = tempfile.mkdtemp(prefix="millsim-browser-size-")
    msd.TMPDIRS.append(tmp)
    proxy = td.RefusingProxy()
    d = td.Daemon(binary, ["--workers", "2"], tmp=tmp).start()
    b = None
    t0 = time.time()
    try:
        g2, theset, kin = make_diagnosis(f, d)
        if g2 is None or g2["state"] != "done":
            return
        check_report(f, g2["report"], kin)
        b = td.Browser(proxy, tmp)
        base = "http://127.0.0.1:%d" % d.port

        def shots(name):  # tall enough for the psd charts and x50(t)
            for w, h in ((1400, 1250), (800, 1800)):
                b.size(w, h)
                time.sleep(0.4)
                b.js("document.getElementById('diagnosis-sizes').scrollIntoView()")
                time.sleep(0.2)
                b.shot(os.path.join(shots_dir, "%s-%d.png" % (name, w)))
            b.size(1400)

        b.go(base + "/")
        b.until("return typeof Chart === 'function' && "
                "!document.getElementById('view-jobs').hidden", 20, "page loaded")
        check_page(f, b, g2, theset, shots)
        b.drain()
        errs = [e for e in b.console if e.get("level") == "SEVERE"]
        f.check(not errs, "no console error: %s" % errs[:3])
        f.check(not proxy.seen, "nothing left loopback: %s" % proxy.seen)
        print("browser size test: %.1f s, screenshots in %s" %
              (time.time() - t0, shots_dir))
    finally:
        if b is not None:
            try:
                b.quit()
            except Exception:
                pass
        d.stop()
        proxy.close()


if __name__ == "__main__":
    # argv: MILLSIMD SHOTS_DIR
    msd.main(lambda f, binary: run(f, binary, sys.argv[2]), sys.argv)
