"""The smaller defects of issue 10 (6, 7 and 8), each against a live daemon.

usage: test_edges.py MILLSIMD

6. A path that decodes to a NUL, or to anything outside the route table,
   is 404: /v1/jobs/1%00junk and /v1/jobs%00/../x (job 1 exists, so a
   truncating router would answer 200), an encoded '/', and a NUL in a
   query value is 400.
7. gravity_m_s2 [-0.0, -9.81, -0.0] and [0, -9.81, 0] are one job; a seed
   must be an exact integer (1e-400, 2.0 are 400 naming seed).
8. Two Content-Length headers, or Content-Length with Transfer-Encoding,
   are 400 and the connection is closed; /v1/fits?mill=bogus is 400 like
   the other lists; a token file its group or others can read stops the
   start (exit 2); connections refused by --per-ip-limit are counted in
   /metrics; with --per-ip-limit 0, 2,000 idle connections from one
   address leave another address's GET served at once (the reserve); a
   job whose daemon is killed three times while running it ends failed
   "abandoned" and the job object shows attempts and max_attempts;
   POST /v1/transfer borrows one database connection (no nested borrow
   is logged, and with a pool of three, four concurrent transfers pass).
"""
import http.client
import errno
import json
import os
import select
import socket
import subprocess
import sys
import threading
import time

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import msd  # noqa: E402

SANITIZED = bool(os.environ.get("MS_SANITIZED"))
CT = {"Content-Type": "application/json"}


def get_from(port, source, path, timeout=10):
    """GET from a given source address; -> (status, body) or (None, err)."""
    c = http.client.HTTPConnection("127.0.0.1", port, timeout=timeout,
                                   source_address=(source, 0))
    try:
        c.request("GET", path)
        r = c.getresponse()
        return r.status, r.read().decode("utf-8", "replace")
    except (OSError, http.client.HTTPException) as e:
        return None, repr(e)
    finally:
        c.close()


def paths_and_numbers(f, binary):
    d = msd.Daemon(binary, ["--workers", "1"]).start()
    try:
        st, _, j = d.request("POST", "/v1/jobs", msd.emax())
        f.check(st == 202 and j["id"] == 1, "job 1 exists")
        for path in ("/v1/jobs/1%00junk", "/v1/jobs%00/../x",
                     "/v1/jobs/1%00", "/v1/jobs%2F1", "/v1/jobs/1%2F"):
            st, head, body = msd.raw_http(
                d.port, b"GET " + path.encode() + b" HTTP/1.1\r\nHost: 127.0.0.1\r\n"
                b"Connection: close\r\n\r\n")
            f.check(st == 404, "GET %s -> 404 (%s)" % (path, st))
        st, _, b = d.request("GET", "/v1/jobs?state=done%00")
        f.check(st == 400 and b.get("field") == "state",
                "a NUL in a query value -> 400 naming it (%s)" % st)
        st, _, b = d.request("GET", "/v1/jobs?sta%00te=done")
        f.check(st == 400 and b.get("type") == "/problems/bad-query",
                "a NUL in a query key -> 400 (%s)" % st)
        st, _, ok = d.request("GET", "/v1/jobs/1")
        f.check(st == 200, "the plain path still answers")
        # 7. Negative zero is zero.
        g1 = msd.emax(gravity_m_s2=[-0.0, -9.81, -0.0], seed=77)
        g2 = msd.emax(gravity_m_s2=[0, -9.81, 0], seed=77)
        body1 = json.dumps(g1)  # Python writes -0.0 as "-0.0"
        st1, _, a = d.request("POST", "/v1/jobs", body1, headers=CT)
        st2, _, b = d.request("POST", "/v1/jobs", g2)
        f.check("-0.0" in body1 and st1 == 202 and st2 == 200 and
                a["id"] == b["id"],
                "[-0.0, -9.81, -0.0] and [0, -9.81, 0] are one job "
                "(%s %s, ids %s %s)" % (st1, st2, a.get("id"), b.get("id")))
        g3 = msd.emax(gravity_m_s2=[0.0, -9.81, -0.0], seed=77)
        st3, _, c = d.request("POST", "/v1/jobs", json.dumps(g3), headers=CT)
        f.check(st3 == 200 and c["id"] == a["id"], "and so is [0.0, -9.81, "
                "-0.0]")
        for raw in ("1e-400", "2.0", "1e3", "-0"):
            text = json.dumps(msd.emax())[:-1] + ', "seed": %s}' % raw
            st, _, p = d.request("POST", "/v1/jobs", text, headers=CT)
            if raw == "-0":  # an integer: seed 0
                f.check(st in (200, 202) and p["spec"]["seed"] == 0,
                        "seed -0 is the integer 0 (%s)" % st)
            else:
                f.check(st == 400 and p.get("field") == "seed",
                        "seed %s -> 400 naming seed (%s %s)" %
                        (raw, st, p.get("field")))
        # 8. Ambiguous framing.
        body = json.dumps(msd.emax(seed=5)).encode()
        for name, hdrs in (
                ("two Content-Length", b"Content-Length: %d\r\n"
                 b"Content-Length: 5\r\n" % len(body)),
                ("Content-Length and Transfer-Encoding",
                 b"Content-Length: %d\r\nTransfer-Encoding: chunked\r\n" %
                 len(body))):
            st, head, resp = msd.raw_http(
                d.port, b"POST /v1/jobs HTTP/1.1\r\nHost: 127.0.0.1\r\n"
                b"Content-Type: application/json\r\n" + hdrs + b"\r\n" + body)
            f.check(st == 400 and b"bad-header" in resp,
                    "%s -> 400 bad-header (%s)" % (name, st))
            f.check(b"close" in head.lower(),
                    "%s: the connection is closed" % name)
        st, _, page = d.request("GET", "/v1/jobs?limit=500")
        f.check(all(it["spec"]["seed"] != 5 for it in page["items"]),
                "no job was stored from a smuggling attempt")
        st, _, b = d.request("GET", "/v1/fits?mill=bogus")
        f.check(st == 400 and b.get("type") == "/problems/bad-query" and
                b.get("field") == "mill", "/v1/fits?mill=bogus -> 400 "
                "bad-query naming mill (%s)" % st)
        st, _, b = d.request("GET", "/v1/fits?mill=emax")
        f.check(st == 200, "/v1/fits?mill=emax -> 200")
        d.wait_job(1)
        f.check(d.stop() == 0, "clean exit")
    finally:
        d.stop()


def token_modes(f, binary):
    d = msd.Daemon(binary, ["--workers", "1"])
    tok = os.path.join(d.tmp, "token")
    with open(tok, "w") as fh:
        fh.write("s3cret-token-0123456789\n")
    for mode, ok in ((0o644, False), (0o640, False), (0o604, False),
                     (0o600, True), (0o400, True)):
        os.chmod(tok, mode)
        p = subprocess.Popen([binary, "--listen", "127.0.0.1:0", "--db",
                              d.db, "--token-file", tok, "--workers", "1"],
                             stdout=subprocess.DEVNULL,
                             stderr=subprocess.PIPE)
        try:
            rc = p.wait(timeout=3)
        except subprocess.TimeoutExpired:
            rc = None
            p.terminate()
            p.wait()
        err = p.stderr.read().decode()
        p.stderr.close()
        if ok:
            f.check(rc is None, "token file mode %04o: starts (%s)" %
                    (mode, err.strip()[-200:]))
        else:
            f.check(rc == 2 and "group or others" in err,
                    "token file mode %04o: refused, exit 2 (%s: %s)" %
                    (mode, rc, err.strip()[-200:]))


def per_ip(f, binary):
    d = msd.Daemon(binary, ["--workers", "1", "--per-ip-limit", "4"]).start()
    held = []
    try:
        for _ in range(4):
            s = socket.create_connection(("127.0.0.1", d.port), timeout=10)
            # An answer on it proves the daemon accepted (and counts) it;
            # it stays open (keep-alive). A fixed sleep did not, under load.
            s.sendall(b"GET /healthz HTTP/1.1\r\nHost: 127.0.0.1:%d\r\n\r\n"
                      % d.port)
            got = b""
            while b"\r\n" not in got:
                chunk = s.recv(4096)
                if not chunk:
                    break
                got += chunk
            f.check(got.startswith(b"HTTP/1.1 200"),
                    "a held connection is served: %r" % got[:40])
            held.append(s)
        refused = 0
        for _ in range(3):
            s = socket.create_connection(("127.0.0.1", d.port), timeout=5)
            s.sendall(b"GET /healthz HTTP/1.1\r\nHost: 127.0.0.1\r\n\r\n")
            try:
                data = s.recv(100)
            except OSError:
                data = b""
            refused += data == b""
            s.close()
        f.check(refused == 3, "the 5th..7th connection of one address is "
                "closed at once (%d of 3)" % refused)
        deadline, n = time.time() + 5, None
        while time.time() < deadline:
            st, m = get_from(d.port, "127.0.0.2", "/metrics")
            n = msd.sample(m, 'millsim_http_connections_refused_total'
                          '{reason="per_ip_limit"}') if st == 200 else None
            if n is not None and n >= 3:
                break
            time.sleep(0.05)
        f.check(n == 3, "/metrics counts the 3 refused connections (%s)" % n)
        for s in held:
            s.close()
        held = []
        # the daemon sees the closes when it next polls them: wait for it
        st = msd.eventually(
            lambda: get_from(d.port, "127.0.0.1", "/healthz")[0] == 200, 10)
        f.check(st, "the address is served again once it holds fewer")
        f.check(d.stop() == 0, "clean exit")
    finally:
        for s in held:
            s.close()
        d.stop()


def client_states(socks, memo):
    """What became of each non-blocking connect: 'connecting' (no answer
    yet), 'failed' (refused or timed out by the kernel: it never reached
    the daemon), 'closed' or 'reset' (the daemon accepted and refused it),
    'open' (held by the daemon or waiting in its accept queue). memo keeps
    each socket's settled state across calls (SO_ERROR reads once)."""
    p = select.poll()
    for i, s in enumerate(socks):
        if memo.get(i) not in ("failed", "closed", "reset"):
            p.register(s, select.POLLOUT | select.POLLIN)
    ready = dict(p.poll(0))
    for i, s in enumerate(socks):
        state = memo.get(i, "connecting")
        if state in ("failed", "closed", "reset"):
            continue
        if state == "connecting":
            if s.fileno() not in ready:
                continue
            err = s.getsockopt(socket.SOL_SOCKET, socket.SO_ERROR)
            if err == errno.ECONNRESET:
                memo[i] = "reset"
                continue
            if err != 0:
                memo[i] = "failed"
                continue
        try:
            data = s.recv(1, socket.MSG_PEEK | socket.MSG_DONTWAIT)
            memo[i] = "closed" if data == b"" else "open"
        except BlockingIOError:
            memo[i] = "open"
        except ConnectionResetError:
            memo[i] = "reset"
    c = {"connecting": 0, "failed": 0, "closed": 0, "reset": 0, "open": 0}
    for i in range(len(socks)):
        c[memo.get(i, "connecting")] += 1
    return c

def reserve(f, binary):
    d = msd.Daemon(binary, ["--workers", "1", "--per-ip-limit", "0"]).start()
    socks = []
    try:
        # All 2,000 at once (non-blocking connects), as a flood would.
        for _ in range(2000):
            s = socket.socket()
            s.setblocking(False)
            s.connect_ex(("127.0.0.1", d.port))
            socks.append(s)
        time.sleep(1.0)
        t0 = time.time()
        st, body = get_from(d.port, "127.0.0.2", "/healthz", timeout=10)
        dt = time.time() - t0
        print("GET /healthz from another address beside them: %s in "
              "%.1f ms" % (st, dt * 1e3))
        f.check(st == 200 and dt < 2.0, "another address is served at once "
                "beside 2,000 idle connections (%s, %.3f s)" % (st, dt))
        # The daemon refuses them as it accepts them. A connection that the
        # full accept queue dropped completes only when the client's kernel
        # resends its SYN (1, 3, 7, 15, 31, 63 s after the first), and one
        # whose retries ran out never reaches the daemon: how many arrive,
        # and when, is the kernel's business. So count from the clients'
        # side what the daemon did to each connection that reached it, and
        # wait until every connection has settled and /metrics agrees.
        deadline = time.time() + 180
        memo = {}
        while True:
            st, m = get_from(d.port, "127.0.0.2", "/metrics")
            n = msd.sample(m, 'millsim_http_connections_refused_total'
                          '{reason="per_ip_limit"}')
            c = client_states(socks, memo)
            if (c["connecting"] == 0 and n == c["closed"] + c["reset"]) \
                    or time.time() > deadline:
                break
            time.sleep(0.5)
        # The previous /metrics connection is closed by its client; give
        # the daemon a moment to see it go before counting what it holds.
        time.sleep(1.0)
        st, m = get_from(d.port, "127.0.0.2", "/metrics")
        held = msd.sample(m, "millsim_http_connections_open") if st == 200 \
            else None
        print("clients: %s; refused (metric): %s; held by the daemon "
              "(metric, with this request): %s" % (c, n, held))
        f.check(c["connecting"] == 0, "every connection settled (%s)" % c)
        f.check(c["closed"] + c["reset"] > 0 and
                n == c["closed"] + c["reset"],
                "every connection the daemon refused was counted, and "
                "nothing else (%s refused, %s seen closed by the clients)"
                % (n, c["closed"] + c["reset"]))
        # What one address holds is the daemon's count, not the clients':
        # a client also sees as open a connection still in the kernel's
        # accept queue (up to the backlog), and one whose last handshake
        # ACK the kernel dropped because that queue was full
        # (tcp_abort_on_overflow = 0): the server side keeps it half-open
        # and resends its SYN-ACK, the client side is established. How
        # many of those there are depends on how fast the daemon accepts
        # (under TSan, several times slower), so no client-side count
        # bounds it. The gauge does: 512 - 32 = 480 for 127.0.0.1, plus
        # this /metrics request from 127.0.0.2.
        f.check(held is not None and 1 <= held <= 480 + 1,
                "one address holds no more than its share: 480, plus this "
                "request (%s held)" % held)
        f.check(held is not None and c["open"] >= held - 1,
                "every connection the daemon holds is open for its client "
                "(%d open, %s held)" % (c["open"], held))
    finally:
        for s in socks:
            s.close()
    f.check(d.stop() == 0, "clean exit")


def abandoned(f, binary):
    hold = {"settle_s": 0.01, "warmup_s": 0.01, "measure_s": 2.0}
    d = msd.Daemon(binary, ["--workers", "1"]).start()
    try:
        st, _, j = d.request("POST", "/v1/jobs", msd.emax(time=hold))
        # The idle worker is woken by the insert and may claim the job
        # before the 202 is rendered from the row: attempts 0 or 1.
        f.check(st == 202 and j["attempts"] in (0, 1) and
                j["max_attempts"] == 3,
                "a new job: attempts 0 (or 1, claimed at once), "
                "max_attempts 3 (%s/%s)" %
                (j.get("attempts"), j.get("max_attempts")))
        for kill in range(1, 4):
            job = d.wait_job(j["id"], states=("running",), timeout=60)
            f.check(job["attempts"] == kill,
                    "claim %d shown as attempts %d" % (kill, job["attempts"]))
            d.kill9()
            d.start()
        job = d.wait_job(j["id"], timeout=30)
        f.check(job["state"] == "failed" and
                job["error"].startswith("abandoned") and
                job["attempts"] == 3 and job["max_attempts"] == 3,
                "after three kills: failed, abandoned, attempts 3 of 3 "
                "(%s, %s)" % (job["state"], job["error"]))
        f.check(d.stop() == 0, "clean exit")
        d2 = msd.Daemon(binary, ["--workers", "1", "--max-attempts", "5"],
                        db=d.db, tmp=d.tmp).start()
        st, _, j2 = d2.request("POST", "/v1/jobs", msd.emax(seed=9))
        f.check(j2["max_attempts"] == 5, "--max-attempts 5 is shown")
        d2.wait_job(j2["id"])
        f.check(d2.stop() == 0, "clean exit")
    finally:
        d.stop()


def transfer(f, binary):
    d = msd.Daemon(binary, ["--workers", "1", "--http-threads", "1",
                            "--log-level", "info"]).start()
    body = {
        "source": {"mill": "emax", "speed_rpm": 800,
                   "media_diameter_mm": 10, "filling_ratio": 0.3},
        "target": {"mill": "emax", "speed_rpm": [600, 1200],
                   "media_diameter_mm": [10], "filling_ratio": 0.3},
        "objective": "max_collision_frequency", "tolerance": 0.5,
        "confirm": 1}
    res = []

    def one(i):
        b = dict(body, job={"time": msd.SHORT, "seed": 100 + i})
        res.append(d.request("POST", "/v1/transfer", b)[0])

    try:
        threads = [threading.Thread(target=one, args=(i,)) for i in range(4)]
        for t in threads:
            t.start()
        for t in threads:
            t.join(60)
        f.check(res == [202] * 4, "four concurrent transfers on a pool of "
                "three connections: %s" % res)
        f.check(d.stop() == 0, "clean exit")
        with open(os.path.join(d.tmp, "daemon.log"), errors="replace") as fh:
            log = fh.read()
        f.check("store_nested_acquire" not in log,
                "no request borrowed a second connection")
        f.check(log.count("route=/v1/transfer status=202") == 4,
                "the four transfers are in the access log")
    finally:
        d.stop()


def run(f, binary):
    paths_and_numbers(f, binary)
    token_modes(f, binary)
    per_ip(f, binary)
    reserve(f, binary)
    abandoned(f, binary)
    transfer(f, binary)


if __name__ == "__main__":
    msd.main(run, sys.argv)
