"""A full database disk under the Slurm executor (issue 10, defect 2).

usage: test_slurm_diskfull.py MILLSIMD MILLSIM

The database lives on a small tmpfs the test mounts itself; the spool
does not. While a job runs on Slurm the test fills the tmpfs to the last
byte. The job finishes on the node and its result waits in the spool, but
the import (result and state done in one transaction) fails: the job stays
running, job_done is not logged, nothing is counted done, the failure is
logged and counted as a retry, and the result file stays where it is. Once
space is freed the import is retried (with backoff) and succeeds: done
with the result, job_done once, the spool cleaned.
"""
import os
import subprocess
import sys

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, os.path.join(os.path.dirname(
    os.path.dirname(os.path.abspath(__file__))), "server"))
import slurmtest  # noqa: E402
import msd  # noqa: E402


def run(f, cluster, millsimd, millsim):
    d = slurmtest.slurm_daemon(millsimd, millsim)
    mnt = os.path.join(d.tmp, "mnt")
    os.mkdir(mnt)
    r = subprocess.run(["mount", "-t", "tmpfs", "-o", "size=4m,mode=0700",
                        "tmpfs", mnt], capture_output=True, text=True)
    if not f.check(r.returncode == 0, "mount a tmpfs: %s" % r.stderr):
        return
    try:
        d.db = os.path.join(mnt, "test.db")
        d.start()
        try:
            full_disk(f, cluster, d, os.path.join(mnt, "filler"))
        finally:
            d.stop()
    finally:
        subprocess.run(["umount", "-l", mnt])


def full_disk(f, cluster, d, filler):
    spec = msd.emax(time={"settle_s": 0.01, "warmup_s": 0.01,
                          "measure_s": 0.6})
    jid = slurmtest.post_job(f, d, spec)
    j = slurmtest.wait_field(d, jid, lambda j: j["slurm_job_id"],
                             what="submitted")
    task = j["slurm_job_id"]
    cluster.wait_task(task, ("RUNNING",))
    msd.fill_disk(filler)
    cluster.wait_task(task, ("COMPLETED",), timeout=60)
    inst = slurmtest.instance(d.db)
    batch = [b for b in os.listdir(os.path.join(d.spool, inst))
             if b.startswith("b")]
    result = os.path.join(d.spool, inst, batch[0], "t0", "result.json")
    f.check(msd.eventually(
        lambda: slurmtest.count_events(d, "job_store") >= 1, 30),
        "the failed import is logged")
    st, _, j = d.request("GET", "/v1/jobs/%d" % jid)
    f.check(j["state"] == "running" and j["result"] is None,
            "the job stays running: %s" % j["state"])
    f.check(os.path.exists(result), "its result waits in the spool")
    f.check(slurmtest.count_events(d, "job_done") == 0, "no job_done")
    f.check(slurmtest.metric(d, 'millsim_jobs_completed_total'
                                '{result="done"}') == 0, "not counted done")
    f.check(msd.eventually(
        lambda: (slurmtest.metric(d, "millsim_job_store_retries_total") or 0)
        >= 1, 10), "the retry is counted")
    os.unlink(filler)
    j = d.wait_job(jid, timeout=90)
    f.check(j["state"] == "done" and j["result"] is not None and
            j["attempts"] == 1, "imported once space is back: %s" %
            j["state"])
    # The daemon logs job_done and cleans the spool after the commit that
    # made the job done (by design), so both are waited for.
    msd.eventually(lambda: slurmtest.count_events(d, "job_done") >= 1, 10)
    f.check(slurmtest.count_events(d, "job_done") == 1, "job_done once")
    f.check(msd.eventually(lambda: not os.path.exists(result), 10),
            "the spool is cleaned")


if __name__ == "__main__":
    slurmtest.main(run, sys.argv)
