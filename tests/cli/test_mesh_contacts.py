#!/usr/bin/python3
"""test_mesh_contacts.py MILLSIM — what per-triangle counting does to the
wall class (docs/validation.md#collision-frequency-in-a-meshed-jar).

The same charge (42 media of 10 mm, the Emax at 800 rpm, seed 5) in the
256-segment Emax stadium of scripts/mesh_gen.py, once with chamber.contacts
"merged" and once "per_triangle":

- per-triangle counting splits wall contacts into more events: its
  media-wall collision frequency exceeds the merged one by more than
  MIN_RAISE (50 %; the sweep's 10 mm points measured +84 % to +125 %,
  this short run +95 %) plus twice the two runs' combined standard error;
- it leaves the media-media class alone: that class agrees within twice
  the combined standard error plus 5 % (the runs part after the first
  different wall contact, so they are two samples of one process);
- P_drive, which does not count events, agrees within 5 % plus twice the
  combined standard error.

The standard error of a class is the run's batch standard error of the
total CF scaled by sqrt(CF_total / CF_class), as in
tests/core/test_mesh_converge.c."""
import json
import math
import os
import subprocess
import sys
import tempfile

MS = sys.argv[1]
HERE = os.path.dirname(os.path.abspath(__file__))
GEN = os.path.join(HERE, "..", "..", "scripts", "mesh_gen.py")
DEPTH = "38.89845296483427"  # the 125 mL Emax jar (docs/job-spec.md)
RUN = ["run", "--mill", "emax", "--speed", "800", "--media", "10",
       "--media-count", "42", "--settle", "0.05", "--warmup", "0.1",
       "--measure", "0.4", "--seed", "5", "--threads", "1", "--json",
       "--no-progress"]
MIN_RAISE = 0.50  # scripts/cf_exponents.py: +84 % to +125 % at 10 mm
fails = 0


def check(cond, what):
    global fails
    print(("ok   " if cond else "FAIL ") + what, flush=True)
    if not cond:
        fails += 1


def run(args):
    p = subprocess.run([MS] + RUN + args, capture_output=True, text=True)
    if p.returncode != 0:
        print(p.stderr)
    check(p.returncode == 0, "millsim run %s exits 0" % " ".join(args))
    return json.loads(p.stdout)


def cls(r, c):
    """(CF of class c, its relative standard error)."""
    tot = r["collision_frequency_hz"]
    rel = r["stderr"]["collision_frequency_hz"] / tot
    x = r["by_contact"][c]["collision_frequency_hz"]
    return x, rel * math.sqrt(tot / x)


with tempfile.TemporaryDirectory() as tmp:
    jar = os.path.join(tmp, "emax256.stl")
    p = subprocess.run([sys.executable, GEN, "stadium", "--width", "50",
                        "--length", "75", "--depth", DEPTH, "--segments",
                        "256", "-o", jar], capture_output=True, text=True)
    check(p.returncode == 0, "mesh_gen.py writes the 256-segment stadium")
    me = run(["--mesh", jar, "--mesh-contacts", "merged"])
    pt = run(["--mesh", jar, "--mesh-contacts", "per_triangle"])

    (w1, s1), (w2, s2) = cls(me, "media_wall"), cls(pt, "media_wall")
    tol = MIN_RAISE + 2.0 * math.hypot(s1, s2)
    check(w2 / w1 - 1.0 > tol,
          "media-wall CF: per_triangle %.5g, merged %.5g (%+.1f %%, must "
          "exceed +%.1f %%)" % (w2, w1, 100 * (w2 / w1 - 1), 100 * tol))
    (m1, s1), (m2, s2) = cls(me, "media_media"), cls(pt, "media_media")
    tol = 0.05 + 2.0 * math.hypot(s1, s2)
    check(abs(m2 / m1 - 1.0) <= tol,
          "media-media CF: per_triangle %.5g, merged %.5g (%+.1f %%, "
          "tolerance %.1f %%)" % (m2, m1, 100 * (m2 / m1 - 1), 100 * tol))
    x, y = pt["power_w"]["drive"], me["power_w"]["drive"]
    sx = pt["stderr"]["power_drive"] / x
    sy = me["stderr"]["power_drive"] / y
    tol = 0.05 + 2.0 * math.hypot(sx, sy)
    check(abs(x / y - 1.0) <= tol,
          "P_drive: per_triangle %.4g W, merged %.4g W (%+.1f %%, "
          "tolerance %.1f %%)" % (x, y, 100 * (x / y - 1), 100 * tol))

print("%d failed" % fails)
sys.exit(1 if fails else 0)
