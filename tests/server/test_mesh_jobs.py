"""Jobs naming a large mesh keep the HTTP threads cheap (issue 19, defect 5;
docs/service.md#mesh-jobs-and-the-http-threads).

On a live daemon, with a 20,000-triangle stadium made by scripts/mesh_gen.py
stored once:
- the first POST /v1/jobs naming it reads and builds the mesh; the same
  request again (a duplicate) and a new job naming it take the built mesh
  from the caches (the built mesh, server/exec/mesh_cache.c, and that its
  chamber was prepared, server/api/job_output.c): the median of 5 such POSTs is under
  50 ms (without them each paid the first one's 1.2-1.9 s here);
- while 4 threads post 8 jobs each naming the mesh, /healthz is probed
  every 20 ms (from before the first POST, and at least 3 times, since the
  32 POSTs can end within one probe): the median of the probes is under 100 ms and none waits
  1 s (before, one unrelated /healthz waited 5.6 s). A median, so that one
  probe slowed by the shared 2-core machine does not fail the test; the
  max bound catches the old behaviour (HTTP threads held for seconds);
- every job posted was acknowledged (202, or 200 for the duplicates);
- the first POST on a new mesh: 4 meshes of 20,000 triangles are stored,
  then 4 threads each post the first job on one of them at once while
  /healthz is probed: each of those POSTs takes under 0.5 s and /healthz
  a median under 100 ms, none over 0.5 s (a mesh chamber is prepared by
  the worker, and POST /v1/meshes leaves the built mesh in the cache;
  before, each first POST held its HTTP thread 0.8-1.9 s building the
  mesh's grid);
- a duplicate naming a mesh is answered before the mesh is touched
  (server/api/job_dedup.c): 200 with the same job;
- the first job posted runs: done within 180 s (the worker prepares it);
- a mesh chamber whose media do not fit on the lattice (a 50 mm cube
  filled to 0.6 with 10 mm media) is accepted (202) and its job fails
  with ms_prepare's message naming media_count.

usage: test_mesh_jobs.py MILLSIMD
"""
import os
import statistics
import subprocess
import sys
import tempfile
import threading
import time

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, HERE)
import msd  # noqa: E402

GEN = os.path.join(HERE, "..", "..", "scripts", "mesh_gen.py")
OCTET = {"Content-Type": "application/octet-stream"}


def timed(d, method, path, body=None):
    t = time.monotonic()
    st, _, m = d.request(method, path, body)
    return st, m, time.monotonic() - t


def run(f, millsimd):
    tmp = tempfile.mkdtemp(prefix="ms_mesh_jobs.")
    msd.TMPDIRS.append(tmp)
    path = os.path.join(tmp, "jar.stl")
    # 4998 segments: 2 x 2500 outline points, 4 triangles each = 20,000
    subprocess.run(["/usr/bin/python3", GEN, "stadium", "--segments", "4998",
                    "-o", path], check=True)
    data = open(path, "rb").read()
    d = msd.Daemon(millsimd, ["--workers", "1", "--http-threads", "4",
                              "--max-body", str(2 * len(data))]).start()
    try:
        st, _, m = d.request("POST", "/v1/meshes", data, headers=OCTET)
        f.check(st == 201 and m.get("triangles") == 20000,
                "20k-triangle mesh stored: %s %s" % (st, m))
        sha = m.get("id", "")

        def spec(seed):
            return msd.emax(seed=seed, chamber={"shape": "mesh", "mesh": sha})

        st, m, cold = timed(d, "POST", "/v1/jobs", spec(1))
        f.check(st == 202, "first job on the mesh: 202, got %s %s" % (st, m))
        warm = []
        for seed in (1, 1, 2, 3, 1):
            st, m, t = timed(d, "POST", "/v1/jobs", spec(seed))
            f.check(st in (200, 202), "job seed %d: 2xx, got %s %s"
                    % (seed, st, m))
            warm.append(t)
        med = statistics.median(warm)
        print("first POST %.3f s; cached: median %.4f s, max %.4f s"
              % (cold, med, max(warm)), flush=True)
        f.check(med < 0.05, "POSTs naming a cached mesh: median %.4f s < "
                "50 ms" % med)

        statuses = []

        def poster(k):
            for i in range(8):
                st, _, _ = d.request("POST", "/v1/jobs",
                                     spec(1000 + 8 * k + i))
                statuses.append(st)

        def work():
            ths = [threading.Thread(target=poster, args=(k,))
                   for k in range(4)]
            for t in ths:
                t.start()
            for t in ths:
                t.join()
        probes = probe_while(d, work, least=3)
        f.check(len(statuses) == 32 and all(s == 202 for s in statuses),
                "32 concurrent job POSTs all 202: %s" % sorted(set(statuses)))
        times = [t for _, t in probes]
        f.check(len(times) >= 3 and all(s == 200 for s, _ in probes),
                "/healthz answered 200 throughout (%d probes)" % len(times))
        if times:
            med, mx = statistics.median(times), max(times)
            print("/healthz during the POSTs: %d probes, median %.4f s, "
                  "max %.4f s" % (len(times), med, mx), flush=True)
            f.check(med < 0.1, "/healthz median %.4f s < 100 ms" % med)
            f.check(mx < 1.0, "/healthz max %.4f s < 1 s" % mx)
        first_posts(f, d, tmp, spec(1))
    finally:
        d.stop()
    no_fit(f, millsimd)


def no_fit(f, millsimd):
    v = [(0, 0, 0), (1, 0, 0), (1, 1, 0), (0, 1, 0),
         (0, 0, 1), (1, 0, 1), (1, 1, 1), (0, 1, 1)]
    faces = [(1, 4, 3, 2), (5, 6, 7, 8), (1, 2, 6, 5), (2, 3, 7, 6),
             (3, 4, 8, 7), (4, 1, 5, 8)]
    obj = "".join("v %d %d %d\n" % (50 * x, 50 * y, 50 * z)
                  for x, y, z in v)
    obj += "".join("f %d %d %d %d\n" % q for q in faces)
    d = msd.Daemon(millsimd, ["--workers", "1"]).start()
    try:
        st, _, m = d.request("POST", "/v1/meshes", obj.encode(),
                             headers=OCTET)
        f.check(st == 201, "50 mm cube stored: %s" % st)
        st, _, j = d.request("POST", "/v1/jobs", msd.emax(
            filling_ratio=0.6, chamber={"shape": "mesh", "mesh": m["id"]}))
        f.check(st == 202, "media that do not fit a mesh chamber: accepted "
                "(prepared by the worker), got %s %s" % (st, j))
        if st == 202:
            j = d.wait_job(j["id"], timeout=120)
            f.check(j["state"] == "failed" and "media_count:" in
                    (j.get("error") or "") and "do not fit" in j["error"],
                    "its job fails naming media_count: %s %s"
                    % (j["state"], j.get("error")))
    finally:
        d.stop()


def probe_while(d, work, least=1):
    """Run work() while /healthz is probed every 20 ms: its probes.

    The work starts once the first probe has been sent, so at least one
    probe overlaps it, and the probing goes on after the work until `least`
    probes have been answered. The work can end within a probe's time: the
    32 cached POSTs took under 60 ms in CI, and a count taken only while the
    work ran came out 2.
    """
    probes = []
    stop = threading.Event()
    started = threading.Event()

    def prober():
        while not (stop.is_set() and len(probes) >= least):
            started.set()
            st, _, t = timed(d, "GET", "/healthz")
            probes.append((st, t))
            time.sleep(0.02)

    pr = threading.Thread(target=prober)
    pr.start()
    started.wait()
    try:
        work()
    finally:
        stop.set()
        pr.join()
    return probes


def first_posts(f, d, tmp, first_spec):
    ids = []
    for k, seg in enumerate((4990, 4992, 4994, 4996)):
        path = os.path.join(tmp, "jar%d.stl" % seg)
        subprocess.run(["/usr/bin/python3", GEN, "stadium", "--segments",
                        str(seg), "-o", path], check=True)
        st, _, m = d.request("POST", "/v1/meshes", open(path, "rb").read(),
                             headers=OCTET)
        f.check(st == 201, "new mesh %d stored: %s" % (k, st))
        ids.append(m.get("id", ""))
    results = []

    def poster(mesh_id):
        st, m, t = timed(d, "POST", "/v1/jobs",
                         msd.emax(seed=7, chamber={"shape": "mesh",
                                                   "mesh": mesh_id}))
        results.append((st, t))

    def work():
        ths = [threading.Thread(target=poster, args=(i,)) for i in ids]
        for t in ths:
            t.start()
        for t in ths:
            t.join()
    probes = probe_while(d, work)
    times = sorted(t for _, t in results)
    print("first POST on each of 4 new meshes, at once: %s s"
          % ", ".join("%.3f" % t for t in times), flush=True)
    f.check(len(results) == 4 and all(s == 202 for s, _ in results),
            "4 first POSTs on new meshes: 202, got %s" % results)
    f.check(times and times[-1] < 0.5, "each first POST on a new mesh "
            "under 0.5 s: max %.3f s" % (times[-1] if times else -1))
    pt = [t for _, t in probes]
    f.check(len(pt) >= 1 and all(s == 200 for s, _ in probes),
            "/healthz answered 200 throughout (%d probes)" % len(pt))
    if pt:
        med, mx = statistics.median(pt), max(pt)
        print("/healthz during the first POSTs: %d probes, median %.4f s, "
              "max %.4f s" % (len(pt), med, mx), flush=True)
        f.check(med < 0.1, "/healthz median %.4f s < 100 ms" % med)
        f.check(mx < 0.5, "/healthz max %.4f s < 0.5 s" % mx)
    st, m, t = timed(d, "POST", "/v1/jobs", first_spec)
    f.check(st == 200, "a duplicate naming the mesh: 200, got %s" % st)
    print("duplicate POST naming the mesh: %.4f s" % t, flush=True)
    job = d.wait_job(m["id"], timeout=180)
    f.check(job["state"] == "done", "the first mesh job, prepared by the "
            "worker, is done: %s %s" % (job["state"], job.get("error")))


if __name__ == "__main__":
    msd.main(run, sys.argv)
