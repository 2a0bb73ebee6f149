"""msd.py — helpers for the live-daemon tests of millsimd (python3 stdlib only).

A Daemon starts millsimd on 127.0.0.1 with port 0 and --port-file, on a
database in a temporary directory, and talks to it with http.client.
"""
import errno
import http.client
import json
import os
import signal
import socket
import subprocess
import sys
import tempfile
import shutil
import time

TMPDIRS = []
SHORT = {"settle_s": 0.01, "warmup_s": 0.01, "measure_s": 0.02}


def emax(**kw):
    spec = {"mill": "emax", "speed_rpm": 800, "media_diameter_mm": 10,
            "filling_ratio": 0.3, "time": dict(SHORT)}
    spec.update(kw)
    return spec


def planetary(**kw):
    spec = {"mill": "planetary", "speed_rpm": 400, "media_diameter_mm": 10,
            "filling_ratio": 0.3, "time": dict(SHORT)}
    spec.update(kw)
    return spec


def eventually(pred, timeout, interval=0.02):
    """pred()'s first truthy value, polled until `timeout` seconds have
    passed, else its last (falsy) value: for f.check(eventually(...), ...).

    For every asynchronous effect a test observes (a log line, a cleanup,
    a metric, a file appearing): the daemon commits a state first and
    writes the rest after it (it logs after the commit, by design), so a
    read right after the state change may still see the old world. pred is
    called at least once, and once more at the deadline."""
    deadline = time.time() + timeout
    while True:
        v = pred()
        if v or time.time() >= deadline:
            return v
        time.sleep(interval)


def wait_for(pred, timeout, what, interval=0.02):
    """eventually(), but a RuntimeError naming `what` when pred never held
    (for a precondition the rest of the test needs)."""
    v = eventually(pred, timeout, interval)
    if not v:
        raise RuntimeError("timed out after %g s waiting for %s"
                           % (timeout, what))
    return v


def log_text(d):
    """The daemon log of Daemon d so far, as text."""
    with open(os.path.join(d.tmp, "daemon.log"), errors="replace") as fh:
        return fh.read()


def sample(text, name, label=None):
    """The value of the sample `name` (with {label} when given, for example
    'kind="meshes"') in a /metrics text, or None."""
    key = name if label is None else "%s{%s}" % (name, label)
    for line in text.splitlines():
        if line.startswith(key + " "):
            return float(line.rsplit(" ", 1)[1])
    return None


def metric(d, name, label=None):
    """The value of the sample `name` ({label}) in d's /metrics, or None,
    also when the daemon does not answer (it may be restarting)."""
    try:
        st, _, text = d.request("GET", "/metrics")
    except (OSError, http.client.HTTPException):
        return None
    return sample(text, name, label) if st == 200 else None


def free_port():
    """A TCP port on 127.0.0.1 that was free a moment ago."""
    s = socket.socket()
    s.bind(("127.0.0.1", 0))
    port = s.getsockname()[1]
    s.close()
    return port


def pct(xs, p):
    """The p-th percentile of xs (nearest rank), NaN when xs is empty."""
    if not xs:
        return float("nan")
    xs = sorted(xs)
    return xs[min(len(xs) - 1, int(p / 100.0 * len(xs)))]


def fill_disk(path):
    """Write path until its file system is full, to the last byte;
    -> bytes written."""
    n = 0
    block = b"\0" * 65536
    fd = os.open(path, os.O_WRONLY | os.O_CREAT, 0o600)
    try:
        while True:
            try:
                k = os.write(fd, block)
            except OSError as e:
                if e.errno != errno.ENOSPC:
                    raise
                block = block[:len(block) // 2]
                if not block:
                    return n
                continue
            n += k
    finally:
        os.close(fd)


class Failures:
    def __init__(self):
        self.n = 0
        self.count = 0

    def check(self, cond, what):
        self.count += 1
        if not cond:
            self.n += 1
            print("FAIL:", what, flush=True)
        return cond

    def report(self):
        """1 when a check failed or when no check ran: a test that asserts
        nothing has tested nothing."""
        if self.count == 0:
            print("FAIL: the test made no check", flush=True)
            return 1
        print("%d checks, %d failed" % (self.count, self.n), flush=True)
        return 1 if self.n else 0


class Daemon:
    def __init__(self, binary, args=(), db=None, tmp=None):
        self.binary = binary
        if tmp is None:
            tmp = tempfile.mkdtemp(prefix="millsimd-test-")
            TMPDIRS.append(tmp)
        self.tmp = tmp
        self.db = db or os.path.join(self.tmp, "test.db")
        self.args = list(args)
        self.proc = None
        self.port = None

    def start(self, timeout=20):
        port_file = os.path.join(self.tmp, "port")
        if os.path.exists(port_file):
            os.unlink(port_file)
        self.log = open(os.path.join(self.tmp, "daemon.log"), "ab")
        cmd = [self.binary, "--listen", "127.0.0.1:0", "--db", self.db,
               "--port-file", port_file, "--log-level", "warn"] + self.args
        self.proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL,
                                     stderr=self.log)
        deadline = time.time() + timeout
        while time.time() < deadline:
            if self.proc.poll() is not None:
                raise RuntimeError("millsimd exited with %d; log in %s" %
                                   (self.proc.returncode, self.tmp))
            try:
                with open(port_file) as f:
                    text = f.read()
                if text.endswith("\n"):
                    self.port = int(text)
                    return self
            except FileNotFoundError:
                pass
            time.sleep(0.02)
        raise RuntimeError("millsimd did not start")

    def stop(self, sig=signal.SIGTERM, timeout=30):
        if self.proc is None:
            return None
        self.proc.send_signal(sig)
        try:
            rc = self.proc.wait(timeout)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            rc = self.proc.wait()
        self.proc = None
        self.log.close()
        return rc

    def kill9(self):
        return self.stop(signal.SIGKILL)

    def conn(self, timeout=30):
        return http.client.HTTPConnection("127.0.0.1", self.port,
                                          timeout=timeout)

    def request(self, method, path, body=None, headers=None, raw=False,
                timeout=30):
        """-> (status, headers dict (lower-case), parsed JSON or text);
        timeout: seconds to wait for the answer."""
        h = {}
        if body is not None and not isinstance(body, (bytes, str)):
            body = json.dumps(body)
            h["Content-Type"] = "application/json"
        if isinstance(body, str):
            body = body.encode()
        h.update(headers or {})
        c = self.conn(timeout)
        try:
            c.request(method, path, body=body, headers=h)
            r = c.getresponse()
            data = r.read()
            hdrs = {k.lower(): v for k, v in r.getheaders()}
        finally:
            c.close()
        if raw:
            return r.status, hdrs, data
        ctype = hdrs.get("content-type", "")
        if "json" in ctype and data:
            return r.status, hdrs, json.loads(data)
        return r.status, hdrs, data.decode("utf-8", "replace")

    def wait_state(self, f, path, timeout):
        """GET path until its state is done or failed (or the GET fails),
        -> the last body; None, and a failed check on f, at the deadline."""
        deadline = time.time() + timeout
        while time.time() < deadline:
            st, _, g = self.request("GET", path)
            if st != 200 or g["state"] in ("done", "failed"):
                return g
            time.sleep(0.2)
        f.check(False, "%s did not finish in %d s" % (path, timeout))
        return None

    def post_settled(self, f, path, body, timeout=120):
        """POST body to path (a diagnosis or a plan) and, when the answer
        is not final yet, GET its Location until it is: the report of a
        diagnosis is computed after the POST answers, even when every run
        exists already (server/api/gap_settle.h). -> (POST status, POST
        headers, the final body, or the POST's answer when it has no
        Location)."""
        st, h, b = self.request("POST", path, body)
        loc = h.get("location")
        if st in (200, 202) and loc and b.get("state") not in (
                "done", "failed", "cancelled"):
            b = self.wait_state(f, loc, timeout) or b
        return st, h, b

    def wait_job(self, job_id, states=("done", "failed", "cancelled"),
                 timeout=120):
        deadline = time.time() + timeout
        while time.time() < deadline:
            st, _, job = self.request("GET", "/v1/jobs/%d" % job_id)
            if st == 200 and job["state"] in states:
                return job
            time.sleep(0.02)
        raise RuntimeError("job %d did not reach %s" % (job_id, states))


def raw_http(port, data, timeout=10):
    """Send raw bytes, return (status, body bytes) of the first response."""
    s = socket.create_connection(("127.0.0.1", port), timeout=timeout)
    try:
        s.sendall(data)
        buf = b""
        while True:
            try:
                chunk = s.recv(65536)
            except (ConnectionResetError, socket.timeout):
                break
            if not chunk:
                break
            buf += chunk
            head, sep, rest = buf.partition(b"\r\n\r\n")
            if sep:
                n = 0
                for line in head.split(b"\r\n")[1:]:
                    k, _, v = line.partition(b":")
                    if k.strip().lower() == b"content-length":
                        n = int(v)
                if len(rest) >= n:
                    break
    finally:
        s.close()
    head, _, rest = buf.partition(b"\r\n\r\n")
    status = int(head.split(b" ")[1]) if head else 0
    return status, head, rest


SANITIZER_REPORTS = ("WARNING: ThreadSanitizer", "ERROR: AddressSanitizer",
                     "ERROR: LeakSanitizer", "runtime error:")


def sanitizer_reports():
    """Sanitizer reports in the daemon logs of this test (a report that did
    not stop the daemon, e.g. ThreadSanitizer without halt_on_error, still
    fails the test)."""
    found = []
    for t in TMPDIRS:
        log = os.path.join(t, "daemon.log")
        if not os.path.exists(log):
            continue
        with open(log, errors="replace") as fh:
            for line in fh:
                if any(r in line for r in SANITIZER_REPORTS):
                    found.append("%s: %s" % (log, line.strip()))
    return found


def main(run, argv):
    binary = argv[1]
    f = Failures()
    try:
        run(f, binary)
    except Exception as e:  # a crash of the test is a failure
        import traceback
        traceback.print_exc()
        f.check(False, "exception: %r" % e)
    for r in sanitizer_reports():
        f.check(False, "sanitizer report: %s" % r)
    if f.n == 0 and f.count > 0:  # keep the logs of a failed run
        for t in TMPDIRS:
            shutil.rmtree(t, ignore_errors=True)
    elif TMPDIRS:
        print("daemon logs and databases kept in", " ".join(TMPDIRS))
    sys.exit(f.report())
