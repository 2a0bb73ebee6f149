"""New writes while the disk is full (issue 10, defect 3), against a live daemon whose database
lives on a small tmpfs that this test mounts, fills while the daemon runs,
frees and unmounts.

usage: test_diskfull_writes.py MILLSIMD

Needs root (mount -t tmpfs); without it the test says so and exits 77,
which CTest reports as skipped (CI runs as root, so CI never skips it).

1. Jobs are accepted and run while there is room.
2. A job is running when the disk fills. New jobs are posted until the
   store reports the full disk: those answers are 503 with the problem
   type disk-full and a Retry-After, never 500; every 202 before it is a
   stored job. /healthz answers 503 "disk_full", /metrics shows
   millsim_db_disk_full 1 and counts the refusals; reads still answer.
3. The running job's final write meets the full disk: the worker must not
   claim success — no job_done line, no done in the metrics, the job is
   not done without its result (what happens to it next is the workers'
   retry policy, not checked here).
4. Space is freed: /healthz is ok again within seconds (its probe write),
   the next job is accepted and runs, and every acknowledged job is in
   the database, which passes PRAGMA integrity_check.
"""
import os
import sqlite3
import subprocess
import sys
import tempfile
import time

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import msd  # noqa: E402

SANITIZED = bool(os.environ.get("MS_SANITIZED"))
LONG = {"settle_s": 0.01, "warmup_s": 0.01,
        "measure_s": 0.5 if SANITIZED else 1.5}
SIZE = "4m"


def run_full(f, binary, mnt):
    tmp = tempfile.mkdtemp(prefix="millsimd-test-")
    msd.TMPDIRS.append(tmp)
    d = msd.Daemon(binary, ["--workers", "1", "--log-level", "info"],
                   db=os.path.join(mnt, "full.db"), tmp=tmp).start()
    filler = os.path.join(mnt, "filler")
    accepted = []
    try:
        # 1. Room: jobs run.
        for seed in (1, 2):
            st, _, j = d.request("POST", "/v1/jobs", msd.emax(seed=seed))
            f.check(st == 202, "job accepted while there is room: %s" % st)
            accepted.append(j["id"])
            f.check(d.wait_job(j["id"])["state"] == "done", "it runs")
        # 2. A long job runs; the disk fills under it.
        st, _, long_job = d.request("POST", "/v1/jobs", msd.emax(time=LONG))
        accepted.append(long_job["id"])
        deadline = time.time() + 60
        while time.time() < deadline:
            if d.request("GET", "/v1/jobs/%d" % long_job["id"])[2][
                    "state"] == "running":
                break
            time.sleep(0.01)
        st, _, m0 = d.request("GET", "/metrics")
        done_before = msd.sample(m0, 'millsim_jobs_completed_total{result="done"}')
        print("filled %d bytes" % msd.fill_disk(filler))
        full = None
        statuses = {}
        for seed in range(100, 400):
            st, h, j = d.request("POST", "/v1/jobs", msd.emax(seed=seed))
            statuses[st] = statuses.get(st, 0) + 1
            if st == 202:
                accepted.append(j["id"])
                continue
            full = (st, h, j)
            break
        print("answers while filling:", statuses)
        f.check(full is not None, "the full disk was met within 300 jobs")
        if full is None:
            return
        st, h, j = full
        f.check(st == 503 and j.get("type") == "/problems/disk-full" and
                j.get("field") == "" and "retry-after" in h,
                "full disk: 503 disk-full with Retry-After (%s %s %s)" %
                (st, j.get("type"), h.get("retry-after")))
        f.check(500 not in statuses, "no 500 on a full disk")
        st, h, hz = d.request("GET", "/healthz")
        f.check(st == 503 and hz.get("status") == "disk_full" and
                hz.get("disk") == "full" and "retry-after" in h,
                "/healthz: 503 disk_full (%s %s)" % (st, hz))
        st, _, m = d.request("GET", "/metrics")
        f.check(msd.sample(m, "millsim_db_disk_full") == 1,
                "/metrics: millsim_db_disk_full 1")
        f.check((msd.sample(m, "millsim_db_disk_full_errors_total") or 0) >= 1 and
                (msd.sample(m, 'millsim_http_rejected_total{reason="disk_full"}')
                 or 0) >= 1, "/metrics counts the full disk")
        st, _, j1 = d.request("GET", "/v1/jobs/%d" % accepted[0])
        f.check(st == 200 and j1["state"] == "done", "reads still answer")
        # 3. The long job's final write meets the full disk.
        log = os.path.join(tmp, "daemon.log")
        tag = "job_id=%d " % long_job["id"]
        deadline = time.time() + 300
        ended = False
        while time.time() < deadline and not ended:
            with open(log, errors="replace") as fh:
                for line in fh:
                    if tag in line and ("job_store" in line or
                                        "job_done" in line):
                        ended = True
            time.sleep(0.05)
        f.check(ended, "the long job's compute ended")
        with open(log, errors="replace") as fh:
            text = fh.read()
        lines = [ln for ln in text.splitlines() if tag in ln]
        f.check(any("job_store" in ln and "disk is full" in ln
                    for ln in lines),
                "its final write failed on the full disk: %s" % lines[-3:])
        f.check(not any("job_done" in ln for ln in lines),
                "no job_done for a result that was not stored")
        st, _, m = d.request("GET", "/metrics")
        f.check(msd.sample(m, 'millsim_jobs_completed_total{result="done"}') ==
                done_before, "no done counted for it")
        st, _, lj = d.request("GET", "/v1/jobs/%d" % long_job["id"])
        f.check(lj["state"] != "done" or lj["result"] is not None,
                "never done without its result (%s)" % lj["state"])
        # 4. Space comes back.
        os.unlink(filler)
        deadline = time.time() + 10
        while time.time() < deadline:
            st, _, hz = d.request("GET", "/healthz")
            if st == 200:
                break
            time.sleep(0.2)
        f.check(st == 200 and hz.get("disk") == "ok",
                "/healthz ok again once space is freed (%s %s)" % (st, hz))
        st, _, j = d.request("POST", "/v1/jobs", msd.emax(seed=999))
        f.check(st == 202, "a job is accepted again: %s" % st)
        if st == 202:
            accepted.append(j["id"])
            f.check(d.wait_job(j["id"])["state"] == "done", "and runs")
        f.check(msd.eventually(lambda: msd.sample(
            d.request("GET", "/metrics")[2], "millsim_db_disk_full") == 0, 10),
                "/metrics: millsim_db_disk_full 0")
        d.stop()
        con = sqlite3.connect(d.db)
        try:
            ids = {r[0] for r in con.execute("SELECT id FROM jobs")}
            f.check(con.execute("PRAGMA integrity_check").fetchone()[0] ==
                    "ok", "integrity_check ok")
        finally:
            con.close()
        missing = [i for i in accepted if i not in ids]
        f.check(not missing, "every acknowledged job is stored (%d jobs, "
                "missing %s)" % (len(accepted), missing))
    finally:
        d.stop()
        if os.path.exists(filler):
            os.unlink(filler)


def run(f, binary):
    mnt = tempfile.mkdtemp(prefix="millsimd-tmpfs-")
    msd.TMPDIRS.append(mnt)
    subprocess.run(["mount", "-t", "tmpfs", "-o", "size=%s,mode=0700" % SIZE,
                    "tmpfs", mnt], check=True)
    try:
        run_full(f, binary, mnt)
    finally:
        subprocess.run(["umount", mnt], check=False)


if __name__ == "__main__":
    if os.geteuid() != 0:
        print("SKIPPED: test_diskfull needs root to mount a tmpfs "
              "(CI runs as root)")
        sys.exit(77)
    msd.main(run, sys.argv)
