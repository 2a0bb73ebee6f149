#!/usr/bin/python3
"""Fit the Emax collision-frequency exponents in the analytic stadium and
in a meshed one, counting wall contacts "merged" and "per_triangle"
(issue 18 part 6; docs/validation.md#collision-frequency-in-a-meshed-jar).

The grid is the one of our own analytic fit (bench/sanity.py): 10 mm media
at 600/800/1000/1200 rpm and 5, 7, 10 mm at 800 rpm, filling 0.3. Each
point runs in the analytic stadium (75 x 50 x 38.9 mm) and in the same
stadium written by scripts/mesh_gen.py (--segments, default 256: fine
enough that the merged counting measures the smooth surface for both
media sizes, docs/meshes.md#when-a-contact-really-ends), with the media
count of the analytic run, once per --contacts mode. The exponents are
least squares of ln CF on ln n (the four speeds) and on ln d (the three
sizes), with two standard errors: from the residuals (as bench/sanity.py)
and from the runs' own batch standard errors propagated through the fit.

  scripts/cf_exponents.py [--millsim build/cli/millsim] [--segments 256]
                          [--warmup 1 --measure 4] [--small-warmup 0.5
                          --small-measure 1] [--modes analytic,merged,per_triangle]
                          [--points 800/10,...] [--jobs 2] [--out cf.json]

Results are written to --out as each run ends and are reused from it (a
run whose spec is already there is not run again), so an interrupted
sweep resumes. Runs go through `nice`, one thread each, at most --jobs at
once. Python standard library only.
"""
import argparse
import concurrent.futures
import json
import math
import os
import subprocess
import sys
import tempfile
import threading

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import mesh_refine  # noqa: E402  (its run())

HERE = os.path.dirname(os.path.abspath(__file__))
STADIUM = ["stadium", "--width", "50", "--length", "75", "--depth",
           "38.89845296483427"]
SPEEDS = [(n, 10) for n in (600, 800, 1000, 1200)]
SIZES = [(800, d) for d in (5, 7, 10)]
POINTS = SPEEDS + [p for p in SIZES if p not in SPEEDS]
PAPER_CF = (1.28e7, 0.51, -3.84)  # Burmeister et al. 2022, Eq. 16, Table 9
MODES = ("analytic", "merged", "per_triangle")


def key(mode, n, d):
    return "%s/%g/%g" % (mode, n, d)


def spec(args, n, d, count=None):
    small = d < 10
    job = {"mill": "emax", "speed_rpm": n, "media_diameter_mm": d,
           "seed": args.seed,
           "time": {"warmup_s": args.small_warmup if small else args.warmup,
                    "measure_s": args.small_measure if small
                    else args.measure}}
    if count is None:
        job["filling_ratio"] = 0.3
    else:
        job["media_count"] = count
    return job


def run(args, job, mesh=None, contacts=None):
    extra = ["--mesh-contacts", contacts] if mesh else []
    return mesh_refine.run(args.millsim, job, mesh, extra)


def fit(xs, ys, ses):
    """Slope b of ln y on ln x: (b, se from residuals, se from the runs'
    relative standard errors ses propagated through the unweighted fit)."""
    lx = [math.log(x) for x in xs]
    ly = [math.log(y) for y in ys]
    mx, my = sum(lx) / len(lx), sum(ly) / len(ly)
    sxx = sum((x - mx) ** 2 for x in lx)
    b = sum((x - mx) * (y - my) for x, y in zip(lx, ly)) / sxx
    res = [y - my - b * (x - mx) for x, y in zip(lx, ly)]
    sr = math.sqrt(sum(e * e for e in res) / (len(xs) - 2) / sxx)
    sp = math.sqrt(sum(((x - mx) / sxx * s) ** 2 for x, s in zip(lx, ses)))
    return b, sr, sp


def cf(r, cls=None):
    """Collision frequency (1/s) of a result, its relative standard error
    (the batch standard error of the total, scaled to a class by
    sqrt(CF_total / CF_class) as tests/core/test_mesh_converge.c does)."""
    tot = r["collision_frequency_hz"]
    rel = r["stderr"]["collision_frequency_hz"] / tot
    if cls is None:
        return tot, rel
    c = r["by_contact"][cls]["collision_frequency_hz"]
    return c, rel * math.sqrt(tot / c)


def report(res, args):
    print("Emax, filling 0.3, seed %d; stadium mesh of %d segments; "
          "10 mm: warm-up %g s, window %g s; 5 and 7 mm: %g s, %g s.\n" % (
              args.seed, args.segments, args.warmup, args.measure,
              args.small_warmup, args.small_measure))
    print("| n (rpm) | d (mm) | N | CF analytic | CF merged | "
          "CF per_triangle | CF paper (Eq. 16) | wall CF analytic | "
          "wall CF merged | wall CF per_triangle |")
    print("|" + "---|" * 10)
    for n, d in sorted(POINTS, key=lambda p: (p[1] != 10, p[1], p[0])):
        cells = ["%g" % n, "%g" % d]
        rs = [res.get(key(m, n, d)) for m in MODES]
        cells.append("%d" % rs[0]["media_count"] if rs[0] else "")
        for r in rs:
            if r:
                c, s = cf(r)
                cells.append("%.3e ± %.1f %%" % (c, 100 * s))
            else:
                cells.append("")
        k, a, b = PAPER_CF
        cells.append("%.3e" % (k * n ** a * d ** b))
        for r in rs:
            if r:
                c, s = cf(r, "media_wall")
                cells.append("%.3e (%.0f %%)" % (c, 100 * c /
                                                 r["collision_frequency_hz"]))
            else:
                cells.append("")
        print("| " + " | ".join(cells) + " |")
    print()
    print("| counting | class | exponent of n (10 mm, 600–1200 rpm) | "
          "exponent of d (5/7/10 mm, 800 rpm) |")
    print("|---|---|---|---|")
    for m in MODES:
        for cls, name in ((None, "all"), ("media_media", "media–media"),
                          ("media_wall", "media–wall")):
            cells = [m, name]
            for pts, i in ((SPEEDS, 0), (SIZES, 1)):
                rs = [res.get(key(m, n, d)) for n, d in pts]
                if not all(rs):
                    cells.append("(not run)")
                    continue
                v = [cf(r, cls) for r in rs]
                b, sr, sp = fit([p[i] for p in pts], [x[0] for x in v],
                                [x[1] for x in v])
                cells.append("%.3f ± %.3f (runs: ± %.3f)" % (b, sr, sp))
            print("| " + " | ".join(cells) + " |")
    print("| paper (EDEM, Eq. 16) | all | %.2f | %.2f |" % PAPER_CF[1:])


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--millsim", default="build/cli/millsim")
    ap.add_argument("--segments", type=int, default=256)
    ap.add_argument("--warmup", type=float, default=1.0)
    ap.add_argument("--measure", type=float, default=4.0)
    ap.add_argument("--small-warmup", type=float, default=0.5)
    ap.add_argument("--small-measure", type=float, default=1.0)
    ap.add_argument("--seed", type=int, default=5)
    ap.add_argument("--modes", default=",".join(MODES))
    ap.add_argument("--points", default=None,
                    help="only these points, e.g. 800/10,800/5 (rpm/mm)")
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--out", default=None)
    ap.add_argument("--report-only", action="store_true")
    args = ap.parse_args()
    modes = args.modes.split(",")
    res = {}
    if args.out and os.path.exists(args.out):
        with open(args.out) as f:
            res = json.load(f)
    lock = threading.Lock()

    def store(k, r):
        with lock:
            res[k] = r
            if args.out:
                with open(args.out + ".tmp", "w") as f:
                    json.dump(res, f, indent=1, sort_keys=True)
                os.replace(args.out + ".tmp", args.out)

    def have(k, job):
        r = res.get(k)
        return r is not None and r.get("spec_in") == job

    tmp = tempfile.mkdtemp(prefix="cf_exponents.")
    stl = os.path.join(tmp, "stadium-%d.stl" % args.segments)
    subprocess.run([sys.executable, os.path.join(HERE, "mesh_gen.py")] +
                   STADIUM + ["--segments", str(args.segments), "-o", stl],
                   check=True)

    def one(mode, n, d):
        k = key(mode, n, d)
        if mode == "analytic":
            job = spec(args, n, d)
            if not have(k, job):
                r = run(args, job)
                r["spec_in"] = job
                store(k, r)
            return
        job = spec(args, n, d, res[key("analytic", n, d)]["media_count"])
        job["segments"] = args.segments
        if have(k, job):
            return
        run_job = dict(job)
        del run_job["segments"]
        r = run(args, run_job, stl, mode)
        r["spec_in"] = job
        store(k, r)

    # the analytic runs first (the mesh runs take their media counts),
    # then the mesh runs, the dearest (5 mm) first
    order = sorted(POINTS, key=lambda p: p[1])
    if args.points:
        want = [tuple(float(x) for x in p.split("/"))
                for p in args.points.split(",")]
        order = [p for p in order if p in want]
    if not args.report_only:
        with concurrent.futures.ThreadPoolExecutor(args.jobs) as ex:
            for f in [ex.submit(one, "analytic", n, d) for n, d in order]:
                f.result()
            fs = [ex.submit(one, m, n, d) for n, d in order for m in modes
                  if m != "analytic"]
            for f in fs:
                f.result()
    os.unlink(stl)
    os.rmdir(tmp)
    report(res, args)


if __name__ == "__main__":
    main()
