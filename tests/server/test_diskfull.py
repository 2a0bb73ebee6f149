"""A job's result that cannot be written is never reported done (issue 10,
defect 2), against a live daemon with the local executor.

usage: test_diskfull.py MILLSIMD

The database lives on a small tmpfs that the test mounts (and unmounts)
itself. While a job runs, the test fills the filesystem to the last byte,
so the worker's write of the result fails (SQLITE_FULL; the store reports
it as an I/O error today). Then:
  - the job stays running (GET works: reads need no space), job_done is
    not logged and millsim_jobs_completed_total{result="done"} stays 0,
    while the failed write is logged (job_store) and counted in
    millsim_job_store_retries_total;
  - once space is freed, the worker's retry (with backoff) records the
    result: the job is done with its result, job_done is logged once and
    counted once.
Needs root (mount); elsewhere it prints SKIP and exits 77.
"""
import os
import subprocess
import sys
import time

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import msd  # noqa: E402

SKIP = 77


def log_lines(d, event):
    with open(os.path.join(d.tmp, "daemon.log"), "rb") as f:
        text = f.read().decode("utf-8", "replace")
    return [ln for ln in text.splitlines()
            if len(ln.split()) > 2 and ln.split()[2] == event]


def run(f, binary):
    d = msd.Daemon(binary, [])
    mnt = os.path.join(d.tmp, "mnt")
    os.mkdir(mnt)
    r = subprocess.run(["mount", "-t", "tmpfs", "-o", "size=4m,mode=0700",
                        "tmpfs", mnt], capture_output=True, text=True)
    if not f.check(r.returncode == 0, "mount a tmpfs as root: %s" % r.stderr):
        return
    try:
        d.db = os.path.join(mnt, "test.db")
        d.args = ["--workers", "1", "--log-level", "info"]
        d.start()
        try:
            full_disk(f, d, os.path.join(mnt, "filler"))
        finally:
            d.stop()
    finally:
        subprocess.run(["umount", "-l", mnt])


def full_disk(f, d, filler):
    spec = msd.emax(time={"settle_s": 0.01, "warmup_s": 0.01,
                          "measure_s": 0.6})
    st, _, job = d.request("POST", "/v1/jobs", spec)
    f.check(st == 202, "POST: 202")
    jid = job["id"]
    d.wait_job(jid, states=("running",), timeout=30)
    msd.fill_disk(filler)
    f.check(msd.eventually(lambda: log_lines(d, "job_store"), 60),
            "the failed write of the result is logged")
    st, _, job = d.request("GET", "/v1/jobs/%d" % jid)
    f.check(st == 200 and job["state"] == "running" and job["result"] is None,
            "the job stays running while its result cannot be written: "
            "%d %s" % (st, job.get("state")))
    # a few retries fail meanwhile, each counted
    f.check(msd.eventually(
        lambda: (msd.metric(d, "millsim_job_store_retries_total") or 0) >= 2, 30),
        "the retries are counted")
    f.check(not log_lines(d, "job_done"), "no job_done while the disk is full")
    f.check(msd.metric(d, 'millsim_jobs_completed_total{result="done"}') == 0,
            "not counted done")
    os.unlink(filler)
    job = d.wait_job(jid, timeout=60)
    f.check(job["state"] == "done" and job["result"] is not None,
            "done with its result once space is back: %s" % job["state"])
    # job_done is logged and counted after the commit that made the job
    # done (by design): wait for them, then count exactly.
    msd.eventually(lambda: log_lines(d, "job_done"), 10)
    f.check(len(log_lines(d, "job_done")) == 1, "job_done logged once")
    f.check(msd.eventually(lambda: msd.metric(
        d, 'millsim_jobs_completed_total{result="done"}') == 1, 10),
        "counted done once")


if __name__ == "__main__":
    if os.geteuid() != 0:
        print("SKIP: mounting a tmpfs needs root")
        sys.exit(SKIP)
    msd.main(run, sys.argv)
