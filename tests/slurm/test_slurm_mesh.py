"""A mesh job through the Slurm executor (issue 18, part 5).

usage: test_slurm_mesh.py MILLSIMD MILLSIM

The same stored mesh (a 32-segment Emax stadium from scripts/mesh_gen.py)
and the same two job specs (seeds 2 and 3, short windows, one thread) go
through a daemon with the local executor and through one with the Slurm
executor on a private single-node cluster. The daemon writes the mesh
beside the specs in the spool (bB/mesh-<id>, once per batch, each task's
tT/mesh a link to it) and the array task runs millsim run --job
tT/spec.json --mesh tT/mesh. Checked:
- both jobs are done on Slurm, once (attempts 1), executor "slurm";
- each result equals the local executor's bit for bit (all but the
  "performance" block: wall time and rate), and so does its spectrum;
- both specs name the mesh, and the stored spec is the local one;
- while the batch was in the spool its mesh file was the stored file's
  bytes (read back before the import), and once both are imported the
  spool holds nothing but the batch script;
- killed after the spec and the mesh were written but before Slurm took
  the batch (slurmctld stopped): the restarted daemon submits it again
  and the job is done once with the local result; the spool is emptied.
"""
import hashlib
import os
import subprocess
import sys
import tempfile
import time

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, HERE)
import slurmtest  # noqa: E402
import msd  # noqa: E402

GEN = os.path.join(HERE, "..", "..", "scripts", "mesh_gen.py")
OCTET = {"Content-Type": "application/octet-stream"}
SHORT = {"settle_s": 0.01, "warmup_s": 0.02, "measure_s": 0.04}


def strip(result):
    r = dict(result)
    r.pop("performance", None)
    return r


def post_mesh(f, d, data):
    st, _, m = d.request("POST", "/v1/meshes", data, headers=OCTET)
    f.check(st == 201, "POST /v1/meshes: 201 (got %s %s)" % (st, m))
    return m.get("id")


def run_jobs(f, d, sha, spool_check=None):
    ids = []
    for seed in (2, 3):
        spec = msd.emax(seed=seed, time=dict(SHORT),
                        chamber={"shape": "mesh", "mesh": sha})
        st, _, job = d.request("POST", "/v1/jobs", spec)
        f.check(st == 202, "POST a mesh job, seed %d: 202 (got %s %s)" %
                (seed, st, job))
        ids.append(job["id"])
    if spool_check is not None:
        spool_check()
    jobs, spectra = [], []
    for jid in ids:
        j = d.wait_job(jid, timeout=180)
        f.check(j["state"] == "done", "job %d done: %s %s" %
                (jid, j["state"], j.get("error")))
        jobs.append(j)
        st, _, raw = d.request("GET", "/v1/jobs/%d/spectrum" % jid, raw=True)
        spectra.append(raw)
    return jobs, spectra


def run(f, cluster, millsimd, millsim):
    tmp = tempfile.mkdtemp(prefix="ms_slurm_mesh.")
    msd.TMPDIRS.append(tmp)
    path = os.path.join(tmp, "jar.stl")
    subprocess.run(["/usr/bin/python3", GEN, "stadium", "--segments", "32",
                    "-o", path], check=True)
    data = open(path, "rb").read()
    sha = hashlib.sha256(data).hexdigest()

    local = msd.Daemon(millsimd, ["--workers", "1"]).start()
    try:
        f.check(post_mesh(f, local, data) == sha, "local: id is the SHA-256")
        ljobs, lspec = run_jobs(f, local, sha)
    finally:
        local.stop()

    d = slurmtest.slurm_daemon(millsimd, millsim).start()
    seen = {}

    def spool_check():
        # the batch's mesh file, read back while a task still needs it
        inst = os.path.join(d.spool, slurmtest.instance(d.db))
        want = "mesh-" + sha
        deadline = time.time() + 60
        while time.time() < deadline and not seen.get("links"):
            for b in os.listdir(inst):
                p = os.path.join(inst, b, want)
                try:
                    # the links are made after the file, before sbatch
                    links = [
                        os.readlink(os.path.join(inst, b, t, "mesh"))
                        for t in os.listdir(os.path.join(inst, b))
                        if os.path.islink(os.path.join(inst, b, t, "mesh"))]
                    if not links:
                        continue
                    with open(p, "rb") as fh:
                        seen["bytes"] = fh.read()
                    seen["links"] = links
                    break
                except OSError:
                    continue
            time.sleep(0.01)

    try:
        f.check(post_mesh(f, d, data) == sha, "slurm: id is the SHA-256")
        t0 = time.time()
        sjobs, sspec = run_jobs(f, d, sha, spool_check)
        print("two mesh jobs through Slurm: %.2f s" % (time.time() - t0))
        f.check(seen.get("bytes") == data,
                "the spool's mesh file is the stored file (%s of %d bytes)"
                % (len(seen["bytes"]) if "bytes" in seen else None,
                   len(data)))
        f.check(seen.get("links") and
                all(t == "../mesh-" + sha for t in seen["links"]),
                "task mesh links point at the batch's copy: %s" %
                seen.get("links"))
        for a, b in zip(ljobs, sjobs):
            f.check(b["executor"] == "slurm" and a["executor"] == "local",
                    "executor local / slurm: %s / %s" %
                    (a["executor"], b["executor"]))
            f.check(b["attempts"] == 1, "done once: attempts %s" %
                    b["attempts"])
            f.check(a["spec"] == b["spec"] and
                    b["spec"]["chamber"]["mesh"] == sha,
                    "same spec, naming the mesh, job %d" % b["id"])
            f.check(b.get("result") is not None and
                    strip(a["result"]) == strip(b["result"]),
                    "result equals the local executor's, seed %s" %
                    b["spec"]["seed"])
        f.check(lspec == sspec, "spectra byte for byte")
        inst = os.path.join(d.spool, slurmtest.instance(d.db))
        deadline = time.time() + 30
        while time.time() < deadline:
            left = sorted(os.listdir(inst))
            if left == ["millsim-task.sh"]:
                break
            time.sleep(0.1)
        f.check(left == ["millsim-task.sh"],
                "the spool is empty once imported (mesh files too): %s" %
                left)
    finally:
        d.stop()
    resubmitted(f, cluster, millsimd, millsim, data, sha, ljobs[0])


def resubmitted(f, cluster, millsimd, millsim, data, sha, local_job):
    """Killed after the batch's spec and mesh were written, before Slurm
    took it (slurmctld down): the restart submits the batch again, keeps
    the whole mesh file there, and the job's result is the local one."""
    cluster.ctl_stop()
    d = slurmtest.slurm_daemon(millsimd, millsim).start()
    try:
        f.check(post_mesh(f, d, data) == sha, "restart case: mesh stored")
        jid = slurmtest.post_job(f, d, local_job["spec"])
        b1 = os.path.join(d.spool, slurmtest.instance(d.db), "b1")
        link = os.path.join(b1, "t0", "mesh")
        deadline = time.time() + 30
        while time.time() < deadline and not os.path.islink(link):
            time.sleep(0.05)
        mesh = os.path.join(b1, "mesh-" + sha)
        f.check(os.path.islink(link) and os.path.isfile(mesh),
                "the spec's mesh is in the spool before sbatch answered")
        st, _, hz = d.request("GET", "/healthz")
        deadline = time.time() + 30
        while time.time() < deadline and hz["status"] == "ok":
            time.sleep(0.2)
            st, _, hz = d.request("GET", "/healthz")
        f.check(hz["status"] == "degraded", "healthz degraded: %s" % hz)
        d.kill9()
        cluster.ctl_start()
        d.start()
        j = d.wait_job(jid, timeout=180)
        f.check(j["state"] == "done" and j["attempts"] == 1 and
                strip(j["result"] or {}) == strip(local_job["result"]),
                "after the restart the mesh job is done once, its result "
                "the local executor's (%s, attempts %s)" %
                (j["state"], j["attempts"]))
        f.check(slurmtest.metric(d, "millsim_slurm_sbatch_total") == 1,
                "submitted once, by the restarted daemon")
        inst = os.path.join(d.spool, slurmtest.instance(d.db))
        deadline = time.time() + 30
        while time.time() < deadline and os.listdir(inst) != [
                "millsim-task.sh"]:
            time.sleep(0.1)
        f.check(os.listdir(inst) == ["millsim-task.sh"],
                "restart case: the spool is empty once imported: %s" %
                os.listdir(inst))
    finally:
        d.stop()


if __name__ == "__main__":
    slurmtest.main(run, sys.argv)
