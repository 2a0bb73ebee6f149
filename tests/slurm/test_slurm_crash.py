"""The Slurm executor killed and restarted: nothing lost, nothing run twice.

usage: test_slurm_crash.py MILLSIMD MILLSIM

1. SIGKILL while Slurm jobs run: six jobs (two run at a time on the
   2-CPU node) are submitted; the daemon is killed while the first two
   run; the test waits until those two have finished (their results wait
   in the spool, the daemon is down) and restarts it. Every job ends done
   with attempts 1, is logged job_done once, the restarted daemon calls
   sbatch zero times, and Slurm holds exactly one task per job (no second
   submission). The spool is empty afterwards.
2. The window between sbatch and storing its answer: with slurmctld
   stopped the daemon claims a job and writes its spec, and sbatch cannot
   reach the controller; the daemon is killed there. The test then does
   what an sbatch finishing after the daemon's death would have done —
   twice, as the worst case: two Slurm jobs of the same attempt, with the
   daemon's --job-name and arguments. One claims the attempt and runs it,
   the other finds it claimed and does nothing. The restarted daemon finds
   the submission by its name instead of submitting again (sbatch calls:
   0), follows the Slurm job that really ran it, and imports its result:
   done, attempts 1.
"""
import os
import signal
import sys
import time

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import slurmtest  # noqa: E402
import msd  # noqa: E402

MID = {"settle_s": 0.01, "warmup_s": 0.01, "measure_s": 0.4}


def kill_while_running(f, cluster, millsimd, millsim):
    d = slurmtest.slurm_daemon(millsimd, millsim).start()
    ids = [slurmtest.post_job(f, d, msd.emax(speed_rpm=600 + 50 * k,
                                             time=dict(MID)))
           for k in range(6)]
    jobs = [slurmtest.wait_field(d, i, lambda j: j["slurm_job_id"],
                                 what="submitted") for i in ids]
    first = [j["slurm_job_id"] for j in jobs[:2]]
    for s in first:
        cluster.wait_task(s, ("RUNNING", "COMPLETING", "COMPLETED"))
    d.kill9()
    for s in first:  # these finish while the daemon is down
        cluster.wait_task(s, ("COMPLETED",), timeout=60)
    states = [cluster.task(j["slurm_job_id"])["T"] for j in jobs]
    f.check(any(s != "COMPLETED" for s in states),
            "some jobs still pending or running at the restart: %s" % states)
    d.start()
    done = [d.wait_job(i, timeout=120) for i in ids]
    for j in done:
        f.check(j["state"] == "done" and j["attempts"] == 1,
                "job %d done once: %s, attempts %d" %
                (j["id"], j["state"], j["attempts"]))
        # job_done is logged after the commit (by design): wait for it
        msd.eventually(
            lambda: slurmtest.count_events(d, "job_done", j["id"]) >= 1, 10)
        f.check(slurmtest.count_events(d, "job_done", j["id"]) == 1,
                "job %d logged job_done once" % j["id"])
    f.check(slurmtest.metric(d, "millsim_slurm_sbatch_total") == 0,
            "the restarted daemon submitted nothing")
    f.check(msd.eventually(lambda: slurmtest.metric(
        d, "millsim_slurm_jobs_imported_total") == 6, 10),
            "the restarted daemon imported all six")
    inst = slurmtest.instance(d.db)
    mine = [t for t in cluster.squeue() if t["j"].startswith("ms-%s-" % inst)]
    f.check(len(mine) == 6 and
            sorted(t["i"] for t in mine) ==
            sorted(j["slurm_job_id"] for j in done),
            "one Slurm task per job, the ones recorded: %s" %
            [t["i"] for t in mine])
    left = sorted(os.listdir(os.path.join(d.spool, inst)))
    f.check(left == ["millsim-task.sh"], "spool empty: %s" % left)
    d.stop()


def sbatch_as_the_daemon(cluster, d, inst, millsim):
    """The sbatch call the daemon makes for batch 1 of one job."""
    bdir = os.path.join(d.spool, inst, "b1")
    out = cluster.run(
        "sbatch", "--parsable", "--job-name=ms-%s-b1" % inst, "--array=0",
        "--no-requeue", "--export=NONE", "--chdir=" + bdir,
        "--output=%s/t%%a.log" % bdir, "--open-mode=append",
        "--cpus-per-task=1", os.path.join(d.spool, inst, "millsim-task.sh"),
        millsim, bdir, "1")
    return out.strip().split(";")[0]


def unrecorded_submission(f, cluster, millsimd, millsim):
    cluster.ctl_stop()
    d = slurmtest.slurm_daemon(millsimd, millsim).start()
    jid = slurmtest.post_job(f, d, msd.emax(speed_rpm=777, time=dict(MID)))
    inst = slurmtest.instance(d.db)
    spec = os.path.join(d.spool, inst, "b1", "t0", "spec.json")
    deadline = time.time() + 30
    while time.time() < deadline and not os.path.exists(spec):
        time.sleep(0.05)
    j = slurmtest.wait_field(d, jid, lambda j: j["state"] == "running",
                             what="claimed")
    f.check(os.path.exists(spec) and j["slurm_job_id"] is None,
            "claimed, spec written, no Slurm id stored")
    st, _, hz = d.request("GET", "/healthz")
    deadline = time.time() + 30
    while time.time() < deadline and hz["status"] == "ok":
        time.sleep(0.2)
        st, _, hz = d.request("GET", "/healthz")
    f.check(hz["status"] == "degraded" and
            not hz["executor"]["reachable"], "healthz degraded: %s" % hz)
    d.proc.send_signal(signal.SIGKILL)
    d.proc.wait()
    d.proc = None
    d.log.close()
    cluster.ctl_start()
    a = sbatch_as_the_daemon(cluster, d, inst, millsim)
    b = sbatch_as_the_daemon(cluster, d, inst, millsim)
    for s in (a, b):
        cluster.wait_task(s + "_0", ("COMPLETED",), timeout=60)
    claim = os.readlink(os.path.join(d.spool, inst, "b1", "t0", "claim"))
    f.check(claim in (a + "_0", b + "_0"), "one of them claimed it: %s" %
            claim)
    with open(os.path.join(d.spool, inst, "b1", "t0.log")) as fh:
        log = fh.read()
    f.check(log.count("does nothing") == 1,
            "the other one did nothing: %r" % log[-300:])
    d.start()
    j = d.wait_job(jid, timeout=60)
    f.check(j["state"] == "done" and j["attempts"] == 1,
            "imported: %s, attempts %d, error %s" %
            (j["state"], j["attempts"], j["error"]))
    f.check(j["slurm_job_id"] == claim,
            "follows the Slurm job that ran it: %s" % j["slurm_job_id"])
    f.check(slurmtest.metric(d, "millsim_slurm_sbatch_total") == 0,
            "found by its name: no sbatch")
    msd.eventually(lambda: slurmtest.count_events(d, "slurm_reattached"), 10)
    f.check(slurmtest.count_events(d, "slurm_reattached") == 1,
            "logged slurm_reattached")
    d.stop()


def run(f, cluster, millsimd, millsim):
    t0 = time.time()
    kill_while_running(f, cluster, millsimd, millsim)
    print("kill -9 while running: %.1f s" % (time.time() - t0), flush=True)
    t0 = time.time()
    unrecorded_submission(f, cluster, millsimd, millsim)
    print("unrecorded submission: %.1f s" % (time.time() - t0), flush=True)


if __name__ == "__main__":
    slurmtest.main(run, sys.argv)
