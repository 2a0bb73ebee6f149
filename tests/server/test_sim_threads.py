"""The daemon's force-loop threads per job (issue 23 part 3; docs/service.md,
--sim-threads), against a live daemon.

usage: test_sim_threads.py MILLSIMD

Without --sim-threads a job gets the charge rule of `millsim run`
(ms_threads_auto: one thread below MS_THREADS_MIN_MEDIA = 2,000 media, one
per 1,000 media above it, at most the cores), capped at cores / --workers:
1. the default workers (one per core): every job runs on one thread,
   also a charge of 2,000 media;
2. --workers 1: the 2,000-media job runs on min(2, cores) threads, the
   42-media one on one;
3. --sim-threads 2 is what the operator insists on: the 42-media job runs
   on two.
The count is the job's result.performance.threads (the engine's block
count, which fixes the result).
"""
import os
import sys

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import msd  # noqa: E402

TINY = {"settle_s": 0.001, "warmup_s": 0.001, "measure_s": 0.002}
SANITIZED = bool(os.environ.get("MS_SANITIZED"))
WAIT = 600 if SANITIZED else 180


def small():
    """42 media of 10 mm in the Emax jar."""
    return msd.emax(time=dict(TINY))


def large():
    """2,000 media of 5 mm in a 52 mm cylinder 350 mm long (the bench's
    cylinders at about the same filling)."""
    return msd.emax(media_diameter_mm=5, filling_ratio=None, media_count=2000,
                    chamber={"shape": "cylinder", "diameter_mm": 52,
                             "length_mm": 350},
                    time=dict(TINY))


def threads_of(f, d, spec, what):
    spec = {k: v for k, v in spec.items() if v is not None}
    st, _, job = d.request("POST", "/v1/jobs", spec)
    f.check(st == 202, "%s: POST -> %s %s" % (what, st, job))
    if st != 202:
        return None
    job = d.wait_job(job["id"], timeout=WAIT)
    f.check(job["state"] == "done", "%s: %s %s" % (what, job["state"],
                                                   job.get("error")))
    if job["state"] != "done":
        return None
    return job["result"]["performance"]["threads"]


def run(f, binary):
    cores = len(os.sched_getaffinity(0))
    cases = [
        ([], [(small, 1), (large, 1)], "default workers (%d)" % cores),
        (["--workers", "1"], [(small, 1), (large, min(2, cores))],
         "--workers 1"),
        (["--workers", "1", "--sim-threads", "2"], [(small, 2)],
         "--sim-threads 2"),
    ]
    for args, jobs, label in cases:
        d = msd.Daemon(binary, args=args)
        try:
            d.start()
            for make, want in jobs:
                got = threads_of(f, d, make(), "%s, %s" % (label,
                                                           make.__name__))
                f.check(got == want, "%s: the %s job ran on %s threads, "
                        "expected %d" % (label, make.__name__, got, want))
        finally:
            rc = d.stop()
            f.check(rc == 0, "%s: daemon exits 0: %s" % (label, rc))


if __name__ == "__main__":
    msd.main(run, sys.argv)
