#!/usr/bin/python3
"""test_collisions.py MILLSIM — `millsim run --collisions FILE` (docs/collisions.md).

Runs a short Emax job with --json and --collisions, reads the CSV back with
the standard library and checks it against the result the same run printed:

- the header is exactly the documented columns, in order; every row has
  them all, finite numbers, ids in [0, n), j = -1 exactly for a wall row
  whose wall is side/top/bottom (empty for media-media), ended 0 or 1;
- the events add up to the result: count / measured_s is
  collision_frequency_hz, per class the by_contact frequency, and the
  per-class spectrum (spectrum.media_media / media_wall) holds the class's
  count; sum SE_n / measured_s is power_w.normal and sum / count the
  normal mean, to 2 n u of the sum (u = 2^-53: the two sums differ only in
  the order of their additions; the numbers are printed with 17 digits, so
  they read back exactly);
- the result with the log is the result without it (same JSON);
- in a mesh chamber (the stadium as 128 segments) the wall events are
  logged as wall "mesh" and count exactly to the result;
- output.collisions.max_events = 100 keeps the first 100 rows and warns on
  stderr; a bad value is refused with status 2 naming the field; an
  unwritable file is refused with status 2 naming it; a failed run leaves
  no file.
"""
import csv
import json
import math
import os
import subprocess
import sys
import tempfile

MS = sys.argv[1]
JOB = ["--mill", "emax", "--speed", "800", "--media", "10", "--filling", "0.3",
       "--settle", "0.03", "--warmup", "0.02", "--measure", "0.05"]
COLUMNS = ["t_start_s", "t_end_s", "i", "j", "wall", "se_normal_j", "se_total_j",
           "v_normal_m_s", "v_tangential_m_s", "f_normal_peak_n", "contact_x_m",
           "contact_y_m", "contact_z_m", "ended"]
U = 2.0 ** -53
failures = 0
checks = 0  # a run that made no check fails (it tested nothing)


def check(cond, what):
    global failures, checks
    checks += 1
    if not cond:
        failures += 1
        print("FAIL:", what)


def run(*args, job=None):
    stdin = json.dumps(job) if job is not None else None
    extra = ["--job", "-"] if job is not None else []
    p = subprocess.run([MS, "run", "--no-progress", *JOB, *extra, *args],
                       input=stdin, capture_output=True, text=True, timeout=120)
    return p


def near(a, b, tol):
    return abs(a - b) <= tol


def mesh_chamber(tmp):
    """The same job in the stadium jar written as a mesh (scripts/mesh_gen.py,
    128 segments): every wall event is logged with wall "mesh", the log's
    counts are the result's exactly, and the log leaves the result as it is."""
    gen = os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "..",
                       "scripts", "mesh_gen.py")
    stl = os.path.join(tmp, "stadium.stl")
    p = subprocess.run([sys.executable, gen, "stadium", "--segments", "128",
                        "--width", "50", "--length", "75", "--depth", "38.9",
                        "-o", stl], capture_output=True, text=True, timeout=60)
    check(p.returncode == 0, "mesh_gen.py: %s" % p.stderr)
    path = os.path.join(tmp, "mesh.csv")
    p = run("--json", "--mesh", stl, "--collisions", path)
    check(p.returncode == 0, "mesh run with --collisions: %s" % p.stderr)
    if p.returncode != 0:
        return
    r = json.loads(p.stdout)
    plain = json.loads(run("--json", "--mesh", stl).stdout)
    r.pop("performance"), plain.pop("performance")
    check(r == plain, "the log changes the mesh jar's result")
    with open(path, newline="") as f:
        rows = list(csv.DictReader(f))
    walls = {}
    for d in rows:
        walls[d["wall"]] = walls.get(d["wall"], 0) + 1
    T, bc = r["measured_s"], r["by_contact"]
    check(set(walls) <= {"", "mesh"} and walls.get("mesh", 0) > 0,
          "mesh walls are logged as 'mesh': %s" % walls)
    check(walls.get("mesh", 0) / T == bc["media_wall"]["collision_frequency_hz"]
          and walls.get("", 0) / T == bc["media_media"]["collision_frequency_hz"],
          "mesh jar: the log's counts are the result's (%s)" % walls)


def main():
    tmp = tempfile.mkdtemp(prefix="ms_coll_")
    path = os.path.join(tmp, "c.csv")
    p = run("--json", "--collisions", path)
    check(p.returncode == 0, "run with --collisions: %s" % p.stderr)
    r = json.loads(p.stdout)
    plain = json.loads(run("--json").stdout)
    r.pop("performance"), plain.pop("performance")
    check(r == plain, "the log changes the result")
    check(not [f for f in os.listdir(tmp) if f.endswith(".tmp")],
          "temporary left behind")
    with open(path, newline="") as f:
        rd = csv.reader(f)
        header = next(rd)
        rows = list(rd)
    check(header == COLUMNS, "header %s" % header)
    T = r["measured_s"]
    n_media = r["media_count"]
    cnt = {"mm": 0, "mw": 0}
    se = {"mm": 0.0, "mw": 0.0}
    bad = 0
    for row in rows:
        if len(row) != len(COLUMNS):
            bad += 1
            continue
        d = dict(zip(COLUMNS, row))
        i, j, ended = int(d["i"]), int(d["j"]), int(d["ended"])
        nums = [float(d[c]) for c in COLUMNS if c not in ("i", "j", "wall", "ended")]
        bad += not all(math.isfinite(x) for x in nums)
        bad += not (0 <= i < n_media and -1 <= j < n_media and i != j)
        bad += ended not in (0, 1)
        bad += not (float(d["t_end_s"]) >= float(d["t_start_s"]))
        if j < 0:
            bad += d["wall"] not in ("side", "top", "bottom")
            cls = "mw"
        else:
            bad += d["wall"] != ""
            cls = "mm"
        cnt[cls] += 1
        se[cls] += float(d["se_normal_j"])
    check(bad == 0, "%d malformed rows" % bad)
    n = cnt["mm"] + cnt["mw"]
    check(n > 500, "only %d events" % n)
    check(n / T == r["collision_frequency_hz"],
          "count/T %r != CF %r" % (n / T, r["collision_frequency_hz"]))
    bc = r["by_contact"]
    for cls, key in (("mm", "media_media"), ("mw", "media_wall")):
        check(cnt[cls] / T == bc[key]["collision_frequency_hz"], key + " CF")
        check(near(se[cls] / T, bc[key]["power_normal_w"],
                   2 * cnt[cls] * U * se[cls] / T), key + " P_normal")
        spec_count = sum(r["spectrum"][key]) * T
        check(near(spec_count, cnt[cls], 1e-9 * cnt[cls]),
              "%s spectrum holds %r events, the log %d" % (key, spec_count, cnt[cls]))
    total = se["mm"] + se["mw"]
    check(near(total / T, r["power_w"]["normal"], 2 * n * U * total / T),
          "sum SE_n / T %r vs P_normal %r" % (total / T, r["power_w"]["normal"]))
    check(near(total / n, r["stressing_energy_j"]["normal_mean"], 2 * n * U * total / n),
          "mean SE_n")
    for k, rate in enumerate(r["spectrum"]["collisions_per_s"]):
        both = r["spectrum"]["media_media"][k] + r["spectrum"]["media_wall"][k]
        check(near(both, rate, 1e-12 * rate), "bin %d: classes add up" % k)

    # max_events keeps the first N and says so
    p = run("--json", "--collisions", path, job={"output": {"collisions": {"max_events": 100}}})
    check(p.returncode == 0, "max_events run: %s" % p.stderr)
    with open(path, newline="") as f:
        check(len(list(csv.reader(f))) == 101, "max_events 100 keeps 100 rows")
    check("output.collisions.max_events" in p.stderr and "first 100" in p.stderr,
          "truncation warned: %r" % p.stderr)

    # refusals
    p = run("--collisions", path, job={"output": {"collisions": {"max_events": 0}}})
    check(p.returncode == 2 and "output.collisions.max_events" in p.stderr,
          "max_events 0: %d %r" % (p.returncode, p.stderr))
    p = run("--collisions", path, job={"output": {"collisions": {"every": 1}}})
    check(p.returncode == 2 and "output.collisions.every" in p.stderr, "unknown field")
    bad_path = os.path.join(tmp, "no", "such", "dir", "c.csv")
    p = run("--collisions", bad_path)
    check(p.returncode == 2 and "--collisions" in p.stderr and bad_path in p.stderr
          and ".tmp" not in p.stderr,
          "unwritable names the file asked for, not its .tmp: %d %r" %
          (p.returncode, p.stderr))
    p = run("--collisions", "")
    check(p.returncode == 2 and "--collisions" in p.stderr, "empty name")
    gone = os.path.join(tmp, "failed.csv")
    p = run("--collisions", gone, "--speed", "-5")
    check(p.returncode == 2 and not os.path.exists(gone)
          and not [f for f in os.listdir(tmp) if f.endswith(".tmp")],
          "a refused run leaves no file")
    p = run("--out", os.path.join(tmp, "o.json"), job={"output": {"collisions": {}}})
    check(p.returncode == 2 and "output.collisions" in p.stderr,
          "--out with output.collisions: %d %r" % (p.returncode, p.stderr))

    mesh_chamber(tmp)
    if checks == 0:
        print("FAIL: the test made no check")
        return 1
    print("%d events checked; %s" % (n, "FAILED" if failures else "ok"))
    return 1 if failures else 0


if __name__ == "__main__":
    sys.exit(main())
