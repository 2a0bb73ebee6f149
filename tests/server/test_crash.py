"""SIGKILL while jobs are queued and running, restart on the same database:
every accepted job finishes, finished results stay intact, no job is left
running, PRAGMA integrity_check is ok.

usage: test_crash.py MILLSIMD
"""
import os
import sqlite3
import sys
import time

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import msd  # noqa: E402


def run(f, binary):
    d = msd.Daemon(binary, ["--workers", "2"]).start()
    accepted = []
    medium = {"settle_s": 0.01, "warmup_s": 0.01, "measure_s": 0.25}
    results_before = {}
    try:
        for rnd in range(2):
            for i in range(6):
                spec = msd.emax(seed=1000 + rnd * 100 + i, time=medium)
                if i % 2:
                    spec = msd.planetary(seed=1000 + rnd * 100 + i,
                                         time=medium)
                st, _, j = d.request("POST", "/v1/jobs", spec, headers={
                    "Idempotency-Key": "crash-%d-%d" % (rnd, i)})
                f.check(st == 202, "accepted %s" % st)
                accepted.append(j["id"])
            # Wait until one job of this round finished and others run,
            # then kill -9.
            deadline = time.time() + 60
            while time.time() < deadline:
                st, _, page = d.request("GET", "/v1/jobs?state=done")
                if any(it["id"] in accepted[rnd * 6:] for it in page["items"]):
                    break
                time.sleep(0.01)
            con = sqlite3.connect(d.db)
            for jid, body in con.execute(
                    "SELECT job_id, body FROM results"):
                results_before[jid] = body
            con.close()
            st, _, page = d.request("GET", "/v1/jobs?state=queued")
            f.check(len(page["items"]) > 0, "round %d: jobs still queued at "
                    "the kill" % rnd)
            d.kill9()
            d.start()
            # Replaying an acknowledged key returns the same job.
            st, _, j = d.request("POST", "/v1/jobs",
                                 msd.emax(seed=1000 + rnd * 100, time=medium),
                                 headers={"Idempotency-Key":
                                          "crash-%d-0" % rnd})
            f.check(j["id"] == accepted[rnd * 6], "idempotency survives")
        for jid in accepted:
            job = d.wait_job(jid, timeout=120)
            f.check(job["state"] == "done" and job["result"],
                    "job %d done after restarts (%s, %s)" %
                    (jid, job["state"], job.get("error")))
        f.check(d.stop() == 0, "clean exit")
        con = sqlite3.connect(d.db)
        f.check(con.execute("PRAGMA integrity_check").fetchone()[0] == "ok",
                "integrity_check ok")
        f.check(con.execute("SELECT count(*) FROM jobs WHERE state = "
                            "'running'").fetchone()[0] == 0, "none running")
        (njobs,) = con.execute("SELECT count(*) FROM jobs").fetchone()
        f.check(njobs == len(accepted), "no job lost or added (%d vs %d)" %
                (njobs, len(accepted)))
        import hashlib
        for jid, body, sha in con.execute(
                "SELECT job_id, body, sha256 FROM results"):
            f.check(hashlib.sha256(body.encode()).hexdigest() == sha,
                    "result %d matches its sha256" % jid)
            if jid in results_before:
                f.check(results_before[jid] == body,
                        "result %d unchanged by the restart" % jid)
        f.check(len(results_before) > 0, "some results existed at a kill")
        con.close()
    finally:
        d.stop()


if __name__ == "__main__":
    msd.main(run, sys.argv)
