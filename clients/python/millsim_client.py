"""millsim_client.py — a client of millsimd for planning scripts (Python
3.9 and later, standard library only: urllib).

One method per route of the service (schema/openapi.json is the contract;
docs/service.md and docs/gap.md describe the fields; README.md beside this
file lists every call):

    c = Client("http://127.0.0.1:8080", token="...")  # or MILLSIM_TOKEN
    job, new = c.submit({"mill": "emax", "speed_rpm": 800,
                         "media_diameter_mm": 10, "filling_ratio": 0.3})
    job = c.wait_job(job["id"])
    job["result"]["power_w"]["drive"]

A planning script's round trip (docs/gap.md#plans):

    p = c.plan(4, experiment=lab_set)            # 200 done, or 202 pending
    if p["state"] not in ("done", "failed", "cancelled"):
        p = c.wait_plan(p["id"])
    p["next_experiments"]                        # at most 4 measurements

Examples: examples/gap_loop.py (diagnose, plan, measure with the virtual
lab, diagnose again) and examples/target_se.py (a target SE_normal at the
highest collision frequency for both mills: sweep, fit, transfer, DEM).

Authentication: a token (the `token` argument, else the MILLSIM_TOKEN
environment variable) is sent as `Authorization: Bearer <token>` on every
request; a daemon started with --token-file requires it on POST and
DELETE. Every POST carries an `Idempotency-Key` (a fresh random one per
call unless given), and a retry of that call sends the same key, so a
retried submit never queues a second job.

Errors: every failure raises MillsimError: an answer that is not 2xx
(with the problem+json fields type, title, status, detail, field), and a
daemon that cannot be reached or that cuts the answer (status None).
429 and 503 answers are retried, honouring Retry-After (seconds), up
to `retries` times with exponential backoff otherwise; so is a call that
got no answer, when sending it again is safe (a read, a DELETE, a POST
of a job or a mesh, or any call whose connection was refused). The
wait_* methods poll with backoff (0.2 s doubling to 5 s) until the
resource is final or `timeout` passes (then TimeoutError).

Ids: every id may be given as int or str (`c.job(1)`, `c.job("1")`).
"""
from __future__ import annotations

import csv
import http.client
import io
import json
import os
import secrets
import tarfile
import time
import urllib.error
import urllib.parse
import urllib.request
from typing import (Any, Callable, Dict, Iterator, List, Mapping,
                    NamedTuple, Optional, Union)

__all__ = ["Client", "MillsimError", "Submitted", "__version__"]
__version__ = "0.2.0"

FINAL_JOB = ("done", "failed", "cancelled")
FINAL_DIAGNOSIS = ("done", "failed", "cancelled")
FINAL_GRINDING = ("done", "failed")

Id = Union[int, str]
Json = Any

# Columns of a collision log (docs/collisions.md) that are integers, and
# the one that is text (side, top, bottom, mesh; empty for media-media).
_CSV_INT_COLUMNS = ("i", "j", "ended")
_CSV_TEXT_COLUMNS = ("wall",)


class MillsimError(Exception):
    """A failed call. `status`: the HTTP status, or None when no answer
    came (the daemon is down, refused the connection, or cut the answer);
    `type`, `title`, `detail` (what is wrong) and `field` (the JSON path
    or query parameter at fault, e.g. "measurements[1].sigma", or None)
    are the fields of the RFC 9457 problem document; `problem` is the
    whole document (a dict, empty when the answer had none)."""

    def __init__(self, status: Optional[int], problem: Any):
        self.status = status
        self.problem: Dict[str, Any] = (problem if isinstance(problem, dict)
                                        else {})
        self.type: Optional[str] = self.problem.get("type")
        self.title: Optional[str] = self.problem.get("title")
        self.detail: str = self.problem.get("detail", str(problem))
        self.field: Optional[str] = self.problem.get("field") or None
        super().__init__("%s %s%s" % (status if status is not None
                                      else "unreachable", self.detail,
                                      " (field %s)" % self.field
                                      if self.field else ""))


class Submitted(NamedTuple):
    """What submit() returns: the job object and whether it is a new job
    (`new`: HTTP 202) or one the daemon had already (False: 200, the same
    spec was submitted before and that job is returned)."""
    job: Dict[str, Any]
    new: bool


class _Answer(NamedTuple):
    status: int
    headers: Mapping[str, str]
    body: Any


def _seg(value: Id) -> str:
    """A path segment from an id given as int or str."""
    if isinstance(value, bool) or not isinstance(value, (int, str)):
        raise TypeError("an id is an int or a str, not %s" %
                        type(value).__name__)
    return urllib.parse.quote(str(value), safe="")


def _qval(value: Any) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    return str(value)


class Client:
    """A millsimd at `base_url` ("http://host:port"). `retries`: how often
    a 429, a 503 or a failed connection is retried; `timeout`: seconds per
    HTTP request; `sleep`: the function that waits (for tests); `token`:
    the bearer token (default: the MILLSIM_TOKEN environment variable,
    none when unset or empty)."""

    def __init__(self, base_url: str = "http://127.0.0.1:8080",
                 retries: int = 5, timeout: float = 30.0,
                 sleep: Callable[[float], None] = time.sleep, *,
                 token: Optional[str] = None):
        self.base = base_url.rstrip("/")
        self.retries = retries
        self.timeout = timeout
        self._sleep = sleep
        if token is None:
            token = os.environ.get("MILLSIM_TOKEN") or None
        self.token = token

    # ------------------------------------------------------------ HTTP
    def _call(self, method: str, path: str, body: Any = None,
              query: Optional[Mapping[str, Any]] = None,
              raw: Optional[bytes] = None,
              content_type: Optional[str] = None,
              idempotency_key: Optional[str] = None,
              accept: Optional[str] = None, decode: bool = True) -> _Answer:
        """One call with retries: the status, headers and body (parsed
        JSON, text, or bytes when decode is False)."""
        url = self.base + path
        if query:
            q = {k: _qval(v) for k, v in query.items() if v is not None}
            if q:
                url += "?" + urllib.parse.urlencode(q)
        data = raw
        if data is None and body is not None:
            data = json.dumps(body).encode()
            content_type = content_type or "application/json"
        if method == "POST" and idempotency_key is None:
            idempotency_key = secrets.token_hex(16)
        delay = 0.5
        for attempt in range(self.retries + 1):
            req = urllib.request.Request(url, data=data, method=method)
            if content_type is not None:
                req.add_header("Content-Type", content_type)
            if self.token:
                req.add_header("Authorization", "Bearer " + self.token)
            if idempotency_key is not None:
                req.add_header("Idempotency-Key", idempotency_key)
            if accept is not None:
                req.add_header("Accept", accept)
            last = attempt == self.retries
            try:
                with urllib.request.urlopen(req, timeout=self.timeout) as r:
                    payload = r.read()
                    return _Answer(r.status, r.headers,
                                   _decode(r.headers, payload)
                                   if decode else payload)
            except urllib.error.HTTPError as e:
                try:
                    payload = _decode(e.headers, e.read())
                except (OSError, http.client.HTTPException):
                    payload = {}
                if e.code in (429, 503) and not last:
                    self._sleep(_retry_after(e.headers, delay))
                    delay = min(2 * delay, 30.0)
                    continue
                if not isinstance(payload, dict) or "detail" not in payload:
                    payload = {"status": e.code, "title": e.reason,
                               "detail": "%s %s: %s" % (method, path, str(
                                   payload).strip()[:200] or e.reason)}
                raise MillsimError(e.code, payload) from None
            except (urllib.error.URLError, OSError,
                    http.client.HTTPException) as e:
                if not last and _resendable(method, path, e):
                    self._sleep(delay)
                    delay = min(2 * delay, 30.0)
                    continue
                why = getattr(e, "reason", None) or e
                raise MillsimError(None, {
                    "title": "unreachable",
                    "detail": "%s %s: no answer from %s: %s" %
                              (method, path, self.base, why)}) from None
        raise AssertionError("unreachable")

    def request(self, method: str, path: str, body: Any = None,
                query: Optional[Mapping[str, Any]] = None) -> Json:
        """One call: JSON in, JSON out (the parsed body, or text for a
        non-JSON answer). None values in `query` are left out and bools
        are sent as true/false. Retries 429/503 and failed connections
        (a POST with the same Idempotency-Key); raises MillsimError on any
        other failure."""
        return self._call(method, path, body, query).body

    def _wait(self, path: str, final: tuple, timeout: float) -> Json:
        deadline = time.monotonic() + timeout
        delay = 0.2
        while True:
            obj = self.request("GET", path)
            if obj.get("state") in final:
                return obj
            if time.monotonic() + delay > deadline:
                raise TimeoutError("%s: still %s after %g s" %
                                   (path, obj.get("state"), timeout))
            self._sleep(delay)
            delay = min(2 * delay, 5.0)

    # ------------------------------------------------------------ jobs
    def submit(self, spec: Mapping[str, Any],
               idempotency_key: Optional[str] = None) -> Submitted:
        """POST /v1/jobs. `spec`: a job spec (mill, speed_rpm,
        media_diameter_mm, filling_ratio, time {settle_s, warmup_s,
        measure_s}, seed, chamber, output {frames, collisions}, ...;
        docs/job-spec.md). `idempotency_key`: 1-64 of [A-Za-z0-9_-]
        (default: a fresh random key, reused by the retries of this call).
        Returns Submitted(job, new): new is True for a job this call queued
        (202), False when the daemon answered with an earlier job (200:
        the same spec is queued, running or done). The same key again
        replays the first answer, so a call repeated with its key says
        what the first said (docs/service.md#deduplication-and-idempotency)."""
        a = self._call("POST", "/v1/jobs", spec,
                       idempotency_key=idempotency_key)
        return Submitted(a.body, a.status == 202)

    def submit_job(self, spec: Mapping[str, Any],
                   idempotency_key: Optional[str] = None) -> Json:
        """POST /v1/jobs, as submit(), returning only the job object."""
        return self.submit(spec, idempotency_key).job

    def job(self, job_id: Id, view: Optional[str] = None) -> Json:
        """GET /v1/jobs/{id}: state, spec and, once done, result (power_w
        {drive, ...}, collision_frequency_hz, SE spectrum moments), links.
        `view`: "full" (default) or "summary" (the spec's setting nested
        under spec, no spectra; see
        docs/service.md#summaries-and-conditional-polls)."""
        return self.request("GET", "/v1/jobs/" + _seg(job_id),
                            query={"view": view})

    def jobs(self, state: Optional[str] = None, mill: Optional[str] = None,
             sweep: Optional[Id] = None, warned: Optional[bool] = None,
             view: Optional[str] = None, limit: Optional[int] = None,
             cursor: Optional[Id] = None) -> Json:
        """GET /v1/jobs: {items (newest first), next_cursor}. Filters:
        `state` (queued, running, done, failed, cancelled), `mill`
        (emax, planetary), `sweep` (the points of a sweep id), `warned`
        (True: jobs whose result has warnings; False: those without);
        `view` ("summary"); `limit` 1..500 (default 50); `cursor` (the
        previous page's next_cursor)."""
        return self.request("GET", "/v1/jobs", query={
            "state": state, "mill": mill, "sweep": sweep, "warned": warned,
            "view": view, "limit": limit, "cursor": cursor})

    def iter_jobs(self, **filters: Any) -> Iterator[Json]:
        """Every job matching the filters of jobs(), newest first, page
        after page (follows next_cursor)."""
        cursor = filters.pop("cursor", None)
        while True:
            page = self.jobs(cursor=cursor, **filters)
            yield from page["items"]
            cursor = page.get("next_cursor")
            if cursor is None:
                return

    def cancel_job(self, job_id: Id) -> Json:
        """DELETE /v1/jobs/{id}: 200 if it was queued, 202 if running
        (stops within a slice of compute); 409 (MillsimError) if ended."""
        return self.request("DELETE", "/v1/jobs/" + _seg(job_id))

    def spectrum(self, job_id: Id) -> Json:
        """GET /v1/jobs/{id}/spectrum: the stressing-energy spectrum of a
        done job (bins, per contact class; docs/collisions.md)."""
        return self.request("GET", "/v1/jobs/%s/spectrum" % _seg(job_id))

    def spectrum_csv(self, job_id: Id) -> str:
        """GET /v1/jobs/{id}/spectrum?format=csv: the same as CSV text."""
        return self.request("GET", "/v1/jobs/%s/spectrum" % _seg(job_id),
                            query={"format": "csv"})

    def wait_job(self, job_id: Id, timeout: float = 3600.0) -> Json:
        """Poll a job until done, failed or cancelled; returns it."""
        return self._wait("/v1/jobs/" + _seg(job_id), FINAL_JOB, timeout)

    # ------------------------------------------------ job outputs
    def frame(self, job_id: Id, name: str) -> bytes:
        """GET /v1/jobs/{id}/frames/{name}: one frame file of a job whose
        spec asked for output.frames: "run.pvd" (the time index) or
        media_NNNNNN.vtp / jar_NNNNNN.vtp (docs/frames.md#the-service)."""
        return self._call("GET", "/v1/jobs/%s/frames/%s" %
                          (_seg(job_id), _seg(name)), decode=False).body

    def frames(self, job_id: Id, dest: str) -> List[str]:
        """GET /v1/jobs/{id}/frames.tar, extracted into the folder `dest`
        (made if missing): returns the paths written, run.pvd first
        (dest/job-<id>/run.pvd, then the .vtp files it lists). Only plain
        files with relative names inside job-<id>/ are written; any other
        member fails the call (MillsimError) before anything is written."""
        data = self._call("GET", "/v1/jobs/%s/frames.tar" % _seg(job_id),
                          decode=False).body
        try:
            with tarfile.open(fileobj=io.BytesIO(data), mode="r:") as tar:
                members = tar.getmembers()
                for m in members:
                    parts = m.name.split("/")
                    if (not m.isfile() or m.name.startswith("/") or
                            len(parts) != 2 or parts[0] in ("", ".", "..")
                            or parts[1] in ("", ".", "..")):
                        raise MillsimError(None, {
                            "title": "bad archive",
                            "detail": "frames.tar of job %s: member %r is "
                                      "not a frame file" % (job_id, m.name)})
                written = []
                for m in members:
                    path = os.path.join(dest, *m.name.split("/"))
                    os.makedirs(os.path.dirname(path), exist_ok=True)
                    src = tar.extractfile(m)
                    with open(path, "wb") as out:
                        out.write(src.read() if src else b"")
                    written.append(path)
                return written
        except tarfile.TarError as e:
            raise MillsimError(None, {
                "title": "bad archive",
                "detail": "frames.tar of job %s: %s" % (job_id, e)}) from None

    def collisions_csv(self, job_id: Id, path: str) -> Dict[str, int]:
        """GET /v1/jobs/{id}/collisions.csv of a done job whose spec asked
        for output.collisions, written to the file `path` (through
        path + ".part", renamed once whole). Returns {"events": the
        events of the window, "kept": the rows written} (fewer kept than
        events when max_events cut the log; docs/collisions.md)."""
        a = self._call("GET", "/v1/jobs/%s/collisions.csv" % _seg(job_id),
                       decode=False)
        tmp = path + ".part"
        with open(tmp, "wb") as out:
            out.write(a.body)
        os.replace(tmp, path)
        return _collision_counts(a.headers, a.body)

    def collisions(self, job_id: Id) -> List[Dict[str, Union[int, float]]]:
        """The collision log of a done job as rows: one dict per event,
        keyed by the CSV header (t_start_s, t_end_s, i, j, wall,
        se_normal_j, se_total_j, v_normal_m_s, v_tangential_m_s,
        f_normal_peak_n, contact_x_m, contact_y_m, contact_z_m, ended);
        i, j (-1 for a wall) and ended are ints, wall a str (side, top,
        bottom, mesh; "" between two media), the rest floats (SI units)."""
        a = self._call("GET", "/v1/jobs/%s/collisions.csv" % _seg(job_id),
                       decode=False)
        rows = []
        for r in csv.DictReader(io.StringIO(a.body.decode("utf-8"))):
            rows.append({k: (v if k in _CSV_TEXT_COLUMNS else
                             int(v) if k in _CSV_INT_COLUMNS else float(v))
                         for k, v in r.items()})
        return rows

    # --------------------------------------------------------- meshes
    def upload_mesh(self, mesh: Union[str, bytes, os.PathLike]) -> Json:
        """POST /v1/meshes: a chamber mesh (binary STL, ASCII STL or OBJ),
        given as a file path or the file's bytes. Returns its summary: id
        (the file's SHA-256, for spec.chamber.mesh), format, triangles,
        vertices, bbox_min, bbox_max, closed, shells, flipped, open_edges,
        volume (docs/meshes.md#the-service). The same file again answers
        the same summary. A file the reader refuses is 422, field
        "body"."""
        if isinstance(mesh, (bytes, bytearray)):
            data = bytes(mesh)
        else:
            with open(mesh, "rb") as fh:
                data = fh.read()
        return self._call("POST", "/v1/meshes", raw=data,
                          content_type="application/octet-stream").body

    def mesh(self, mesh_id: str) -> Json:
        """GET /v1/meshes/{id}: the summary of a stored mesh."""
        return self.request("GET", "/v1/meshes/" + _seg(mesh_id))

    # ------------------------------------------------ sweeps and fits
    def submit_sweep(self, sweep: Mapping[str, Any]) -> Json:
        """POST /v1/sweeps. `sweep`: the job-spec fields plus speeds_rpm,
        media_diameters_mm, filling_ratios (lists): their grid."""
        return self.request("POST", "/v1/sweeps", sweep)

    def sweep(self, sweep_id: Id, view: Optional[str] = None) -> Json:
        """GET /v1/sweeps/{id}: its jobs' states and results (`view`:
        "summary" for job summaries)."""
        return self.request("GET", "/v1/sweeps/" + _seg(sweep_id),
                            query={"view": view})

    def sweeps(self, limit: Optional[int] = None,
               cursor: Optional[Id] = None) -> Json:
        """GET /v1/sweeps: {items, next_cursor}, newest first, each with
        id, mill, created_at, state, points, counts, warned, grid, links
        (no jobs: jobs(sweep=id) lists them)."""
        return self.request("GET", "/v1/sweeps",
                            query={"limit": limit, "cursor": cursor})

    def wait_sweep(self, sweep_id: Id, timeout: float = 3600.0) -> Json:
        """Poll a sweep until its state is done, failed or cancelled (every
        job final); returns it with its jobs and their results."""
        return self._wait("/v1/sweeps/" + _seg(sweep_id), FINAL_JOB, timeout)

    def fit(self, body: Mapping[str, Any]) -> Json:
        """POST /v1/fits. `body`: quantity, vary, and sweep_id, jobs or
        filter: a power law ln Q = ln k + a ln n + ... over finished jobs
        (exponents with standard errors, R^2), and `warnings`: one
        {code, detail, jobs} per warning code of the fitted jobs, [] when
        none."""
        return self.request("POST", "/v1/fits", body)

    def fits(self, mill: Optional[str] = None,
             quantity: Optional[str] = None) -> Json:
        """GET /v1/fits: stored fits, newest first."""
        return self.request("GET", "/v1/fits",
                            query={"mill": mill, "quantity": quantity})

    def get_fit(self, fit_id: Id) -> Json:
        """GET /v1/fits/{id}: residuals and covariance."""
        return self.request("GET", "/v1/fits/" + _seg(fit_id))

    def models(self) -> Json:
        """GET /v1/models: the built-in paper models."""
        return self.request("GET", "/v1/models")

    def predict(self, **query: Any) -> Json:
        """GET /v1/predict?mill=&speed_rpm=&media_diameter_mm=&
        filling_ratio=&model=&powder_mass_g=&grinding_time_s=&
        active_mass_g=: stressing conditions and power from a model,
        without DEM. `model` in the reply says which: the built-in model
        unless `model=` names another."""
        return self.request("GET", "/v1/predict", query=query)

    def transfer(self, body: Mapping[str, Any]) -> Json:
        """POST /v1/transfer. `body`: source, target, objective, power,
        tolerance, confirm, ...: settings of a target mill that reproduce
        a source's stressing conditions. The reply names `source_model`
        and `target_model` (the built-ins unless source.model /
        target.model name others) and carries `warnings`, {code, detail,
        jobs} of the confirming jobs and of a named fit."""
        return self.request("POST", "/v1/transfer", body)

    def get_transfer(self, transfer_id: Id) -> Json:
        """GET /v1/transfer/{id}: predicted and confirmed side by side."""
        return self.request("GET", "/v1/transfer/" + _seg(transfer_id))

    # --------------------------------------------- the gap diagnosis
    def add_experiment(self, experiment_set: Mapping[str, Any]) -> Json:
        """POST /v1/experiments. `experiment_set`: {name, measurements:
        [{id, conditions, observable, value, sigma | series, sigma_c,
        sigma_level_rel, coolant, ambient_c, holdout}]} (docs/gap.md)."""
        return self.request("POST", "/v1/experiments", experiment_set)

    def experiment(self, exp_id: Id) -> Json:
        """GET /v1/experiments/{id}: the set and its diagnoses."""
        return self.request("GET", "/v1/experiments/" + _seg(exp_id))

    def experiments(self, limit: Optional[int] = None,
                    cursor: Optional[Id] = None) -> Json:
        """GET /v1/experiments: newest first, without the sets."""
        return self.request("GET", "/v1/experiments",
                            query={"limit": limit, "cursor": cursor})

    def diagnose(self, experiment: Optional[Mapping[str, Any]] = None,
                 experiment_id: Optional[Id] = None,
                 options: Optional[Mapping[str, Any]] = None) -> Json:
        """POST /v1/diagnoses with an inline set or a stored one's id, and
        options (windows, replicates, friction_grid, restitution_grid,
        max_causes, next {budget, new_conditions}). Returns the diagnosis
        (id, state, progress, runs, and report once done; `warnings`, null
        until then: {code, detail, runs, jobs} per warning code of its
        runs)."""
        body: Dict[str, Any] = {}
        if experiment is not None:
            body["experiment"] = experiment
        if experiment_id is not None:
            body["experiment_id"] = _int_id(experiment_id)
        if options is not None:
            body["options"] = options
        return self.request("POST", "/v1/diagnoses", body)

    def diagnosis(self, diag_id: Id) -> Json:
        """GET /v1/diagnoses/{id}. Its report: gap, where, candidates,
        cause, causes, param_correlations, causes_excluded, holdout
        (shrink, noise_floor, shrink_explainable), next_experiments."""
        return self.request("GET", "/v1/diagnoses/" + _seg(diag_id))

    def diagnoses(self, experiment_id: Optional[Id] = None,
                  state: Optional[str] = None, limit: Optional[int] = None,
                  cursor: Optional[Id] = None) -> Json:
        """GET /v1/diagnoses: newest first, with cause and shrink."""
        return self.request("GET", "/v1/diagnoses", query={
            "experiment_id": experiment_id, "state": state, "limit": limit,
            "cursor": cursor})

    def cancel_diagnosis(self, diag_id: Id) -> Json:
        """DELETE /v1/diagnoses/{id}."""
        return self.request("DELETE", "/v1/diagnoses/" + _seg(diag_id))

    def wait_diagnosis(self, diag_id: Id, timeout: float = 3600.0) -> Json:
        """Poll a diagnosis until done, failed or cancelled; returns it."""
        return self._wait("/v1/diagnoses/" + _seg(diag_id), FINAL_DIAGNOSIS,
                          timeout)

    def next_experiments(self, diag_id: Id,
                         timeout: float = 3600.0) -> List[Json]:
        """The report's next_experiments of a diagnosis, once done (the
        measurements that would settle its open questions; plan() asks
        for them alone, with a budget)."""
        d = self.wait_diagnosis(diag_id, timeout)
        return (d.get("report") or {}).get("next_experiments", [])

    # --------------------------------------------------------- plans
    def plan(self, budget: int,
             experiment: Optional[Mapping[str, Any]] = None,
             experiment_id: Optional[Id] = None,
             new_conditions: Optional[int] = None,
             options: Optional[Mapping[str, Any]] = None) -> Json:
        """POST /v1/plans: the next measurements of a set, for a budget,
        without the diagnosis report (docs/gap.md#plans). `budget`: how
        many measurements to propose at most (1..16); `new_conditions`: how
        many of them may be at conditions the set has no DEM runs for
        (0..16, default 2); an inline set (`experiment`) or a stored one's
        id (`experiment_id`); `options`: those of a diagnosis except
        `next`. Returns the plan: {id, experiment_id, state (queued |
        running | done | failed | cancelled), progress, budget,
        new_conditions, options, jobs {total, queued, running, done,
        failed}, job_ids, cause, causes, significant, next_experiments,
        next_questions, next_dem_runs, warnings (of its runs, as a
        diagnosis's), error, links {self, diagnosis,
        experiment}}. With every DEM run done it is done at once (HTTP
        200); else it is pending (202) and wait_plan() polls it. Each item
        of next_experiments: rank, observable, conditions (a job spec plus
        chambers), duration_s (a temperature_series), sigma {relative,
        absolute_w | per_reading_c, assumed}, question (index into
        next_questions), separates {kind, a, b},
        expected_chi2_separation, cumulative_chi2_separation, dem
        (planned | interpolated). next_questions: kind, a, b, threshold,
        now, after. next_dem_runs: the job specs the new conditions
        need (listed, not queued)."""
        body: Dict[str, Any] = {"budget": budget}
        if experiment is not None:
            body["experiment"] = experiment
        if experiment_id is not None:
            body["experiment_id"] = _int_id(experiment_id)
        if new_conditions is not None:
            body["new_conditions"] = new_conditions
        if options is not None:
            body["options"] = options
        return self.request("POST", "/v1/plans", body)

    def get_plan(self, plan_id: Id) -> Json:
        """GET /v1/plans/{id}: the plan as plan() returns it."""
        return self.request("GET", "/v1/plans/" + _seg(plan_id))

    def wait_plan(self, plan_id: Id, timeout: float = 3600.0) -> Json:
        """Poll a plan until done, failed or cancelled; returns it."""
        return self._wait("/v1/plans/" + _seg(plan_id), FINAL_DIAGNOSIS,
                          timeout)

    # ------------------------------------------------------- grinding
    def grind(self, job: Union[Id, Mapping[str, Any]],
              powder: Mapping[str, Any], times_s: List[float],
              target_x50_um: Optional[float] = None, wait: bool = True,
              timeout: float = 3600.0) -> Json:
        """POST /v1/grinding (docs/grinding.md): the breakage kinetics of
        `powder` (mass_g, density_kg_m3, bulk_porosity, feed {sizes_um,
        passing}, breakage {model, ...}) under the stressing conditions of
        `job` (a job id, or a job spec, queued as submit_job queues it) at
        the grinding times `times_s`, and the time to `target_x50_um`.
        With wait (the default) polls until done or failed and returns the
        grinding with its kinetics (psd per time: passing, x10/x50/x90_um,
        specific energies, stressing number; time_to_target_s); without,
        returns it as accepted (state queued, running or done)."""
        if not isinstance(job, Mapping):
            job = _int_id(job)
        g = self.request("POST", "/v1/grinding", {
            "job": job, "powder": powder, "times_s": list(times_s),
            "target_x50_um": target_x50_um})
        if not wait or g.get("state") in FINAL_GRINDING:
            return g
        return self.wait_grinding(g["id"], timeout)

    def grinding(self, grinding_id: Id) -> Json:
        """GET /v1/grinding/{id}: state, request, kinetics once done."""
        return self.request("GET", "/v1/grinding/" + _seg(grinding_id))

    def wait_grinding(self, grinding_id: Id,
                      timeout: float = 3600.0) -> Json:
        """Poll a grinding until done or failed; returns it."""
        return self._wait("/v1/grinding/" + _seg(grinding_id),
                          FINAL_GRINDING, timeout)

    def grind_fit(self, measurements: List[Mapping[str, Any]],
                  wait: bool = True, timeout: float = 3600.0,
                  fit: Optional[List[str]] = None) -> Json:
        """POST /v1/grinding/fits (docs/grinding.md#the-fit): the
        Vogel-Peukert f_mat and x_wmin of a material fitted to measured
        size distributions, each {conditions: job id or job spec, powder
        (without breakage), t_s, sizes_um, passing, sigma}; fit names any
        of "phi", "gamma", "beta" of Austin's breakage function to fit as
        well. With wait (the default) polls until done or failed; the fit
        has the parameters, their standard errors and correlations, whether
        they are identifiable, chi2, and the held-out error of each
        condition."""
        body: Dict[str, Any] = {"measurements": list(measurements)}
        if fit is not None:
            body["fit"] = list(fit)
        g = self.request("POST", "/v1/grinding/fits", body)
        if not wait or g.get("state") in FINAL_GRINDING:
            return g
        return self._wait("/v1/grinding/fits/" + _seg(g["id"]),
                          FINAL_GRINDING, timeout)

    def grinding_fit(self, fit_id: Id) -> Json:
        """GET /v1/grinding/fits/{id}: state, job_ids, fit once done."""
        return self.request("GET", "/v1/grinding/fits/" + _seg(fit_id))

    # --------------------------------------------------------- system
    def health(self) -> Json:
        """GET /healthz: {status, version, executor, disk, ...}
        (docs/service.md#health). A draining daemon answers 503, which
        is retried and then raised."""
        return self.request("GET", "/healthz")

    def metrics(self) -> str:
        """GET /metrics: the Prometheus text (docs/service.md#metrics)."""
        return self.request("GET", "/metrics")

    def openapi(self) -> Json:
        """GET /openapi.json: the daemon's contract (OpenAPI 3.1)."""
        return self.request("GET", "/openapi.json")


# POSTs whose repeat the daemon answers with the first one's resource:
# /v1/jobs honours the Idempotency-Key; a mesh is stored under its hash.
_KEYED_POSTS = ("/v1/jobs", "/v1/meshes")


def _resendable(method: str, path: str, exc: BaseException) -> bool:
    """May a call that failed without an HTTP answer be sent again? Reads
    and DELETE (idempotent), the keyed POSTs, and any call whose
    connection was refused (it never reached the daemon). Another POST
    that may have arrived is not repeated: it could make a second
    sweep, fit or diagnosis."""
    reason = getattr(exc, "reason", exc)
    if method != "POST" or path in _KEYED_POSTS:
        return True
    return isinstance(reason, ConnectionRefusedError)


def _int_id(value: Id) -> int:
    """An id for a JSON body, where the daemon wants a number."""
    if isinstance(value, bool) or not isinstance(value, (int, str)):
        raise TypeError("an id is an int or a str, not %s" %
                        type(value).__name__)
    try:
        return int(value)
    except ValueError:
        raise TypeError("an id is a whole number, not %r" % value) from None


def _collision_counts(headers: Mapping[str, str],
                      body: bytes) -> Dict[str, int]:
    rows = max(0, body.count(b"\n") - 1)

    def num(name: str) -> int:
        try:
            return int(headers.get(name) or rows)
        except ValueError:
            return rows
    return {"events": num("X-Collision-Events"), "kept": rows}


def _decode(headers: Any, raw: bytes) -> Any:
    ctype = (headers.get("Content-Type") or "") if headers else ""
    text = raw.decode("utf-8", "replace")
    if "json" in ctype:
        try:
            return json.loads(text)
        except ValueError:
            return text
    return text


def _retry_after(headers: Any, default: float) -> float:
    v = headers.get("Retry-After") if headers else None
    try:
        return max(0.0, float(v))
    except (TypeError, ValueError):
        return default
