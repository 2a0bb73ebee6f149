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

        # Startup integrity: after the kills the daemon said it checked the
        # file; after a clean stop it does not check again.
        f.check(msd.eventually(lambda: msd.log_text(d).count(
            "did not shut down cleanly; quick_check ok") == 2, 10),
                "quick_check after each of the two kills")
        d.start()
        f.check(d.stop() == 0, "clean exit again")
        with open(os.path.join(d.tmp, "daemon.log")) as lf:
            f.check(lf.read().count("quick_check ok") == 2,
                    "no check after a clean shutdown")

        # A damaged file is refused, not served. The copy is marked as left
        # by a crash (clean_shutdown = 0) and its last third — where the
        # result bodies, written last, live — is overwritten with garbage:
        # the schema and the small tables at the front still read, so it is
        # quick_check at startup that must catch it.
        bad = os.path.join(d.tmp, "damaged.db")
        con = sqlite3.connect(d.db)
        con.execute("PRAGMA journal_mode=DELETE")
        con.execute("VACUUM INTO ?", (bad,))
        con.close()
        con = sqlite3.connect(bad)
        con.execute("UPDATE daemon_state SET value = '0'")
        con.commit()
        con.close()
        with open(bad, "r+b") as fh:
            data = bytearray(fh.read())
            start = (len(data) * 2 // 3) // 4096 * 4096
            for k in range(start, len(data)):
                data[k] = (k * 131 + 7) & 0xFF
            fh.seek(0)
            fh.write(data)
        b = msd.Daemon(d.binary, ["--workers", "1"], db=bad, tmp=d.tmp)
        try:
            b.start(timeout=10)
            f.check(False, "a damaged database must not be served")
            b.stop()
        except RuntimeError as e:
            f.check("exited with 1" in str(e), "damaged database: exit 1 "
                    "(%s)" % e)
        with open(os.path.join(d.tmp, "daemon.log")) as lf:
            f.check("is damaged (quick_check" in lf.read(),
                    "quick_check names the damage")
    finally:
        d.stop()


if __name__ == "__main__":
    msd.main(run, sys.argv)
