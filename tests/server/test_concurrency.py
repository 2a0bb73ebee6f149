"""8 threads x 50 submissions lose nothing and duplicate nothing; 8 threads
submitting the same spec get one job.

usage: test_concurrency.py MILLSIMD
"""
import os
import sqlite3
import sys
import threading

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import msd  # noqa: E402

THREADS, PER = 8, 50


def run(f, binary):
    # One worker and long jobs: the point is the submission path.
    d = msd.Daemon(binary, ["--workers", "1"]).start()
    long_t = {"settle_s": 0.01, "warmup_s": 0.01, "measure_s": 30}
    got, same, errors = {}, [], []
    lock = threading.Lock()

    def submit(t):
        c = None
        for i in range(PER):
            try:
                seed = 10000 + t * PER + i
                st, _, j = d.request("POST", "/v1/jobs",
                                     msd.emax(seed=seed, time=long_t))
                st2, _, j2 = d.request("POST", "/v1/jobs",
                                       msd.planetary(seed=5, time=long_t))
                with lock:
                    if st != 202:
                        errors.append((seed, st, j))
                    got.setdefault(seed, []).append(j["id"])
                    same.append((st2, j2["id"]))
            except Exception as ex:  # noqa: BLE001
                with lock:
                    errors.append(repr(ex))
        return c

    try:
        ts = [threading.Thread(target=submit, args=(t,))
              for t in range(THREADS)]
        for t in ts:
            t.start()
        for t in ts:
            t.join()
        f.check(not errors, "no errors: %s" % errors[:5])
        ids = [v[0] for v in got.values()]
        f.check(len(got) == THREADS * PER and
                all(len(v) == 1 for v in got.values()), "every seed once")
        f.check(len(set(ids)) == THREADS * PER, "distinct ids")
        same_ids = {i for _, i in same}
        f.check(len(same_ids) == 1, "one job for the shared spec: %s" %
                sorted(same_ids)[:5])
        f.check(sum(1 for s, _ in same if s == 202) == 1,
                "exactly one 202 for the shared spec")
        # Every id is listed, once.
        seen, cursor = [], None
        while True:
            q = "/v1/jobs?limit=500" + ("&cursor=" + cursor if cursor else "")
            st, _, page = d.request("GET", q)
            seen += [it["id"] for it in page["items"]]
            cursor = page["next_cursor"]
            if cursor is None:
                break
        want = set(ids) | same_ids
        f.check(len(seen) == len(set(seen)) and set(seen) == want,
                "listing has every job once (%d listed, %d expected)" %
                (len(seen), len(want)))
        con = sqlite3.connect(d.db)
        n, nh = con.execute("SELECT count(*), count(DISTINCT spec_hash) "
                            "FROM jobs").fetchone()
        con.close()
        f.check(n == nh == len(want), "database: %d rows, %d specs" % (n, nh))
        f.check(d.stop() == 0, "clean exit")
    finally:
        d.stop()


if __name__ == "__main__":
    msd.main(run, sys.argv)
