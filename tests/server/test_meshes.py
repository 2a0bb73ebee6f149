"""Chamber meshes through the daemon (docs/meshes.md#the-service).

POST /v1/meshes stores a mesh file by its SHA-256 and answers its summary;
GET /v1/meshes/{id} answers it again; a job whose chamber is
{"shape": "mesh", "mesh": id} runs on it. Checked on a live daemon:
- the id is the SHA-256 of the bytes; triangles, box, volume (against the
  stadium's geometry) and closed come back; the same file again is 200
  with the same summary; GET gives the same; unknown and malformed ids 404;
- a file the reader refuses is 422 naming "body", an open shell is stored
  with closed false, a body over --max-mesh-bytes is 413 naming it;
- a job on the stored mesh runs, and its result is byte for byte what
  `millsim run --job SPEC --mesh FILE` prints (both doors, one core);
- a job naming a mesh not stored is 422 naming chamber.mesh, one on the
  open shell 400 naming chamber.mesh;
- the stored mesh survives a restart (kill -9).

usage: test_meshes.py MILLSIMD MILLSIM
"""
import hashlib
import json
import os
import re
import subprocess
import sys
import tempfile

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, HERE)
import msd  # noqa: E402

GEN = os.path.join(HERE, "..", "..", "scripts", "mesh_gen.py")
PERF = re.compile(rb'"performance":\{[^}]*\}')
OCTET = {"Content-Type": "application/octet-stream"}


def member_text(body, name):
    """The raw text of a top-level member of a JSON object (no re-encode)."""
    dec = json.JSONDecoder()
    text = body.decode()
    i = text.index('"%s":' % name) + len(name) + 3
    _, end = dec.raw_decode(text, i)
    return text[i:end].encode()


def run(f, millsimd, millsim):
    tmp = tempfile.mkdtemp(prefix="ms_meshes.")
    msd.TMPDIRS.append(tmp)
    path = os.path.join(tmp, "jar.stl")
    subprocess.run(["/usr/bin/python3", GEN, "stadium", "--segments", "32",
                    "-o", path], check=True)
    data = open(path, "rb").read()
    sha = hashlib.sha256(data).hexdigest()
    d = msd.Daemon(millsimd, ["--workers", "1", "--max-mesh-bytes",
                              "1048576"]).start()
    try:
        st, h, m = d.request("POST", "/v1/meshes", data, headers=OCTET)
        f.check(st == 201, "POST mesh: 201, got %s %s" % (st, m))
        f.check(m.get("id") == sha, "id is the file's SHA-256")
        f.check(h.get("location") == "/v1/meshes/" + sha, "Location")
        # 32 segments: 2 * 17 outline points, 4 triangles each
        f.check(m.get("triangles") == 136 and m.get("closed") is True and
                m.get("format") == "stl-binary",
                "summary: %s" % {k: m.get(k) for k in ("triangles", "closed",
                                                        "format")})
        # stadium 50 x 75 mm, 38.9 mm deep: pi 25^2 + 25 * 50 mm^2 x 38.9,
        # less the inscribed polygon's deficit (under 1 % at 32 segments)
        vol = (3.141592653589793 * 25 ** 2 + 25 * 50) * 38.9
        f.check(m.get("volume") is not None and
                0.99 * vol < m["volume"] < vol,
                "volume %s mm^3 (stadium %g)" % (m.get("volume"), vol))
        f.check(m.get("bbox_min") is not None and
                abs(m["bbox_max"][0] - m["bbox_min"][0] - 75) < 1e-3,
                "box %s .. %s" % (m.get("bbox_min"), m.get("bbox_max")))
        st, _, m2 = d.request("POST", "/v1/meshes", data, headers=OCTET)
        f.check(st == 200 and m2 == m, "the same file again: 200, same summary")
        st, _, g = d.request("GET", "/v1/meshes/" + sha)
        f.check(st == 200 and g == m, "GET: the summary (%s)" % st)
        st, _, _ = d.request("GET", "/v1/meshes/" + "0" * 64)
        f.check(st == 404, "unknown id: 404, got %s" % st)
        st, _, _ = d.request("GET", "/v1/meshes/xyz")
        f.check(st == 404, "malformed id: 404, got %s" % st)
        st, _, p = d.request("POST", "/v1/meshes", b"not a mesh\n",
                             headers=OCTET)
        f.check(st == 422 and p.get("field") == "body",
                "garbage: 422 naming body, got %s %s" % (st, p))
        open_obj = (b"v 0 0 0\nv 20 0 0\nv 20 20 0\nv 0 20 0\n"
                    b"v 0 0 20\nv 20 0 20\nv 20 20 20\nv 0 20 20\n"
                    b"f 1 4 3 2\nf 1 2 6 5\nf 2 3 7 6\nf 3 4 8 7\nf 4 1 5 8\n")
        st, _, om = d.request("POST", "/v1/meshes", open_obj, headers=OCTET)
        f.check(st == 201 and om.get("closed") is False and
                om.get("volume") is None and om.get("open_edges") == 4,
                "open shell: stored, closed false (%s %s)" % (st, om))
        # answered from Content-Length, before a byte of the body is read
        st, _, raw = msd.raw_http(d.port, b"POST /v1/meshes HTTP/1.1\r\n"
                                  b"Host: 127.0.0.1\r\n"
                                  b"Content-Type: application/octet-stream\r\n"
                                  b"Content-Length: 2097152\r\n\r\n")
        f.check(st == 413 and b"--max-mesh-bytes" in raw,
                "over --max-mesh-bytes: 413 naming it, got %s %s" %
                (st, raw[-160:]))

        # a job on the stored mesh, and the command on the file
        spec = msd.emax(seed=2, chamber={"shape": "mesh", "mesh": sha})
        st, _, job = d.request("POST", "/v1/jobs", spec)
        f.check(st == 202, "job on the mesh: 202, got %s %s" % (st, job))
        if st == 202:
            done = d.wait_job(job["id"])
            f.check(done["state"] == "done", "job done: %s" % done.get("error"))
            f.check(done["spec"]["chamber"]["mesh"] == sha and
                    abs(done["spec"]["chamber"]["volume_ml"] -
                        m["volume"] * 1e-3) < 1e-9,
                    "stored spec: the id and the mesh's volume")
            st, _, body = d.request("GET", "/v1/jobs/%d" % job["id"], raw=True)
            served = member_text(body, "result")
            sp = os.path.join(tmp, "spec.json")
            with open(sp, "w") as t:
                json.dump(done["spec"], t)
            out = subprocess.run([millsim, "run", "--job", sp, "--mesh", path,
                                  "--threads", "1", "--json"],
                                 capture_output=True, check=False)
            f.check(out.returncode == 0, "millsim run --mesh: exit %d %s" %
                    (out.returncode, out.stderr[-300:]))
            a = PERF.sub(b'"performance":{}', out.stdout.rstrip(b"\n"))
            b = PERF.sub(b'"performance":{}', served)
            f.check(a == b, "CLI text == served text (%d vs %d bytes)" %
                    (len(a), len(b)))
        # a sweep in the lab's jar: each point is a job on the mesh, and
        # the point at the job's setting is that job (the same spec)
        sweep = {"mill": "emax", "speeds_rpm": [800, 1000],
                 "media_diameters_mm": [10], "filling_ratios": [0.3],
                 "time": msd.SHORT, "seed": 2,
                 "chamber": {"shape": "mesh", "mesh": sha}}
        st, _, sw = d.request("POST", "/v1/sweeps", sweep)
        f.check(st == 202 and sw.get("points") == 2,
                "a sweep on the mesh: 202, got %s %s" % (st, sw))
        if st == 202 and job:
            ids = [j["id"] for j in sw["jobs"]]
            f.check(job["id"] in ids, "the 800 rpm point is the job on the "
                    "mesh posted before (%s in %s)" % (job["id"], ids))
            for jid in ids:
                dj = d.wait_job(jid)
                f.check(dj["state"] == "done" and
                        dj["spec"]["chamber"]["mesh"] == sha,
                        "sweep point %d done on the mesh: %s" %
                        (jid, dj.get("error")))
        bad = dict(sweep, chamber={"shape": "mesh", "mesh": "2" * 64})
        st, _, p = d.request("POST", "/v1/sweeps", bad)
        f.check(st == 422 and p.get("field") == "chamber.mesh",
                "a sweep on an unknown mesh: 422 naming chamber.mesh "
                "(%s %s)" % (st, p))
        st, _, p = d.request("POST", "/v1/jobs", msd.emax(
            chamber={"shape": "mesh", "mesh": "1" * 64}))
        f.check(st == 422 and p.get("field") == "chamber.mesh",
                "unknown mesh id: 422 naming chamber.mesh (%s %s)" % (st, p))
        st, _, p = d.request("POST", "/v1/jobs", msd.emax(
            chamber={"shape": "mesh", "mesh": om.get("id", ""),
                     "scale": 0.001}))
        f.check(st == 400 and p.get("field") == "chamber.mesh" and
                "open shell" in p.get("detail", ""),
                "open shell as a jar: 400 naming chamber.mesh (%s %s)" %
                (st, p))
        d.kill9()
        d.start()
        st, _, g = d.request("GET", "/v1/meshes/" + sha)
        f.check(st == 200 and g == m, "after kill -9: the same summary")
        # the Slurm executor runs a mesh chamber too (the spool carries the
        # mesh, tests/slurm/test_slurm_mesh.py): accepted and queued here,
        # where no cluster answers
        d.stop()
        spool = tempfile.mkdtemp(prefix="ms_mesh_spool.")
        msd.TMPDIRS.append(spool)
        d = msd.Daemon(millsimd, ["--executor", "slurm", "--slurm-spool",
                                  spool, "--slurm-millsim", millsim],
                       db=d.db, tmp=d.tmp).start()
        st, _, p = d.request("POST", "/v1/jobs", msd.emax(
            seed=3, chamber={"shape": "mesh", "mesh": sha}))
        # The executor is woken by the insert and may claim the job (and
        # start submitting it) before the 202 is rendered from the row.
        f.check(st == 202 and (p.get("state") == "queued" or
                               (p.get("state") == "running" and
                                p.get("executor") == "slurm")),
                "slurm: a mesh job is accepted, 202 queued or already "
                "claimed by the Slurm executor (%s %s)" % (st, p))
    finally:
        d.stop()


if __name__ == "__main__":
    ff = msd.Failures()
    try:
        run(ff, sys.argv[1], sys.argv[2])
    except Exception as e:
        import traceback
        traceback.print_exc()
        ff.check(False, "exception: %r" % e)
    if ff.n == 0:
        import shutil
        for t in msd.TMPDIRS:
            shutil.rmtree(t, ignore_errors=True)
    else:
        print("daemon logs and databases kept in", " ".join(msd.TMPDIRS))
    sys.exit(ff.report())
