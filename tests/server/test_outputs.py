"""Storage quotas on frames and collision logs, and their retention (issue
19, item 4; docs/service.md#storage-quotas, docs/service.md#retention).

Quotas, on a live daemon with one worker kept busy by a long job without
outputs, so every job posted after it stays queued and is charged its
spec's estimate (POST ?dry_run=true shows it as storage.frames_bytes /
collisions_bytes), two clients (127.0.0.1 and 127.0.0.2: no token, so the
address is the client):
- client one's jobs with frames fit --max-client-frames-storage until the
  next is 507 output-storage-quota naming the flag (field output.frames,
  quota, limit_bytes, bytes) and is not queued; a duplicate of a queued
  job is 200 (free of charge);
- client two's job fits, then the total binds: 507 naming
  --max-frames-storage; the same two steps for collision logs and
  --max-client-collisions-storage / --max-collisions-storage;
- a sweep whose points would pass the quota is 507 and stores nothing;
- cancelling a queued job frees its charge: client one's next job is 202;
- every refusal is counted as reason="storage_quota".
Retention, on a daemon with --retain-outputs 0.00002 (1.7 s):
- a finished job's frames and collision log are served (200) at first;
  within a deadline the job object carries outputs_removed {by:
  "retention", at}, at least 1.7 s after finished_at; frames.tar,
  frames/run.pvd and collisions.csv are 410 outputs-removed naming the
  policy; millsim_stored_bytes of frames and collisions return to 0;
- after a restart the removal is still reported (it is in the database).

usage: test_outputs.py MILLSIMD
"""
import http.client
import json
import os
import sys
import time

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, HERE)
import msd  # noqa: E402

FRAMES = {"frames": {"every_s": 0.004}}
COLL = {"collisions": {"max_events": 1000}}


def post_from(d, source, path, spec):
    """POST a JSON spec from source address -> (status, parsed JSON)."""
    c = http.client.HTTPConnection("127.0.0.1", d.port, timeout=30,
                                   source_address=(source, 0))
    try:
        c.request("POST", path, body=json.dumps(spec),
                  headers={"Content-Type": "application/json"})
        r = c.getresponse()
        body = r.read()
    finally:
        c.close()
    return r.status, (json.loads(body) if body else None)


def estimate(d, spec):
    st, _, r = d.request("POST", "/v1/jobs?dry_run=true", spec)
    if st != 200:
        raise RuntimeError("dry run: %s %s" % (st, r))
    return r["storage"]["frames_bytes"], r["storage"]["collisions_bytes"]


def check_507(f, st, m, flag, field, what):
    m = m or {}
    f.check(st == 507 and m.get("type", "").endswith("output-storage-quota")
            and m.get("title") == "Output storage at its quota"
            and m.get("quota") == flag and m.get("field") == field and
            ("--" + flag) in m.get("detail", "") and
            isinstance(m.get("limit_bytes"), int) and
            isinstance(m.get("bytes"), int),
            "%s: 507 output-storage-quota naming --%s (field %s), got %s %s"
            % (what, flag, field, st, m))


def quotas(f, millsimd):
    probe = msd.Daemon(millsimd, ["--workers", "1"]).start()
    try:
        ef, z = estimate(probe, msd.emax(seed=1, output=FRAMES))
        f.check(ef > 0 and z == 0, "a frames job is charged its frames' "
                "estimate (%s), no collision bytes (%s)" % (ef, z))
        z, ec = estimate(probe, msd.emax(seed=1, output=COLL))
        f.check(ec == 1000 * 512 and z == 0, "a collisions job is charged "
                "max_events x 512 bytes (%s), no frames (%s)" % (ec, z))
        z = estimate(probe, msd.emax(seed=1))
        f.check(z == (0, 0), "a job without outputs is charged nothing: %s"
                % (z,))
    finally:
        probe.stop()
    args = ["--workers", "1",
            "--max-client-frames-storage", str(2 * ef + ef // 2),
            "--max-frames-storage", str(3 * ef + ef // 2),
            "--max-client-collisions-storage", str(ec + ec // 2),
            "--max-collisions-storage", str(2 * ec + ec // 2)]
    d = msd.Daemon(millsimd, args).start()
    try:
        long_time = {"settle_s": 0.01, "warmup_s": 0.01, "measure_s": 600}
        st, _, blocker = d.request("POST", "/v1/jobs",
                                   msd.emax(seed=99, time=long_time))
        f.check(st == 202, "the blocker: 202, got %s" % st)
        msd.wait_for(lambda: d.request("GET", "/v1/jobs/%d" % blocker["id"])
                     [2]["state"] == "running", 60, "the blocker to run")
        ids = []
        for seed in (1, 2):
            st, m = post_from(d, "127.0.0.1", "/v1/jobs",
                              msd.emax(seed=seed, output=FRAMES))
            f.check(st == 202, "client one's frames job %d within its "
                    "quota: 202, got %s %s" % (seed, st, m))
            ids.append((m or {}).get("id"))
        st, m = post_from(d, "127.0.0.1", "/v1/jobs",
                          msd.emax(seed=3, output=FRAMES))
        check_507(f, st, m, "max-client-frames-storage", "output.frames",
                  "client one's third frames job")
        st, _, lst = d.request("GET", "/v1/jobs?limit=500")
        f.check(len(lst.get("items", [])) == 3, "the refused job was not "
                "stored (3 jobs), got %d" % len(lst.get("items", [])))
        st, m = post_from(d, "127.0.0.1", "/v1/jobs",
                          msd.emax(seed=1, output=FRAMES))
        f.check(st == 200 and (m or {}).get("id") == ids[0],
                "a duplicate at the quota is 200 with the same job, got %s"
                % st)
        st, m = post_from(d, "127.0.0.2", "/v1/jobs",
                          msd.emax(seed=3, output=FRAMES))
        f.check(st == 202, "client two's frames job: 202, got %s %s"
                % (st, m))
        st, m = post_from(d, "127.0.0.2", "/v1/jobs",
                          msd.emax(seed=4, output=FRAMES))
        check_507(f, st, m, "max-frames-storage", "output.frames",
                  "a frames job past the total")
        st, m = post_from(d, "127.0.0.1", "/v1/jobs",
                          msd.emax(seed=1, output=COLL))
        f.check(st == 202, "client one's collisions job: 202, got %s %s"
                % (st, m))
        st, m = post_from(d, "127.0.0.1", "/v1/jobs",
                          msd.emax(seed=2, output=COLL))
        check_507(f, st, m, "max-client-collisions-storage",
                  "output.collisions", "client one's second collisions job")
        st, m = post_from(d, "127.0.0.2", "/v1/jobs",
                          msd.emax(seed=2, output=COLL))
        f.check(st == 202, "client two's collisions job: 202, got %s %s"
                % (st, m))
        st, m = post_from(d, "127.0.0.2", "/v1/jobs",
                          msd.emax(seed=3, output=COLL))
        check_507(f, st, m, "max-collisions-storage", "output.collisions",
                  "a collisions job past the total")
        sweep = msd.emax(output=FRAMES)
        del sweep["speed_rpm"], sweep["media_diameter_mm"], \
            sweep["filling_ratio"]
        sweep.update({"speeds_rpm": [700, 900], "media_diameters_mm": [10],
                      "filling_ratios": [0.3]})
        st, m = post_from(d, "127.0.0.2", "/v1/sweeps", sweep)
        check_507(f, st, m, "max-frames-storage", "output.frames",
                  "a sweep of frames jobs past the total")
        st, _, lst = d.request("GET", "/v1/jobs?limit=500")
        f.check(len(lst.get("items", [])) == 6, "the refused sweep stored "
                "no job (6 jobs), got %d" % len(lst.get("items", [])))
        st, _, _ = d.request("DELETE", "/v1/jobs/%d" % ids[0])
        f.check(st == 200, "cancel client one's queued frames job: 200, "
                "got %s" % st)
        st, m = post_from(d, "127.0.0.1", "/v1/jobs",
                          msd.emax(seed=5, output=FRAMES))
        f.check(st == 202, "a cancelled job's charge is freed: client "
                "one's next frames job 202, got %s %s" % (st, m))
        f.check(msd.metric(d, "millsim_http_rejected_total",
                       'reason="storage_quota"') == 5,
                "the 5 refusals counted as reason=storage_quota")
        d.request("DELETE", "/v1/jobs/%d" % blocker["id"])
    finally:
        d.stop()


def retention(f, millsimd):
    d = msd.Daemon(millsimd, ["--workers", "1", "--retain-outputs",
                              "0.00002"]).start()
    try:
        ids = {}
        for name, out in (("frames", FRAMES), ("collisions", COLL)):
            st, _, job = d.request("POST", "/v1/jobs",
                                   msd.emax(seed=7, output=out))
            f.check(st == 202, "%s job: 202, got %s" % (name, st))
            ids[name] = job["id"]
        jf = d.wait_job(ids["frames"], timeout=120)
        f.check(jf["state"] == "done", "the frames job is done: %s"
                % jf["state"])
        jc = d.wait_job(ids["collisions"], timeout=120)
        f.check(jc["state"] == "done", "the collisions job is done: %s"
                % jc["state"])
        # the sweeper must not take them before their time
        if "outputs_removed" not in d.request(
                "GET", "/v1/jobs/%d" % ids["collisions"])[2]:
            st, _, _ = d.request("GET", "/v1/jobs/%d/collisions.csv"
                                 % ids["collisions"])
            f.check(st == 200, "the fresh collision log is served: %s" % st)

        def removed(jid):
            st, _, j = d.request("GET", "/v1/jobs/%d" % jid)
            return j if "outputs_removed" in j else None
        for name, jid in ids.items():
            j = msd.eventually(lambda: removed(jid), 30, 0.1)
            f.check(bool(j), "%s job: outputs_removed within 30 s" % name)
            if not j:
                continue
            o = j["outputs_removed"]
            f.check(o.get("by") == "retention", "removed by retention: %s"
                    % o)
            f.check("frames" not in j["links"] and "collisions" not in j,
                    "no frames link or collision summary once removed: %s"
                    % j["links"])
            fin = time.mktime(time.strptime(j["finished_at"][:19],
                                            "%Y-%m-%dT%H:%M:%S"))
            at = time.mktime(time.strptime(o["at"][:19],
                                           "%Y-%m-%dT%H:%M:%S"))
            f.check(at - fin >= 1.0, "removed at least ~1.7 s after it "
                    "ended (%s -> %s)" % (j["finished_at"], o["at"]))
        for path in ("/v1/jobs/%d/frames.tar" % ids["frames"],
                     "/v1/jobs/%d/frames/run.pvd" % ids["frames"],
                     "/v1/jobs/%d/collisions.csv" % ids["collisions"]):
            st, _, p = d.request("GET", path)
            p = p if isinstance(p, dict) else {}
            f.check(st == 410 and p.get("type", "").endswith(
                "outputs-removed") and p.get("policy") == "retain-outputs"
                and p.get("title") == "Outputs removed by the retention policy"
                and "--retain-outputs" in p.get("detail", ""),
                "%s: 410 outputs-removed naming --retain-outputs, got %s %s"
                % (path, st, p))
        for kind in ("frames", "collisions"):
            v = msd.eventually(lambda: msd.metric(d, "millsim_stored_bytes",
                                              'kind="%s"' % kind) == 0, 10)
            f.check(v, "millsim_stored_bytes{kind=\"%s\"} back to 0" % kind)
        d.stop()
        d.start()
        st, _, p = d.request("GET", "/v1/jobs/%d/frames.tar" % ids["frames"])
        f.check(st == 410, "after a restart frames.tar is still 410: %s" % st)
    finally:
        d.stop()


def run(f, millsimd):
    quotas(f, millsimd)
    retention(f, millsimd)


if __name__ == "__main__":
    msd.main(run, sys.argv)
