#!/usr/bin/python3
"""test_mesh_cad.py MILLSIM — the CAD-like jar of scripts/mesh_gen.py
(docs/meshes.md#a-cad-like-jar): the Emax stadium with 3 mm fillets on the
lid edges and a lid seam, 2048 segments per turn (108,000 triangles).

- its volume (divergence theorem over the file's triangles) is the
  analytic stadium's less what the fillets remove (Pappus, 0.627 %), to
  within the chords' deficit (0.05 %);
- the same charge (the analytic jar's 10 mm media at filling 0.3) in it
  and in the analytic stadium: P_drive and the collision frequency agree
  within the bound for the totals (2 %) plus the fillets' share of the
  volume, plus twice the two runs' combined standard error."""
import json
import math
import os
import struct
import subprocess
import sys
import tempfile

MS = sys.argv[1]
HERE = os.path.dirname(os.path.abspath(__file__))
GEN = os.path.join(HERE, "..", "..", "scripts", "mesh_gen.py")
DEPTH = "38.89845296483427"  # the 125 mL Emax jar (docs/job-spec.md)
RUN = ["run", "--mill", "emax", "--speed", "800", "--media", "10",
       "--settle", "0.05", "--warmup", "0.1", "--measure", "0.4",
       "--seed", "5", "--json", "--no-progress"]
fails = 0


def check(cond, what):
    global fails
    print(("ok   " if cond else "FAIL ") + what, flush=True)
    if not cond:
        fails += 1


def stl_volume(path):
    with open(path, "rb") as f:
        b = f.read()
    n = struct.unpack("<I", b[80:84])[0]
    vol = 0.0
    for i in range(n):
        f = struct.unpack("<9f", b[84 + 50 * i + 12:84 + 50 * i + 48])
        a, p, c = f[0:3], f[3:6], f[6:9]
        vol += (a[0] * (p[1] * c[2] - p[2] * c[1])
                - a[1] * (p[0] * c[2] - p[2] * c[0])
                + a[2] * (p[0] * c[1] - p[1] * c[0])) / 6.0
    return n, vol


def run(args):
    p = subprocess.run([MS] + RUN + args, capture_output=True, text=True)
    if p.returncode != 0:
        print(p.stderr)
    check(p.returncode == 0, "millsim run %s exits 0" % " ".join(args[:2]))
    return json.loads(p.stdout)


with tempfile.TemporaryDirectory() as tmp:
    jar = os.path.join(tmp, "cad.stl")
    p = subprocess.run([sys.executable, GEN, "cad", "--segments", "2048",
                        "--fillet", "3", "--depth", DEPTH, "-o", jar],
                       capture_output=True, text=True)
    check(p.returncode == 0, "mesh_gen.py cad writes the jar")
    print(p.stderr.strip())
    n, vol = stl_volume(jar)
    check(n >= 100000, "the CAD jar has %d >= 1e5 triangles" % n)
    a, sx, hz, rf = 25.0, 12.5, 0.5 * float(DEPTH), 3.0
    v_jar = (math.pi * a * a + 4.0 * a * sx) * 2.0 * hz
    area = rf * rf * (1.0 - 0.25 * math.pi)
    xc = rf * (10.0 - 3.0 * math.pi) / (3.0 * (4.0 - math.pi))
    v_fil = 2.0 * area * (4.0 * sx + 2.0 * math.pi * (a - xc))
    share = v_fil / v_jar
    rel = vol / (v_jar - v_fil) - 1.0
    print("volume %.2f mm^3; analytic %.2f less fillets %.2f (%.3f %%): "
          "%+.4f %%" % (vol, v_jar, v_fil, 100.0 * share, 100.0 * rel))
    check(abs(share - 0.00627) < 0.00005, "the fillets remove 0.627 %")
    check(-0.0005 < rel <= 0.0, "the mesh volume is the filleted jar's, "
          "less the chords' deficit (< 0.05 %)")

    an = run(["--filling", "0.3"])
    me = run(["--media-count", str(an["media_count"]), "--mesh", jar])
    for key, name in (("collision_frequency_hz", "collision frequency"),
                      ("power_drive", "P_drive")):
        x = me["power_w"]["drive"] if key == "power_drive" else me[key]
        y = an["power_w"]["drive"] if key == "power_drive" else an[key]
        sx_ = me["stderr"][key] / x
        sy_ = an["stderr"][key] / y
        tol = 0.02 + share + 2.0 * math.hypot(sx_, sy_)
        d = x / y - 1.0
        check(abs(d) <= tol, "%s: CAD jar %.5g, analytic %.5g (%+.2f %%, "
              "tolerance %.2f %%)" % (name, x, y, 100 * d, 100 * tol))

print("%d failed" % fails)
sys.exit(1 if fails else 0)
