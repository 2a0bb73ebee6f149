#!/usr/bin/env python3
"""slurm_bench.py — overhead and dispatch rate of millsimd's Slurm executor
(issue 13), on a private single-node cluster (tests/slurm/cluster.sh).

usage: bench/slurm_bench.py [BUILD_DIR] [N_SEQ] [N_BATCH]
  BUILD_DIR  default ./build (uses server/millsimd and cli/millsim)
  N_SEQ      jobs run one after the other for the overhead (default 10)
  N_BATCH    jobs of the dispatch figures (default 200)
Needs root (the cluster's slurmd) and Debian's slurm-wlm and munge.
Environment: POLL (--slurm-poll, default 0.2 and the default 5); PARTS
(default seq,sweep,posts: which figures); MS_SLURM_CPUS (default 64).

It prints:
  1. overhead per job: a tiny job (10 mm Emax, 0.02 s measured, ~0.2 s of
     compute) submitted and waited for, N_SEQ times in a row, through the
     local executor and through Slurm: wall time from POST to done, the
     job's own compute time (result.performance.wall_s), and the
     difference, the overhead (mean and max);
  2. dispatch: N_BATCH jobs POSTed at once (one POST /v1/sweeps: one job
     array; and N_BATCH POST /v1/jobs: arrays of whatever was queued):
     jobs/s from the first POST until every job has its Slurm id;
  3. import: the daemon stopped, the N_BATCH jobs left to finish on Slurm,
     then the daemon started again: jobs/s from its start until all are
     done (squeue, reading each result, one transaction each); and, when
     Slurm lost some attempts meanwhile (NODE_FAIL of a starved slurmd),
     how many, and the rate of the others, until the last of them is done.
The node is given 64 CPUs (MS_SLURM_CPUS) so that Slurm runs the jobs
side by side: the figures are the daemon's and Slurm's, not the DEM's.
"""
import json
import os
import statistics
import sys
import time

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, os.path.join(os.path.dirname(HERE), "tests", "slurm"))
import slurmtest  # noqa: E402
import msd  # noqa: E402

TINY = {"settle_s": 0.01, "warmup_s": 0.01, "measure_s": 0.02}


def sequential(d, n, base_rpm):
    lat, comp = [], []
    for k in range(n):
        spec = msd.emax(speed_rpm=base_rpm + k, time=dict(TINY))
        t0 = time.time()
        st, _, job = d.request("POST", "/v1/jobs", spec)
        assert st == 202, (st, job)
        job = d.wait_job(job["id"], timeout=300)
        lat.append(time.time() - t0)
        assert job["state"] == "done", job
        comp.append(job["result"]["performance"]["wall_s"])
    over = [a - b for a, b in zip(lat, comp)]
    return statistics.mean(lat), statistics.mean(comp), \
        statistics.mean(over), max(over)


def wait_all(d, ids, pred, timeout=900):
    """Wait until pred holds for every job; the times it was seen to."""
    deadline = time.time() + timeout
    left, seen = set(ids), []
    while left and time.time() < deadline:
        for i in list(left):
            st, _, j = d.request("GET", "/v1/jobs/%d" % i)
            if pred(j):
                left.discard(i)
                seen.append(time.time())
        time.sleep(0.05)
    assert not left, "not reached: %s" % sorted(left)[:5]
    return sorted(seen)


def dispatch(cluster, millsimd, millsim, n, how, poll):
    d = slurmtest.slurm_daemon(
        millsimd, millsim, ["--slurm-max-inflight", str(n), "--log-level",
                            "warn"], poll=poll).start()
    try:
        t0 = time.time()
        if how == "sweep":
            speeds = [400 + k for k in range(n // 2)]
            st, _, sw = d.request("POST", "/v1/sweeps", {
                "mill": "emax", "speeds_rpm": speeds,
                "media_diameters_mm": [10], "filling_ratios": [0.2, 0.3],
                "time": TINY})
            assert st == 202, sw
            st, _, sw = d.request("GET", "/v1/sweeps/%d" % sw["id"])
            ids = [j["id"] for j in sw["jobs"]]
        else:
            ids = []
            for k in range(n):
                st, _, j = d.request("POST", "/v1/jobs", msd.emax(
                    speed_rpm=1100 + k, time=dict(TINY)))
                assert st == 202, j
                ids.append(j["id"])
        wait_all(d, ids, lambda j: j["slurm_job_id"])
        t_sub = time.time() - t0
        sbatch = slurmtest.metric(d, "millsim_slurm_sbatch_total")
        tasks = []
        for i in ids:
            st, _, j = d.request("GET", "/v1/jobs/%d" % i)
            tasks.append(j["slurm_job_id"])
    finally:
        d.stop()
    # The daemon is down: let Slurm finish them all. A task that ended may
    # already be gone from squeue (MinJobAge; no accounting here), so wait
    # until none of them is still held as pending or running.
    # (NODE_FAIL, TIMEOUT, ... are ended too: wait for the live states.)
    mine, deadline = set(tasks), time.time() + 900
    while any(t["i"] in mine and t["T"] in ("PENDING", "RUNNING",
                                            "CONFIGURING", "COMPLETING",
                                            "SUSPENDED", "REQUEUED",
                                            "RESIZING")
              for t in cluster.squeue()):
        assert time.time() < deadline, "Slurm did not finish the batch"
        time.sleep(0.5)
    t0 = time.time()
    d.start()
    try:
        seen = wait_all(d, ids, lambda j: j["state"] == "done")
        t_imp = time.time() - t0
        # Attempts Slurm lost while the daemon was down (NODE_FAIL on a
        # loaded node, ...) are requeued and run again: the import of the
        # others is the first n - lost.
        lost = int(slurmtest.metric(d, "millsim_slurm_jobs_requeued_total")
                   or 0)
        t_first = seen[n - lost - 1] - t0 if lost < n else float("nan")
    finally:
        d.stop()
    return t_sub, sbatch, t_imp, lost, t_first


def main():
    build = sys.argv[1] if len(sys.argv) > 1 else "build"
    n_seq = int(sys.argv[2]) if len(sys.argv) > 2 else 10
    n_batch = int(sys.argv[3]) if len(sys.argv) > 3 else 200
    millsimd = os.path.abspath(os.path.join(build, "server", "millsimd"))
    millsim = os.path.abspath(os.path.join(build, "cli", "millsim"))
    polls = os.environ.get("POLL", "0.2,5").split(",")
    parts = os.environ.get("PARTS", "seq,sweep,posts").split(",")
    os.environ.setdefault("MS_SLURM_CPUS", "64")
    cluster = slurmtest.Cluster().start()
    out = {"n_seq": n_seq, "n_batch": n_batch}
    try:
        if "seq" in parts:
            local = msd.Daemon(millsimd, ["--workers", "1"]).start()
            try:
                out["local"] = sequential(local, n_seq, 500)
            finally:
                local.stop()
            for p in polls:
                d = slurmtest.slurm_daemon(millsimd, millsim, poll=p).start()
                try:
                    out["slurm_poll_" + p] = sequential(d, n_seq, 600)
                finally:
                    d.stop()
        p = polls[0]
        for how in ("sweep", "posts"):
            if how in parts:
                out[how] = dispatch(cluster, millsimd, millsim, n_batch, how,
                                    p)
    finally:
        cluster.stop()
    print("overhead per job, %d tiny jobs one after the other "
          "(POST -> done, minus the job's compute):" % n_seq)
    for k in ["local"] + ["slurm_poll_" + p for p in polls]:
        if k not in out:
            continue
        lat, comp, over, mx = out[k]
        print("  %-18s latency %6.3f s, compute %5.3f s, overhead %6.3f s "
              "(max %.3f)" % (k, lat, comp, over, mx))
    print("dispatch, %d jobs (poll %s s):" % (n_batch, polls[0]))
    for k, what in (("sweep", "one POST /v1/sweeps"),
                    ("posts", "%d POST /v1/jobs" % n_batch)):
        if k not in out:
            continue
        t_sub, sbatch, t_imp, lost, t_first = out[k]
        print("  %-22s submitted %7.1f jobs/s (%d sbatch calls, %.2f s); "
              "imported %6.1f jobs/s (%.2f s)" %
              (what, n_batch / t_sub, sbatch, t_sub, n_batch / t_imp, t_imp))
        print("  %-22s %d attempts lost in Slurm, run again; the other %d "
              "imported at %.1f jobs/s (%.2f s)" %
              ("", lost, n_batch - lost, (n_batch - lost) / t_first,
               t_first))
    print(json.dumps(out))
    for t in msd.TMPDIRS:
        import shutil
        shutil.rmtree(t, ignore_errors=True)


if __name__ == "__main__":
    main()
