"""At least 30 bad requests, each answered with the right status and an
RFC 9457 problem body naming the field; the daemon keeps serving.

usage: test_bad_requests.py MILLSIMD
"""
import json
import os
import sqlite3
import sys

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import msd  # noqa: E402

GOOD = json.dumps(msd.emax())


def body_with(fragment):
    """A valid spec with one raw JSON member appended (text surgery, so
    that invalid JSON can be produced)."""
    return GOOD[:-1] + ", " + fragment + "}"


CT = {"Content-Type": "application/json"}

# (name, method, path, body (str/bytes/None), headers, status, field or None)
CASES = [
    ("malformed", "POST", "/v1/jobs", "{", CT, 400, "body"),
    ("truncated", "POST", "/v1/jobs", GOOD[:40], CT, 400, "body"),
    ("not an object", "POST", "/v1/jobs", "[1, 2]", CT, 400, "body"),
    ("bare string", "POST", "/v1/jobs", '"emax"', CT, 400, "body"),
    ("empty body", "POST", "/v1/jobs", "", CT, 400, "body"),
    ("deep nesting", "POST", "/v1/jobs", "[" * 5000 + "]" * 5000, CT, 400,
     "body"),
    ("deep nesting in a field", "POST", "/v1/jobs",
     body_with('"chamber": ' + '{"a":' * 3000 + "1" + "}" * 3000), CT, 400,
     None),
    ("huge real", "POST", "/v1/jobs",
     GOOD.replace('"speed_rpm": 800', '"speed_rpm": 1e999'), CT, 400,
     "body"),
    ("huge integer", "POST", "/v1/jobs",
     GOOD.replace('"speed_rpm": 800', '"speed_rpm": 99999999999999999999999'),
     CT, 400, "body"),
    ("NaN", "POST", "/v1/jobs",
     GOOD.replace('"speed_rpm": 800', '"speed_rpm": NaN'), CT, 400, "body"),
    ("Infinity", "POST", "/v1/jobs",
     GOOD.replace('"speed_rpm": 800', '"speed_rpm": Infinity'), CT, 400,
     "body"),
    ("string for number", "POST", "/v1/jobs",
     GOOD.replace('"speed_rpm": 800', '"speed_rpm": "800"'), CT, 400,
     "speed_rpm"),
    ("bool for number", "POST", "/v1/jobs",
     GOOD.replace('"filling_ratio": 0.3', '"filling_ratio": true'), CT, 400,
     "filling_ratio"),
    ("null mill", "POST", "/v1/jobs",
     GOOD.replace('"mill": "emax"', '"mill": null'), CT, 400, "mill"),
    ("unknown field", "POST", "/v1/jobs", body_with('"colour": "red"'), CT,
     400, "colour"),
    ("unknown nested field", "POST", "/v1/jobs",
     GOOD.replace('"measure_s": 0.02', '"measure_s": 0.02, "foo": 1'), CT,
     400, "time.foo"),
    ("speed out of range", "POST", "/v1/jobs",
     GOOD.replace('"speed_rpm": 800', '"speed_rpm": 99999'), CT, 400,
     "speed_rpm"),
    ("negative filling", "POST", "/v1/jobs",
     GOOD.replace('"filling_ratio": 0.3', '"filling_ratio": -0.3'), CT, 400,
     "filling_ratio"),
    ("missing mill", "POST", "/v1/jobs",
     GOOD.replace('"mill": "emax", ', ''), CT, 400, "mill"),
    ("unknown mill", "POST", "/v1/jobs",
     GOOD.replace('"mill": "emax"', '"mill": "ballmill9000"'), CT, 400,
     "mill"),
    ("duplicate key", "POST", "/v1/jobs", body_with('"mill": "emax"'), CT,
     400, "body"),
    ("trailing garbage", "POST", "/v1/jobs", GOOD + " xyz", CT, 400, "body"),
    ("invalid UTF-8", "POST", "/v1/jobs",
     GOOD.encode().replace(b'"emax"', b'"em\xff\xfeax"'), CT, 400, "body"),
    ("NUL escape", "POST", "/v1/jobs",
     GOOD.replace('"emax"', '"em\\u0000ax"'), CT, 400, "body"),
    ("SQL in a string", "POST", "/v1/jobs",
     GOOD.replace('"emax"', '"emax\'); DROP TABLE jobs; --"'), CT, 400,
     "mill"),
    ("text/plain", "POST", "/v1/jobs", GOOD, {"Content-Type": "text/plain"},
     415, "Content-Type"),
    ("no content type", "POST", "/v1/jobs", GOOD, {}, 415, "Content-Type"),
    ("form content type", "POST", "/v1/sweeps", GOOD,
     {"Content-Type": "application/x-www-form-urlencoded"}, 415,
     "Content-Type"),
    ("PUT jobs", "PUT", "/v1/jobs", GOOD, CT, 405, "method"),
    ("DELETE collection", "DELETE", "/v1/jobs", None, {}, 405, "method"),
    ("POST to a job", "POST", "/v1/jobs/1", GOOD, CT, 405, "method"),
    ("PATCH healthz", "PATCH", "/healthz", None, {}, 405, "method"),
    ("POST metrics", "POST", "/metrics", "{}", CT, 405, "method"),
    ("dot-dot path", "GET", "/v1/jobs/../../etc/passwd", None, {}, 404,
     "path"),
    ("encoded dot-dot", "GET", "/v1/jobs/%2e%2e%2f%2e%2e%2fetc", None, {},
     404, "path"),
    ("SQL in id", "GET", "/v1/jobs/1%3BDROP%20TABLE%20jobs", None, {}, 404,
     "path"),
    ("quote in id", "GET", "/v1/jobs/1'%20OR%20'1'='1", None, {}, 404,
     "path"),
    ("negative id", "GET", "/v1/jobs/-1", None, {}, 404, "path"),
    ("zero id", "GET", "/v1/jobs/0", None, {}, 404, "path"),
    ("20-digit id", "GET", "/v1/jobs/99999999999999999999", None, {}, 404,
     "path"),
    ("hex id", "GET", "/v1/jobs/0x10", None, {}, 404, "path"),
    ("trailing slash", "GET", "/v1/jobs/", None, {}, 404, "path"),
    ("double slash", "GET", "//v1/jobs", None, {}, 404, "path"),
    ("no such job", "GET", "/v1/jobs/999999", None, {}, 404, "id"),
    ("no such spectrum", "GET", "/v1/jobs/999999/spectrum", None, {}, 404,
     "id"),
    ("cancel missing job", "DELETE", "/v1/jobs/999999", None, {}, 404, "id"),
    ("no such sweep", "GET", "/v1/sweeps/424242", None, {}, 404, "id"),
    ("sweep id not a number", "GET", "/v1/sweeps/abc", None, {}, 404,
     "path"),
    ("unknown path", "GET", "/v2/jobs", None, {}, 404, "path"),
    ("limit too big", "GET", "/v1/jobs?limit=501", None, {}, 400, "limit"),
    ("limit not a number", "GET", "/v1/jobs?limit=abc", None, {}, 400,
     "limit"),
    ("limit zero", "GET", "/v1/jobs?limit=0", None, {}, 400, "limit"),
    ("bad state", "GET", "/v1/jobs?state=bogus", None, {}, 400, "state"),
    ("bad mill filter", "GET", "/v1/jobs?mill=x%27%20OR%201=1", None, {},
     400, "mill"),
    ("SQL in cursor", "GET", "/v1/jobs?cursor=1;DROP%20TABLE%20jobs", None,
     {}, 400, "cursor"),
    ("unknown query key", "GET", "/v1/jobs?sort=id", None, {}, 400, "sort"),
    ("repeated query key", "GET", "/v1/jobs?limit=1&limit=2", None, {}, 400,
     "limit"),
    ("bad Idempotency-Key", "POST", "/v1/jobs", GOOD,
     dict(CT, **{"Idempotency-Key": "a b;c"}), 400, "Idempotency-Key"),
    ("long Idempotency-Key", "POST", "/v1/jobs", GOOD,
     dict(CT, **{"Idempotency-Key": "k" * 65}), 400, "Idempotency-Key"),
    ("sweep list of strings", "POST", "/v1/sweeps",
     json.dumps({"mill": "emax", "speeds_rpm": ["fast"],
                 "media_diameters_mm": [10], "filling_ratios": [0.3]}), CT,
     400, "speeds_rpm[0]"),
    ("sweep missing list", "POST", "/v1/sweeps",
     json.dumps({"mill": "emax", "speeds_rpm": [800],
                 "media_diameters_mm": [10]}), CT, 400, "filling_ratios"),
    ("sweep with a scalar speed", "POST", "/v1/sweeps",
     json.dumps({"mill": "emax", "speed_rpm": 800, "speeds_rpm": [800],
                 "media_diameters_mm": [10], "filling_ratios": [0.3]}), CT,
     400, "speed_rpm"),
    ("sweep too large", "POST", "/v1/sweeps",
     json.dumps({"mill": "emax", "speeds_rpm": list(range(600, 1100)),
                 "media_diameters_mm": [5, 10, 15],
                 "filling_ratios": [0.3]}), CT, 400, "media_diameters_mm"),
    # media that pass every range but do not fit the placement lattice:
    # refused at submit time by ms_prepare, 422 naming the field
    ("media that do not fit", "POST", "/v1/jobs",
     json.dumps(msd.emax(filling_ratio=None, media_count=64)), CT, 422,
     "media_count"),
    ("sweep point that does not fit", "POST", "/v1/sweeps",
     json.dumps({"mill": "emax", "speeds_rpm": [800],
                 "media_diameters_mm": [10], "filling_ratios": [0.9]}), CT,
     422, "media_count"),
    ("sweep unknown field", "POST", "/v1/sweeps",
     json.dumps({"mill": "emax", "speeds_rpm": [800], "colour": 1,
                 "media_diameters_mm": [10], "filling_ratios": [0.3]}), CT,
     400, "colour"),
]


def check_problem(f, name, status, hdrs, body, want_status, want_field):
    ok = f.check(status == want_status, "%s: status %s, want %s (%s)" %
                 (name, status, want_status, body))
    f.check(hdrs.get("content-type") == "application/problem+json",
            "%s: problem+json, got %s" % (name, hdrs.get("content-type")))
    if not isinstance(body, dict):
        f.check(False, "%s: body is not JSON: %r" % (name, body))
        return
    f.check(body.get("status") == status and body.get("title") and
            body.get("type", "").startswith("/problems/") and
            "detail" in body and body.get("request_id") and "field" in body,
            "%s: problem members %s" % (name, body))
    if want_field is not None and ok:
        f.check(body.get("field") == want_field, "%s: field %r, want %r" %
                (name, body.get("field"), want_field))
    if want_status == 405:
        f.check(bool(hdrs.get("allow")), "%s: Allow header" % name)


def run(f, binary):
    d = msd.Daemon(binary, ["--workers", "1"]).start()
    try:
        print("%d bad requests" % len(CASES))
        f.check(len(CASES) >= 30, "at least 30 cases")
        for name, method, path, body, hdrs, want, field in CASES:
            try:
                st, h, b = d.request(method, path, body=body, headers=hdrs)
            except (ConnectionError, OSError) as ex:
                f.check(False, "%s: connection error %r" % (name, ex))
                continue
            check_problem(f, name, st, h, b, want, field)

        # 2 MiB body with Content-Length: 413 before the body is read (the
        # client is still sending when the answer comes).
        st, head, body = msd.raw_http(
            d.port, b"POST /v1/jobs HTTP/1.1\r\nHost: 127.0.0.1\r\n"
            b"Content-Type: application/json\r\n"
            b"Content-Length: %d\r\n\r\n[" % (2 << 20) + b" " * 65536)
        f.check(st == 413, "2 MiB body: 413, got %s" % st)
        f.check(b"application/problem+json" in head and
                json.loads(body).get("field") == "body", "413 problem")

        # Chunked 2 MiB body: drained, then 413.
        chunk = b"[" + b" " * 65535
        req = (b"POST /v1/jobs HTTP/1.1\r\nHost: 127.0.0.1\r\n"
               b"Content-Type: application/json\r\n"
               b"Transfer-Encoding: chunked\r\n\r\n")
        for _ in range(32):
            req += b"%x\r\n%s\r\n" % (len(chunk), chunk)
        req += b"0\r\n\r\n"
        st, head, body = msd.raw_http(d.port, req)
        f.check(st == 413, "chunked 2 MiB: 413, got %s" % st)
        f.check(b"application/problem+json" in head and
                json.loads(body).get("field") == "body", "chunked problem")

        # Headers too large: MHD answers by itself (431).
        st, head, _ = msd.raw_http(
            d.port, b"GET /healthz HTTP/1.1\r\nHost: 127.0.0.1\r\nX-Big: " +
            b"a" * (100 * 1024) + b"\r\n\r\n")
        f.check(st in (431, 413, 400), "oversized headers refused: %s" % st)

        # Still serving, and nothing was stored by the bad requests.
        st, _, hz = d.request("GET", "/healthz")
        f.check(st == 200 and hz["status"] == "ok", "still serving")
        con = sqlite3.connect(d.db)
        (n,) = con.execute("SELECT count(*) FROM jobs").fetchone()
        f.check(con.execute("SELECT count(*) FROM sqlite_schema WHERE "
                            "name = 'jobs'").fetchone()[0] == 1,
                "jobs table intact")
        con.close()
        f.check(n == 0, "bad requests stored no job (%d)" % n)
        st, _, j = d.request("POST", "/v1/jobs", msd.emax())
        f.check(st == 202, "a good request after all that: %s" % st)
        d.wait_job(j["id"])
        f.check(d.stop() == 0, "clean exit")
    finally:
        d.stop()


if __name__ == "__main__":
    msd.main(run, sys.argv)
