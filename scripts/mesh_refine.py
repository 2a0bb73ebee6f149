#!/usr/bin/python3
"""Print the mesh refinement table of docs/meshes.md#refinement: each jar
as the analytic chamber and as meshes of 64, 256, 1024 and 4096 segments
per turn (scripts/mesh_gen.py), the same charge, and per contact class the
collision frequency and mean SE_normal with their difference to the
analytic jar.

  scripts/mesh_refine.py [--millsim build/cli/millsim] [--segments 64,256,1024,4096]
                         [--jars cyl5,stadium5,stadium10] [--warmup 0.45] [--measure 0.3]
                         [--seeds 5] [--jobs 1] [--out runs.json]

One thread per run, seed 5 (the setup of issue 18). With several --seeds
every seed runs the analytic jar and the meshes, a row is printed per seed,
and a row "mean of N seeds" gives, per column, the mean of the seeds'
differences to their own analytic run ± its standard error (the standard
deviation of the differences over sqrt(N)): a bias of the mesh shows as a
mean several standard errors from zero, scatter as one within them.
--jobs runs that many at once (under `nice`); --out keeps every result as
it ends and reuses it, so an interrupted table resumes. Python standard
library only.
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

HERE = os.path.dirname(os.path.abspath(__file__))

# name: (job spec of the analytic jar, mesh_gen.py arguments)
JARS = {
    "cyl5": ({"mill": "emax", "speed_rpm": 800, "media_diameter_mm": 5,
              "media_count": 332,
              "chamber": {"shape": "cylinder", "diameter_mm": 50,
                          "length_mm": 63.7}},
             ["cylinder", "--diameter", "50", "--length", "63.7"]),
    "stadium5": ({"mill": "emax", "speed_rpm": 800, "media_diameter_mm": 5,
                  "filling_ratio": 0.3},
                 ["stadium", "--width", "50", "--length", "75", "--depth",
                  "38.89845296483427"]),
    "stadium10": ({"mill": "emax", "speed_rpm": 800, "media_diameter_mm": 10,
                   "filling_ratio": 0.3},
                  ["stadium", "--width", "50", "--length", "75", "--depth",
                   "38.89845296483427"]),
}


def run(millsim, job, mesh=None, extra=()):
    """`millsim run` of job (with --mesh mesh, then the arguments extra) on
    one thread under nice; -> its result."""
    with tempfile.NamedTemporaryFile("w", suffix=".json", delete=False) as f:
        json.dump(job, f)
        path = f.name
    cmd = ["nice", millsim, "run", "--job", path, "--json", "--threads", "1",
           "--no-progress"]
    if mesh:
        cmd += ["--mesh", mesh]
    cmd += list(extra)
    print("running", " ".join(cmd[1:]), json.dumps(job), file=sys.stderr,
          flush=True)
    try:
        out = subprocess.run(cmd, check=True, capture_output=True, text=True)
    finally:
        os.unlink(path)
    return json.loads(out.stdout)


def values(r):
    """The table's quantities of a result, in column order."""
    w, m = r["by_contact"]["media_wall"], r["by_contact"]["media_media"]
    return [r["power_w"]["drive"], r["collision_frequency_hz"],
            m["collision_frequency_hz"], w["collision_frequency_hz"],
            w["normal_mean_j"]]


FMT = ["%.2f W", "%.4g", "%.4g", "%.4g", "%.4g J"]


def row(name, r, a=None):
    v = values(r)
    av = values(a) if a else None
    cells = [name]
    for i, x in enumerate(v):
        c = FMT[i] % x
        if a:
            c += " (%+.1f %%)" % (100.0 * (x / av[i] - 1.0))
        cells.append(c)
    cells += ["%.3g" % (100.0 * r["stderr"]["collision_frequency_hz"]
                        / r["collision_frequency_hz"]),
              "%.1f M" % (r["performance"]["particle_steps_per_s"] / 1e6)]
    print("| " + " | ".join(cells) + " |", flush=True)


def mean_row(name, pairs):
    """Mean ± standard error over seeds of each column's relative
    difference (mesh / analytic - 1), in per cent."""
    cells = [name]
    n = len(pairs)
    diffs = [[100.0 * (x / y - 1.0) for x, y in zip(values(m), values(a))]
             for m, a in pairs]
    for i in range(len(FMT)):
        d = [x[i] for x in diffs]
        mu = sum(d) / n
        se = (math.sqrt(sum((x - mu) ** 2 for x in d) / (n - 1) / n)
              if n > 1 else float("nan"))
        cells.append("%+.1f ± %.1f %%" % (mu, se))
    cells += ["", ""]
    print("| " + " | ".join(cells) + " |", flush=True)


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--millsim", default="build/cli/millsim")
    ap.add_argument("--segments", default="64,256,1024,4096")
    ap.add_argument("--jars", default="cyl5,stadium5,stadium10")
    ap.add_argument("--warmup", type=float, default=0.45)
    ap.add_argument("--measure", type=float, default=0.3)
    ap.add_argument("--seeds", default="5")
    ap.add_argument("--jobs", type=int, default=1)
    ap.add_argument("--out", default=None)
    args = ap.parse_args()
    seeds = [int(s) for s in args.seeds.split(",")]
    segs = args.segments.split(",")
    jars = args.jars.split(",")
    res = {}
    if args.out and os.path.exists(args.out):
        with open(args.out) as f:
            res = json.load(f)
    lock = threading.Lock()
    tmp = tempfile.mkdtemp(prefix="mesh_refine.")

    def job_of(jar, seed):
        job, _ = JARS[jar]
        return dict(job, seed=seed,
                    time={"warmup_s": args.warmup, "measure_s": args.measure})

    def cached(k, job, mesh_seg=None):
        with lock:
            r = res.get(k)
        if r is not None and r.get("spec_in") == [job, mesh_seg]:
            return r
        return None

    def store(k, job, mesh_seg, r):
        r["spec_in"] = [job, mesh_seg]
        with lock:
            res[k] = r
            if args.out:
                with open(args.out + ".tmp", "w") as f:
                    json.dump(res, f, indent=1, sort_keys=True)
                os.replace(args.out + ".tmp", args.out)
        return r

    def analytic(jar, seed):
        k, job = "%s/analytic/%d" % (jar, seed), job_of(jar, seed)
        return cached(k, job) or store(k, job, None, run(args.millsim, job))

    def mesh(jar, seg, seed, count):
        k = "%s/%s/%d" % (jar, seg, seed)
        job = dict(job_of(jar, seed), media_count=count)
        job.pop("filling_ratio", None)
        r = cached(k, job, seg)
        if r:
            return r
        stl = os.path.join(tmp, "%s-%s-%d.stl" % (jar, seg, seed))
        subprocess.run([sys.executable, os.path.join(HERE, "mesh_gen.py")]
                       + JARS[jar][1] + ["--segments", seg, "-o", stl],
                       check=True)
        try:
            return store(k, job, seg, run(args.millsim, job, stl))
        finally:
            os.unlink(stl)

    with concurrent.futures.ThreadPoolExecutor(args.jobs) as ex:
        an = {(j, s): ex.submit(analytic, j, s) for j in jars for s in seeds}
        an = {k: f.result() for k, f in an.items()}
        me = {(j, g, s): ex.submit(mesh, j, g, s, an[(j, s)]["media_count"])
              for j in jars for g in segs for s in seeds}
        me = {k: f.result() for k, f in me.items()}
    os.rmdir(tmp)

    print("| jar | P_drive | CF | media–media CF | media–wall CF "
          "| media–wall mean SE_n | stderr CF % | particle-steps/s |")
    print("|---|---|---|---|---|---|---|---|")
    for jar in jars:
        for s in seeds:
            row("%s analytic, seed %d" % (jar, s), an[(jar, s)])
        for g in segs:
            for s in seeds:
                row("%s mesh %s, seed %d" % (jar, g, s), me[(jar, g, s)],
                    an[(jar, s)])
            if len(seeds) > 1:
                mean_row("%s mesh %s, mean of %d seeds" % (jar, g, len(seeds)),
                         [(me[(jar, g, s)], an[(jar, s)]) for s in seeds])


if __name__ == "__main__":
    main()
