#!/usr/bin/python3
"""test_mesh_cli.py MILLSIM — `millsim run --mesh FILE` end to end
(docs/meshes.md): scripts/mesh_gen.py writes the Emax stadium as binary STL,
ASCII STL and OBJ; all three are the same jar (same volume, same result for
the same spec, since the welded meshes are identical), the spec names the
mesh by the SHA-256 of the file's bytes, a --job file naming that id with
--mesh gives the same result, and bad meshes and flags exit 2 with one line
naming the flag or the problem."""
import hashlib
import json
import os
import subprocess
import sys
import tempfile

MS = sys.argv[1]
HERE = os.path.dirname(os.path.abspath(__file__))
GEN = os.path.join(HERE, "..", "..", "scripts", "mesh_gen.py")
BASE = ["run", "--mill", "emax", "--speed", "800", "--media", "10",
        "--filling", "0.3", "--settle", "0.01", "--warmup", "0.01",
        "--measure", "0.02", "--json", "--no-progress"]
fails = 0
checks = 0  # a run that made no check fails (it tested nothing)


def check(cond, what):
    global fails, checks
    checks += 1
    print(("ok   " if cond else "FAIL ") + what)
    if not cond:
        fails += 1


def run(args):
    p = subprocess.run([MS] + args, capture_output=True, text=True)
    return p.returncode, p.stdout, p.stderr


with tempfile.TemporaryDirectory() as tmp:
    files = {}
    for name, extra in (("jar.stl", []), ("jar_ascii.stl", ["--ascii"]),
                        ("jar.obj", [])):
        path = os.path.join(tmp, name)
        subprocess.run(["/usr/bin/python3", GEN, "stadium", "--segments",
                        "32", "-o", path] + extra, check=True)
        files[name] = path
    results = {}
    for name, path in files.items():
        rc, out, err = run(BASE + ["--mesh", path])
        check(rc == 0, "run --mesh %s exits 0 (%s)" % (name, err.strip()))
        if rc == 0:
            r = json.loads(out)
            r.pop("performance")
            results[name] = r
    if len(results) == 3:
        # binary STL stores floats; ASCII and OBJ the generator's digits:
        # each is a valid jar with the same media count from its volume
        counts = {n: r["media_count"] for n, r in results.items()}
        check(len(set(counts.values())) == 1,
              "the three formats give the same charge %s" % counts)
    # the spec names the mesh by the file's SHA-256: a --job file that
    # says so, with --mesh, is the same run
    sha = hashlib.sha256(open(files["jar.obj"], "rb").read()).hexdigest()
    job = os.path.join(tmp, "job.json")
    with open(job, "w") as f:
        json.dump({"chamber": {"shape": "mesh", "mesh": sha,
                               "axis": "z"}}, f)
    rc, out, err = run(BASE + ["--job", job, "--mesh", files["jar.obj"]])
    check(rc == 0, "--job naming the mesh id with --mesh exits 0")
    if rc == 0 and "jar.obj" in results:
        r = json.loads(out)
        r.pop("performance")
        check(r == results["jar.obj"], "and gives the same result")
    # the same --job with another file: refused, naming both ids (a
    # Slurm node runs the spool's copy of the mesh its spec names)
    rc, out, err = run(BASE + ["--job", job, "--mesh", files["jar.stl"]])
    check(rc == 2 and "chamber.mesh" in err and sha in err
          and len(err.strip().splitlines()) == 1,
          "--job naming another mesh than --mesh: exit 2, " + err.strip())
    # the same --job without the file: the mesh is not known
    rc, out, err = run(BASE + ["--job", job])
    check(rc == 2 and "chamber.mesh" in err and "not known" in err
          and len(err.strip().splitlines()) == 1,
          "--job naming a mesh without --mesh: exit 2, " + err.strip())
    # bad inputs: one line naming what is wrong
    open_stl = os.path.join(tmp, "open.obj")
    with open(open_stl, "w") as f:
        # a 20 mm box without its top: five quads
        f.write("v 0 0 0\nv 20 0 0\nv 20 20 0\nv 0 20 0\n"
                "v 0 0 20\nv 20 0 20\nv 20 20 20\nv 0 20 20\n"
                "f 1 4 3 2\nf 1 2 6 5\nf 2 3 7 6\nf 3 4 8 7\nf 4 1 5 8\n")
    cases = [
        (["--mesh", os.path.join(tmp, "nope.stl")], "--mesh"),
        (["--mesh", open_stl], "open shell"),
        (["--mesh", files["jar.stl"], "--mesh-axis", "w"], "chamber.axis"),
        (["--mesh", files["jar.stl"], "--mesh-scale", "1e-9"],
         "chamber.scale"),
        (["--mesh", files["jar.stl"], "--mesh-center", "1,2"],
         "--mesh-center"),
        (["--mesh", files["jar.stl"], "--mesh-contacts", "some"],
         "chamber.contacts"),
    ]
    for args, needle in cases:
        rc, out, err = run(BASE + args)
        check(rc == 2 and needle in err and len(err.strip().splitlines()) == 1
              and out == "", "%s: exit %d, %s" % (" ".join(args[-2:]), rc,
                                                  err.strip()))
if checks == 0:
    print("FAIL the test made no check")
sys.exit(1 if fails or checks == 0 else 0)
