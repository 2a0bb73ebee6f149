"""Large mesh files through the daemon (issue 18, part 5;
docs/meshes.md#the-service).

usage: test_mesh_upload.py MILLSIMD

POST /v1/meshes has its own cap, --max-mesh-bytes (default 64 MiB), not
--max-body's 1 MiB, and the store keeps a mesh file in chunks of 1 MiB
(schema/0021_mesh_chunks.sql). Checked on a live daemon:
1. default flags: a 200,000-triangle binary STL (the Emax cylinder
   50 x 63.7 mm, 1000 segments, its side cut into 99 rings: 10,000,084
   bytes; scripts/mesh_gen.py's lids are fans of one triangle a segment,
   which at 50000 segments pass the grid's limit) is 201 with its summary;
   the database holds it as 10 chunks whose bytes are the file's; the same
   file again is 200; a job on it runs to done (short window), its spec
   naming the mesh; after a restart the chunks still read back (a second
   job on it is done);
2. a body declaring 64 MiB + 1 is 413 naming --max-mesh-bytes, answered
   from Content-Length with none of the body sent (as every refusal from
   a length below); --max-body still caps
   every other route (a 2 MiB JSON body is 413 naming --max-body);
3. a 40 MB mesh raises the daemon's peak resident memory by less than 1.5
   copies of it (the upload is held once), and is stored whole;
4. --max-mesh-bytes 2000000: a 2,000,001-byte mesh is 413 naming the flag
   and the limit; not stored; while four uploads of 2,000,000 bytes are on
   their way in (4 x --max-mesh-bytes), another mesh is 503 uploads-busy
   with Retry-After, and stored once they went away;
5. the storage quotas still apply to the chunked meshes:
   --max-client-mesh-storage 12000000 takes the 10 MB mesh and refuses a
   second 3 MB one with 507 naming that flag, as --max-mesh-storage does.
"""
import hashlib
import json
import math
import os
import socket
import sqlite3
import struct
import sys
import time

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, HERE)
import msd  # noqa: E402

OCTET = {"Content-Type": "application/octet-stream"}
MiB = 1024 * 1024


def cube_obj(side, size, lines=False):
    """A closed cube OBJ padded with a comment to exactly size bytes (one
    comment line, or with lines lines of 80 bytes, as an exporter's
    header)."""
    v = ["v %d %d %d" % (x * side, y * side, z * side)
         for x in (0, 1) for y in (0, 1) for z in (0, 1)]
    # vertices: index 1 + 4x + 2y + z
    quads = [(1, 3, 4, 2), (5, 6, 8, 7), (1, 2, 6, 5), (3, 7, 8, 4),
             (1, 5, 7, 3), (2, 4, 8, 6)]
    text = ("\n".join(v + ["f %d %d %d %d" % q for q in quads]) + "\n")
    body = text.encode()
    if lines:
        n = (size - len(body)) // 80
        body += (b"# " + b"x" * 77 + b"\n") * (n - 1)
    pad = size - len(body) - 3
    body += b"# " + b"x" * pad + b"\n"
    assert len(body) == size
    return body


def cylinder_stl(segments, rings, diameter=50.0, length=63.7):
    """A closed cylinder (axis z, mm) as a binary STL of float32 corners:
    segments around, its side cut into rings along the axis (2 triangles a
    quad), each lid a fan about its centre: 2 * segments * (rings + 1)
    triangles. Every corner is computed once, so shared corners weld (the
    reader re-winds and orients the triangles, docs/meshes.md)."""
    r = diameter / 2
    ring = [(r * math.cos(2 * math.pi * i / segments),
             r * math.sin(2 * math.pi * i / segments))
            for i in range(segments)]
    zs = [-length / 2 + length * k / rings for k in range(rings + 1)]
    tris = []
    for k in range(rings):
        for i in range(segments):
            j = (i + 1) % segments
            a = (ring[i][0], ring[i][1], zs[k])
            b = (ring[j][0], ring[j][1], zs[k])
            c = (ring[j][0], ring[j][1], zs[k + 1])
            d = (ring[i][0], ring[i][1], zs[k + 1])
            tris += [(a, b, c), (a, c, d)]
    for z, flip in ((zs[0], True), (zs[-1], False)):
        for i in range(segments):
            j = (i + 1) % segments
            a, b = (ring[i][0], ring[i][1], z), (ring[j][0], ring[j][1], z)
            tris.append(((0.0, 0.0, z), b, a) if flip else
                        ((0.0, 0.0, z), a, b))
    out = [b"millsim test_mesh_upload.py".ljust(80, b" "),
           struct.pack("<I", len(tris))]
    for t in tris:
        out.append(struct.pack("<12fH", 0, 0, 0, *t[0], *t[1], *t[2], 0))
    return b"".join(out), len(tris)


def declare(d, path, ctype, n):
    """POST with Content-Length n and none of the body: (status, problem)."""
    st, _, raw = msd.raw_http(d.port, b"POST %s HTTP/1.1\r\n"
                              b"Host: 127.0.0.1\r\n"
                              b"Content-Type: %s\r\n"
                              b"Content-Length: %d\r\n\r\n" %
                              (path.encode(), ctype.encode(), n))
    try:
        return st, json.loads(raw)
    except ValueError:
        return st, {"raw": raw[:200]}


def chunks(db, sha):
    c = sqlite3.connect(db)
    try:
        rows = c.execute("SELECT seq, data FROM mesh_chunks WHERE mesh_id = ?"
                         " ORDER BY seq", (sha,)).fetchall()
        nbytes = c.execute("SELECT bytes FROM meshes WHERE id = ?",
                           (sha,)).fetchone()
    finally:
        c.close()
    return rows, nbytes[0] if nbytes else None


def big_stl(f, binary):
    data, ntri = cylinder_stl(1000, 99)
    f.check(ntri == 200000 and len(data) == 84 + 50 * 200000,
            "the 200k-triangle STL is %d bytes" % len(data))
    sha = hashlib.sha256(data).hexdigest()
    d = msd.Daemon(binary, ["--workers", "1"]).start()
    try:
        st, _, m = d.request("POST", "/v1/meshes", data, headers=OCTET)
        f.check(st == 201 and m.get("id") == sha and
                m.get("triangles") == 200000 and m.get("closed") is True,
                "10 MB STL with the default flags: 201, 200000 triangles "
                "(%s %s)" % (st, {k: m.get(k) for k in
                                   ("id", "triangles", "closed", "detail")}))
        rows, nbytes = chunks(d.db, sha)
        f.check(nbytes == len(data) and [r[0] for r in rows] ==
                list(range(10)) and all(len(r[1]) <= MiB for r in rows) and
                b"".join(r[1] for r in rows) == data,
                "stored as 10 chunks of at most 1 MiB holding the file "
                "(%d chunks, %s bytes)" % (len(rows), nbytes))
        st, _, m2 = d.request("POST", "/v1/meshes", data, headers=OCTET)
        f.check(st == 200 and m2 == m, "the same file again: 200 (%s)" % st)
        spec = msd.emax(seed=4, chamber={"shape": "mesh", "mesh": sha,
                                         "scale": 0.001})
        st, _, job = d.request("POST", "/v1/jobs", spec)
        f.check(st == 202, "a job on it: 202 (%s %s)" % (st, job))
        if st == 202:
            done = d.wait_job(job["id"], timeout=240)
            f.check(done["state"] == "done" and
                    done["spec"]["chamber"]["mesh"] == sha,
                    "the job on the 200k-triangle mesh is done: %s %s" %
                    (done["state"], done.get("error")))
        # after a restart, from the chunks (no cache): another seed
        d.stop()
        d.start()
        st, _, job = d.request("POST", "/v1/jobs", dict(spec, seed=5))
        f.check(st == 202, "after a restart, a job on it: 202 (%s %s)" %
                (st, job))
        if st == 202:
            done = d.wait_job(job["id"], timeout=240)
            f.check(done["state"] == "done",
                    "after a restart the job is done: %s %s" %
                    (done["state"], done.get("error")))
        # 64 MiB + 1 declared: refused before a byte of the body is sent
        st, p = declare(d, "/v1/meshes", "model/stl", 64 * MiB + 1)
        f.check(st == 413 and p.get("field") == "body" and
                "--max-mesh-bytes" in p.get("detail", "") and
                str(64 * MiB) in p.get("detail", ""),
                "64 MiB + 1: 413 naming --max-mesh-bytes (%s %s)" % (st, p))
        # --max-body still caps the JSON routes
        st, p = declare(d, "/v1/jobs", "application/json", 2 * MiB)
        f.check(st == 413 and "--max-body" in p.get("detail", ""),
                "a 2 MiB JSON body: 413 naming --max-body (%s %s)" % (st, p))
    finally:
        d.stop()
    return data


def vm_hwm(pid):
    """The process's peak resident set, bytes (/proc/PID/status VmHWM)."""
    with open("/proc/%d/status" % pid) as fh:
        for line in fh:
            if line.startswith("VmHWM:"):
                return int(line.split()[1]) * 1024
    return None


def one_copy(f, binary):
    """A 40 MB mesh (a cube OBJ whose file is mostly comment lines, so
    that building it costs nothing) raises the daemon's peak resident
    memory by about one copy of the file: the body buffer, read a line at
    a time, hashed and bound into the store in place."""
    size = 40 * 1000 * 1000
    body = cube_obj(50, size, lines=True)
    d = msd.Daemon(binary, ["--workers", "1"]).start()
    try:
        st, _, _ = d.request("GET", "/healthz")
        before = vm_hwm(d.proc.pid)
        st, _, m = d.request("POST", "/v1/meshes", body, headers=OCTET)
        after = vm_hwm(d.proc.pid)
        f.check(st == 201, "a 40 MB mesh: 201 (%s)" % st)
        grew = after - before
        print("40 MB mesh upload: peak RSS %+.1f MB" % (grew / 1e6))
        if os.environ.get("MS_SANITIZED"):
            # ASan keeps freed blocks in its quarantine (256 MB by
            # default) and pads each with redzones, so the peak resident
            # set says nothing about copies there; Release asserts it.
            print("sanitized build: the one-copy bound is checked in "
                  "Release only")
        else:
            f.check(grew < 1.5 * size,
                    "the upload holds about one copy: peak RSS grew %.1f MB "
                    "for a %.0f MB file (limit 1.5 copies)"
                    % (grew / 1e6, size / 1e6))
        rows, nbytes = chunks(d.db, m.get("id", ""))
        f.check(nbytes == size and len(rows) == math.ceil(size / MiB) and
                b"".join(r[1] for r in rows) == body,
                "and it is stored whole, as %d chunks" % len(rows))
    finally:
        d.stop()


def small_cap(f, binary):
    # the held uploads below stay idle while the test waits on the daemon:
    # long idle and header timeouts keep them open on a loaded machine,
    # where a starved daemon may read their headers late
    d = msd.Daemon(binary, ["--workers", "1", "--max-mesh-bytes", "2000000",
                            "--connection-timeout", "600",
                            "--header-timeout", "600"]).start()
    try:
        body = cube_obj(50, 2000001)
        st, p = declare(d, "/v1/meshes", "application/octet-stream",
                        len(body))
        f.check(st == 413 and p.get("field") == "body" and
                "--max-mesh-bytes" in p.get("detail", "") and
                "2000000" in p.get("detail", ""),
                "--max-mesh-bytes 2000000: a 2000001-byte mesh is 413 naming "
                "it (%s %s)" % (st, p))
        sha = hashlib.sha256(body).hexdigest()
        st, _, _ = d.request("GET", "/v1/meshes/" + sha)
        f.check(st == 404, "and it is not stored (GET %s)" % st)
        body = cube_obj(50, 2000000)
        st, _, p = d.request("POST", "/v1/meshes", body, headers=OCTET)
        f.check(st == 201, "a 2000000-byte mesh: 201 (%s %s)" % (st, p))
        # the uploads above have given their bytes back (a request's end is
        # counted after its answer is sent): only the four below will count
        deadline = time.time() + 120
        while time.time() < deadline and \
                msd.metric(d, "millsim_mesh_upload_bytes") != 0:
            time.sleep(0.05)
        # four uploads of the largest file on their way in fill the bound
        # (4 x --max-mesh-bytes in flight); the next is 503 uploads-busy
        held = []
        for _ in range(4):
            s = socket.create_connection(("127.0.0.1", d.port), timeout=10)
            s.sendall(b"POST /v1/meshes HTTP/1.1\r\nHost: 127.0.0.1\r\n"
                      b"Content-Type: model/stl\r\n"
                      b"Content-Length: 2000000\r\n\r\n")
            held.append(s)
        probe = cube_obj(50, 5000)
        # the daemon counts an upload once it has read its headers: wait
        # for its own gauge to hold all four (slow under a sanitizer),
        # then one probe must be refused
        deadline, reserved = time.time() + 120, None
        while time.time() < deadline:
            reserved = msd.metric(d, "millsim_mesh_upload_bytes")
            if reserved is not None and reserved >= 4 * 2000000:
                break
            time.sleep(0.05)
        f.check(reserved == 4 * 2000000,
                "the gauge holds the four uploads' 4 x 2000000 bytes (%s; "
                "connections open %s)" %
                (reserved, msd.metric(d, "millsim_http_connections_open")))
        st, h, p = d.request("POST", "/v1/meshes", probe, headers=OCTET)
        f.check(st == 503 and p.get("type", "").endswith("uploads-busy") and
                h.get("retry-after") == "5" and
                "--max-mesh-bytes" in p.get("detail", ""),
                "4 largest uploads in flight: the next mesh is 503 "
                "uploads-busy with Retry-After (%s %s)" % (st, p))
        for s in held:
            s.close()
        # and once the daemon has seen them go, their bytes are given back
        deadline = time.time() + 120
        while time.time() < deadline:
            reserved = msd.metric(d, "millsim_mesh_upload_bytes")
            if reserved == 0:
                break
            time.sleep(0.05)
        f.check(reserved == 0, "closed, the four give their bytes back (%s)" %
                reserved)
        st, _, p = d.request("POST", "/v1/meshes", probe, headers=OCTET)
        f.check(st in (200, 201), "once they went away, it is stored (%s)" %
                st)
    finally:
        d.stop()


def quotas(f, binary, big):
    for flag in ("--max-client-mesh-storage", "--max-mesh-storage"):
        d = msd.Daemon(binary, ["--workers", "1", flag, "12000000"]).start()
        try:
            st, _, m = d.request("POST", "/v1/meshes", big, headers=OCTET)
            f.check(st == 201, "%s 12000000: the 10 MB mesh is 201 (%s)" %
                    (flag, st))
            body = cube_obj(50, 3 * 1000 * 1000)
            st, _, p = d.request("POST", "/v1/meshes", body, headers=OCTET)
            f.check(st == 507 and p.get("quota") == flag[2:],
                    "%s: a second, 3 MB mesh is 507 naming it (%s %s)" %
                    (flag, st, p))
            st, _, _ = d.request("GET", "/v1/meshes/" +
                                 hashlib.sha256(body).hexdigest())
            f.check(st == 404, "%s: the refused mesh is not stored (%s)" %
                    (flag, st))
            st, _, m2 = d.request("POST", "/v1/meshes", big, headers=OCTET)
            f.check(st == 200, "%s: the stored one again is 200, free (%s)"
                    % (flag, st))
        finally:
            d.stop()


def run(f, binary):
    big = big_stl(f, binary)
    one_copy(f, binary)
    small_cap(f, binary)
    quotas(f, binary, big)


if __name__ == "__main__":
    msd.main(run, sys.argv)
