#!/usr/bin/env python3
"""The long soak of millsimd (issue 19; docs/service.md#the-long-soak): a
benchmark, not a CI test (CI keeps tests/server/test_soak.py's 60 s).

    python3 bench/soak.py build/server/millsimd [--seconds 600] [--kills 10]
                          [--clients 4] [--out figures.json]

Traffic, from CLIENTS threads on keep-alive connections, for SECONDS:
new jobs (each with an Idempotency-Key; plain, with output.frames, with
output.collisions, on a stored mesh), duplicates of them, mesh uploads
(each a new file: a cube with its own comment line), GET of frames.tar and
collisions.csv of done jobs (each checked whole: a tar ends in its two
zero blocks, a CSV has X-Collision-Kept rows), diagnoses of a small
inline experiment set, GETs of jobs, lists, /healthz, /metrics, and
DELETEs. New work is held back while more than MAX_QUEUED jobs wait, so
the queue drains at the end on a loaded machine. The daemon runs with
--retain-outputs 0.0005 (43 s), so the retention sweeper works throughout.

Faults: KILLS SIGKILLs at evenly spread, jittered times, each followed by
a restart on the same port and database; after the second restart, a
second daemon is started on a hard link of the database (it must refuse,
exit 1, while the first serves on); midway the database's file system (a
tmpfs the bench mounts: root only, else this fault is skipped and said so)
is filled to its last byte for FULL_S seconds, then freed.

Afterwards (the queue drained, the daemon stopped with SIGTERM):
- PRAGMA integrity_check ok;
- every acknowledged job, mesh and diagnosis is stored, each
  Idempotency-Key names one job, no two live jobs share a spec hash;
- every acknowledged job ended done or cancelled (or failed saying the
  disk was full, counted);
- no partial log: every done job's collision log is complete with
  kept = its rows, chunks numbered 0..n-1; every done job's frames are
  numbered 0..n-1; a job whose outputs retention removed has none left;
- no orphaned blob: no frame, chunk or log row of a missing, cancelled
  or queued job; each job's output charge equals the bytes it holds
  (schema/0019_outputs.sql); each mesh's bytes equal its data;
- no 5xx but 503, and 503 only in a fault's window (a kill to 5 s after
  its restart, the full disk to 10 s after it was freed).
It prints its figures (and writes them to --out); exit 0 when every
check held, 1 otherwise.
"""
import argparse
import http.client
import json
import os
import random
import sqlite3
import subprocess
import sys
import threading
import time

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, os.path.join(HERE, "..", "tests", "server"))
import msd  # noqa: E402

NEW_PER_S = 3.0     # new jobs per second, all clients together
MESH_PER_S = 0.5    # new meshes per second
DIAG_EVERY_S = 30.0  # one diagnosis per this many seconds
MAX_QUEUED = 24     # no new work while more jobs than this wait
FULL_S = 15.0       # seconds the disk stays full
SHORT = {"settle_s": 0.01, "warmup_s": 0.01, "measure_s": 0.02}
FRAMES = {"frames": {"every_s": 0.01}}
COLL = {"collisions": {"max_events": 500}}
CUBE_V = [(0, 0, 0), (1, 0, 0), (1, 1, 0), (0, 1, 0),
          (0, 0, 1), (1, 0, 1), (1, 1, 1), (0, 1, 1)]
CUBE_F = [(1, 4, 3, 2), (5, 6, 7, 8), (1, 2, 6, 5), (2, 3, 7, 6),
          (3, 4, 8, 7), (4, 1, 5, 8)]


def cube_obj(n, side=50):
    lines = ["# soak mesh %d" % n]
    lines += ["v %r %r %r" % (x * side, y * side, z * side)
              for x, y, z in CUBE_V]
    lines += ["f %d %d %d %d" % q for q in CUBE_F]
    return ("\n".join(lines) + "\n").encode()


class Load:
    def __init__(self, port, seconds):
        self.port, self.seconds = port, seconds
        self.lock = threading.Lock()
        self.t0 = time.time()
        self.stop = False
        self.hold = False          # the queue is long: no new work
        self.windows = []          # (start, end) where 503 is expected
        self.keys = {}             # Idempotency-Key -> job id
        self.ids = set()           # every job id answered 200/202
        self.kind = {}             # job id -> plain/frames/collisions/mesh
        self.specs = []            # (key, spec) accepted
        self.meshes = set()        # mesh ids answered 200/201
        self.diags = set()         # diagnosis ids answered 202/200
        self.status, self.lat = {}, []
        self.bad = []              # (t, method, path, status)
        self.broken = []           # outputs served in part
        self.errors = 0
        self.served = {"frames.tar": 0, "collisions.csv": 0}
        self.seq = 0
        self.next_new = self.next_mesh = self.next_diag = time.time()

    def _due(self, attr, per_s):
        now = time.time()
        if self.hold or now < getattr(self, attr):
            return False
        setattr(self, attr, max(getattr(self, attr) + 1.0 / per_s, now - 1))
        return True

    def op(self, rnd):
        """-> (method, path, body, headers, tag)."""
        x = rnd.random()
        with self.lock:
            if x < 0.22 and self._due("next_new", NEW_PER_S):
                self.seq += 1
                n = self.seq
                kinds = ["plain", "frames", "collisions"]
                if self.meshes:
                    kinds.append("mesh")
                kind = rnd.choice(kinds)
                spec = msd.emax(seed=20000 + n, time=dict(SHORT))
                if kind == "frames":
                    spec["output"] = FRAMES
                elif kind == "collisions":
                    spec["output"] = COLL
                elif kind == "mesh":
                    spec["chamber"] = {"shape": "mesh",
                                       "mesh": rnd.choice(sorted(
                                           self.meshes))}
                key = "soak-%d" % n
                return "POST", "/v1/jobs", spec, {"Idempotency-Key": key}, \
                    ("job", kind, key, spec)
            if x < 0.26 and self._due("next_mesh", MESH_PER_S):
                self.seq += 1
                return "POST", "/v1/meshes", cube_obj(self.seq), \
                    {"Content-Type": "model/obj"}, ("mesh",)
            if x < 0.27 and self._due("next_diag", 1.0 / DIAG_EVERY_S):
                self.seq += 1
                return "POST", "/v1/diagnoses", self.diagnosis(self.seq), \
                    None, ("diag",)
            posted = list(self.specs)
            done = [i for i, k in self.kind.items()
                    if k in ("frames", "collisions")]
            ids = list(self.ids)
        if x < 0.40 and posted:
            key, spec = rnd.choice(posted)
            h = {"Idempotency-Key": key} if rnd.random() < 0.5 else None
            return "POST", "/v1/jobs", spec, h, ("dup", key)
        if x < 0.50 and done:
            i = rnd.choice(done)
            if self.kind[i] == "frames":
                return "GET", "/v1/jobs/%d/frames.tar" % i, None, None, \
                    ("tar",)
            return "GET", "/v1/jobs/%d/collisions.csv" % i, None, None, \
                ("csv",)
        if x < 0.58:
            return "GET", "/v1/jobs?limit=%d&view=summary" % rnd.choice(
                (10, 50)), None, None, ()
        if x < 0.62:
            return "GET", rnd.choice(("/healthz", "/metrics",
                                      "/v1/diagnoses?limit=10")), None, \
                None, ()
        if x < 0.65 and ids:
            return "DELETE", "/v1/jobs/%d" % rnd.choice(ids), None, None, ()
        if ids:
            return "GET", "/v1/jobs/%d" % rnd.choice(ids), None, None, ()
        return "GET", "/healthz", None, None, ()

    @staticmethod
    def diagnosis(n):
        meas = [{"id": "soak-%d-%d" % (n, s),
                 "conditions": {"mill": "emax", "speed_rpm": s,
                                "media_diameter_mm": 10,
                                "filling_ratio": 0.3, "time": dict(SHORT)},
                 "observable": "power_w", "value": 0.02 * s, "sigma": 0.5}
                for s in (600 + n % 50, 900 + n % 50)]
        return {"experiment": {"name": "soak-%d" % n, "measurements": meas},
                "options": {"windows": dict(SHORT, warmup_rev=None,
                                            measure_media_s=None,
                                            measure_rev=None),
                            "friction_grid": [], "restitution_grid": [],
                            "replicates": {"baseline": 1}}}

    def check_output(self, tag, st, hdrs, raw, path):
        if st != 200:
            return
        ok = True
        if tag[0] == "tar":
            ok = len(raw) % 512 == 0 and len(raw) >= 1024 and \
                raw[-1024:] == b"\0" * 1024
            self.served["frames.tar"] += 1
        else:
            rows = raw.count(b"\n") - 1
            ok = str(rows) == hdrs.get("x-collision-kept")
            self.served["collisions.csv"] += 1
        if not ok:
            self.broken.append((path, len(raw), hdrs.get("x-collision-kept")))

    def record(self, method, path, st, hdrs, raw, tag, dt):
        body = None
        if raw and "json" in hdrs.get("content-type", ""):
            try:
                body = json.loads(raw)
            except ValueError:
                body = None
        with self.lock:
            self.status[st] = self.status.get(st, 0) + 1
            self.lat.append(dt)
            if st >= 500:
                self.bad.append((time.time(), method, path, st))
            if tag and tag[0] in ("tar", "csv"):
                self.check_output(tag, st, hdrs, raw, path)
                return
            if method != "POST" or st not in (200, 201, 202) or body is None:
                return
            if tag[0] == "mesh":
                self.meshes.add(body["id"])
            elif tag[0] == "diag":
                self.diags.add(body["id"])
            elif tag[0] in ("job", "dup"):
                self.ids.add(body["id"])
                key = tag[2] if tag[0] == "job" else None
                if tag[0] == "dup" and hdrs.get("idempotent-replayed"):
                    key = tag[1]
                if key is not None and \
                        self.keys.setdefault(key, body["id"]) != body["id"]:
                    self.bad.append((time.time(), "KEY", key, body["id"]))
                if tag[0] == "job" and st == 202:
                    self.specs.append((tag[2], tag[3]))
                    self.kind[body["id"]] = tag[1]

    def client(self, n):
        rnd = random.Random(n)
        conn = None
        while not self.stop and time.time() - self.t0 < self.seconds:
            method, path, body, hdrs, tag = self.op(rnd)
            h = dict(hdrs or {})
            if body is not None and not isinstance(body, bytes):
                body = json.dumps(body)
                h["Content-Type"] = "application/json"
            t = time.time()
            try:
                if conn is None:
                    conn = http.client.HTTPConnection("127.0.0.1", self.port,
                                                      timeout=60)
                conn.request(method, path, body=body, headers=h)
                r = conn.getresponse()
                raw = r.read()
                rh = {k.lower(): v for k, v in r.getheaders()}
                self.record(method, path, r.status, rh, raw, tag,
                            time.time() - t)
                if rh.get("connection", "").lower() == "close":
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


def hard_link_attempt(binary, d, port):
    """A second daemon on a hard link of the live database: refused."""
    link = d.db + ".link"
    os.link(d.db, link)
    try:
        other = msd.Daemon(binary, ["--listen", "127.0.0.1:%d" % msd.free_port()],
                           db=link)
        try:
            other.start(timeout=30)
            other.stop()
            return False, "a second daemon started on a hard link"
        except RuntimeError as e:
            ok = "exited with 1" in str(e)
            return ok, str(e)
    finally:
        os.unlink(link)


def schedule(seconds, kills, rnd):
    """Kill times, evenly spread with jitter, none in the full-disk
    window (FULL_S at the middle, plus 10 s each side)."""
    fill_at = seconds / 2.0
    times = []
    for k in range(kills):
        t = seconds * (k + 1) / (kills + 1) + rnd.uniform(-2, 2)
        if fill_at - 10 < t < fill_at + FULL_S + 10:
            t = fill_at - 12 if t < fill_at + FULL_S / 2 else \
                fill_at + FULL_S + 12
        times.append(t)
    return sorted(times), fill_at


def run(args, figures):
    checks = []

    def check(cond, what):
        checks.append((bool(cond), what))
        if not cond:
            print("FAIL:", what, flush=True)
        return cond

    rnd = random.Random(19)
    port = msd.free_port()
    d = msd.Daemon(args.millsimd, [])
    mnt = None
    if os.geteuid() == 0:
        mnt = os.path.join(d.tmp, "mnt")
        os.mkdir(mnt)
        r = subprocess.run(["mount", "-t", "tmpfs", "-o",
                            "size=%dm,mode=0700" % args.tmpfs_mb, "tmpfs",
                            mnt], capture_output=True, text=True)
        if r.returncode != 0:
            print("no tmpfs (%s): the full-disk fault is skipped"
                  % r.stderr.strip())
            mnt = None
        else:
            d.db = os.path.join(mnt, "soak.db")
    else:
        print("not root: the full-disk fault is skipped")
    d.args = ["--workers", "2", "--listen", "127.0.0.1:%d" % port,
              "--max-attempts", "100", "--retain-outputs", "0.0005"]
    try:
        d.start()
        load = Load(port, args.seconds)
        kills, fill_at = schedule(args.seconds, args.kills, rnd)
        threads = [threading.Thread(target=load.client, args=(i,))
                   for i in range(args.clients)]
        for t in threads:
            t.start()
        restarts, done_kills, full = [], 0, None
        linked = None
        while time.time() - load.t0 < args.seconds:
            now = time.time() - load.t0
            q = msd.metric(d, "millsim_queue_depth")
            load.hold = q is not None and q > MAX_QUEUED
            if done_kills < len(kills) and now >= kills[done_kills]:
                t = time.time()
                d.kill9()
                d.start(timeout=60)
                up = time.time()
                with load.lock:
                    load.windows.append((t - 1, up + 5))
                restarts.append(up - t)
                done_kills += 1
                print("%6.1f s: SIGKILL %d, restarted in %.2f s"
                      % (now, done_kills, up - t), flush=True)
                if done_kills == 2:
                    time.sleep(3)
                    linked = hard_link_attempt(args.millsimd, d, port)
                    print("%6.1f s: hard link: %s" % (
                        time.time() - load.t0, linked[1][:100]), flush=True)
            if mnt and full is None and now >= fill_at:
                filler = os.path.join(mnt, "filler")
                full = [time.time(), None]
                with load.lock:
                    load.windows.append((full[0], full[0] + FULL_S + 10))
                msd.fill_disk(filler)
                print("%6.1f s: disk full" % now, flush=True)
            if full and full[1] is None and time.time() - full[0] >= FULL_S:
                os.unlink(os.path.join(mnt, "filler"))
                full[1] = time.time()
                print("%6.1f s: disk freed" % (time.time() - load.t0),
                      flush=True)
            time.sleep(0.5)
        load.hold = True
        for t in threads:
            t.join(120)
        drain_t = time.time()
        while time.time() - drain_t < 900:
            q = msd.metric(d, "millsim_queue_depth")
            r = msd.metric(d, 'millsim_workers{status="busy"}')
            if q == 0 and r == 0:
                break
            time.sleep(1)
        drain_s = time.time() - drain_t
        rss = None
        try:
            with open("/proc/%d/status" % d.proc.pid) as fh:
                for line in fh:
                    if line.startswith("VmRSS:"):
                        rss = int(line.split()[1])
        except OSError:
            pass
        check(d.stop() == 0, "clean exit (SIGTERM) after the soak")
        verify(check, d.db, load, figures)
    finally:
        d.stop()
        if mnt:
            subprocess.run(["umount", "-l", mnt])
    n = sum(load.status.values())
    figures.update({
        "seconds": args.seconds, "clients": args.clients,
        "requests": n, "per_s": round(n / args.seconds, 1),
        "status": {str(k): v for k, v in sorted(load.status.items())},
        "connection_errors": load.errors,
        "p50_ms": round(msd.pct(load.lat, 50) * 1e3, 1),
        "p99_ms": round(msd.pct(load.lat, 99) * 1e3, 1),
        "kills": len(restarts),
        "restart_s_max": round(max(restarts or [0]), 2),
        "hard_link_refused": bool(linked and linked[0]),
        "disk_full": "skipped" if not mnt else (full is not None),
        "drain_s": round(drain_s, 1), "rss_end_kib": rss,
        "acknowledged": {"jobs": len(load.ids), "keys": len(load.keys),
                         "meshes": len(load.meshes),
                         "diagnoses": len(load.diags)},
        "outputs_served": load.served,
    })
    check(len(restarts) == args.kills, "%d kills and restarts (%d)"
          % (args.kills, len(restarts)))
    check(linked is None or linked[0], "the hard-linked daemon is refused: "
          "%s" % (linked and linked[1]))
    for t, method, path, st in load.bad:
        ok = method != "KEY" and st == 503 and any(
            a <= t <= b for a, b in load.windows)
        check(ok, "%s %s answered %s at %.1f s" % (method, path, st,
                                                   t - load.t0))
    check(not load.broken, "no output served in part: %s" % load.broken[:5])
    return checks


def verify(check, db, load, figures):
    con = sqlite3.connect(db)
    try:
        q = lambda sql, *a: con.execute(sql, a).fetchall()  # noqa: E731
        check(q("PRAGMA integrity_check")[0][0] == "ok", "integrity_check ok")
        rows = {i: (s, e, r) for i, s, e, r in q(
            "SELECT id, state, error, outputs_removed_at FROM jobs")}
        missing = sorted(i for i in load.ids if i not in rows)
        check(not missing, "every acknowledged job stored (%d; missing %s)"
              % (len(load.ids), missing[:10]))
        dups = q("SELECT count(*) FROM (SELECT spec_hash FROM jobs WHERE "
                 "state IN ('queued','running','done') GROUP BY spec_hash "
                 "HAVING count(*) > 1)")[0][0]
        check(dups == 0, "no two live jobs share a spec (%d)" % dups)
        states, disk_failed = {}, 0
        for i in load.ids:
            s, e, _ = rows.get(i, (None, None, None))
            states[s] = states.get(s, 0) + 1
            if s == "failed" and e and "disk" in e:
                disk_failed += 1
            elif s not in ("done", "cancelled"):
                check(False, "job %d ended %s: %s" % (i, s, e))
        figures["ended"] = states
        figures["failed_disk_full"] = disk_failed
        meshes = {m for (m,) in q("SELECT id FROM meshes")}
        check(load.meshes <= meshes, "every acknowledged mesh stored (%d; "
              "missing %d)" % (len(load.meshes), len(load.meshes - meshes)))
        check(q("SELECT count(*) FROM meshes WHERE bytes != length(data)")
              [0][0] == 0, "each mesh's bytes equal its data")
        diags = {g for (g,) in q("SELECT id FROM diagnoses")}
        check(load.diags <= diags, "every acknowledged diagnosis stored "
              "(%d)" % len(load.diags))
        for t in ("job_frames", "job_collisions", "job_collision_logs"):
            n = q("SELECT count(*) FROM %s x LEFT JOIN jobs j ON j.id = "
                  "x.job_id WHERE j.id IS NULL OR j.state IN ('cancelled', "
                  "'queued') OR j.outputs_removed_at IS NOT NULL" % t)[0][0]
            check(n == 0, "no %s row of a missing, cancelled, queued or "
                  "swept job (%d)" % (t, n))
        bad = q("SELECT l.job_id, l.kept, coalesce(sum(c.rows), 0), "
                "count(c.seq), coalesce(max(c.seq), -1) "
                "FROM job_collision_logs l JOIN jobs j ON j.id = l.job_id "
                "LEFT JOIN job_collisions c ON c.job_id = l.job_id "
                "WHERE j.state = 'done' GROUP BY l.job_id "
                "HAVING l.complete != 1 OR l.kept != coalesce(sum(c.rows), 0)"
                " OR count(c.seq) != coalesce(max(c.seq), -1) + 1")
        check(not bad, "every done job's collision log is whole: %s"
              % bad[:5])
        bad = q("SELECT f.job_id, count(*), max(idx) FROM job_frames f "
                "GROUP BY f.job_id HAVING count(*) != max(idx) + 1")
        check(not bad, "every job's frames are numbered 0..n-1: %s" % bad[:5])
        bad = q("SELECT j.id, j.state, j.frames_bytes, j.collisions_bytes, "
                "(SELECT coalesce(sum(length(media) + length(jar)), 0) "
                "FROM job_frames f WHERE f.job_id = j.id), "
                "(SELECT coalesce(sum(length(csv)), 0) FROM job_collisions c "
                "WHERE c.job_id = j.id) FROM jobs j "
                "WHERE j.state IN ('done', 'failed', 'cancelled')")
        bad = [b for b in bad if (b[2], b[3]) != (b[4], b[5])]
        check(not bad, "each ended job's output charge equals what it holds:"
              " %s" % bad[:5])
        figures["outputs_removed_by_retention"] = q(
            "SELECT count(*) FROM jobs WHERE outputs_removed_at IS NOT NULL"
        )[0][0]
        figures["stored_bytes"] = {
            "frames": q("SELECT coalesce(sum(length(media)+length(jar)),0) "
                        "FROM job_frames")[0][0],
            "collisions": q("SELECT coalesce(sum(length(csv)), 0) FROM "
                            "job_collisions")[0][0],
            "meshes": q("SELECT coalesce(sum(bytes), 0) FROM meshes")[0][0]}
    finally:
        con.close()


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("millsimd")
    ap.add_argument("--seconds", type=float, default=600)
    ap.add_argument("--kills", type=int, default=10)
    ap.add_argument("--clients", type=int, default=4)
    ap.add_argument("--tmpfs-mb", type=int, default=256)
    ap.add_argument("--out")
    args = ap.parse_args()
    figures = {}
    checks = run(args, figures)
    failed = [w for ok, w in checks if not ok]
    figures["checks"] = len(checks)
    figures["failed"] = len(failed)
    print(json.dumps(figures, indent=1))
    if args.out:
        with open(args.out, "w") as fh:
            json.dump(figures, fh, indent=1)
    print("%d checks, %d failed" % (len(checks), len(failed)))
    if not failed:
        for t in msd.TMPDIRS:
            subprocess.run(["rm", "-rf", t])
    else:
        print("daemon logs and database kept in", " ".join(msd.TMPDIRS))
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
