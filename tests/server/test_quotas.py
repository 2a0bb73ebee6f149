"""Storage quotas on the mesh store (issue 19, defect 4;
docs/service.md#storage-quotas).

Checked on a live daemon started with small --max-client-mesh-storage and
--max-mesh-storage, with two clients (the identity the cost limits use: no
token here, so the address; the second client connects from 127.0.0.2):
- meshes within the client's quota are stored (201); the next new one is
  507 mesh-storage-quota naming --max-client-mesh-storage and is not
  stored (GET 404); the same file again is 200 (stored, free of charge);
- the other client may still store one (201), and then the total quota is
  reached: 507 naming --max-mesh-storage;
- /metrics shows millsim_stored_bytes{kind="meshes"} equal to the sum of
  the stored files, frames and collisions 0, and counts both refusals as
  millsim_http_rejected_total{reason="storage_quota"};
- after a restart the charges hold (the quota is in the database, not in
  memory): with a larger total, client one's next mesh is still 507;
- a running job's frames are deleted when it is cancelled (the metric
  drops to 0) and its frames.tar is 404 saying so (it was 200).

usage: test_quotas.py MILLSIMD
"""
import http.client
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


def post_from(d, source, data):
    """POST /v1/meshes from source address -> (status, parsed JSON)."""
    c = http.client.HTTPConnection("127.0.0.1", d.port, timeout=30,
                                   source_address=(source, 0))
    try:
        c.request("POST", "/v1/meshes", body=data, headers=OCTET)
        r = c.getresponse()
        body = r.read()
    finally:
        c.close()
    import json
    return r.status, (json.loads(body) if body else None)


def run(f, millsimd):
    tmp = tempfile.mkdtemp(prefix="ms_quotas.")
    msd.TMPDIRS.append(tmp)
    files = []
    for seg in (32, 36, 40, 44, 48):
        path = os.path.join(tmp, "jar%d.stl" % seg)
        subprocess.run(["/usr/bin/python3", GEN, "stadium", "--segments",
                        str(seg), "-o", path], check=True)
        files.append(open(path, "rb").read())
    a, b, c, e, g = files
    # client one may hold a and b, not c; the total holds a, b and c only
    per_client = len(a) + len(b) + len(c) // 2
    total = len(a) + len(b) + len(c) + len(e) // 2
    args = ["--workers", "1", "--max-client-mesh-storage", str(per_client),
            "--max-mesh-storage", str(total)]
    d = msd.Daemon(millsimd, args).start()
    try:
        for name, data in (("a", a), ("b", b)):
            st, m = post_from(d, "127.0.0.1", data)
            f.check(st == 201, "mesh %s within client one's quota: 201, got "
                    "%s %s" % (name, st, m))
        st, m = post_from(d, "127.0.0.1", c)
        f.check(st == 507, "mesh c past client one's quota: 507, got %s %s"
                % (st, m))
        m = m or {}
        f.check(m.get("type", "").endswith("mesh-storage-quota") and
                m.get("quota") == "max-client-mesh-storage" and
                "--max-client-mesh-storage" in m.get("detail", "") and
                m.get("limit_bytes") == per_client,
                "the 507 names --max-client-mesh-storage: %s" % m)
        import hashlib
        cid = hashlib.sha256(c).hexdigest()
        st, _, _ = d.request("GET", "/v1/meshes/" + cid)
        f.check(st == 404, "the refused mesh is not stored: GET 404, got %s"
                % st)
        st, m = post_from(d, "127.0.0.1", a)
        f.check(st == 200, "a mesh stored before is 200 at the quota (free "
                "of charge), got %s %s" % (st, m))
        st, m = post_from(d, "127.0.0.2", c)
        f.check(st == 201, "client two stores mesh c: 201, got %s %s"
                % (st, m))
        st, m = post_from(d, "127.0.0.2", e)
        m = m or {}
        f.check(st == 507 and m.get("quota") == "max-mesh-storage" and
                "--max-mesh-storage" in m.get("detail", ""),
                "mesh e past the total quota: 507 naming --max-mesh-storage, "
                "got %s %s" % (st, m))
        st, _, text = d.request("GET", "/metrics")
        stored = len(a) + len(b) + len(c)
        f.check(msd.sample(text, "millsim_stored_bytes", 'kind="meshes"') ==
                stored, "millsim_stored_bytes{kind=\"meshes\"} = %d" % stored)
        for kind in ("frames", "collisions"):
            f.check(msd.sample(text, "millsim_stored_bytes", 'kind="%s"' % kind)
                    == 0, "millsim_stored_bytes{kind=\"%s\"} = 0" % kind)
        f.check(msd.sample(text, "millsim_http_rejected_total",
                       'reason="storage_quota"') == 2,
                "both refusals counted as reason=storage_quota")
        d.stop()
        # a larger total, so the client's own quota is the one that binds
        d.args[d.args.index("--max-mesh-storage") + 1] = str(10 * total)
        d.start()
        st, m = post_from(d, "127.0.0.1", g)
        f.check(st == 507 and (m or {}).get("quota") ==
                "max-client-mesh-storage",
                "after a restart client one is still at its quota: 507, got "
                "%s %s" % (st, m))
        st, m = post_from(d, "127.0.0.2", b)
        f.check(st == 200, "after a restart mesh b is still stored: 200, "
                "got %s" % st)
        cancelled_outputs(f, d)
    finally:
        d.stop()


def stored(d, kind):
    st, _, text = d.request("GET", "/metrics")
    return msd.sample(text, "millsim_stored_bytes", 'kind="%s"' % kind)


def cancelled_outputs(f, d):
    """A running job with frames, cancelled: its frames are deleted."""
    spec = msd.emax(seed=5, output={"frames": {"every_s": 0.004}},
                    time={"settle_s": 0.01, "warmup_s": 0.01,
                          "measure_s": 4.0})
    st, _, job = d.request("POST", "/v1/jobs", spec)
    f.check(st == 202, "job with frames: 202, got %s %s" % (st, job))
    jid = job["id"]
    deadline = time.time() + 60
    while time.time() < deadline and not (stored(d, "frames") or 0) > 0:
        time.sleep(0.05)
    had = stored(d, "frames") or 0
    f.check(had > 0, "the running job stored frames (%s bytes)" % had)
    st, _, _ = d.request("DELETE", "/v1/jobs/%d" % jid)
    f.check(st == 202, "DELETE of the running job: 202, got %s" % st)
    done = d.wait_job(jid, timeout=60)
    f.check(done.get("state") == "cancelled", "the job ends cancelled: %s"
            % done.get("state"))
    f.check(stored(d, "frames") == 0, "its frames are deleted: "
            "millsim_stored_bytes{kind=\"frames\"} 0, got %s"
            % stored(d, "frames"))
    st, _, p = d.request("GET", "/v1/jobs/%d/frames.tar" % jid)
    f.check(st == 404 and "cancelled" in (p or {}).get("detail", ""),
            "frames.tar of the cancelled job: 404 saying why, got %s %s"
            % (st, p))


if __name__ == "__main__":
    msd.main(run, sys.argv)
