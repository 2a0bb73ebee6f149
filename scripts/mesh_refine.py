#!/usr/bin/python3
"""Print the mesh refinement table of docs/meshes.md#refinement: each jar
as the analytic chamber and as meshes of 64, 256, 1024 and 4096 segments
per turn (scripts/mesh_gen.py), the same charge, and per contact class the
collision frequency and mean SE_normal with their difference to the
analytic jar.

  scripts/mesh_refine.py [--millsim build/cli/millsim] [--segments 64,256,1024,4096]
                         [--jars cyl5,stadium5,stadium10] [--warmup 0.45] [--measure 0.3]

One thread, seed 5 (the setup of issue 18). Python standard library only.
"""
import argparse
import json
import os
import subprocess
import sys
import tempfile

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


def run(millsim, job, mesh=None):
    with tempfile.NamedTemporaryFile("w", suffix=".json", delete=False) as f:
        json.dump(job, f)
        path = f.name
    cmd = [millsim, "run", "--job", path, "--json", "--threads", "1",
           "--no-progress"]
    if mesh:
        cmd += ["--mesh", mesh]
    try:
        out = subprocess.run(cmd, check=True, capture_output=True, text=True)
    finally:
        os.unlink(path)
    return json.loads(out.stdout)


def row(name, r, a=None):
    w, m = r["by_contact"]["media_wall"], r["by_contact"]["media_media"]

    def rel(x, y):
        return "" if a is None else " (%+.1f %%)" % (100.0 * (x / y - 1.0))

    aw = a["by_contact"]["media_wall"] if a else None
    am = a["by_contact"]["media_media"] if a else None
    cells = [
        name,
        "%.2f W%s" % (r["power_w"]["drive"],
                      rel(r["power_w"]["drive"], a["power_w"]["drive"]) if a else ""),
        "%.4g%s" % (r["collision_frequency_hz"],
                    rel(r["collision_frequency_hz"], a["collision_frequency_hz"]) if a else ""),
        "%.4g%s" % (m["collision_frequency_hz"],
                    rel(m["collision_frequency_hz"], am["collision_frequency_hz"]) if a else ""),
        "%.4g%s" % (w["collision_frequency_hz"],
                    rel(w["collision_frequency_hz"], aw["collision_frequency_hz"]) if a else ""),
        "%.4g J%s" % (w["normal_mean_j"],
                      rel(w["normal_mean_j"], aw["normal_mean_j"]) if a else ""),
        "%.3g" % (100.0 * r["stderr"]["collision_frequency_hz"]
                  / r["collision_frequency_hz"]),
        "%.1f M" % (r["performance"]["particle_steps_per_s"] / 1e6),
    ]
    print("| " + " | ".join(cells) + " |", flush=True)


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--millsim", default="build/cli/millsim")
    ap.add_argument("--segments", default="64,256,1024,4096")
    ap.add_argument("--jars", default="cyl5,stadium5,stadium10")
    ap.add_argument("--warmup", type=float, default=0.45)
    ap.add_argument("--measure", type=float, default=0.3)
    ap.add_argument("--seed", type=int, default=5)
    args = ap.parse_args()
    tmp = tempfile.mkdtemp(prefix="mesh_refine.")
    print("| jar | P_drive | CF | media–media CF | media–wall CF "
          "| media–wall mean SE_n | stderr CF % | particle-steps/s |")
    print("|---|---|---|---|---|---|---|---|")
    for jar in args.jars.split(","):
        job, gen = JARS[jar]
        job = dict(job, seed=args.seed,
                   time={"warmup_s": args.warmup, "measure_s": args.measure})
        a = run(args.millsim, job)
        row("%s analytic" % jar, a)
        mjob = dict(job, media_count=a["media_count"])
        mjob.pop("filling_ratio", None)
        for seg in args.segments.split(","):
            stl = os.path.join(tmp, "%s-%s.stl" % (jar, seg))
            subprocess.run([sys.executable, os.path.join(HERE, "mesh_gen.py")]
                           + gen + ["--segments", seg, "-o", stl], check=True)
            row("%s mesh %s" % (jar, seg), run(args.millsim, mjob, stl), a)
            os.unlink(stl)
    os.rmdir(tmp)


if __name__ == "__main__":
    main()
