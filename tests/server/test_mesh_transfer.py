"""A stored mesh as a transfer's target jar (issue 18, part 5;
docs/meshes.md#the-service).

usage: test_mesh_transfer.py MILLSIMD

POST /v1/transfer with target.chamber (or job.chamber) naming a stored
mesh: the confirmation jobs run in the lab's own jar. Checked on a live
daemon, with a 32-segment Emax stadium from scripts/mesh_gen.py:
- 202; the confirmation job's spec is a mesh chamber naming the id, with
  the mesh's volume, at the predicted setting; it runs to done and the
  transfer shows its confirmed values;
- that job is the one POST /v1/jobs of its spec names (the same id,
  deduplicated), so a transfer's confirmation in a mesh is the job either
  door would run;
- the same through job.chamber;
- refusals name the field: an id not stored is 422 target.chamber.mesh
  (job.chamber.mesh through job), an open shell 400 target.chamber.mesh,
  a chamber that is not an object 400 target.chamber.
"""
import hashlib
import math
import os
import subprocess
import sys
import tempfile
import time

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, HERE)
import msd  # noqa: E402

GEN = os.path.join(HERE, "..", "..", "scripts", "mesh_gen.py")
OCTET = {"Content-Type": "application/octet-stream"}
TIME = {"settle_s": 0.01, "warmup_s": 0.02, "measure_s": 0.04}
OPEN_OBJ = (b"v 0 0 0\nv 20 0 0\nv 20 20 0\nv 0 20 0\n"
            b"v 0 0 20\nv 20 0 20\nv 20 20 20\nv 0 20 20\n"
            b"f 1 4 3 2\nf 1 2 6 5\nf 2 3 7 6\nf 3 4 8 7\nf 4 1 5 8\n")


def body(chamber=None, job_chamber=None, seed=2):
    job = {"time": TIME, "seed": seed}
    if job_chamber is not None:
        job["chamber"] = job_chamber
    tgt = {"mill": "emax", "speed_rpm": [600, 1000],
           "media_diameter_mm": [10], "filling_ratio": 0.3}
    if chamber is not None:
        tgt["chamber"] = chamber
    return {"source": {"mill": "emax", "speed_rpm": 800,
                       "media_diameter_mm": 10, "filling_ratio": 0.3},
            "target": tgt, "objective": "match_collision_frequency",
            "tolerance": 0.5, "confirm": 1, "job": job}


def confirmed(f, d, what, b, sha, volume_ml):
    st, _, t = d.request("POST", "/v1/transfer", b)
    f.check(st == 202 and isinstance(t.get("settings"), list) and
            isinstance(t["settings"][0].get("job_id"), int),
            "%s: 202 with a confirmation job (%s %s)" % (what, st, t))
    if st != 202:
        return
    s0 = t["settings"][0]
    job = d.wait_job(s0["job_id"], timeout=180)
    ch = job["spec"]["chamber"]
    f.check(ch.get("shape") == "mesh" and ch.get("mesh") == sha and
            abs(ch.get("volume_ml", 0) - volume_ml) < 1e-9 and
            abs(job["spec"]["speed_rpm"] - s0["speed_rpm"]) < 1e-9,
            "%s: the confirmation job runs in the mesh (%s) at %.1f rpm" %
            (what, ch, job["spec"]["speed_rpm"]))
    f.check(job["state"] == "done", "%s: the confirmation job is done (%s "
            "%s)" % (what, job["state"], job.get("error")))
    deadline = time.time() + 60
    while time.time() < deadline:
        st, _, g = d.request("GET", "/v1/transfer/%d" % t["id"])
        if g.get("state") != "confirming":
            break
        time.sleep(0.1)
    c = g["settings"][0].get("confirmed") or {}
    se = (c.get("stressing_energy_j") or {}).get("normal_mean")
    f.check(g.get("state") in ("confirmed", "not_confirmed") and
            isinstance(se, float) and math.isfinite(se),
            "%s: confirmed values beside the predicted (%s, SE_n %s)" %
            (what, g.get("state"), se))
    st, _, again = d.request("POST", "/v1/jobs", job["spec"])
    f.check(st in (200, 202) and again.get("id") == job["id"],
            "%s: POST /v1/jobs of its spec is the same job (%s: %s vs %s)" %
            (what, st, again.get("id"), job["id"]))


def run(f, binary):
    tmp = tempfile.mkdtemp(prefix="ms_mesh_transfer.")
    msd.TMPDIRS.append(tmp)
    path = os.path.join(tmp, "jar.stl")
    subprocess.run(["/usr/bin/python3", GEN, "stadium", "--segments", "32",
                    "-o", path], check=True)
    data = open(path, "rb").read()
    sha = hashlib.sha256(data).hexdigest()
    d = msd.Daemon(binary, ["--workers", "1"]).start()
    try:
        st, _, m = d.request("POST", "/v1/meshes", data, headers=OCTET)
        f.check(st == 201 and m.get("id") == sha, "POST mesh: 201 (%s)" % st)
        vol = m["volume"] * 1e-3  # mm^3 -> mL
        mesh = {"shape": "mesh", "mesh": sha}
        confirmed(f, d, "target.chamber", body(chamber=mesh), sha, vol)
        confirmed(f, d, "job.chamber", body(job_chamber=mesh, seed=3), sha,
                  vol)
        st, _, p = d.request("POST", "/v1/transfer", body(
            chamber={"shape": "mesh", "mesh": "0" * 64}))
        f.check(st == 422 and p.get("field") == "target.chamber.mesh" and
                "0" * 64 in p.get("detail", ""),
                "an id not stored: 422 naming target.chamber.mesh (%s %s)" %
                (st, p))
        st, _, p = d.request("POST", "/v1/transfer", body(
            job_chamber={"shape": "mesh", "mesh": "1" * 64}))
        f.check(st == 422 and p.get("field") == "job.chamber.mesh",
                "through job: 422 naming job.chamber.mesh (%s %s)" % (st, p))
        st, _, om = d.request("POST", "/v1/meshes", OPEN_OBJ, headers=OCTET)
        f.check(st == 201 and om.get("closed") is False,
                "an open shell is stored (%s)" % st)
        st, _, p = d.request("POST", "/v1/transfer", body(
            chamber={"shape": "mesh", "mesh": om.get("id", "")}))
        f.check(st == 400 and p.get("field") == "target.chamber.mesh" and
                "open shell" in p.get("detail", ""),
                "an open shell as the target jar: 400 naming "
                "target.chamber.mesh (%s %s)" % (st, p))
        st, _, p = d.request("POST", "/v1/transfer", body(chamber="mesh"))
        f.check(st == 400 and p.get("field") == "target.chamber",
                "a chamber that is not an object: 400 naming target.chamber "
                "(%s %s)" % (st, p))
    finally:
        d.stop()


if __name__ == "__main__":
    msd.main(run, sys.argv)
