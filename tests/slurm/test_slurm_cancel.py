"""Cancelling Slurm jobs: from outside and through the API (issue 13).

usage: test_slurm_cancel.py MILLSIMD MILLSIM

1. scancel from outside: an administrator cancels the Slurm job of a
   running job; the job ends failed, its error names the cancel and the
   Slurm job, and it is not requeued (attempts 1).
2. DELETE /v1/jobs/{id} of a running job answers 202 and calls scancel:
   Slurm shows its task CANCELLED and the job ends cancelled (not failed),
   counted once in millsim_jobs_completed_total{result="cancelled"} (the
   jobs the executor ended).
3. DELETE of a queued job while the only slot is taken (max in flight 1)
   cancels it at once (200): it never reaches Slurm.
"""
import os
import sys

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import slurmtest  # noqa: E402
import msd  # noqa: E402

LONG = {"settle_s": 0.01, "warmup_s": 0.01, "measure_s": 3.0}


def running(cluster, d, jid):
    j = slurmtest.wait_field(d, jid, lambda j: j["slurm_job_id"],
                             what="submitted")
    cluster.wait_task(j["slurm_job_id"], ("RUNNING",))
    return j["slurm_job_id"]


def run(f, cluster, millsimd, millsim):
    d = slurmtest.slurm_daemon(millsimd, millsim,
                               ["--slurm-max-inflight", "1"]).start()
    try:
        a = slurmtest.post_job(f, d, msd.emax(speed_rpm=700, time=dict(LONG)))
        sa = running(cluster, d, a)
        cluster.run("scancel", sa)
        j = d.wait_job(a, timeout=60)
        f.check(j["state"] == "failed" and "cancelled in Slurm" in
                (j["error"] or "") and sa in j["error"],
                "scancel from outside: failed with the reason: %s %s" %
                (j["state"], j["error"]))
        f.check(j["attempts"] == 1, "not requeued: attempts %d" %
                j["attempts"])

        b = slurmtest.post_job(f, d, msd.emax(speed_rpm=710, time=dict(LONG)))
        sb = running(cluster, d, b)
        c = slurmtest.post_job(f, d, msd.emax(speed_rpm=720, time=dict(LONG)))
        st, _, jc = d.request("GET", "/v1/jobs/%d" % c)
        f.check(jc["state"] == "queued", "the third waits for the slot: %s"
                % jc["state"])
        st, _, jc = d.request("DELETE", "/v1/jobs/%d" % c)
        f.check(st == 200 and jc["state"] == "cancelled" and
                jc["slurm_job_id"] is None,
                "DELETE of a queued job: 200 cancelled, never on Slurm")
        st, _, jb = d.request("DELETE", "/v1/jobs/%d" % b)
        f.check(st == 202 and jb["cancel_requested"],
                "DELETE of a running job: 202 (got %d)" % st)
        t = cluster.wait_task(sb, ("CANCELLED",), timeout=30)
        f.check(t["T"] == "CANCELLED", "DELETE called scancel: %s" % t)
        j = d.wait_job(b, timeout=60)
        f.check(j["state"] == "cancelled" and j["error"] is None,
                "cancelled, not failed: %s %s" % (j["state"], j["error"]))
        f.check(msd.eventually(lambda: slurmtest.metric(
            d, 'millsim_jobs_completed_total{result="cancelled"}') == 1, 10),
            "the executor counted its one cancellation once")
    finally:
        d.stop()


if __name__ == "__main__":
    slurmtest.main(run, sys.argv)
