"""The dashboard in a real browser (issue 11), against a live millsimd.

usage: test_dashboard.py MILLSIMD SCREENSHOT_DIR

Debian's chromium, driven through chromedriver by python3-selenium, runs
headless with a fresh profile and without Chromium's own background
traffic; a recording proxy is its only way out of loopback, so anything
that is not the daemon on 127.0.0.1 is recorded and refused. The test
drives the page as a user would:

 1. queue position, progress and ETA of live jobs; cancel from the list;
 2. a job and a 4-point sweep submitted through the forms ("job N
    queued", the note for an identical job), bad fields answered at the
    field with the service's own detail, an empty field not sent;
 3. a warned job (the whole Rayleigh step) shows amber with its reasons,
    and the warned filter lists it alone;
 4. the sweep's four charts hold the four points the API reports, with
    the paper's model and the fitted power laws drawn over them;
 5. one job: every result field, the spectrum chart's 60 bins equal to
    the result's, the spec, the links (JSON, CSV);
 6. models: a live prediction and its curve over speed; a transfer with
    predicted and DEM-confirmed values side by side;
 7. a diagnosis: measured against simulated with the held-out point
    marked, candidates, slopes, shrink, its jobs; grinding results: the
    size distributions of one (a curve a time), x50(t) of several
    overlaid, a fit's measured points with sigma against its curves, each
    number the API's;
 8. the daemon stopped: "service unreachable, retrying"; restarted on the
    same port: the message clears by itself;
 9. an idle list costs a 304 per poll (bytes measured from the browser's
    own network events, against the full list the old page pulled);
10. at 800 px nothing overflows the page, at 400 px neither (tables
    scroll in their box); screenshots at 1400 and 800 px of every view;
11. no console error but those the test provoked, every request to the
    daemon, nothing through the proxy.
"""
import decimal
import http.client
import json
import math
import os
import re
import signal
import socket
import subprocess
import sys
import tempfile
import threading
import time

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)),
                                "..", "server"))
import msd  # noqa: E402

try:
    from selenium import webdriver
    from selenium.webdriver.chrome.service import Service
    from selenium.webdriver.common.by import By
except ImportError as e:  # a missing tool fails the test, never skips it
    print("FAIL: python3-selenium is missing (scripts/setup.sh installs "
          "it): %s" % e)
    sys.exit(1)

CHROMIUM = "/usr/bin/chromium"
CHROMEDRIVER = "/usr/bin/chromedriver"
SANITIZED = bool(os.environ.get("MS_SANITIZED"))
# Cheap runs: 7 media of 10 mm (filling 0.05); a window of 5+ revolutions
# at these speeds, so the sound jobs carry no warning.
SOUND = {"settle_s": 0.02, "warmup_s": 0.1, "measure_s": 0.26}
SWEEP_SPEEDS = [1200, 1400, 1600, 1800]


# --------------------------------------------------------------- proxy

class RefusingProxy:
    """An HTTP proxy on loopback that records the first line of every
    request (GET http://..., CONNECT host:443) and closes it unanswered."""

    def __init__(self):
        self.sock = socket.socket()
        self.sock.bind(("127.0.0.1", 0))
        self.sock.listen(16)
        self.port = self.sock.getsockname()[1]
        self.seen = []
        self.stop = False
        threading.Thread(target=self.loop, daemon=True).start()

    def loop(self):
        self.sock.settimeout(0.2)
        while not self.stop:
            try:
                c, _ = self.sock.accept()
            except (socket.timeout, OSError):
                continue
            try:
                c.settimeout(2)
                line = c.recv(4096).split(b"\r\n", 1)[0]
                self.seen.append(line.decode("latin-1"))
                c.sendall(b"HTTP/1.1 403 Forbidden\r\nContent-Length: 0\r\n"
                          b"Connection: close\r\n\r\n")
            except OSError:
                pass
            finally:
                c.close()

    def close(self):
        self.stop = True
        self.sock.close()


# -------------------------------------------------------------- daemon

class Daemon(msd.Daemon):
    """msd.Daemon that can come back on the port it had."""

    def start_on(self, port, timeout=20):
        port_file = os.path.join(self.tmp, "port")
        if os.path.exists(port_file):
            os.unlink(port_file)
        self.log = open(os.path.join(self.tmp, "daemon.log"), "ab")
        cmd = [self.binary, "--listen", "127.0.0.1:%d" % port, "--db",
               self.db, "--port-file", port_file, "--log-level", "warn"]
        cmd += self.args
        deadline = time.time() + timeout
        self.proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL,
                                     stderr=self.log)
        while time.time() < deadline:
            if self.proc.poll() is not None:
                raise RuntimeError("millsimd exited on restart")
            if os.path.exists(port_file):
                with open(port_file) as fh:
                    if fh.read().endswith("\n"):
                        self.port = port
                        return self
            time.sleep(0.02)
        raise RuntimeError("millsimd did not restart")

    def wait(self, path, pred, timeout=120, what="condition"):
        deadline = time.time() + timeout
        while time.time() < deadline:
            st, _, body = self.request("GET", path)
            if st == 200 and pred(body):
                return body
            time.sleep(0.1)
        raise RuntimeError("timed out waiting for %s (%s)" % (what, path))


# ------------------------------------------------------------- browser

class Browser:
    def __init__(self, proxy, tmp):
        o = webdriver.ChromeOptions()
        o.binary_location = CHROMIUM
        for a in ("--headless=new", "--no-sandbox", "--disable-gpu",
                  "--disable-background-networking",
                  "--disable-component-update", "--disable-sync",
                  "--no-first-run", "--disable-default-apps",
                  "--disable-extensions", "--disable-dev-shm-usage",
                  "--user-data-dir=" + os.path.join(tmp, "profile"),
                  "--proxy-server=http://127.0.0.1:%d" % proxy.port,
                  "--window-size=1400,1000"):
            o.add_argument(a)
        # Chromium's own traffic, which the page has no part in: network
        # time, autofill and optimisation hints, component updates, Google
        # sign-in (sent to a dead loopback port), and the new-tab page
        # (which preconnects to the search engine) replaced by about:blank.
        dead = "http://127.0.0.1:9"
        for a in ("--disable-features=AutofillServerCommunication,"
                  "OptimizationHints,OptimizationHintsFetching,"
                  "OptimizationGuideModelDownloading,NetworkTimeServiceQuerying,"
                  "MediaRouter,DialMediaRouteProvider,Translate,"
                  "CertificateTransparencyComponentUpdater",
                  "--disable-domain-reliability", "--no-pings",
                  "--disable-breakpad", "--gaia-url=" + dead,
                  "--google-apis-url=" + dead, "--lso-url=" + dead,
                  "--component-updater=url-source=" + dead + "/"):
            o.add_argument(a)
        o.add_experimental_option("prefs", {
            "session.restore_on_startup": 4,
            "session.startup_urls": ["about:blank"],
            "homepage": "about:blank", "homepage_is_newtabpage": False,
            "net.network_prediction_options": 2, "signin.allowed": False,
            "translate.enabled": False, "safebrowsing.enabled": False})
        o.set_capability("goog:loggingPrefs",
                         {"performance": "ALL", "browser": "ALL"})
        self.d = webdriver.Chrome(service=Service(CHROMEDRIVER), options=o)
        self.d.set_script_timeout(30)
        self.perf = []
        self.console = []

    def drain(self):
        for e in self.d.get_log("performance"):
            self.perf.append(json.loads(e["message"])["message"])
        self.console += self.d.get_log("browser")

    def js(self, script, *args):
        return self.d.execute_script(script, *args)

    def until(self, script, timeout=60, what=None, *args):
        deadline = time.time() + timeout
        while time.time() < deadline:
            v = self.js(script, *args)
            if v:
                return v
            time.sleep(0.1)
        raise RuntimeError("timed out: %s" % (what or script))

    def go(self, url):
        self.d.get(url)

    def hash(self, h):
        self.js("location.hash = arguments[0]", h)

    def fill(self, form, values):
        """Set the named fields of form (id) and fire input events."""
        self.js("""
            const f = document.getElementById(arguments[0]);
            for (const [k, v] of Object.entries(arguments[1])) {
              const el = f.elements.namedItem(k);
              el.value = v;
              el.dispatchEvent(new Event(el.tagName === 'SELECT' ? 'change' : 'input', {bubbles: true}));
            }""", form, values)

    def submit(self, form):
        self.d.find_element(By.CSS_SELECTOR, "#%s button" % form).click()

    def size(self, w, h=1000):
        self.d.set_window_size(w, h)
        time.sleep(0.3)

    def shot(self, path):
        self.d.save_screenshot(path)

    def quit(self):
        self.d.quit()


def chart(b, canvas):
    """The datasets of the Chart.js chart on canvas id (label, data)."""
    return b.js("""
        const c = Chart.getChart(document.getElementById(arguments[0]));
        return c ? c.data.datasets.map(d => ({label: d.label, data: d.data,
                   errorBars: d.errorBars || null})) : null;""", canvas)


def shown(text, v):
    """The number v, rounded to the digits text shows, is text: |v - text|
    is at most half a unit of text's last digit ("0.193" for 0.19339,
    "3.008e-4" for 3.00793e-4)."""
    d = decimal.Decimal(text)
    unit = decimal.Decimal(1).scaleb(d.as_tuple().exponent)
    return abs(decimal.Decimal(repr(float(v))) - d) <= unit * \
        decimal.Decimal("0.5000001")


def close(a, b, rel=1e-9):
    return (a is None and b is None) or (
        a is not None and b is not None and
        abs(a - b) <= rel * max(abs(a), abs(b), 1e-300))


# --------------------------------------------------------------- steps

def live_jobs(f, b, d, base):
    """Two long jobs on the two workers, a third queued: the list shows
    progress with an ETA and the queue position; cancel from the list."""
    long_t = {"settle_s": 0.01, "warmup_s": 0.01, "measure_s": 10}
    ids = []
    for seed in (101, 102, 103):
        st, _, j = d.request("POST", "/v1/jobs",
                             msd.emax(seed=seed, time=dict(long_t)))
        ids.append(j["id"])
    d.wait("/v1/jobs?state=running&view=summary",
           lambda p: len(p["items"]) == 2 and
           all(j["progress"] > 0.01 for j in p["items"]), 60, "two running")
    b.hash("#jobs")
    row = lambda i: "document.querySelector('#jobs-table tr[data-id=\"%d\"]')" % i
    text = b.until("const r = %s; return r && /ETA \\d+:\\d\\d/.test(r.textContent) "
                   "&& r.textContent" % row(ids[0]), 30, "running row with ETA")
    f.check("running" in text and "%" in text, "running row: %r" % text[:80])
    qtext = b.until("const r = %s; return r && r.textContent.includes('in queue') "
                    "&& r.textContent" % row(ids[2]), 30, "queued row")
    f.check("#1 in queue" in qtext, "queued row shows #1 in queue: %r" % qtext[:60])
    for i in reversed(ids):
        b.js("document.querySelector('button[data-cancel=\"%d\"]').click()" % i)
        d.wait("/v1/jobs/%d" % i, lambda j: j["state"] == "cancelled", 30,
               "job %d cancelled" % i)
    b.until("return ![...document.querySelectorAll('#jobs-table button')].length",
            20, "no cancel button left")
    # The list's state cells against the API's states, job by job.
    shown = b.js("return [...document.querySelectorAll('#jobs-table tr[data-id]')]"
                 ".map(r => [+r.dataset.id, r.querySelector('td[class*=\"state-\"]').textContent.trim()])")
    shown = {i: t for i, t in shown}
    api = {i: d.request("GET", "/v1/jobs/%d" % i)[2]["state"] for i in ids}
    f.check(all(api[i] == "cancelled" and shown.get(i) == api[i] for i in ids),
            "cancelled three jobs from the list: page %r, API %r" % (shown, api))


def submit_forms(f, b, d, base):
    b.hash("#submit")
    b.until("return !document.getElementById('view-submit').hidden", 10)
    sound = {"mill": "emax", "speed_rpm": "1600", "media_diameter_mm": "10",
             "filling_ratio": "0.05", "media_count": "",
             "time.settle_s": str(SOUND["settle_s"]),
             "time.warmup_s": str(SOUND["warmup_s"]),
             "time.measure_s": "0.2", "time.timestep_fraction": "", "seed": "",
             "contact.restitution": "", "contact.static_friction": "",
             "contact.rolling_friction": ""}
    b.fill("job-form", sound)
    b.submit("job-form")
    note = b.until("const n = document.getElementById('notice'); "
                   "return !n.hidden && n.textContent", 20, "job queued notice")
    st, _, page = d.request("GET", "/v1/jobs?limit=1&view=summary")
    job_id = page["items"][0]["id"]
    f.check(note.strip() == "job %d queued" % job_id, "notice %r" % note)
    spec = d.request("GET", "/v1/jobs/%d" % job_id)[2]["spec"]
    # Empty fields are "not given": the defaults apply, never 0.
    f.check(spec["seed"] == 1 and spec["media_count"] == 7 and
            spec["time"]["timestep_fraction"] == 0.2 and
            spec["contact"]["restitution"] == 0.47 and
            spec["time"]["measure_s"] == 0.2, "empty fields not sent: %s" % spec)
    b.submit("job-form")
    note = b.until("const n = document.getElementById('notice'); return !n.hidden"
                   " && n.textContent.includes('identical') && n.textContent", 20)
    f.check("job %d" % job_id in note, "identical job noted: %r" % note)

    # The warned job: the whole Rayleigh step over a short window.
    b.fill("job-form", dict(sound, speed_rpm="800", filling_ratio="0.3",
                            **{"time.measure_s": "0.05",
                               "time.timestep_fraction": "1"}))
    b.submit("job-form")
    b.until("const n = document.getElementById('notice'); return !n.hidden && "
            "/job \\d+ queued/.test(n.textContent)", 20)
    warned_id = d.request("GET", "/v1/jobs?limit=1")[2]["items"][0]["id"]

    # Bad fields: the service's own detail at the field it names.
    bad = dict(sound, **{"contact.restitution": "2"})
    b.fill("job-form", bad)
    b.submit("job-form")
    msg = b.until("const e = document.querySelector('#job-form .field-error');"
                  " return e && [e.dataset.for, e.textContent, "
                  "e.closest('label').querySelector('input').name]", 20)
    body = {"mill": "emax", "speed_rpm": 1600, "media_diameter_mm": 10,
            "filling_ratio": 0.05, "time": {"settle_s": 0.02, "warmup_s": 0.1,
                                            "measure_s": 0.2},
            "contact": {"restitution": 2}}
    st, _, prob = d.request("POST", "/v1/jobs", body)
    f.check(st == 400 and msg == [prob["field"], prob["detail"],
                                  "contact.restitution"],
            "restitution error at its field: %s vs %s" % (msg, prob))
    b.fill("job-form", dict(sound, speed_rpm=""))
    b.submit("job-form")
    msg = b.until("const e = document.querySelector('#job-form .field-error');"
                  " return e && e.dataset.for === 'speed_rpm' && e.textContent", 20)
    f.check(msg.startswith("speed_rpm: required"),
            "an empty speed is not given (required), not 0: %r" % msg)
    b.fill("job-form", sound)

    # The sweep: four speeds through the form, one bad value first.
    b.fill("sweep-form", {"mill": "emax", "variable": "speeds_rpm",
                          "values": "1200, fast, 1600", "media_diameters_mm": "10",
                          "filling_ratios": "0.05",
                          "time.settle_s": str(SOUND["settle_s"]),
                          "time.warmup_s": str(SOUND["warmup_s"]),
                          "time.measure_s": str(SOUND["measure_s"])})
    b.submit("sweep-form")
    msg = b.until("const e = document.querySelector('#sweep-form .field-error');"
                  " return e && [e.dataset.for, e.textContent, "
                  "e.closest('label').querySelector('input').name]", 20)
    f.check(msg[0] == "speeds_rpm[1]" and "must be a number" in msg[1] and
            msg[2] == "values", "sweep's bad value at the values field: %s" % msg)
    b.fill("sweep-form", {"values": ", ".join(map(str, SWEEP_SPEEDS))})
    b.submit("sweep-form")
    note = b.until("const n = document.getElementById('notice'); return !n.hidden"
                   " && n.textContent.startsWith('sweep') && n.textContent", 20)
    st, _, sweeps = d.request("GET", "/v1/sweeps")
    sweep_id = sweeps["items"][0]["id"]
    f.check(note.strip() == "sweep %d queued: 4 points" % sweep_id,
            "sweep notice %r" % note)
    return job_id, warned_id, sweep_id


def check_lists(f, b, d, job_id, warned_id, sweep_id, shots):
    b.hash("#jobs")
    b.until("return document.querySelector('#jobs-table tr[data-id=\"%d\"]')"
            " && !document.querySelector('#jobs-table .state-running,"
            " #jobs-table .state-queued')" % warned_id, 60, "list settled")
    info = b.js("""
        const r = document.querySelector('#jobs-table tr[data-id="' + arguments[0] + '"]');
        const s = document.querySelector('#jobs-table tr[data-id="' + arguments[1] + '"]');
        return [r.className, getComputedStyle(r.cells[0]).backgroundColor,
                r.querySelector('.warn').textContent, r.querySelector('.warn').title,
                getComputedStyle(r.querySelector('.warn')).color,
                s.className, s.querySelector('.warn') === null];""", warned_id, job_id)
    api = d.request("GET", "/v1/jobs/%d" % warned_id)[2]["result"]["warnings"]
    codes = [w["code"] for w in api]
    f.check("energy_balance" in codes and "large_timestep" in codes,
            "the whole Rayleigh step is warned: %s" % codes)
    f.check(info[0] == "warned" and info[1] == "rgb(255, 244, 214)" and
            info[4] == "rgb(178, 106, 0)", "warned row amber: %s" % info[:5])
    f.check(all(c in info[2] for c in codes) and
            all(w["detail"] in info[3] for w in api), "reasons shown: %r" % info[2])
    f.check(info[5] == "" and info[6], "the sound job is not amber")
    b.js("document.querySelector('#job-filters [name=warned]').click()")
    ids = b.until("""const rows = [...document.querySelectorAll('#jobs-table tr[data-id]')];
        return document.querySelector('#job-filters [name=warned]').checked &&
               rows.every(r => r.className === 'warned') && rows.map(r => +r.dataset.id)""", 20)
    st, _, page = d.request("GET", "/v1/jobs?warned=true&view=summary")
    f.check(ids == [j["id"] for j in page["items"]] and warned_id in ids and
            job_id not in ids, "warned filter: %s" % ids)
    b.js("document.querySelector('#job-filters [name=warned]').click()")
    b.until("return document.querySelector('#jobs-table tr[data-id=\"%d\"]')" % job_id, 20)
    shots("jobs")
    b.hash("#sweeps")
    b.until("return document.querySelector('#sweeps-table a[href=\"#sweep/%d\"]')" % sweep_id, 20)
    shots("sweeps")


def check_sweep(f, b, d, sweep_id, shots):
    sw = d.wait("/v1/sweeps/%d" % sweep_id, lambda s: s["state"] == "done", 120,
                "sweep done")
    b.hash("#sweep/%d" % sweep_id)
    b.until("const c = Chart.getChart(document.getElementById('sweep-chart-power_drive'));"
            " return c && c.data.datasets[0].data.length === 4 && "
            "c.data.datasets.some(d => /burmeister/.test(d.label))", 60, "sweep charts")
    want = {"power_drive": lambda r: (r["power_w"]["drive"], r["stderr"]["power_drive"]),
            "power_normal": lambda r: (r["power_w"]["normal"], r["stderr"]["power_normal"]),
            "collision_frequency": lambda r: (r["collision_frequency_hz"],
                                              r["stderr"]["collision_frequency_hz"]),
            "se_normal_mean": lambda r: (r["stressing_energy_j"]["normal_mean"],
                                         r["stderr"]["normal_mean"])}
    for key, get in want.items():
        ds = chart(b, "sweep-chart-" + key)
        dem = ds[0]
        pts = [(p["x"], p["y"]) for p in dem["data"]]
        api = [(j["spec"]["speed_rpm"], get(j["result"])[0]) for j in sw["jobs"]]
        errs = [get(j["result"])[1] for j in sw["jobs"]]
        f.check(len(pts) == 4 and all(close(a[0], c[0]) and close(a[1], c[1])
                                      for a, c in zip(pts, api)) and
                [p[0] for p in pts] == SWEEP_SPEEDS and
                all(close(a, c) for a, c in zip(dem["errorBars"], errs)),
                "%s: 4 points as the API has them: %s vs %s" % (key, pts, api))
        f.check(any("burmeister2022_emax" in x["label"] for x in ds),
                "%s: the paper's model drawn" % key)
    b.js("document.getElementById('sweep-fit').click()")
    labels = b.until("const c = Chart.getChart(document.getElementById('sweep-chart-se_normal_mean'));"
                     " const l = c.data.datasets.map(d => d.label);"
                     " return l.some(x => x.startsWith('fit')) && l", 30, "fit drawn")
    st, _, fits = d.request("GET", "/v1/fits?mill=emax&quantity=se_normal_mean")
    fit = [x for x in fits["items"] if x.get("sweep_id") == sweep_id][-1]
    line = [x for x in chart(b, "sweep-chart-se_normal_mean") if x["label"].startswith("fit")][0]
    x0, y0 = line["data"][0]["x"], line["data"][0]["y"]
    f.check(close(y0, fit["k"] * x0 ** fit["exponents"]["speed_rpm"], 1e-9),
            "fitted power law drawn from the stored fit: %s" % labels)
    shots("sweep")


def check_job(f, b, d, job_id, warned_id, shots):
    job = d.request("GET", "/v1/jobs/%d" % job_id)[2]
    b.hash("#job/%d" % job_id)
    check_spectra(f, b, job)
    r = job["result"]
    table = b.js("return [...document.querySelectorAll('#job-result tr')]"
                 ".map(r => [...r.cells].map(c => c.textContent.trim()))")
    e, p, se = r["stressing_energy_j"], r["power_w"], r["stderr"]
    want = [(r["collision_frequency_hz"], se["collision_frequency_hz"]),
            (e["normal_mean"], se["normal_mean"]), (e["total_mean"], None),
            (e["event_dissipated_mean"], None), (p["normal"], se["power_normal"]),
            (p["total"], se["power_total"]), (p["drive"], se["power_drive"]),
            (r["media_count"], None), (r["timestep_s"], None),
            (r["measured_s"], None), (r["performance"]["wall_s"], None)]
    ok = len(table) >= len(want)
    for row, (v, err) in zip(table, want):
        ok = ok and shown(row[1], v)
        if err is not None:
            ok = ok and row[2].startswith("± ") and close(float(row[2][2:]), err, 5e-2)
    f.check(ok, "every result field with its standard error: %s, want "
            "(value, stderr) %s" % (table, want))
    labels = [row[0] for row in table]
    f.check("time step" in labels and "wall time" in labels, "time step, wall time")
    contacts = b.js("return [...document.querySelectorAll('#job-contacts tr')]"
                    ".slice(1).map(r => [...r.cells].map(c => c.textContent.trim()))")
    bc = r["by_contact"]
    f.check([c[0] for c in contacts] == ["media–media", "media–wall"] and
            all(close(float(c[1]), bc[k]["collision_frequency_hz"], 2e-3) and
                close(float(c[3]), bc[k]["power_normal_w"], 2e-3)
                for c, k in zip(contacts, ("media_media", "media_wall"))),
            "media-media / media-wall split: %s" % contacts)
    bal = b.js("return [...document.querySelectorAll('#job-balance tr')]"
               ".map(r => [...r.cells].map(c => c.textContent.trim()))")
    f.check(bal[-1][0] == "residual" and
            close(float(bal[-1][1].rstrip(" %")),
                  100 * r["energy_balance"]["residual_rel"], 2e-3) and
            close(float(bal[0][1]), r["energy_balance"]["drive_j"], 2e-3),
            "energy balance: %s" % bal)
    spec_text = b.js("return document.getElementById('job-spec').textContent")
    f.check(json.loads(spec_text) == job["spec"], "the spec in full")
    links = b.js("return [...document.querySelectorAll('#job-links a')].map(a => a.getAttribute('href'))")
    f.check(links == ["/v1/jobs/%d" % job_id, "/v1/jobs/%d/spectrum" % job_id,
                      "/v1/jobs/%d/spectrum?format=csv" % job_id], "links %s" % links)
    st, h, csv = d.request("GET", links[2])
    f.check(st == 200 and h["content-type"].startswith("text/csv") and
            csv.count("\n") == 61, "the CSV link answers CSV")
    shots("job")
    b.hash("#job/%d" % warned_id)
    w = b.until("const w = document.querySelector('#job-warnings .warnings');"
                " return w && [w.textContent, getComputedStyle(w).backgroundColor]", 30)
    f.check("energy_balance" in w[0] and w[1] == "rgb(255, 244, 214)",
            "warned job's reasons in amber: %s" % w[1])
    shots("job-warned")


def check_models(f, b, d, shots):
    b.hash("#models")
    b.until("const c = Chart.getChart(document.getElementById('predict-chart'));"
            " return c && c.data.datasets[0].data.length > 10", 30, "predict curve")
    b.fill("predict-form", {"speed_rpm": "1000", "quantity": "power_w.total"})
    q = "/v1/predict?mill=emax&speed_rpm=1000&media_diameter_mm=10&filling_ratio=0.3"
    want = d.request("GET", q)[2]
    got = b.until("const c = Chart.getChart(document.getElementById('predict-chart'));"
                  " const p = c && c.data.datasets[1].data[0];"
                  " return p && p.x === 1000 && p", 30, "the live point at 1000 rpm")
    f.check(close(got["y"], want["power_w"]["total"]),
            "live prediction %s = API %s" % (got["y"], want["power_w"]["total"]))
    b.fill("transfer-form", {"source.mill": "emax", "source.speed_rpm": "800",
                             "source.media_diameter_mm": "10",
                             "source.filling_ratio": "0.3", "target.mill": "emax",
                             "target.speed_rpm.0": "600", "target.speed_rpm.1": "1600",
                             "target.media_diameter_mm": "10",
                             "target.filling_ratio": "0.3", "confirm": "1",
                             "job.time.settle_s": "0.02", "job.time.warmup_s": "0.1",
                             "job.time.measure_s": "0.3"})
    b.submit("transfer-form")
    row = b.until("const r = document.querySelector('#transfer-table tbody tr');"
                  " return r && /confirmed|not_confirmed/.test("
                  "document.getElementById('transfer-state').textContent) && "
                  "[...r.cells].map(c => c.textContent.trim())", 90, "transfer confirmed")
    tr_id = int(b.js("return document.querySelector('#transfer-state span').textContent"
                     ".replace(/\\D/g, '')"))
    t = d.request("GET", "/v1/transfer/%d" % tr_id)[2]
    s0 = t["settings"][0]
    f.check(close(float(row[3]), s0["predicted"]["stressing_energy_j"]["normal_mean"], 2e-3)
            and close(float(row[4]), s0["confirmed"]["stressing_energy_j"]["normal_mean"], 2e-3)
            and close(float(row[5]), s0["predicted"]["collision_frequency_hz"], 2e-3)
            and close(float(row[6]), s0["confirmed"]["collision_frequency_hz"], 2e-3)
            and row[9].endswith("%"),
            "predicted and confirmed side by side: %s" % row)
    check_transfer_warnings(f, b, d, tr_id)
    shots("models")


def check_transfer_warnings(f, b, d, tr_id):
    """A transfer's warnings (its confirming job's, issue 20) where its
    table is, amber, with the warned jobs linked; none when it has none."""
    t = d.request("GET", "/v1/transfer/%d" % tr_id)[2]
    api_w = t.get("warnings") or []
    got = b.until("const w = document.querySelector('#transfer-warnings .warnings');"
                  " return (arguments[0] === 0 && !w) || (w && [w.textContent,"
                  " getComputedStyle(w).backgroundColor,"
                  " [...w.querySelectorAll('a')].map(a => +a.textContent)])",
                  20, "transfer warnings", len(api_w))
    if api_w:
        f.check(got[1] == "rgb(255, 244, 214)" and all(x["code"] in got[0] for x in api_w)
                and sorted(got[2]) == sorted(i for x in api_w for i in x.get("jobs", [])),
                "the transfer's warnings shown: %s" % got[0][:100])
    else:
        f.check(got is True, "no warnings box for a transfer without warnings")
    print("transfer warnings: %s" % [x["code"] for x in api_w])


def check_diagnosis(f, b, d, shots):
    # A lab whose drive adds 0.01 W/rpm n + 1e-8 W/rpm^3 n^3 to the DEM's
    # power at these windows (the DEM gives 6.46, 11.6, 16.9, 22.7, 32.1,
    # 44.0, 56.6 W); 900 and 1200 rpm held out.
    w = {"settle_s": 0.01, "warmup_s": 0.05, "measure_s": 0.1}
    meas = []
    for n, v, hold in ((600, 14.62, False), (700, 22.05, False),
                       (800, 30.03, False), (900, 39.01, True),
                       (1000, 52.07, False), (1100, 68.34, False),
                       (1200, 85.87, True)):
        meas.append({"id": "p%d" % n, "observable": "power_w", "value": v,
                     "sigma": 0.5, "holdout": hold,
                     "conditions": {"mill": "emax", "speed_rpm": n,
                                    "media_diameter_mm": 10,
                                    "filling_ratio": 0.3, "time": dict(w)}})
    st, _, g = d.request("POST", "/v1/diagnoses", {
        "experiment": {"name": "browser", "measurements": meas},
        "options": {"windows": dict(w, warmup_rev=None, measure_media_s=None,
                                    measure_rev=None),
                    "friction_grid": [], "restitution_grid": [],
                    "replicates": {"baseline": 1}}})
    f.check(st == 202, "diagnosis queued: %s" % st)
    b.hash("#diagnoses")
    b.until("return document.querySelector('#diagnoses-table a[href=\"#diagnosis/%d\"]')" % g["id"], 30)
    done = d.wait("/v1/diagnoses/%d" % g["id"], lambda x: x["state"] == "done",
                  120, "diagnosis done")
    shots("diagnoses")
    b.hash("#diagnosis/%d" % g["id"])
    b.until("const c = Chart.getChart(document.getElementById('diagnosis-chart'));"
            " return c && !document.getElementById('diagnosis-report').hidden", 30)
    ds = chart(b, "diagnosis-chart")
    rep = done["report"]
    held = [m for m in rep["gap"]["per_measurement"] if m["id"] in ("p900", "p1200")]
    f.check(ds[1]["label"] == "held out" and len(ds[1]["data"]) == 2 and
            all(close(p["x"], m["measured"]) and close(p["y"], m["simulated"])
                for p, m in zip(ds[1]["data"], held)) and len(ds[0]["data"]) == 5,
            "held-out points marked apart: %s" % ds[1])
    after = chart(b, "diagnosis-errors-chart")
    want = {m["id"]: m["after"] for m in rep["holdout"]["per_measurement"]}
    got = after[1]["data"]
    ids = [m["id"] for m in rep["gap"]["per_measurement"]]
    f.check(all((got[i] is None) == (ids[i] not in want) and
                (got[i] is None or close(got[i], want[ids[i]])) for i in range(len(ids))),
            "after the cause, per held-out measurement: %s" % got)
    cands = b.js("return [...document.querySelectorAll('#diagnosis-candidates tbody tr')]"
                 ".map(r => [r.cells[0].textContent, r.cells[7].textContent, r.cells[8].textContent])")
    f.check(len(cands) == len(rep["candidates"]) and
            all(c[1] == ("yes" if x["identifiable"] else "no") and c[2] == x["note"]
                for c, x in zip(cands, rep["candidates"])), "candidates table")
    where = b.js("return document.getElementById('diagnosis-where').innerText")
    slope = rep["where"]["dependence"]["speed_rpm"]["slope"]
    f.check("d ln speed_rpm" in where and "±" in where, "where slopes with errors")
    gap_text = b.js("return document.getElementById('diagnosis-gap').innerText")
    f.check("shrink" in gap_text and "held-out rms" in gap_text, "the shrink")
    jobs = b.js("return document.querySelectorAll('#diagnosis-jobs tbody tr').length")
    f.check(jobs == len(done["runs"]), "its jobs and their states (%d)" % jobs)
    print("diagnosis: cause %s, speed slope %.3g" % (rep["cause"], slope))
    shots("diagnosis")


# ------------------------------------------------- issue 20: analyses

AXES_JS = """
const c = Chart.getChart(document.getElementById(arguments[0]));
if (!c) return null;
const a = c.chartArea, out = {area: [a.left, a.top, a.right, a.bottom], axes: {}, clipped: []};
for (const id of ['x', 'y']) {
  const s = c.scales[id];
  out.axes[id] = {type: s.type, min: s.min, max: s.max, ticks: s.ticks.map(t => t.value),
                  labels: s.ticks.map(t => t.label), title: s.options.title.text, data: []};
}
c.data.datasets.forEach((ds, i) => {
  if (!c.isDatasetVisible(i)) return;
  ds.data.forEach((p, k) => {
    if (p === null || p === undefined) return;
    const y = typeof p === 'number' ? p : p.y, se = ds.errorBars ? ds.errorBars[k] : null;
    if (typeof p !== 'number') out.axes.x.data.push(p.x);
    out.axes.y.data.push(y);
    if (typeof se === 'number' && isFinite(se)) out.axes.y.data.push(y + se, y - se);
  });
  const r = ds.pointRadius || 0;
  c.getDatasetMeta(i).data.forEach((el, k) => {
    if (ds.type === 'line' || c.config.type === 'line' || c.config.type === 'bar') {
      if (el.x < a.left - 0.5 || el.x > a.right + 0.5) out.clipped.push([i, k, el.x, el.y]);
      return;
    }
    if (el.x - r < a.left - 0.5 || el.x + r > a.right + 0.5 ||
        el.y - r < a.top - 0.5 || el.y + r > a.bottom + 0.5) out.clipped.push([i, k, el.x, el.y, r]);
  });
});
return out;"""


def readable_ticks(ax):
    """1-2-5 times powers of ten on a log axis, or one step of 1, 2 or 5
    times a power of ten (on either axis)."""
    t = ax["ticks"]
    if len(t) < 2:
        return False
    if ax["type"] == "logarithmic" and all(
            any(abs(v / 10 ** math.floor(math.log10(v) + 1e-9) - m) < 1e-6
                for m in (1, 2, 5)) for v in t if v > 0):
        return True
    steps = [b - a for a, b in zip(t, t[1:])]
    st = steps[0]
    mant = st / 10 ** math.floor(math.log10(st) + 1e-9)
    return all(abs(x - st) <= 1e-6 * abs(st) for x in steps) and \
        any(abs(mant - m) < 1e-6 for m in (1, 2, 5))


def check_axes(f, b, canvas, zero_y=False):
    """The chart's axes span its data, padded (not snapped to decades),
    tick readably, and no point is clipped by the border."""
    info = b.js(AXES_JS, canvas)
    if not f.check(info is not None, "%s drawn" % canvas):
        return None
    for name, ax in info["axes"].items():
        if name == "x" and not ax["data"]:
            continue  # a bar chart's categories
        data = [v for v in ax["data"] if v is not None and
                (ax["type"] != "logarithmic" or v > 0)]
        lo, hi = min(data), max(data)
        if ax["type"] == "logarithmic":
            span = math.log10(hi / lo) or 0.2
            pad_lo, pad_hi = math.log10(lo / ax["min"]), math.log10(ax["max"] / hi)
        else:
            span = (hi - lo) or abs(hi) * 0.2 or 1
            pad_lo, pad_hi = lo - ax["min"], ax["max"] - hi
            if zero_y and name == "y" and ax["min"] == 0:
                pad_lo = 0
        f.check(-1e-9 <= pad_lo <= 0.0501 * span + 1e-12 and
                -1e-9 <= pad_hi <= 0.0501 * span + 1e-12,
                "%s %s ranged to its data [%.4g, %.4g]: axis [%.4g, %.4g]"
                % (canvas, name, lo, hi, ax["min"], ax["max"]))
        f.check(readable_ticks(ax) and len(ax["ticks"]) >= 3 and
                all(ax["min"] * (1 - 1e-9) <= v <= ax["max"] * (1 + 1e-9)
                    for v in ax["ticks"]),
                "%s %s ticks %s" % (canvas, name, ax["labels"]))
        f.check(bool(ax["title"]) and (name == "x" or "(" in ax["title"]),
                "%s %s titled with its unit: %r" % (canvas, name, ax["title"]))
    f.check(not info["clipped"], "%s: no point clipped: %s" % (canvas, info["clipped"][:3]))
    return info


def spectrum_want(sp, key, cumulative):
    """What the page should draw of the API's spectrum (see dashboard.js
    spectrumSeries): bins from one below the first non-empty to one above
    the last."""
    allc = sp["collisions_per_s"]
    nz = [k for k, v in enumerate(allc) if v > 0]
    k0, k1 = (max(0, nz[0] - 1), min(len(allc) - 1, nz[-1] + 1)) if nz else (0, len(allc) - 1)
    e, rate = sp["bin_edges_j"], sp[key]
    if cumulative:
        return [(e[k], sum(rate[k:])) for k in range(k0, k1 + 1)]
    return [(math.sqrt(e[k] * e[k + 1]), rate[k]) for k in range(k0, k1 + 1)]


def same_points(got, want, rel=1e-9):
    return len(got) == len(want) and all(
        close(p["x"], x, 1e-12) and close(p["y"], y, rel) for p, (x, y) in zip(got, want))


def check_spectra(f, b, job):
    """Per class (the API's plain arrays) and cumulative, each bin the
    API's; axes ranged to the non-empty bins."""
    b.until("const c = Chart.getChart(document.getElementById('cumulative-chart'));"
            " return c && c.data.datasets.length === 3", 30, "per-class spectra")
    sp = job["result"]["spectrum"]
    f.check(isinstance(sp.get("media_media"), list) and
            isinstance(sp.get("media_wall"), list), "the API's classes are plain arrays")
    for canvas, cum in (("spectrum-chart", False), ("cumulative-chart", True)):
        ds = chart(b, canvas)
        labels = [x["label"] for x in ds]
        f.check(labels == ["all contacts", "media–media", "media–wall"],
                "%s: three classes %s" % (canvas, labels))
        for x, key in zip(ds, ("collisions_per_s", "media_media", "media_wall")):
            want = spectrum_want(sp, key, cum)
            f.check(same_points(x["data"], want),
                    "%s %s: the API's bins (%d shown)" % (canvas, key, len(want)))
        info = check_axes(f, b, canvas, zero_y=True)
        if info and not cum:
            f.check(info["axes"]["x"]["type"] == "logarithmic", "log energy axis")
    total = sum(sp["collisions_per_s"])
    first = chart(b, "cumulative-chart")[0]["data"][0]["y"]
    f.check(close(first, total, 1e-9) and
            close(total, job["result"]["collision_frequency_hz"], 1e-6),
            "cumulative starts at the job's CF: %s %s" % (first, total))


def check_plot_axes(f, b, sweep_id):
    """The sweep's and the models' plots: ranged, readable, none clipped;
    the paper's P_total curve says what it models."""
    b.hash("#sweep/%d" % sweep_id)
    b.until("const c = Chart.getChart(document.getElementById('sweep-chart-power_drive'));"
            " return c && c.data.datasets[0].data.length === 4", 30, "sweep charts again")
    for key in ("power_drive", "power_normal", "collision_frequency", "se_normal_mean"):
        info = check_axes(f, b, "sweep-chart-" + key)
        if info and key == "power_drive":
            x = info["axes"]["x"]
            # 1200-1800 rpm: a decade-snapped axis would run 1000-10000
            f.check(x["min"] > 1100 and x["max"] < 1900, "speed axis %s-%s" % (x["min"], x["max"]))
    model = [x["label"] for x in chart(b, "sweep-chart-power_drive")
             if "burmeister" in x["label"]]
    f.check(model and "P_total" in model[0] and "not P_drive" in model[0],
            "the model drawn over P_drive says it models P_total: %s" % model)


def check_estimate(f, b, d):
    """Cost and ETA before submitting, from a dry run and the rate the
    newest done jobs measured; the
    cost is the one the job then carries."""
    b.hash("#submit")
    b.until("return !document.getElementById('view-submit').hidden", 10)
    spec = {"mill": "emax", "speed_rpm": "1500", "media_diameter_mm": "10",
            "filling_ratio": "0.05", "media_count": "", "seed": "31",
            "time.settle_s": "0.02", "time.warmup_s": "0.1", "time.measure_s": "0.2",
            "time.timestep_fraction": "", "contact.restitution": "",
            "contact.static_friction": "", "contact.rolling_friction": "",
            "output.frames.every_s": "0.05", "output.collisions.max_events": "40"}
    n_before = len(d.request("GET", "/v1/jobs?limit=200&view=summary")[2]["items"])
    body = {"mill": "emax", "speed_rpm": 1500, "media_diameter_mm": 10,
            "filling_ratio": 0.05, "seed": 31,
            "time": {"settle_s": 0.02, "warmup_s": 0.1, "measure_s": 0.2},
            "output": {"frames": {"every_s": 0.05}, "collisions": {"max_events": 40}}}
    st, _, dry = d.request("POST", "/v1/jobs?dry_run=true", body)
    f.check(st == 200 and dry["dry_run"] is True, "a dry run answers 200: %s" % st)
    b.fill("job-form", spec)
    est = b.until("const e = document.getElementById('job-estimate');"
                  " return +e.dataset.cost === arguments[0] && e.querySelector('.cost') && "
                  "[+e.dataset.cost, e.dataset.rate, e.dataset.eta, e.textContent]", 20,
                  "estimate", dry["cost"]["particle_steps"])
    f.check(len(d.request("GET", "/v1/jobs?limit=200&view=summary")[2]["items"]) == n_before,
            "the estimate queued nothing")
    newest = d.request("GET", "/v1/jobs?state=done&limit=5")[2]["items"]
    rates = sorted(j["result"]["performance"]["particle_steps_per_s"] for j in newest)
    n = len(rates)
    rate = rates[(n - 1) // 2] if n % 2 else (rates[n // 2 - 1] + rates[n // 2]) / 2
    f.check(close(float(est[1]), rate, 1e-6) and close(float(est[2]), est[0] / rate, 1e-6),
            "ETA from the rate of the newest done jobs %.4g: %s" % (rate, est[1:3]))
    b.submit("job-form")
    b.until("const n = document.getElementById('notice'); return !n.hidden && "
            "/job \\d+ queued/.test(n.textContent)", 20)
    job = d.request("GET", "/v1/jobs?limit=1")[2]["items"][0]
    f.check(job["cost"]["particle_steps"] == est[0] and job["spec"]["seed"] == 31 and
            job["spec"]["output"]["collisions"]["max_events"] == 40,
            "the estimated cost is the job's: %s vs %s" % (est[0], job["cost"]))
    f.check("particle-steps" in est[3] and re.search(r"about \d+:\d\d", est[3]),
            "estimate text %r" % est[3])
    return job["id"]


def check_outputs(f, b, d, job_id, shots):
    """frames.tar, collisions.csv and the log's truncation on the job page."""
    job = d.wait("/v1/jobs/%d" % job_id, lambda j: j["state"] == "done", 60, "outputs job")
    b.hash("#job/%d" % job_id)
    links = b.until("const a = [...document.querySelectorAll('#job-links a')];"
                    " return a.length === 5 && a.map(x => [x.textContent, x.getAttribute('href')])",
                    30, "five links")
    f.check(dict(links).get("frames.tar") == job["links"]["frames"] ==
            "/v1/jobs/%d/frames.tar" % job_id and
            dict(links).get("collisions.csv") == job["links"]["collisions"],
            "frames and collision links: %s" % links)
    kept = b.js("const o = document.getElementById('job-outputs');"
                " return [o.querySelector('.kept').textContent, o.querySelector('.events').textContent, o.textContent]")
    c = job["collisions"]
    f.check(int(kept[0]) == c["kept"] == 40 and int(kept[1]) == c["events"] and
            c["truncated"] and "truncated" in kept[2],
            "the log kept %s of %s (API %s)" % (kept[0], kept[1], c))
    st, h, body = d.request("GET", dict(links)["frames.tar"], raw=True)
    f.check(st == 200 and h["content-type"] == "application/x-tar" and len(body) > 1024,
            "frames.tar answers a tar")
    st, h, body = d.request("GET", dict(links)["collisions.csv"])
    f.check(st == 200 and body.count("\n") == 41, "collisions.csv: a header and 40 rows")
    b.js("document.getElementById('spectrum-chart').scrollIntoView()")
    shots("job-outputs")


def jobs_rows(b):
    return b.js("""return [...document.querySelectorAll('#jobs-table tr[data-id]')].map(r => ({
        id: +r.dataset.id, seed: r.querySelector('.seed').textContent,
        contact: r.querySelector('.contact').textContent,
        member: r.querySelector('.member').textContent}))""")


def check_notebook(f, b, d, sweep_id, diag_id):
    """The jobs list fits 1400 px and shows seed, contact parameters and
    membership; a diagnosis's re-runs are named as such."""
    b.size(1400)
    b.hash("#jobs")
    st, _, diag = d.request("GET", "/v1/diagnoses/%d" % diag_id)
    rerun = [r for r in diag["runs"] if r["kind"] == "friction"][0]
    b.until("const r = document.querySelector('#jobs-table tr[data-id=\"%d\"] .member');"
            " return r && r.textContent.includes('re-run')" % rerun["job_id"], 30,
            "memberships shown")
    w = b.js("const s = document.querySelector('#view-jobs .scroll');"
             " return [s.scrollWidth, s.clientWidth, document.documentElement.scrollWidth, innerWidth]")
    f.check(w[0] <= w[1] and w[2] <= w[3], "the jobs list fits 1400 px: %s" % w)
    rows = {r["id"]: r for r in jobs_rows(b)}
    page = d.request("GET", "/v1/jobs?view=summary&limit=50")[2]["items"]
    ok = bool(page)
    for j in page:
        r, c = rows.get(j["id"]), j["spec"]["contact"]
        ok = ok and r is not None and r["seed"] == str(j["spec"]["seed"]) and \
            r["contact"] == "e %s · μs %s · μr %s" % tuple(
                "%g" % c[k] for k in ("restitution", "static_friction", "rolling_friction"))
    f.check(ok, "seed and contact of every row are the API's")
    sw = d.request("GET", "/v1/sweeps/%d?view=summary" % sweep_id)[2]
    f.check(all(("sweep %d · point %d of 4" % (sweep_id, k + 1)) in rows[j["id"]]["member"]
                for k, j in enumerate(sw["jobs"])), "sweep membership")
    kinds = {"base": "baseline", "friction": "static friction %g re-run",
             "restitution": "restitution %g re-run"}
    listed = [r for r in diag["runs"] if r["job_id"] in rows]
    f.check(listed and all(("diagnosis %d · " % diag_id) +
                           (kinds[r["kind"]] % r["value"] if "%" in kinds[r["kind"]] else "baseline")
                           in rows[r["job_id"]]["member"] for r in listed),
            "diagnosis runs named by kind: %s" % [rows[r["job_id"]]["member"] for r in listed][:3])
    base = [r for r in diag["runs"] if r["kind"] == "base" and r["job_id"] in rows][0]
    fr = [r for r in diag["runs"] if r["kind"] == "friction" and r["job_id"] in rows
          and r["condition"] == base["condition"]][0]
    f.check(rows[base["job_id"]]["contact"] != rows[fr["job_id"]]["contact"] and
            "re-run" in rows[fr["job_id"]]["member"] and
            "re-run" not in rows[base["job_id"]]["member"],
            "a re-run does not look like its baseline: %s / %s" % (rows[base["job_id"]], rows[fr["job_id"]]))


def check_compare(f, b, d, ids, shots):
    """Up to 6 jobs chosen in the list, overlaid: spectra and the table."""
    b.hash("#jobs")
    b.until("return document.querySelector('#jobs-table input[data-compare]')", 20)
    every = b.js("return [...document.querySelectorAll('#jobs-table input[data-compare]')].map(x => +x.dataset.compare)")
    for i in every[:7]:
        b.js("const x = document.querySelector('#jobs-table input[data-compare=\"%d\"]');"
             " if (!x.disabled) x.click();" % i)
    n = b.js("return document.querySelectorAll('#jobs-table input[data-compare]:checked').length")
    f.check(n == 6, "at most 6 chosen: %d" % n)
    for i in every[:7]:  # clear, then choose the ones wanted
        b.js("const x = document.querySelector('#jobs-table input[data-compare=\"%d\"]');"
             " if (x.checked) x.click();" % i)
    for i in ids:
        b.js("document.querySelector('#jobs-table input[data-compare=\"%d\"]').click()" % i)
    b.js("document.getElementById('compare-go').click()")
    b.until("const c = Chart.getChart(document.getElementById('compare-spectrum-chart'));"
            " return c && c.data.datasets.length === %d" % len(ids), 30, "overlay")
    jobs = [d.request("GET", "/v1/jobs/%d" % i)[2] for i in ids]
    for key in ("collisions_per_s", "media_media"):
        b.js("const s = document.getElementById('compare-class'); s.value = arguments[0];"
             " s.dispatchEvent(new Event('change'))", key)
        for canvas, cum in (("compare-spectrum-chart", False), ("compare-cumulative-chart", True)):
            ds = chart(b, canvas)
            ok = len(ds) == len(jobs)
            for x, j in zip(ds, jobs):
                sp = j["result"]["spectrum"]
                got = {round(p["x"], 30): p["y"] for p in x["data"]}
                want = spectrum_want(sp, key, cum)
                ok = ok and x["label"].startswith("job %d" % j["id"]) and \
                    all(close(got.get(round(xx, 30), 0.0), yy) for xx, yy in want)
            f.check(ok, "%s %s: each job's bins" % (canvas, key))
        check_axes(f, b, "compare-spectrum-chart", zero_y=True)
    head = b.js("return [...document.querySelectorAll('#compare-table thead th.job')].map(t => +t.dataset.id)")
    f.check(head == ids, "one column a job: %s" % head)
    table = b.js("return [...document.querySelectorAll('#compare-table tbody tr')]"
                 ".map(r => [...r.cells].map(c => c.textContent.trim()))")
    rows = {r[0]: r[1:-1] for r in table}
    f.check(all(shown(rows["CF"][k].split(" ±")[0], j["result"]["collision_frequency_hz"]) and
                shown(rows["Pdrive"][k].split(" ±")[0], j["result"]["power_w"]["drive"]) and
                rows["seed"][k] == str(j["spec"]["seed"]) for k, j in enumerate(jobs)),
            "the table side by side is the API's: %s" % {k: rows[k] for k in ("CF", "Pdrive", "seed")})
    shots("compare")


GRIND_POWDER = {"mass_g": 5, "density_kg_m3": 2700, "bulk_porosity": 0.5,
                "feed": {"sizes_um": [100, 200, 400], "passing": [0, 0.3, 1]},
                "min_size_um": 0.5}


def check_grinding(f, b, d, ids, shots):
    """Grinding results on the page (docs/dashboard.md#grinding): one
    result's size distributions, one curve a time, equal to the API's; the
    x50(t) of several overlaid, chosen in the page's form, each curve the
    API's x50 at each time; a fit's measured points with σ as error bars
    against the fitted model's curves, one of each per measurement."""
    powder = dict(GRIND_POWDER, breakage={"model": "vogel_peukert",
                                          "f_mat_kg_per_j_m": 20,
                                          "x_wmin_j_m_per_kg": 0.002})
    times = [0, 0.1, 0.3, 1.0, 3.0]
    grinds = []
    for jid in ids:
        st, _, g = d.request("POST", "/v1/grinding",
                             {"job": jid, "powder": powder, "times_s": times})
        f.check(st == 200 and g.get("state") == "done",
                "grinding of job %d: %s %s" % (jid, st, g.get("error")))
        grinds.append(g)
    grinds = [g for g in grinds if g.get("state") == "done"]
    if len(grinds) < 2:
        return
    g0 = grinds[0]
    psd = g0["kinetics"]["psd"]
    b.hash("#grinding/%d" % g0["id"])
    b.until("const c = Chart.getChart(document.getElementById('grind-psd-chart'));"
            " return c && c.data.datasets.length === %d" % len(psd), 30, "psd chart")
    ds = chart(b, "grind-psd-chart")
    ok = len(ds) == len(times)
    for x, p in zip(ds, psd):
        want = sorted((s_, q) for s_, q in zip(p["sizes_um"], p["passing"]) if q > 0)
        got = [(pt["x"], pt["y"]) for pt in x["data"]]
        ok = ok and ("%g s" % p["t_s"]) in x["label"] and len(got) == len(want) and \
            all(close(a[0], w[0]) and close(a[1], w[1]) for a, w in zip(got, want))
    f.check(ok, "one curve a time (%d), each the API's passing" % len(times))
    check_axes(f, b, "grind-psd-chart", zero_y=True)
    table = b.js("return [...document.querySelectorAll('#grind-psd-table tbody tr')]"
                 ".map(r => [...r.cells].map(c => c.textContent.trim()))")
    f.check(len(table) == len(psd) and all(
        shown(r[2], p["x50_um"]) for r, p in zip(table, psd) if p["x50_um"] is not None),
        "the table's x50 are the API's: %s" % [r[2] for r in table])
    shots("grinding")

    # Several results overlaid, chosen in the list as jobs are for theirs:
    # the list is GET /v1/grinding's, newest first.
    b.hash("#grinding")
    want_ids = sorted((g["id"] for g in grinds), reverse=True)
    b.until("return [...document.querySelectorAll('#grinds-list input[data-grind]')]"
            ".map(x => +x.dataset.grind).join(',') === arguments[0]", 20,
            "grinding list", ",".join(str(i) for i in want_ids))
    for g in grinds:
        b.js("document.querySelector('#grinds-list input[data-grind=\"%d\"]').click()" % g["id"])
    label = b.js("return document.getElementById('grinds-go').textContent")
    f.check(label.startswith("x50(t) of %d chosen" % len(grinds)), "chosen: %r" % label)
    b.js("document.getElementById('grinds-go').click()")
    b.until("const c = Chart.getChart(document.getElementById('grinds-x50-chart'));"
            " return c && c.data.datasets.length === %d" % len(grinds), 30, "x50 chart")
    ds = chart(b, "grinds-x50-chart")
    ok = len(ds) == len(grinds)
    for x, g in zip(ds, grinds):
        want = [(p["t_s"], p["x50_um"]) for p in g["kinetics"]["psd"]
                if p["t_s"] > 0 and p["x50_um"] is not None]
        got = [(pt["x"], pt["y"]) for pt in x["data"]]
        ok = ok and x["label"].startswith("grinding %d" % g["id"]) and \
            len(got) == len(want) == len(times) - 1 and \
            all(close(a[0], w[0]) and close(a[1], w[1]) for a, w in zip(got, want))
    f.check(ok, "x50(t) of %d results, each equal to the API's" % len(grinds))
    st, _, lst = d.request("GET", "/v1/grinding?limit=2")
    f.check(st == 200 and [x["id"] for x in lst["items"]] == want_ids[:2] and
            all(x["state"] == "done" for x in lst["items"]),
            "GET /v1/grinding lists the newest first: %s" % lst)
    st, _, p = d.request("GET", "/v1/grinding?limit=0")
    f.check(st == 400 and p.get("field") == "limit", "a bad limit: %s %s" % (st, p))
    check_axes(f, b, "grinds-x50-chart")
    shots("grindings")

    # A fit: measured points of two jobs (the model's plus 2 % noise) with
    # their sigma, and the fitted model's curve of each measurement.
    meas = []
    for k, g in enumerate(grinds[:2]):
        for p in g["kinetics"]["psd"][2:4]:
            pts = [(x, q) for x, q in zip(p["sizes_um"], p["passing"])
                   if 2.0 <= x <= 300.0 and 0.01 < q < 0.95]
            pts.sort()
            meas.append({"conditions": g["job_id"], "powder": GRIND_POWDER,
                         "t_s": p["t_s"], "sizes_um": [x for x, _ in pts],
                         "passing": [q * (1 + 0.02 * math.sin(7 * i + k))
                                     for i, (_, q) in enumerate(pts)],
                         "sigma": [0.02 * q for _, q in pts]})
    st, _, gf = d.request("POST", "/v1/grinding/fits", {"measurements": meas})
    f.check(st == 200 and gf.get("state") == "done",
            "fit: %s %s" % (st, gf.get("error")))
    if gf.get("state") != "done":
        return
    curves = gf["fit"]["curves"]
    b.hash("#grinding-fit/%d" % gf["id"])
    b.until("const c = Chart.getChart(document.getElementById('gfit-chart'));"
            " return c && c.data.datasets.length === %d" % (2 * len(meas)), 30, "fit chart")
    ds = chart(b, "gfit-chart")
    measured = [x for x in ds if x["label"].endswith("measured")]
    fitted = [x for x in ds if x["label"].endswith("fitted")]
    f.check(len(measured) == len(meas) and len(fitted) == len(curves) == len(meas),
            "a measured and a fitted curve per measurement: %d, %d of %d" %
            (len(measured), len(fitted), len(meas)))
    f.check(all(x["errorBars"] == m["sigma"] and
                [(pt["x"], pt["y"]) for pt in x["data"]] ==
                list(zip(m["sizes_um"], m["passing"]))
                for x, m in zip(measured, meas)),
            "the measured points with their sigma as error bars")
    f.check(all([(pt["x"], pt["y"]) for pt in x["data"]] ==
                sorted((s_, q) for s_, q in zip(c["sizes_um"], c["passing"]) if q > 0)
                for x, c in zip(fitted, curves)),
            "the fitted curves are the API's")
    check_axes(f, b, "gfit-chart", zero_y=True)
    shots("grinding-fit")


def check_diagnosis_form(f, b, d, shots):
    """A set and its diagnosis created from the page; the diagnosis by
    conditions, with units and error bars, and its warnings if any."""
    b.hash("#diagnoses")
    b.until("return !document.getElementById('view-diagnoses').hidden", 10)
    lines = "\n".join("p%d, power_w, %s, 0.5, %d, 10, 0.3%s" % (n, v, n, ", holdout" if hold else "")
                      for n, v, hold in ((600, 14.62, False), (700, 22.05, False),
                                         (800, 30.03, False), (900, 39.01, True),
                                         (1000, 52.07, False), (1100, 68.34, False),
                                         (1200, 85.87, True)))
    b.fill("set-form", {"name": "from the page", "mill": "emax", "measurements": lines,
                        "windows.settle_s": "0.01", "windows.warmup_s": "0.05",
                        "windows.measure_s": "0.1", "friction_grid": "0.25",
                        "restitution_grid": "none", "replicates.baseline": "1",
                        "replicates.friction": "1", "replicates.restitution": "1"})
    b.d.find_element(By.CSS_SELECTOR, "#set-form button[name=diagnose]").click()
    note = b.until("const n = document.getElementById('notice'); return !n.hidden && "
                   "/diagnosis \\d+/.test(n.textContent) && n.textContent", 20, "diagnosis notice")
    diag_id = int(re.search(r"diagnosis (\d+)", note).group(1))
    dg = d.request("GET", "/v1/diagnoses/%d" % diag_id)[2]
    st, _, ex = d.request("GET", "/v1/experiments/%d" % dg["experiment_id"])
    f.check(ex["name"] == "from the page" and ex["measurements"] == 7 and
            [m["conditions"]["speed_rpm"] for m in ex["set"]["measurements"]] ==
            [600, 700, 800, 900, 1000, 1100, 1200] and
            sum(1 for m in ex["set"]["measurements"] if m.get("holdout")) == 2,
            "the set as typed: %s" % ex["name"])
    f.check(len(dg["runs"]) == 14 and
            sorted({r["kind"] for r in dg["runs"]}) == ["base", "friction"],
            "7 baselines and 7 friction re-runs: %d" % len(dg["runs"]))
    done = d.wait("/v1/diagnoses/%d" % diag_id, lambda x: x["state"] in ("done", "failed"),
                  150, "page diagnosis done")
    f.check(done["state"] == "done", "diagnosis done: %s" % done.get("error"))
    b.hash("#diagnosis/%d" % diag_id)
    b.until("return !document.getElementById('diagnosis-report').hidden && "
            "document.querySelectorAll('#diagnosis-jobs tbody tr').length === 14 && "
            "document.querySelector('#diagnosis-jobs td.cond').textContent", 30, "report")
    runs = b.js("return [...document.querySelectorAll('#diagnosis-jobs tbody tr')]"
                ".map(r => [...r.cells].map(c => c.textContent.trim()))")
    ok = True
    for row, r in zip(runs, done["runs"]):
        s = d.request("GET", "/v1/jobs/%d?view=summary" % r["job_id"])[2]["spec"]
        ok = ok and row[1] == "%g rpm · %g mm · φ %g" % (s["speed_rpm"], s["media_diameter_mm"],
                                                          s["filling_ratio"]) and \
            row[2] == ("baseline" if r["kind"] == "base" else
                       "static friction %g re-run" % r["value"]) and row[3] == str(s["seed"])
    f.check(ok, "runs named by conditions and kind: %s" % runs[:2])
    rep = done["report"]
    info = check_axes(f, b, "diagnosis-chart")
    if info:
        f.check("(power_w, W)" in info["axes"]["x"]["title"] and
                "(power_w, W)" in info["axes"]["y"]["title"], "units on both axes")
    ds = chart(b, "diagnosis-chart")
    fitted = [m for m in rep["gap"]["per_measurement"] if m["id"] not in rep["holdout"]["ids"]]
    f.check(all(close(e, m["simulated"] * m["sigma_log"]) for e, m in zip(ds[0]["errorBars"], fitted))
            and len(ds[0]["errorBars"]) == len(fitted), "error bars: σ of the log ratio")
    bars = chart(b, "diagnosis-errors-chart")
    f.check(all(close(e, m["sigma_log"]) for e, m in zip(bars[0]["errorBars"],
                                                         rep["gap"]["per_measurement"])),
            "error bars on the log errors")
    labels = b.js("return Chart.getChart(document.getElementById('diagnosis-errors-chart')).data.labels")
    f.check(labels[0] == ["p600", "600 rpm", "10 mm · φ 0.3"] and len(labels) == 7,
            "conditions, not indices: %s" % labels[:2])
    warn = b.js("const w = document.querySelector('#diagnosis-warnings .warnings');"
                " return w && [w.textContent, getComputedStyle(w).backgroundColor,"
                " [...w.querySelectorAll('a')].map(a => +a.textContent)]")
    api_w = done.get("warnings")
    if api_w:
        f.check(warn and warn[1] == "rgb(255, 244, 214)" and
                all(x["code"] in warn[0] for x in api_w) and
                sorted(warn[2]) == sorted(i for x in api_w for i in x.get("jobs", [])),
                "the diagnosis's warnings where its conclusion is: %s" % (warn and warn[0][:120]))
    else:
        f.check(warn is None, "no warnings box when the API gives none")
    shots("diagnosis-form")
    return diag_id


def sweep_jobs(d, sweep_id):
    return [j["id"] for j in d.request("GET", "/v1/sweeps/%d?view=summary" % sweep_id)[2]["jobs"]]


def check_outage(f, b, d, base):
    b.hash("#jobs")
    time.sleep(0.5)
    port = d.port
    t0 = time.time()
    d.stop()
    b.until("const u = document.getElementById('unreachable');"
            " return !u.hidden && u.textContent === 'service unreachable, retrying'",
            15, "unreachable message")
    # The page says unreachable while the service really is: a request of
    # our own is refused.
    try:
        d.request("GET", "/v1/jobs?limit=1")
        down = False
    except OSError:
        down = True
    f.check(down, "unreachable shown %.1f s after the stop, and the service "
            "refuses a request" % (time.time() - t0))
    d.start_on(port)
    t1 = time.time()
    b.until("return document.getElementById('unreachable').hidden", 15,
            "the message clears")
    st, _, _ = d.request("GET", "/v1/jobs?limit=1")
    f.check(st == 200, "cleared %.1f s after the restart, and the service "
            "answers (%d)" % (time.time() - t1, st))
    return t0, t1


def idle_bytes(f, b, d):
    """Bytes of the list's polls while nothing changes, from the browser's
    network events; against the full list the old page pulled."""
    b.hash("#jobs")
    time.sleep(2.5)
    b.drain()
    start = len(b.perf)
    time.sleep(6.5)
    b.drain()
    reqs, sizes, status = {}, {}, {}
    for m in b.perf[start:]:
        p = m.get("params", {})
        if m["method"] == "Network.requestWillBeSent":
            reqs[p["requestId"]] = p["request"]["url"]
        elif m["method"] == "Network.responseReceived":
            # Bytes received so far: the whole of a 304, which has no body.
            status[p["requestId"]] = p["response"]["status"]
            sizes[p["requestId"]] = p["response"]["encodedDataLength"]
        elif m["method"] == "Network.loadingFinished":
            sizes[p["requestId"]] = p["encodedDataLength"]
    polls = [(status.get(r), sizes.get(r)) for r, u in reqs.items()
             if "/v1/jobs?" in u and r in sizes]
    f.check(len(polls) >= 2 and all(s == 304 for s, _ in polls),
            "idle polls are 304: %s" % polls)
    per_poll = max(n for _, n in polls) if polls else 0
    c = d.conn()
    c.request("GET", "/v1/jobs?limit=50")
    r = c.getresponse()
    full = len(r.read()) + sum(len(k) + len(v) + 4 for k, v in r.getheaders())
    c.close()
    njobs = len(d.request("GET", "/v1/jobs?limit=50")[2]["items"])
    c = d.conn()
    c.request("GET", "/v1/jobs?limit=50&view=summary")
    r = c.getresponse()
    summary = len(r.read()) + sum(len(k) + len(v) + 4 for k, v in r.getheaders())
    c.close()
    print("bytes per idle poll: %d (304, from the browser's network events); "
          "a changed summary page: %d; the old page's full list: %d (%d jobs: "
          "%d and %d bytes a job)" % (per_poll, summary, full, njobs,
                                      summary // max(njobs, 1), full // max(njobs, 1)))
    f.check(0 < per_poll < 600, "an idle poll costs %d bytes" % per_poll)


def check_widths(f, b, shots_dir, base):
    for w in (800, 400):
        b.size(w)
        for view in ("#jobs", "#submit", "#models"):
            b.hash(view)
            time.sleep(0.6)
            over = b.js("return [document.documentElement.scrollWidth, window.innerWidth]")
            f.check(over[0] <= over[1], "%s at %d px: page %d px wide in a %d px window"
                    % (view, w, over[0], over[1]))
        scroll = b.js("const s = document.querySelector('#view-models .scroll');"
                      " return s && getComputedStyle(s).overflowX")
        f.check(scroll == "auto", "tables scroll in their box")
    b.hash("#jobs")
    time.sleep(0.6)
    b.shot(os.path.join(shots_dir, "jobs-400.png"))
    b.size(1400)


def check_console(f, b, base, outage, bad_posts):
    b.drain()
    bad = []
    for e in b.console:
        if e["level"] != "SEVERE":
            continue
        msg = e["message"]
        t = e["timestamp"] / 1000.0
        provoked_400 = e.get("source") == "network" and "status of 400" in msg and \
            any(u in msg for u in bad_posts)
        down = e.get("source") == "network" and "ERR_CONNECTION_REFUSED" in msg and \
            outage[0] - 1 <= t <= outage[1] + 5
        if not (provoked_400 or down):
            bad.append(msg)
    f.check(not bad, "no console errors: %s" % bad[:5])
    urls = [m["params"]["request"]["url"] for m in b.perf
            if m["method"] == "Network.requestWillBeSent"]
    # Every request of the page (about:blank before it is no request).
    outside = [u for u in urls if not u.startswith(base + "/")]
    f.check(urls and not outside, "%d requests, all to %s: %s" % (len(urls), base, outside[:5]))


def run(f, binary, shots_dir):
    for p in (CHROMIUM, CHROMEDRIVER):
        if not os.access(p, os.X_OK):
            f.check(False, "%s is missing (scripts/setup.sh installs chromium "
                           "and chromium-driver)" % p)
            return
    os.makedirs(shots_dir, exist_ok=True)
    tmp = tempfile.mkdtemp(prefix="millsim-browser-")
    msd.TMPDIRS.append(tmp)
    proxy = RefusingProxy()
    d = Daemon(binary, ["--workers", "2"], tmp=tmp).start()
    b = None
    t_start = time.time()
    try:
        b = Browser(proxy, tmp)
        base = "http://127.0.0.1:%d" % d.port

        def shots(name):
            time.sleep(0.3)
            b.shot(os.path.join(shots_dir, "%s-1400.png" % name))
            b.size(800)
            time.sleep(0.4)
            b.shot(os.path.join(shots_dir, "%s-800.png" % name))
            b.size(1400)
            time.sleep(0.2)

        b.go(base + "/")
        b.until("return typeof Chart === 'function' && "
                "!document.getElementById('view-jobs').hidden", 20, "page loaded")
        live_jobs(f, b, d, base)
        job_id, warned_id, sweep_id = submit_forms(f, b, d, base)
        shots("submit")
        d.wait("/v1/jobs?view=summary",
               lambda p: all(j["state"] not in ("queued", "running")
                             for j in p["items"]), 150, "all jobs final")
        check_lists(f, b, d, job_id, warned_id, sweep_id, shots)
        check_sweep(f, b, d, sweep_id, shots)
        check_job(f, b, d, job_id, warned_id, shots)
        check_models(f, b, d, shots)
        check_diagnosis(f, b, d, shots)
        check_plot_axes(f, b, sweep_id)
        out_id = check_estimate(f, b, d)
        check_outputs(f, b, d, out_id, shots)
        diag_id = check_diagnosis_form(f, b, d, shots)
        check_notebook(f, b, d, sweep_id, diag_id)
        check_compare(f, b, d, [job_id, out_id, sweep_jobs(d, sweep_id)[0]], shots)
        check_grinding(f, b, d, [job_id, out_id, sweep_jobs(d, sweep_id)[0]], shots)
        b.hash("#jobs")
        b.until("return document.querySelector('#jobs-table td.member')", 20)
        shots("jobs-notebook")
        outage = check_outage(f, b, d, base)
        idle_bytes(f, b, d)
        check_widths(f, b, shots_dir, base)
        check_console(f, b, base, outage, [base + "/v1/jobs", base + "/v1/sweeps"])
        f.check(not proxy.seen, "nothing left loopback: %s" % proxy.seen)
        print("browser test: %.1f s, screenshots in %s" % (time.time() - t_start,
                                                          shots_dir))
    finally:
        if b is not None:
            try:
                b.quit()
            except Exception:
                pass
        d.stop()
        proxy.close()


if __name__ == "__main__":
    # argv: MILLSIMD SHOTS_DIR
    msd.main(lambda f, binary: run(f, binary, sys.argv[2]), sys.argv)
