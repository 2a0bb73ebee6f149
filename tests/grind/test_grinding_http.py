#!/usr/bin/env python3
"""POST /v1/grinding and GET /v1/grinding/{id} against a live millsimd, and
the same numbers through both doors (docs/service.md#grinding): the
kinetics the daemon stores for a job equal, member for member and number
for number, what `millsim grind --json` prints for the same spec (the
command runs the DEM with one thread, the workers' canonical result).

POST /v1/grinding/fits by job ids gives the same fit as `millsim grind-fit`
on the jobs' {spec, result}.

Also: 202 + Location while the job runs and 200 once done; a request by
job id answers 200 at once when that job is done; bad input gets a problem
document naming the field; the request survives a daemon restart.

usage: test_grinding_http.py MILLSIMD MILLSIM
"""
import datetime
import json
import os
import random
import subprocess
import sys
import tempfile
import time

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, os.path.join(HERE, "..", "server"))
sys.path.insert(0, os.path.join(HERE, "..", "..", "clients", "python"))
import msd  # noqa: E402
import millsim_client  # noqa: E402

POWDER = {"mass_g": 5, "density_kg_m3": 2700, "bulk_porosity": 0.5,
          "feed": {"sizes_um": [500, 707, 1000], "passing": [0, 0.5, 1]},
          "min_size_um": 1,
          "breakage": {"model": "cho_austin", "a": 0.235, "m": 0.58,
                       "c_j_per_g": 0.13}}
TIMES = [0, 0.2, 0.5]
TARGET = 300


def stamp(text):
    """Seconds since the epoch of an RFC 3339 time of the API."""
    return datetime.datetime.fromisoformat(
        text.replace("Z", "+00:00")).timestamp()


def wait_grinding(d, gid, timeout=120):
    deadline = time.time() + timeout
    while time.time() < deadline:
        st, _, g = d.request("GET", "/v1/grinding/%d" % gid)
        if st == 200 and g["state"] in ("done", "failed"):
            return g
        time.sleep(0.05)
    raise RuntimeError("grinding %d did not finish" % gid)


def run(f, binaries):
    millsimd, millsim = binaries
    tmp = tempfile.mkdtemp(prefix="ms_grinding_")
    d = msd.Daemon(millsimd, ["--workers", "1"], tmp=tmp).start()
    try:
        spec = msd.planetary(seed=7)
        body = {"job": spec, "powder": POWDER, "times_s": TIMES,
                "target_x50_um": TARGET}
        st, hdrs, g = d.request("POST", "/v1/grinding", body)
        f.check(st in (200, 202), "POST: %s %s" % (st, g))
        f.check(st != 202 or g["state"] in ("queued", "running"),
                "202 while the job runs: %s" % g.get("state"))
        loc = hdrs.get("location")
        f.check(loc == "/v1/grinding/%d" % g["id"], "Location %r" % loc)
        # Settled by the job-final hook, not by a GET: wait for the job
        # alone (no GET of the grinding), let 1.5 s pass, then the first
        # GET finds the kinetics written when the job finished.
        deadline = time.time() + 120
        job = {}
        while time.time() < deadline:
            _, _, job = d.request("GET", "/v1/jobs/%d" % g["job_id"])
            if job.get("state") in ("done", "failed", "cancelled"):
                break
            time.sleep(0.05)
        f.check(job.get("state") == "done", "job done: %s" % job.get("state"))
        time.sleep(1.5)
        done = wait_grinding(d, g["id"])
        f.check(done["state"] == "done", "done: %s" % done.get("error"))
        lag = stamp(done["finished_at"]) - stamp(job["finished_at"])
        f.check(0 <= lag < 1.0, "settled with its job, %.3f s after it "
                "(not by the GET 1.5 s later)" % lag)
        k = done["kinetics"]

        # The DEM job's warnings travel on (docs/service.md#grinding): one
        # entry per code of its result's warnings, naming the job.
        jcodes = [w["code"] for w in job["result"].get("warnings") or []]
        f.check(len(jcodes) > 0, "the short job is warned: %s" % jcodes)
        f.check([w["code"] for w in done.get("warnings", [])] == jcodes and
                all(w.get("jobs") == [g["job_id"]] and w.get("detail")
                    for w in done["warnings"]),
                "the grinding carries its job's warnings: %s" %
                done.get("warnings"))

        # The other door: the same spec and powder through the command.
        sp = os.path.join(tmp, "spec.json")
        pw = os.path.join(tmp, "powder.json")
        with open(sp, "w") as fh:
            json.dump(spec, fh)
        with open(pw, "w") as fh:
            json.dump(POWDER, fh)
        out = subprocess.run([millsim, "grind", "--job", sp, "--powder", pw,
                              "--times", ",".join(str(t) for t in TIMES),
                              "--target-x50", str(TARGET), "--json",
                              "--no-cache"],
                             capture_output=True, text=True, timeout=300)
        f.check(out.returncode == 0, "millsim grind: " + out.stderr[-300:])
        cli = json.loads(out.stdout) if out.returncode == 0 else None
        f.check(cli == k, "the same kinetics through both doors")
        if cli is not None and cli != k:
            for key in cli:
                if cli[key] != k.get(key):
                    print("  differs:", key, file=sys.stderr)
        f.check(k["psd"][1]["x50_um"] < k["psd"][0]["x50_um"], "x50 falls")

        # By job id, once the job is done: 200 at once.
        st, _, g2 = d.request("POST", "/v1/grinding",
                              {"job": done["job_id"], "powder": POWDER,
                               "times_s": TIMES, "target_x50_um": TARGET})
        f.check(st == 200 and g2["state"] == "done", "by id: %s" % st)
        f.check(g2.get("kinetics") == k, "by id: the same kinetics")

        # The Python client's grind(): the same kinetics by job id.
        cl = millsim_client.Client("http://127.0.0.1:%d" % d.port)
        g3 = cl.grind(done["job_id"], POWDER, TIMES, TARGET)
        f.check(g3["state"] == "done" and g3["kinetics"] == k,
                "client grind(): %s" % g3.get("state"))
        try:
            cl.grind(done["job_id"], dict(POWDER, mass_g=-1), TIMES)
            f.check(False, "client grind(): a bad powder raises")
        except millsim_client.MillsimError as e:
            f.check(e.status == 400 and e.field == "powder.mass_g",
                    "client error names the field: %s" % e.field)

        # Bad input: problem documents naming the field.
        bad = dict(body, powder=dict(POWDER, bulk_porosity=1.5))
        st, _, p = d.request("POST", "/v1/grinding", bad)
        f.check(st == 400 and p.get("field") == "powder.bulk_porosity",
                "bad porosity: %s %s" % (st, p))
        bad = dict(body, times_s=[1, -2])
        st, _, p = d.request("POST", "/v1/grinding", bad)
        f.check(st == 400 and p.get("field") == "times_s[1]",
                "bad time: %s %s" % (st, p))
        bad = dict(body, target_x50_um=0.001)
        st, _, p = d.request("POST", "/v1/grinding", bad)
        f.check(st == 400 and p.get("field") == "target_x50_um",
                "bad target: %s %s" % (st, p))
        bad = dict(body, speed=1)
        st, _, p = d.request("POST", "/v1/grinding", bad)
        f.check(st == 400 and p.get("field") == "speed",
                "unknown member: %s %s" % (st, p))
        st, _, p = d.request("POST", "/v1/grinding", dict(body, job=999999))
        f.check(st == 422 and p.get("field") == "job",
                "unknown job: %s %s" % (st, p))
        st, _, p = d.request("GET", "/v1/grinding/999999")
        f.check(st == 404, "unknown grinding: %s" % st)

        # The fit through both doors: distributions the daemon makes with
        # known Vogel-Peukert parameters for two jobs, plus 2 % noise; the
        # fit by job ids (the Python client) and `millsim grind-fit` on the
        # same measurements with the jobs' {spec, result}: the same fit.
        vp = dict(POWDER, feed={"sizes_um": [100, 200, 400],
                                "passing": [0, 0.3, 1]}, min_size_um=0.5,
                  breakage={"model": "vogel_peukert", "f_mat_kg_per_j_m": 20,
                            "x_wmin_j_m_per_kg": 0.002})
        fit_powder = {k2: v for k2, v in vp.items() if k2 != "breakage"}
        st, _, jb = d.request("POST", "/v1/jobs", msd.emax(seed=9))
        job_ids = [done["job_id"], jb["id"]]
        rng = random.Random(21)
        meas = []
        for jid in job_ids:
            gk = cl.grind(jid, vp, [0.1, 0.3, 1.0])
            f.check(gk["state"] == "done", "vp grind %d" % jid)
            for p in gk["kinetics"]["psd"]:
                pts = sorted((x, q) for x, q in zip(p["sizes_um"], p["passing"])
                             if 2.0 <= x <= 300.0 and 0.01 < q < 0.95)
                meas.append({"conditions": jid, "powder": fit_powder,
                             "t_s": p["t_s"], "sizes_um": [x for x, _ in pts],
                             "passing": [q * (1 + 0.02 * rng.gauss(0, 1))
                                         for _, q in pts],
                             "sigma": [0.02 * q for _, q in pts]})
        gf = cl.grind_fit(meas)
        f.check(gf["state"] == "done" and gf["job_ids"] == job_ids,
                "fit done: %s %s" % (gf["state"], gf.get("error")))
        fit = gf.get("fit") or {}
        zf = (fit.get("f_mat_kg_per_j_m", 0) - 20) / \
            fit.get("stderr", {}).get("f_mat_kg_per_j_m", 1)
        f.check(abs(zf) <= 2, "f_mat within 2 SE: z %.2f" % zf)
        cli_meas = []
        for m in meas:
            _, _, job = d.request("GET", "/v1/jobs/%d" % m["conditions"])
            cli_meas.append(dict(m, conditions={"spec": job["spec"],
                                                "result": job["result"]}))
        setf = os.path.join(tmp, "set.json")
        with open(setf, "w") as fh:
            json.dump({"measurements": cli_meas}, fh)
        out = subprocess.run([millsim, "grind-fit", setf, "--json",
                              "--no-cache"], capture_output=True, text=True,
                             timeout=300)
        f.check(out.returncode == 0 and json.loads(out.stdout) == fit,
                "the same fit through both doors: %s" % out.stderr[-200:])

        # Austin's phi, gamma, beta fitted too: distributions made with known
        # values, the fit by job ids and `millsim grind-fit` with the same
        # "fit" member give the same numbers; each parameter has its
        # standard error and the correlations are a symmetric matrix over
        # the five fitted parameters.
        bf = {"phi": 0.4, "gamma": 0.9, "beta": 3.5}
        vp_bf = dict(vp, breakage_function=bf)
        meas_bf = []
        for jid in job_ids:
            gk = cl.grind(jid, vp_bf, [0.05, 0.15, 0.4, 1.0])
            for p in gk["kinetics"]["psd"]:
                pts = sorted((x, q) for x, q in zip(p["sizes_um"], p["passing"])
                             if 2.0 <= x <= 300.0 and 0.01 < q < 0.95)
                meas_bf.append({"conditions": jid, "powder": fit_powder,
                                "t_s": p["t_s"],
                                "sizes_um": [x for x, _ in pts],
                                "passing": [q * (1 + 0.02 * rng.gauss(0, 1))
                                            for _, q in pts],
                                "sigma": [0.02 * q for _, q in pts]})
        names = ["phi", "gamma", "beta"]
        gb = cl.grind_fit(meas_bf, fit=names)
        fb = gb.get("fit") or {}
        f.check(gb["state"] == "done" and fb.get("fitted") ==
                ["f_mat_kg_per_j_m", "x_wmin_j_m_per_kg"] + names,
                "phi, gamma, beta fitted: %s %s" % (gb["state"],
                                                   gb.get("error")))
        corr = fb.get("correlations", {})
        mat = corr.get("matrix", [])
        f.check(corr.get("parameters") == fb.get("fitted") and len(mat) == 5
                and all(abs(mat[a][b] - mat[b][a]) < 1e-9 and
                        abs(mat[a][a] - 1) < 1e-9
                        for a in range(5) for b in range(5)),
                "a symmetric 5 x 5 correlation matrix: %s" % corr)
        f.check(isinstance(fb.get("identifiable"), bool) and
                (fb.get("identifiable") or fb.get("not_identifiable")),
                "identifiability reported: %s %s" %
                (fb.get("identifiable"), fb.get("not_identifiable")))
        print("  phi, gamma, beta fit: %s; %s" % (
            "identifiable" if fb.get("identifiable") else
            fb.get("not_identifiable"),
            ", ".join("%s %.4g +- %.3g" % (n, fb["breakage_function"][n],
                                           fb["stderr"][n] or 0)
                      for n in names) if fb else "-"), file=sys.stderr)
        if fb.get("identifiable"):
            for n in names:
                z = (fb["breakage_function"][n] - bf[n]) / fb["stderr"][n]
                f.check(abs(z) <= 2, "%s within 2 SE: z %.2f" % (n, z))
        cli_bf = []
        for m in meas_bf:
            _, _, job = d.request("GET", "/v1/jobs/%d" % m["conditions"])
            cli_bf.append(dict(m, conditions={"spec": job["spec"],
                                              "result": job["result"]}))
        with open(setf, "w") as fh:
            json.dump({"measurements": cli_bf, "fit": names}, fh)
        out = subprocess.run([millsim, "grind-fit", setf, "--json",
                              "--no-cache"], capture_output=True, text=True,
                             timeout=300)
        f.check(out.returncode == 0 and json.loads(out.stdout) == fb,
                "phi, gamma, beta: the same fit through both doors: %s" %
                out.stderr[-200:])
        st, _, p = d.request("POST", "/v1/grinding/fits",
                             {"measurements": meas_bf, "fit": ["delta"]})
        f.check(st == 400 and p.get("field") == "fit[0]",
                "unknown fit parameter: %s %s" % (st, p))

        bad = [dict(meas[0], sigma=0)]
        st, _, p = d.request("POST", "/v1/grinding/fits",
                             {"measurements": bad})
        f.check(st == 400 and p.get("field") == "measurements[0].sigma[0]",
                "bad sigma: %s %s" % (st, p))
        bad = [dict(meas[0], conditions=999999)]
        st, _, p = d.request("POST", "/v1/grinding/fits",
                             {"measurements": bad})
        f.check(st == 422 and p.get("field") == "measurements[0].conditions",
                "unknown job: %s %s" % (st, p))

        # POST /v1/transfer with "match": "x50": the planetary job as the
        # source, the Emax over a speed range as mill B, both objectives.
        xfer = {"match": "x50", "source": spec,
                "target": {"mill": "emax", "speed_rpm": [600, 1200],
                           "media_diameter_mm": 10, "filling_ratio": 0.3},
                "powder": POWDER, "target_x50_um": TARGET,
                "target_mass_g": 8, "job": {"time": dict(msd.SHORT)}}
        results = {}
        for objective in ("same_time", "least_time"):
            st, hdrs, t = d.request("POST", "/v1/transfer",
                                    dict(xfer, objective=objective))
            f.check(st in (200, 202), "x50 transfer: %s %s" % (st, t))
            deadline = time.time() + 120
            while t.get("state") == "running" and time.time() < deadline:
                time.sleep(0.05)
                _, _, t = d.request("GET", "/v1/transfer/%d" % t["id"])
            results[objective] = t
            f.check(t.get("state") == "done", "x50 transfer %s: %s" %
                    (objective, t.get("state")))
            cands = t.get("candidates", [])
            f.check(len(cands) == 5, "five candidate speeds")
            times = [c["time_to_target_s"] for c in cands]
            src_t = t["source"]["time_to_target_s"]
            f.check(src_t is not None and None not in times,
                    "both mills answer: %s %s" % (src_t, times))
            if None in times or src_t is None:
                continue
            if objective == "least_time":
                f.check(t["best"]["time_to_target_s"] == min(times),
                        "least time: the fastest setting")
            else:
                import math
                ratios = [abs(math.log(x / src_t)) for x in times]
                f.check(abs(math.log(t["best"]["time_to_target_s"] / src_t))
                        == min(ratios), "same time: the closest setting")
        # The best setting's time is what `millsim grind` gives for its job.
        best = results["same_time"].get("best") or {}
        if best.get("job_id"):
            _, _, bj = d.request("GET", "/v1/jobs/%d" % best["job_id"])
            jf = os.path.join(tmp, "best.json")
            with open(jf, "w") as fh:
                json.dump({"spec": bj["spec"], "result": bj["result"]}, fh)
            pw8 = os.path.join(tmp, "powder8.json")
            with open(pw8, "w") as fh:
                json.dump(dict(POWDER, mass_g=8), fh)
            out = subprocess.run([millsim, "grind", "--result", jf,
                                  "--powder", pw8, "--times", "0",
                                  "--target-x50", str(TARGET), "--json"],
                                 capture_output=True, text=True, timeout=60)
            cli_t = json.loads(out.stdout)["time_to_target_s"] \
                if out.returncode == 0 else None
            f.check(cli_t == best["time_to_target_s"],
                    "x50 transfer and millsim grind agree: %s %s" %
                    (cli_t, best["time_to_target_s"]))
        st, _, p = d.request("POST", "/v1/transfer",
                             dict(xfer, target_x50_um=None))
        f.check(st == 400 and p.get("field") == "target_x50_um",
                "x50 transfer without a target: %s %s" % (st, p))

        # Stored: the same answer after a restart. And a row left pending
        # while no hook ran (a crash between the job's commit and its
        # settling, or a daemon before the hook): the start hook settles
        # it, so its first GET, which only reads, finds it done with the
        # same kinetics. The row is put back to pending in the stopped
        # daemon's database by hand.
        d.stop()
        import sqlite3
        con = sqlite3.connect(d.db)
        con.execute("UPDATE grindings SET state = 'pending', kinetics = NULL,"
                    " finished_at = NULL WHERE id = ?", (g2["id"],))
        con.commit()
        con.close()
        d = msd.Daemon(millsimd, ["--workers", "1"], db=d.db, tmp=tmp).start()
        st, _, again = d.request("GET", "/v1/grinding/%d" % g2["id"])
        f.check(st == 200 and again.get("state") == "done" and
                again.get("kinetics") == k,
                "a pending row settled at start: %s %s" %
                (st, again.get("state")))
        st, _, again = d.request("GET", "/v1/grinding/%d" % g["id"])
        f.check(st == 200 and again.get("kinetics") == k,
                "after a restart: %s" % st)
        st, _, again = d.request("GET", "/v1/grinding/fits/%d" % gf["id"])
        f.check(st == 200 and again.get("fit") == fit,
                "the fit after a restart: %s" % st)
    finally:
        d.stop()


if __name__ == "__main__":
    sys.argv = [sys.argv[0], (sys.argv[1], sys.argv[2])]
    msd.main(run, sys.argv)
