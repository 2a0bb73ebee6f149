"""Issue 19's defects against a live daemon (hardening, third round).

usage: test_harden.py MILLSIMD

Each block is one numbered defect of the issue, its reproducer first:
 2. a mesh over one SQLite value's limit (16 MiB) was 200 "stored before"
    and not stored, or 500. A mesh file is now stored in chunks (issue 18:
    schema/0021_mesh_chunks.sql) up to --max-mesh-bytes (64 MiB): at 17 MB
    and at 16,777,173 bytes it is 201 with the default flags, and after
    every 2xx the row exists (GET 200); 64 MiB + 1 is 413 naming
    --max-mesh-bytes from its Content-Length;
 3. a web page cannot write: POST /v1/meshes needs a mesh media type (a
    cross-origin text/plain form is 415), and a Host header that is not a
    loopback name, the --listen address or an --allowed-host is 421
    host-not-allowed naming Host, counted in /metrics (DNS rebinding);
 8. a closed mesh whose volume overflows (a 1e150 cube) is 422 with the
    size limit's message, as is one too small for any scale;
 9. a token file with blanks on both sides works; one with a blank inside
    refuses to start;
 6. slowloris: connections that trickle a header line a second, past
    --connection-timeout, are closed at --header-timeout, counted; a slow
    request that completes its headers in time, and an idle keep-alive
    connection within the idle timeout, are served;
 7. a query of 1,000-7,000 parameters is 414 bad-query naming query (it
    had no answer at all), counted; MHD's own 414/431 are counted too;
10. one query check for every route, in the router: an unknown key on
    frames/{file}, frames.tar, collisions.csv, meshes/{id} (and every other
    route) is 400 bad-query naming it, as the older routes were; "?limit"
    without "=" is 400 naming limit, not the default;
11. "f 1 3 2x" and "vertex -25 -25 -25 garbage" are 422 naming the line;
    texture/normal corners ("1/2/3", "1//3") still read; a chamber.center
    1 m outside a 50 mm jar is refused naming chamber.center, and one in
    the box but more than the jar's radius across its axis from its middle
    runs with the warning off_centre.
"""
import hashlib
import os
import socket
import subprocess
import sys
import tempfile
import time

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import msd  # noqa: E402

OCTET = {"Content-Type": "application/octet-stream"}
CUBE_V = [(0, 0, 0), (1, 0, 0), (1, 1, 0), (0, 1, 0),
          (0, 0, 1), (1, 0, 1), (1, 1, 1), (0, 1, 1)]
CUBE_F = [(1, 4, 3, 2), (5, 6, 7, 8), (1, 2, 6, 5), (2, 3, 7, 6),
          (3, 4, 8, 7), (4, 1, 5, 8)]


def cube_obj(side, corner="%d"):
    lines = ["v %r %r %r" % (x * side, y * side, z * side)
             for x, y, z in CUBE_V]
    lines += ["f " + " ".join(corner % i for i in q) for q in CUBE_F]
    return ("\n".join(lines) + "\n").encode()


def cube_stl_ascii(side, bad_vertex=None):
    out, n = ["solid cube"], 0
    for a, b, c, d in CUBE_F:
        for tri in ((a, b, c), (a, c, d)):
            out += ["facet normal 0 0 0", "outer loop"]
            for i in tri:
                x, y, z = (k * side for k in CUBE_V[i - 1])
                line = "vertex %r %r %r" % (x, y, z)
                if n == bad_vertex:
                    line += " garbage"
                out.append(line)
                n += 1
            out += ["endloop", "endfacet"]
    out.append("endsolid cube")
    return ("\n".join(out) + "\n").encode()


def problem(f, what, st, body, want, field):
    ok = f.check(st == want and isinstance(body, dict) and
                 body.get("field") == field,
                 "%s: %s naming %r, got %s %s" % (what, want, field, st, body))
    return ok


def rejected(d, reason):
    st, _, m = d.request("GET", "/metrics")
    key = 'millsim_http_rejected_total{reason="%s"} ' % reason
    for line in m.splitlines():
        if line.startswith(key):
            return int(line.split()[-1])
    return None


def web_page(f, binary):
    """Defect 3."""
    d = msd.Daemon(binary, ["--workers", "1"]).start()
    try:
        cube = cube_obj(50)
        for ct in ("text/plain", "application/x-www-form-urlencoded",
                   "multipart/form-data; boundary=x", None):
            h = {"Content-Type": ct} if ct else {}
            st, _, p = d.request("POST", "/v1/meshes", cube, headers=h)
            problem(f, "mesh as %s" % ct, st, p, 415, "Content-Type")
        st, _, p = d.request("GET", "/v1/meshes/" +
                             hashlib.sha256(cube).hexdigest())
        f.check(st == 404, "nothing stored by the refused posts (%s)" % st)
        for i, ct in enumerate(("model/stl", "application/sla", "model/obj",
                                "application/octet-stream",
                                "Model/OBJ; charset=binary")):
            body = cube_obj(50 + i)
            st, _, m = d.request("POST", "/v1/meshes", body,
                                 headers={"Content-Type": ct})
            f.check(st == 201 and m.get("closed") is True,
                    "mesh as %s: 201 (%s %s)" % (ct, st, m))
        before = rejected(d, "bad_host")
        for host in ("evil.example", "evil.example:%d" % d.port,
                     "127.0.0.1.evil.example", "localhost.evil.example:80",
                     "127.0.0.1:abc", "[::1]x", "127.0.0.1:"):
            for method, path, body in (("GET", "/healthz", None),
                                       ("POST", "/v1/jobs", msd.emax())):
                st, _, p = d.request(method, path, body,
                                     headers={"Host": host})
                problem(f, "%s %s with Host %s" % (method, path, host), st,
                        p, 421, "Host")
        after = rejected(d, "bad_host")
        f.check(before == 0 and after == 14,
                "421s counted in /metrics (%s -> %s)" % (before, after))
        for host in ("127.0.0.1", "127.0.0.1:%d" % d.port, "localhost",
                     "LOCALHOST:1", "[::1]:%d" % d.port, "[::1]"):
            st, _, _ = d.request("GET", "/healthz", headers={"Host": host})
            f.check(st == 200, "Host %s: 200 (%s)" % (host, st))
        # HTTP/1.0 without Host: no browser sends that
        st, head, _ = msd.raw_http(d.port, b"GET /healthz HTTP/1.0\r\n\r\n")
        f.check(st == 200, "HTTP/1.0 without Host: 200 (%s)" % st)
        f.check(d.stop() == 0, "clean exit")
        e = msd.Daemon(binary, ["--workers", "1", "--allowed-host",
                                "millsim.lab", "--allowed-host",
                                "10.0.0.7"]).start()
        try:
            for host, want in (("millsim.lab:8080", 200), ("MILLSIM.LAB", 200),
                               ("10.0.0.7:80", 200), ("evil.example", 421),
                               ("localhost", 200)):
                st, _, _ = e.request("GET", "/healthz",
                                     headers={"Host": host})
                f.check(st == want, "--allowed-host: Host %s -> %s (%s)" %
                        (host, want, st))
        finally:
            e.stop()
        for bad in ("evil.example:80", "*.lab", "a b"):
            p = subprocess.run([binary, "--allowed-host", bad, "--db",
                                os.path.join(d.tmp, "x.db")],
                               capture_output=True, timeout=30)
            f.check(p.returncode == 2 and b"allowed-host" in p.stderr,
                    "--allowed-host %r refused (%s %s)" %
                    (bad, p.returncode, p.stderr[-200:]))
    finally:
        d.stop()


def meshes(f, binary):
    """Defects 8 and 11."""
    d = msd.Daemon(binary, ["--workers", "1"]).start()
    try:
        for side in (1e150, 1e7, 1e-7):
            st, _, p = d.request("POST", "/v1/meshes", cube_obj(side),
                                 headers=OCTET)
            ok = problem(f, "cube of side %g" % side, st, p, 422, "body")
            f.check(ok and "each side must be in [1, 2000] mm" in
                    p.get("detail", ""),
                    "cube of side %g: the size limit's message (%s)" %
                    (side, p.get("detail") if ok else p))
        bad_f = cube_obj(50).replace(b"f 1 4 3 2\n", b"f 1 4 3 2x\n")
        st, _, p = d.request("POST", "/v1/meshes", bad_f, headers=OCTET)
        ok = problem(f, "f 1 4 3 2x", st, p, 422, "body")
        f.check(ok and "line 9:" in p["detail"],
                "f 1 4 3 2x: names line 9 (%s)" % (p.get("detail"),))
        stl = cube_stl_ascii(50, bad_vertex=4)
        st, _, p = d.request("POST", "/v1/meshes", stl, headers=OCTET)
        ok = problem(f, "vertex ... garbage", st, p, 422, "body")
        f.check(ok and "line 12:" in p["detail"],
                "vertex ... garbage: names line 12 (%s)" %
                (p.get("detail"),))
        st, _, m = d.request("POST", "/v1/meshes", cube_stl_ascii(50),
                             headers=OCTET)
        f.check(st == 201, "the same STL without garbage: 201 (%s)" % st)
        for corner in ("%d/1/1", "%d//1", "%d/1"):
            st, _, m = d.request("POST", "/v1/meshes",
                                 cube_obj(50, corner), headers=OCTET)
            f.check(st in (200, 201) and m.get("closed") is True,
                    "corners %s still read (%s %s)" % (corner, st, m))
        obj = cube_obj(50) + b"v 1 2 3 1.0\n"  # a weight: still an OBJ
        st, _, m = d.request("POST", "/v1/meshes", obj, headers=OCTET)
        f.check(st == 201, "v with a weight: 201 (%s %s)" % (st, m))
        sha = hashlib.sha256(cube_obj(50)).hexdigest()
        st, _, m = d.request("POST", "/v1/meshes", cube_obj(50),
                             headers=OCTET)
        f.check(st in (200, 201), "50 mm cube stored (%s)" % st)
        spec = msd.emax(chamber={"shape": "mesh", "mesh": sha,
                                 "center": [1025, 25, 25]})
        st, _, p = d.request("POST", "/v1/jobs", spec)
        ok = f.check(st in (400, 422) and
                     str(p.get("field", "")).startswith("chamber.center"),
                     "centre 1 m outside the jar: refused naming "
                     "chamber.center (%s %s)" % (st, p))
        spec["chamber"]["center"] = [25, 25, 25]
        st, _, j = d.request("POST", "/v1/jobs", spec)
        f.check(st == 202, "centre inside the jar: 202 (%s %s)" % (st, j))
        if st == 202:
            done = d.wait_job(j["id"])
            codes = [w["code"] for w in done["result"]["warnings"]]
            f.check(done["state"] == "done" and "off_centre" not in codes,
                    "cube job done, centred: no off_centre (%s)" % codes)
        # inside the box but 35 mm across the axis from the middle of a
        # 25 mm-radius jar: runs, warned
        spec["chamber"]["center"] = [0, 0, 25]
        st, _, j = d.request("POST", "/v1/jobs", spec)
        f.check(st == 202, "centre at the box's edge: 202 (%s %s)" % (st, j))
        if st == 202:
            done = d.wait_job(j["id"])
            w = {x["code"]: x["detail"] for x in done["result"]["warnings"]}
            f.check(done["state"] == "done" and "off_centre" in w and
                    "35.36 mm" in w["off_centre"],
                    "off-centre jar: warned off_centre, 35.36 mm (%s)" % w)
    finally:
        d.stop()


def token(f, binary):
    """Defect 9."""
    d = msd.Daemon(binary)
    tok = os.path.join(d.tmp, "token")
    secret = "s3cret-token-0123456789"
    with open(tok, "w") as fh:
        fh.write("  \t%s \r\n\n" % secret)
    os.chmod(tok, 0o600)
    d.args = ["--token-file", tok, "--workers", "1"]
    d.start()
    try:
        st, _, _ = d.request("POST", "/v1/jobs", msd.emax(seed=3),
                             headers={"Authorization": "Bearer " + secret})
        f.check(st == 202, "token file with blanks around: the token "
                "writes (%s)" % st)
        st, _, _ = d.request("POST", "/v1/jobs", msd.emax(seed=4))
        f.check(st == 401, "no token: 401 (%s)" % st)
    finally:
        d.stop()
    with open(tok, "w") as fh:
        fh.write("s3cret-token 0123456789\n")
    p = subprocess.run([binary, "--token-file", tok, "--db",
                        os.path.join(d.tmp, "y.db")], capture_output=True,
                       timeout=30)
    f.check(p.returncode == 2 and b"token-file" in p.stderr and
            b"no blanks" in p.stderr,
            "a blank inside the token: refused at start (%s %s)" %
            (p.returncode, p.stderr[-200:]))


def bad_env(f, binary):
    """An unknown MILLSIM_SIMD would fail every job: refused at start."""
    tmp = tempfile.mkdtemp(prefix="millsimd-test-")
    msd.TMPDIRS.append(tmp)
    env = dict(os.environ, MILLSIM_SIMD="sse9")
    p = subprocess.run([binary, "--db", os.path.join(tmp, "z.db"),
                        "--listen", "127.0.0.1:0"], capture_output=True,
                       timeout=30, env=env)
    f.check(p.returncode == 2 and b"MILLSIM_SIMD" in p.stderr and
            b"sse9" in p.stderr,
            "MILLSIM_SIMD=sse9: refused at start, naming it (%s %s)" %
            (p.returncode, p.stderr[-200:]))


def slow_headers(f, binary):
    """Defect 6."""
    d = msd.Daemon(binary, ["--workers", "1", "--connection-timeout", "2",
                            "--header-timeout", "4"]).start()
    socks = []
    try:
        t0 = time.time()
        for i in range(10):
            s = socket.create_connection(("127.0.0.1", d.port), timeout=30)
            s.sendall(b"GET /healthz HTTP/1.1\r\nHost: 127.0.0.1\r\n")
            socks.append(s)
        ok = socket.create_connection(("127.0.0.1", d.port), timeout=30)
        ok.sendall(b"GET /healthz HTTP/1.1\r\nHost: 127.0.0.1\r\n")
        closed_at = {}
        n = 0
        while len(closed_at) < len(socks) and time.time() - t0 < 30:
            time.sleep(1.0)
            n += 1
            if n == 1:  # well inside the deadline: this one is served
                ok.sendall(b"X-Late: 1\r\n\r\n")
                data = ok.recv(4096)
                f.check(data.startswith(b"HTTP/1.1 200"),
                        "headers complete in 1 s: served (%r)" % data[:40])
            if n == 2:  # kept alive 1 s, under the idle timeout: served
                ok.sendall(b"GET /healthz HTTP/1.1\r\nHost: 127.0.0.1\r\n"
                           b"\r\n")
                data = ok.recv(4096)
                f.check(data.startswith(b"HTTP/1.1 200"),
                        "keep-alive: a second request served (%r)" %
                        data[:40])
                ok.close()
            for i, s in enumerate(socks):
                if i in closed_at:
                    continue
                try:
                    s.sendall(b"X-Slow-%d: %d\r\n" % (i, n))
                except OSError:
                    closed_at[i] = time.time() - t0
        for i, s in enumerate(socks):
            if i in closed_at:
                continue
            s.settimeout(0.5)
            try:
                gone = s.recv(1) == b""
            except socket.timeout:
                gone = False
            except OSError:
                gone = True
            if gone:
                closed_at[i] = time.time() - t0
        f.check(len(closed_at) == len(socks),
                "all %d slow header blocks closed (%d), one line a second "
                "past --connection-timeout 2" % (len(socks), len(closed_at)))
        late = max(closed_at.values()) if closed_at else 99
        f.check(3.5 <= min(closed_at.values() or [0]) and late < 8,
                "closed at the 4 s header deadline (%.1f .. %.1f s)" %
                (min(closed_at.values() or [0]), late))
        st, _, _ = d.request("GET", "/healthz")
        f.check(st == 200, "the daemon serves on")
        cnt = rejected(d, "slow_headers")
        f.check(cnt == len(socks), "slow_headers counted: %s" % cnt)
    finally:
        for s in socks:
            s.close()
        d.stop()


def big_queries(f, binary):
    """Defect 7."""
    d = msd.Daemon(binary, ["--workers", "1"]).start()
    try:
        for n in (65, 1000, 3000, 7000):
            q = "&".join("a%d=1" % i for i in range(n))
            t0 = time.time()
            st, _, body = msd.raw_http(d.port, ("GET /v1/jobs?%s HTTP/1.1\r\n"
                                                "Host: 127.0.0.1\r\n\r\n" %
                                                q).encode(), timeout=10)
            p = {}
            try:
                import json
                p = json.loads(body)
            except ValueError:
                pass
            f.check(st == 414 and p.get("field") == "query" and
                    p.get("type") == "/problems/bad-query",
                    "%d query parameters: 414 bad-query naming query in "
                    "%.2f s (%s %r)" % (n, time.time() - t0, st, body[:120]))
        st, _, _ = d.request("GET", "/v1/jobs?limit=5")
        f.check(st == 200, "a normal query still works (%s)" % st)
        st, _, body = msd.raw_http(d.port, b"GET /healthz?" + b"a" * 100000 +
                                   b" HTTP/1.1\r\nHost: 127.0.0.1\r\n\r\n")
        f.check(st == 414, "a 100 kB URI: libmicrohttpd's 414 (%s)" % st)
        st, _, body = msd.raw_http(d.port, b"GET /healthz?x=1 HTTP/1.1\r\n"
                                   b"Host: 127.0.0.1\r\n" +
                                   b"X-Big: " + b"b" * 70000 + b"\r\n\r\n")
        f.check(st == 431, "a 70 kB header: libmicrohttpd's 431 (%s)" % st)
        # the 4 answers 414 and MHD's 431 (which it sends before its
        # completion callback: wait for it); MHD's 414 for a request line
        # past the memory is before any callback and is not counted
        deadline = time.time() + 10
        while time.time() < deadline and rejected(d, "headers_too_large") < 5:
            time.sleep(0.05)
        cnt = rejected(d, "headers_too_large")
        f.check(cnt == 5, "the 414s and the 431 counted in /metrics (%s)" %
                cnt)
    finally:
        d.stop()


def queries(f, binary):
    """Defect 10."""
    d = msd.Daemon(binary, ["--workers", "1"]).start()
    try:
        st, _, j = d.request("POST", "/v1/jobs", msd.emax(seed=11))
        f.check(st == 202, "a job (%s)" % st)
        d.wait_job(j["id"])
        jid = j["id"]
        mesh = "0" * 64
        for path in ("/v1/jobs/%d/frames/frame_0000.vtk" % jid,
                     "/v1/jobs/%d/frames.tar" % jid,
                     "/v1/jobs/%d/collisions.csv" % jid,
                     "/v1/meshes/" + mesh, "/v1/jobs/%d" % jid, "/v1/jobs",
                     "/v1/sweeps", "/v1/fits", "/v1/models", "/healthz",
                     "/v1/jobs/%d/spectrum" % jid, "/v1/plans/1",
                     "/v1/transfer/1", "/v1/experiments/1",
                     "/v1/diagnoses/1"):
            st, _, p = d.request("GET", path + "?foo=1")
            problem(f, "GET %s?foo=1" % path, st, p, 400, "foo")
        st, _, p = d.request("DELETE", "/v1/jobs/%d?force=1" % jid)
        problem(f, "DELETE ?force=1", st, p, 400, "force")
        for path in ("/v1/jobs?limit", "/v1/jobs?limit=2&cursor",
                     "/v1/sweeps?limit", "/v1/jobs/%d?view" % jid):
            key = path.rsplit("&", 1)[-1].rsplit("?", 1)[-1]
            st, _, p = d.request("GET", path)
            ok = problem(f, "GET %s" % path, st, p, 400, key)
            f.check(ok and "has no value" in p.get("detail", ""),
                    "%s: says it has no value (%s)" % (path, p))
        st, _, p = d.request("GET", "/v1/jobs?limit=1&limit=2")
        problem(f, "limit twice", st, p, 400, "limit")
        for path in ("/v1/jobs?limit=1", "/v1/jobs/%d?view=summary" % jid,
                     "/v1/jobs/%d/spectrum?format=csv" % jid):
            st, _, _ = d.request("GET", path)
            f.check(st == 200, "GET %s: 200 (%s)" % (path, st))
    finally:
        d.stop()


def big_meshes(f, binary):
    """Defect 2."""
    d = msd.Daemon(binary, ["--workers", "1"]).start()
    try:
        cube = cube_obj(50)
        limit = 64 * 1024 * 1024
        st, _, raw = msd.raw_http(d.port, b"POST /v1/meshes HTTP/1.1\r\n"
                                  b"Host: 127.0.0.1\r\n"
                                  b"Content-Type: application/octet-stream\r\n"
                                  b"Content-Length: %d\r\n\r\n" % (limit + 1))
        f.check(st == 413 and b"max-mesh-bytes" in raw and
                str(limit).encode() in raw,
                "64 MiB + 1 declared: 413 naming --max-mesh-bytes %d (%s %s)"
                % (limit, st, raw[:200]))
        for size, want in ((17000000, 201), (16777173, 201),
                           (16 * 1024 * 1024 - 100 * 1024, 201)):
            pad = size - len(cube) - 3
            body = cube + b"# " + b"x" * pad + b"\n"
            assert len(body) == size
            sha = hashlib.sha256(body).hexdigest()
            st, _, p = d.request("POST", "/v1/meshes", body, headers=OCTET)
            if want == 413:
                ok = problem(f, "a %d-byte mesh" % size, st, p, 413, "body")
                f.check(ok and str(limit) in p.get("detail", ""),
                        "%d bytes: names the limit %d (%s)" %
                        (size, limit, p.get("detail") if ok else p))
            else:
                f.check(st == want, "a %d-byte mesh: %s (%s)" %
                        (size, want, st))
            st2, _, g = d.request("GET", "/v1/meshes/" + sha)
            f.check((st2 == 200) == (200 <= st < 300),
                    "%d bytes: answered %s, GET %s: stored exactly when "
                    "acknowledged" % (size, st, st2))
            if st in (200, 201):
                st, _, again = d.request("POST", "/v1/meshes", body,
                                         headers=OCTET)
                f.check(st == 200, "%d bytes again: 200 (%s)" % (size, st))
    finally:
        d.stop()


def run(f, binary):
    bad_env(f, binary)
    big_meshes(f, binary)
    queries(f, binary)
    slow_headers(f, binary)
    big_queries(f, binary)
    web_page(f, binary)
    meshes(f, binary)
    token(f, binary)


if __name__ == "__main__":
    msd.main(run, sys.argv)
