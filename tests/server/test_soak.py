"""Soak: 60 s of mixed load on loopback with one SIGKILL and restart in the
middle (issue 10). A benchmark more than a timed test: it prints its
figures (requests, errors, latency percentiles, RSS) and asserts only
what must hold however slow the machine is.

usage: test_soak.py MILLSIMD [SECONDS]

Load: CLIENTS threads with keep-alive connections mix POST of new specs
(each with its own Idempotency-Key, a few per second in all so the two
workers keep up), POST of duplicates of earlier specs, GET of jobs, of
lists, of /healthz and /metrics, and DELETE of earlier jobs. Halfway the
daemon is killed with SIGKILL and restarted on the same port and database;
the clients retry through the gap (connection errors there are counted,
not failures). Afterwards, with the queue drained:

- every acknowledged job (202 or 200) exists, once: each Idempotency-Key
  names one job, every id answered is a stored job, no two live jobs share
  a spec hash;
- every acknowledged job ended done or cancelled;
- PRAGMA integrity_check is ok;
- no 5xx but 503, and 503 only from the kill to 5 s after the restart;
- the daemon's RSS grew by at most RSS_BOUND_MIB between 5 s after the
  restart and the end (the rendered-job cache and SQLite's page caches
  fill in that time; a leak of a few hundred bytes per request over the
  tens of thousands of requests would pass it).
"""
import http.client
import json
import os
import random
import signal
import sqlite3
import sys
import threading
import time

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import msd  # noqa: E402

CLIENTS = 4
NEW_PER_S = 6.0
RSS_BOUND_MIB = 48


def rss_kib(pid):
    try:
        with open("/proc/%d/status" % pid) as f:
            for line in f:
                if line.startswith("VmRSS:"):
                    return int(line.split()[1])
    except OSError:
        pass
    return None


class Load:
    def __init__(self, port, seconds):
        self.port = port
        self.seconds = seconds
        self.lock = threading.Lock()
        self.stop = False
        self.t0 = time.time()
        self.kill_at = None
        self.up_at = None
        self.keys = {}      # Idempotency-Key -> job id
        self.ids = set()    # every id answered 200/202
        self.specs = []     # (key, spec) posted and accepted
        self.known = set()  # the keys in specs
        self.status = {}
        self.bad = []       # (t, method, path, status)
        self.errors = 0     # connection errors (the restart)
        self.lat = []
        self.next_new = time.time()
        self.seq = 0

    def new_spec(self):
        with self.lock:
            now = time.time()
            if now < self.next_new:
                return None
            self.next_new = max(self.next_new + 1.0 / NEW_PER_S, now - 1.0)
            self.seq += 1
            return "soak-%d" % self.seq, msd.emax(seed=10000 + self.seq)

    def op(self, rnd):
        x = rnd.random()
        if x < 0.15:
            ks = self.new_spec()
            if ks is not None:
                key, spec = ks
                return "POST", "/v1/jobs", spec, key
        with self.lock:
            ids = list(self.ids)
            posted = list(self.specs)
        if x < 0.30 and posted:
            key, spec = rnd.choice(posted)
            return "POST", "/v1/jobs", spec, key if rnd.random() < 0.5 \
                else None
        if x < 0.40:
            return "GET", "/v1/jobs?limit=%d" % rnd.choice((10, 50)), None, \
                None
        if x < 0.45:
            return "GET", rnd.choice(("/healthz", "/metrics")), None, None
        if x < 0.48 and ids:
            return "DELETE", "/v1/jobs/%d" % rnd.choice(ids), None, None
        if ids:
            return "GET", "/v1/jobs/%d" % rnd.choice(ids), None, None
        return "GET", "/healthz", None, None

    def record(self, method, path, st, body, spec, key, dt):
        with self.lock:
            self.status[st] = self.status.get(st, 0) + 1
            self.lat.append(dt)
            if st >= 500:
                self.bad.append((time.time(), method, path, st))
            if method != "POST" or st not in (200, 202):
                return
            self.ids.add(body["id"])
            if key is None:
                return
            if self.keys.setdefault(key, body["id"]) != body["id"]:
                self.bad.append((time.time(), "KEY", key, body["id"]))
            if st == 202 and key not in self.known:
                self.known.add(key)
                self.specs.append((key, spec))

    def client(self, n):
        rnd = random.Random(n)
        conn = None
        while not self.stop and time.time() - self.t0 < self.seconds:
            method, path, spec, key = self.op(rnd)
            hdrs = {}
            data = None
            if spec is not None:
                data = json.dumps(spec)
                hdrs["Content-Type"] = "application/json"
            if key is not None:
                hdrs["Idempotency-Key"] = key
            t = time.time()
            try:
                if conn is None:
                    conn = http.client.HTTPConnection("127.0.0.1", self.port,
                                                      timeout=30)
                conn.request(method, path, body=data, headers=hdrs)
                r = conn.getresponse()
                raw = r.read()
                body = json.loads(raw) if raw and "json" in r.getheader(
                    "Content-Type", "") else None
                self.record(method, path, r.status, body, spec, key,
                            time.time() - t)
                if r.getheader("Connection", "").lower() == "close":
                    conn.close()
                    conn = None
            except (OSError, http.client.HTTPException):
                with self.lock:
                    self.errors += 1
                if conn is not None:
                    conn.close()
                conn = None
                time.sleep(0.05)
        if conn is not None:
            conn.close()


def run(f, binary, seconds):
    port = msd.free_port()
    d = msd.Daemon(binary, ["--workers", "2", "--listen",
                            "127.0.0.1:%d" % port]).start()
    load = Load(port, seconds)
    threads = [threading.Thread(target=load.client, args=(i,))
               for i in range(CLIENTS)]
    for t in threads:
        t.start()
    rss0 = rss1 = None
    try:
        time.sleep(seconds / 2.0)
        load.kill_at = time.time()
        d.kill9()
        d.start()
        load.up_at = time.time()
        print("killed and restarted in %.2f s" % (load.up_at - load.kill_at))
        time.sleep(5.0)
        rss0 = rss_kib(d.proc.pid)
        for t in threads:
            t.join(seconds + 60)
        rss1 = rss_kib(d.proc.pid)
        # Drain: every job ends.
        deadline = time.time() + 300
        while time.time() < deadline:
            st, _, m = d.request("GET", "/metrics")
            live = [ln for ln in m.splitlines() if
                    ln.startswith('millsim_jobs{state="queued"}') or
                    ln.startswith('millsim_jobs{state="running"}')]
            if all(ln.endswith(" 0") for ln in live):
                break
            time.sleep(0.5)
        f.check(d.stop() == 0, "clean exit after the soak")
    finally:
        load.stop = True
        d.stop()
    n = sum(load.status.values())
    print("soak %d s, %d clients: %d requests (%.0f/s), by status %s, "
          "%d connection errors (restart)" %
          (seconds, CLIENTS, n, n / seconds, dict(sorted(
              load.status.items())), load.errors))
    print("latency p50 %.1f ms, p99 %.1f ms, max %.1f ms" %
          (msd.pct(load.lat, 50) * 1e3, msd.pct(load.lat, 99) * 1e3,
           max(load.lat or [0]) * 1e3))
    if rss0 and rss1:
        print("RSS %d KiB -> %d KiB (%+d KiB; bound %d MiB)" %
              (rss0, rss1, rss1 - rss0, RSS_BOUND_MIB))
        f.check(rss1 - rss0 <= RSS_BOUND_MIB * 1024,
                "RSS grew by %d KiB (bound %d MiB)" %
                (rss1 - rss0, RSS_BOUND_MIB))
    else:
        f.check(False, "RSS could not be read")
    for t, method, path, st in load.bad:
        in_gap = (method != "KEY" and st == 503 and
                  load.kill_at - 1 <= t <= load.up_at + 5)
        f.check(in_gap, "%s %s answered %s at %+.1f s from the kill" %
                (method, path, st, t - (load.kill_at or 0)))
    con = sqlite3.connect(d.db)
    try:
        f.check(con.execute("PRAGMA integrity_check").fetchone()[0] == "ok",
                "integrity_check ok")
        rows = dict(con.execute("SELECT id, state FROM jobs"))
        dups = con.execute(
            "SELECT count(*) FROM (SELECT spec_hash FROM jobs WHERE state IN "
            "('queued', 'running', 'done') GROUP BY spec_hash "
            "HAVING count(*) > 1)").fetchone()[0]
    finally:
        con.close()
    missing = sorted(i for i in load.ids if i not in rows)
    f.check(not missing, "every acknowledged job is stored (%d, missing %s)"
            % (len(load.ids), missing[:10]))
    f.check(dups == 0, "no two live jobs share a spec (%d)" % dups)
    states = {}
    for i in load.ids:
        states[rows.get(i)] = states.get(rows.get(i), 0) + 1
    print("acknowledged jobs: %d, %d keys, ended %s" %
          (len(load.ids), len(load.keys), states))
    f.check(set(states) <= {"done", "cancelled"},
            "every acknowledged job ended done or cancelled: %s" % states)
    f.check(len(load.ids) > 50 and n > 1000,
            "the soak did some work (%d jobs, %d requests)" %
            (len(load.ids), n))


if __name__ == "__main__":
    secs = float(sys.argv[2]) if len(sys.argv) > 2 else 60.0
    msd.main(lambda f, b: run(f, b, secs), sys.argv[:2])
