"""Online backup and restore (issue 19), against a live daemon.

usage: test_backup.py MILLSIMD

1. Under write load (a thread posting jobs as fast as they are accepted),
   three POST /v1/admin/backup and two `millsimd backup --db DB DEST` runs
   each give a file that opens, passes PRAGMA integrity_check, is not in
   WAL mode (a plain file, nothing beside it), and holds every job that
   was acknowledged (202) before the backup was asked for.
2. The refusals: without the bearer token 401; a daemon without
   --token-file 403; one without --backup-dir 409; the command on an
   existing DEST exits 1 and leaves it as it was; with no DEST, 2.
3. Restore (docs/service.md#backup-and-restore): the daemon stopped, the
   last backup copied over the database (its -wal and -shm removed), a
   daemon started on it serves every job in the backup, and runs on.
"""
import os
import shutil
import sqlite3
import subprocess
import sys
import threading
import time

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import msd  # noqa: E402

SECRET = "backup-token-0123456789"
AUTH = {"Authorization": "Bearer " + SECRET}


class Poster(threading.Thread):
    """Posts jobs until stopped; acked = [(id, monotonic time of the 202)]."""

    def __init__(self, d):
        super().__init__(daemon=True)
        self.d, self.stop, self.acked, self.errors = d, False, [], []

    def run(self):
        seed = 1000
        while not self.stop:
            seed += 1
            try:
                st, _, j = self.d.request("POST", "/v1/jobs",
                                          msd.emax(seed=seed), headers=AUTH)
            except OSError as e:
                self.errors.append(repr(e))
                continue
            if st == 202:
                self.acked.append((j["id"], time.monotonic()))
            elif st != 429:
                self.errors.append(st)


def check_backup(f, path, before, what):
    """before: ids acknowledged before the backup was asked for."""
    f.check(os.path.exists(path), "%s: %s exists" % (what, path))
    f.check(not os.path.exists(path + "-wal"), "%s: no -wal beside it" % what)
    con = sqlite3.connect("file:%s?mode=ro" % path, uri=True)
    try:
        ok = con.execute("PRAGMA integrity_check").fetchone()[0]
        mode = con.execute("PRAGMA journal_mode").fetchone()[0]
        ids = {r[0] for r in con.execute("SELECT id FROM jobs")}
    finally:
        con.close()
    f.check(ok == "ok", "%s: integrity_check %s" % (what, ok))
    f.check(mode == "delete", "%s: journal_mode %s" % (what, mode))
    missing = sorted(set(before) - ids)
    f.check(not missing and len(before) > 0,
            "%s: all %d jobs acknowledged before it are in it (missing %s)"
            % (what, len(before), missing[:10]))
    return ids


def run(f, binary):
    tmp = msd.Daemon(binary).tmp
    tok = os.path.join(tmp, "token")
    with open(tok, "w") as fh:
        fh.write(SECRET + "\n")
    os.chmod(tok, 0o600)
    bdir = os.path.join(tmp, "backups")
    os.mkdir(bdir)
    d = msd.Daemon(binary, ["--workers", "1", "--token-file", tok,
                            "--backup-dir", bdir, "--max-queue", "100000"],
                   tmp=tmp).start()
    last, last_ids = None, set()
    try:
        st, _, p = d.request("POST", "/v1/admin/backup")
        f.check(st == 401, "backup without the token: 401 (%s)" % st)
        poster = Poster(d)
        poster.start()
        time.sleep(0.5)
        for i in range(5):
            t0 = time.monotonic()
            before = [j for j, t in poster.acked if t < t0]
            if i % 2 == 0:
                st, _, b = d.request("POST", "/v1/admin/backup",
                                     headers=AUTH)
                ok = f.check(st == 201 and b.get("bytes", 0) > 0 and
                             os.path.dirname(b.get("path", "")) == bdir,
                             "POST /v1/admin/backup: 201 in --backup-dir "
                             "(%s %s)" % (st, b))
                path = b["path"] if ok else None
                what = "POST backup %d" % i
            else:
                path = os.path.join(tmp, "cli-%d.db" % i)
                p = subprocess.run([binary, "backup", "--db", d.db, path],
                                   capture_output=True, timeout=120)
                f.check(p.returncode == 0 and b"backed up" in p.stdout,
                        "millsimd backup: exit 0 (%s %s)" %
                        (p.returncode, p.stderr[-200:]))
                what = "millsimd backup %d" % i
            print("%s: %.2f s, %d jobs acknowledged before" %
                  (what, time.monotonic() - t0, len(before)))
            if path:
                last_ids = check_backup(f, path, before, what)
                last = path
            time.sleep(0.3)
        poster.stop = True
        poster.join()
        f.check(not poster.errors, "no failed posts: %s" % poster.errors[:5])
        f.check(len(poster.acked) > 20, "%d jobs posted during the backups" %
                len(poster.acked))
        # the command never replaces a file
        keep = os.path.join(tmp, "keep.db")
        with open(keep, "wb") as fh:
            fh.write(b"not mine")
        p = subprocess.run([binary, "backup", "--db", d.db, keep],
                           capture_output=True, timeout=60)
        f.check(p.returncode == 1 and b"exists" in p.stderr and
                open(keep, "rb").read() == b"not mine",
                "an existing DEST: exit 1, untouched (%s %s)" %
                (p.returncode, p.stderr[-200:]))
        p = subprocess.run([binary, "backup"], capture_output=True,
                           timeout=60)
        f.check(p.returncode == 2, "no DEST: exit 2 (%s)" % p.returncode)
        f.check(d.stop() == 0, "clean exit")
    finally:
        d.stop()
    e = msd.Daemon(binary, ["--workers", "1", "--token-file", tok]).start()
    try:
        st, _, p = e.request("POST", "/v1/admin/backup", headers=AUTH)
        f.check(st == 409 and p.get("type") == "/problems/conflict",
                "no --backup-dir: 409 (%s %s)" % (st, p))
    finally:
        e.stop()
    g = msd.Daemon(binary, ["--workers", "1", "--backup-dir", bdir]).start()
    try:
        st, _, p = g.request("POST", "/v1/admin/backup")
        f.check(st == 403 and p.get("field") == "Authorization",
                "no --token-file: 403 naming Authorization (%s %s)" % (st, p))
    finally:
        g.stop()
    # Restore: the daemon is stopped; the backup becomes the database.
    if last is None:
        f.check(False, "no backup to restore")
        return
    for side in ("", "-wal", "-shm"):
        if os.path.exists(d.db + side):
            os.unlink(d.db + side)
    shutil.copyfile(last, d.db)
    os.chmod(d.db, 0o600)
    r = msd.Daemon(binary, ["--workers", "1", "--token-file", tok],
                   db=d.db, tmp=tmp).start()
    try:
        bad = []
        for i in sorted(last_ids):
            st, _, j = r.request("GET", "/v1/jobs/%d" % i)
            if st != 200:
                bad.append((i, st))
        f.check(not bad and last_ids,
                "restored: all %d jobs of the backup served (%s)" %
                (len(last_ids), bad[:5]))
        st, _, j = r.request("POST", "/v1/jobs", msd.emax(seed=5),
                             headers=AUTH)
        f.check(st == 202, "restored daemon accepts jobs (%s)" % st)
        if st == 202:
            f.check(j["id"] > max(last_ids), "new ids after the restored ones")
        # The poster leaves hundreds of jobs queued in the backup, and one
        # worker runs them in id order: the restored daemon runs them if
        # the first of them ends done (waiting for the new job would wait
        # for all of them, minutes under a sanitizer).
        con = sqlite3.connect("file:%s?mode=ro" % last, uri=True)
        try:
            row = con.execute("SELECT min(id) FROM jobs WHERE state IN "
                              "('queued', 'running')").fetchone()
        finally:
            con.close()
        first = row[0] if row and row[0] is not None else j.get("id")
        done = r.wait_job(first, timeout=300)
        f.check(done["state"] == "done",
                "and runs them: job %s of the backup ends done" % first)
        f.check(r.stop() == 0, "restored daemon: clean exit")
    finally:
        r.stop()


if __name__ == "__main__":
    msd.main(run, sys.argv)
