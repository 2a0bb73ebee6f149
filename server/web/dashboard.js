/*
 * dashboard.js — the millsim dashboard (served by millsimd at /, embedded
 * at build time with Debian's Chart.js; nothing comes from elsewhere).
 *
 * One ES module, no framework. A view per location hash (#jobs, #job/N,
 * #sweeps, #sweep/N, #submit, #models, #diagnoses, #diagnosis/N); the
 * shown view's refresh() runs now and every POLL_MS. Every GET carries
 * the ETag of its last answer, so an unchanged list is a 304 of a few
 * hundred bytes; a job's full result (with its spectrum) is fetched once,
 * when it is final. A failed request shows "service unreachable,
 * retrying" until one succeeds. Errors of a submit are the service's own
 * problem+json detail, shown at the field it names.
 */
const POLL_MS = 2000;

const $ = (s, r = document) => r.querySelector(s);
const $$ = (s, r = document) => Array.from(r.querySelectorAll(s));
/* formats and plots: server/web/dashboard_plot.js */
const { num, esc, fmt, COLORS, plot, scales, titled } = window.msplot;

/* ------------------------------------------------------------ formats */

const pm = (v, se) => num(se) ? `${fmt(v)} <span class="pm">± ${fmt(se, 2)}</span>` : fmt(v);

function when(iso) {
  if (!iso) return "";
  const d = new Date(iso), now = new Date();
  const t = d.toTimeString().slice(0, 8);
  const day = d.toDateString() === now.toDateString() ? "" : d.toISOString().slice(0, 10) + " ";
  return `<span title="${esc(iso)}">${day}${t}</span>`;
}

function duration(s) {
  if (!num(s)) return "";
  s = Math.round(s);
  const h = Math.floor(s / 3600), m = Math.floor((s % 3600) / 60), r = s % 60;
  return (h ? h + ":" + String(m).padStart(2, "0") : m) + ":" + String(r).padStart(2, "0");
}

function stateCell(j) {
  const cls = `l state-${esc(j.state)}`;
  if (j.state === "running") {
    const p = Math.round(100 * (j.progress || 0));
    const eta = num(j.eta_s) ? ` · ETA ${duration(j.eta_s)}` : "";
    return `<td class="${cls}">running <progress value="${j.progress || 0}" max="1"></progress> ${p} %${eta}</td>`;
  }
  if (j.state === "queued")
    return `<td class="${cls}">queued${j.queue_position ? ` · #${j.queue_position} in queue` : ""}</td>`;
  const err = j.error ? `: <span class="wrap">${esc(j.error)}</span>` : "";
  return `<td class="${cls}">${esc(j.state)}${err}</td>`;
}

const warningsOf = (j) => (j.result && j.result.warnings) || [];
function warnCell(j) {
  const w = warningsOf(j);
  if (!w.length) return `<td class="l"></td>`;
  const title = w.map((x) => x.code + ": " + x.detail).join("\n");
  return `<td class="l warn" title="${esc(title)}">⚠ ${w.map((x) => esc(x.code)).join(", ")}</td>`;
}
function warningsBox(w) {
  if (!w || !w.length) return "";
  return `<div class="warnings"><b>⚠ Do not trust this result blindly:</b><ul>` +
    w.map((x) => `<li><b>${esc(x.code)}</b>: ${esc(x.detail)}</li>`).join("") + "</ul></div>";
}
/* The warnings of a conclusion (a fit, transfer, diagnosis or plan that
 * rests on warned results: [{code, detail, jobs: [ids]}]), amber like a
 * job's, with links to the warned jobs; nothing when the reply has none
 * (or is of a daemon that does not send the field). */
function conclusionWarnings(w, what) {
  if (!Array.isArray(w) || !w.length) return "";
  return `<div class="warnings conclusion"><b>⚠ This ${esc(what)} rests on warned results:</b><ul>` +
    w.map((x) => `<li><b class="code">${esc(x.code)}</b>: ${esc(x.detail)}` +
      (Array.isArray(x.jobs) && x.jobs.length ? ` (jobs ${x.jobs.map((id) => `<a href="#job/${+id}">${+id}</a>`).join(", ")})` : "") +
      "</li>").join("") + "</ul></div>";
}

/* --------------------------------------------------------------- HTTP */

const tagged = new Map(); /* url -> {etag, data}: the last 200 of a GET */

function showUnreachable(on) {
  $("#unreachable").hidden = !on;
}

/* GET url as JSON, conditional on its last ETag. -> {status, data}. */
async function get(url) {
  const last = tagged.get(url);
  const headers = last ? { "If-None-Match": last.etag } : {};
  let r;
  try {
    r = await fetch(url, { headers, cache: "no-store" });
  } catch (e) {
    showUnreachable(true);
    throw e;
  }
  showUnreachable(false);
  if (r.status === 304 && last) return { status: 200, data: last.data };
  const data = await r.json().catch(() => null);
  const etag = r.headers.get("ETag");
  if (r.ok && etag) tagged.set(url, { etag, data });
  return { status: r.status, data };
}

/* POST or DELETE with the token typed in. -> {status, data}. */
async function send(method, url, body) {
  const headers = {};
  const token = $("#token").value.trim();
  if (token) headers.Authorization = "Bearer " + token;
  if (body !== undefined) headers["Content-Type"] = "application/json";
  let r;
  try {
    r = await fetch(url, { method, headers, body: body === undefined ? undefined : JSON.stringify(body) });
  } catch (e) {
    showUnreachable(true);
    throw e;
  }
  showUnreachable(false);
  return { status: r.status, data: await r.json().catch(() => null) };
}

function notice(html, existing = false) {
  const n = $("#notice");
  n.innerHTML = html;
  n.classList.toggle("existing", existing);
  n.hidden = !html;
}

/* -------------------------------------------------------------- views */

const views = {};
let current = null, timer = null;

function route() {
  const [name, arg] = (location.hash.slice(1) || "jobs").split("/");
  const view = views[name] ? name : "jobs";
  $$(".view").forEach((s) => { s.hidden = s.id !== "view-" + view; });
  $$("#nav a").forEach((a) => a.classList.toggle("active", a.dataset.view === view ||
    a.dataset.view + "s" === view || (a.dataset.view === "diagnoses" && view === "diagnosis")));
  current = { name: view, arg, done: false };
  notice("");
  if (views[view].enter) views[view].enter(arg);
  tick();
}

/* Refresh the shown view; again in POLL_MS unless it said it is final. */
async function tick() {
  clearTimeout(timer);
  const me = current;
  try {
    await views[me.name].refresh(me.arg, me);
  } catch (e) {
    if (!(e instanceof TypeError)) console.warn(e);
  }
  if (me === current && !me.done) timer = setTimeout(tick, POLL_MS);
}

/* --------------------------------------------------------------- jobs */

const jobsPages = [null]; /* cursor stack: index 0 is the newest page */

function jobsUrl() {
  const f = new FormData($("#job-filters"));
  const q = new URLSearchParams({ view: "summary", limit: f.get("limit") || "50" });
  for (const k of ["state", "mill", "sweep"]) if (f.get(k)) q.set(k, f.get(k).trim());
  if (f.get("warned")) q.set("warned", "true");
  const cursor = jobsPages[jobsPages.length - 1];
  if (cursor) q.set("cursor", cursor);
  return "/v1/jobs?" + q;
}

/* Which sweep or diagnosis each listed job belongs to (job id -> text),
 * from the newest 20 sweeps and diagnoses, re-read at most every 10 s
 * (304s while nothing changed). A diagnosis's re-runs are named as such:
 * "diagnosis 2 · static friction 0.25 re-run". */
const member = new Map();
let memberAt = 0;
async function memberships() {
  if (Date.now() - memberAt < 10000) return;
  memberAt = Date.now();
  const [sw, dg] = await Promise.all([get("/v1/sweeps"), get("/v1/diagnoses")]);
  const next = new Map(), add = (id, text) => next.set(id, (next.has(id) ? next.get(id) + "; " : "") + text);
  await Promise.all([
    ...((sw.status === 200 && sw.data.items) || []).slice(0, 20).map(async (x) => {
      const r = await get(`/v1/sweeps/${x.id}?view=summary`);
      if (r.status === 200) r.data.jobs.forEach((j, k) => add(j.id, `sweep ${x.id} · point ${k + 1} of ${r.data.jobs.length}`));
    }),
    ...((dg.status === 200 && dg.data.items) || []).slice(0, 20).map(async (x) => {
      const r = await get(`/v1/diagnoses/${x.id}`);
      if (r.status === 200) for (const run of r.data.runs) add(run.job_id, `diagnosis ${x.id} · ${window.msapp.runText(run)}`);
    }),
  ]);
  member.clear();
  for (const [k, v] of next) member.set(k, v);
}

/* "e 0.47 · μs 0.58 · μr 0.05" of a spec's contact. */
const contactText = (c) => !c ? "" :
  `e ${fmt(c.restitution)} · μ<sub>s</sub> ${fmt(c.static_friction)} · μ<sub>r</sub> ${fmt(c.rolling_friction)}`;

/* The jobs chosen for the overlay (at most 6), kept across pages. */
const chosen = new Set();
const MAX_CHOSEN = 6;
function chosenUpdate() {
  $("#compare-go").disabled = chosen.size < 1;
  $("#compare-go").textContent = `compare ${chosen.size} chosen` + (chosen.size >= MAX_CHOSEN ? " (at most 6)" : "");
  $$("#jobs-table input[data-compare]").forEach((c) => { c.disabled = !c.checked && chosen.size >= MAX_CHOSEN; });
}

function jobRow(j) {
  const s = j.spec || {}, r = j.result || {}, se = r.stderr || {};
  const sen = r.stressing_energy_j || {}, p = r.power_w || {};
  const fill = num(s.filling_ratio) ? "φ " + fmt(s.filling_ratio) + " (" + fmt(s.media_count) + ")" : fmt(s.media_count) + " media";
  const live = j.state === "queued" || j.state === "running";
  const box = `<input type="checkbox" data-compare="${j.id}" aria-label="compare job ${j.id}"${chosen.has(j.id) ? " checked" : ""}>`;
  return `<tr data-id="${j.id}" class="${warningsOf(j).length ? "warned" : ""}">
    <td>${box}</td><td><a href="#job/${j.id}">${j.id}</a></td>${stateCell(j)}${warnCell(j)}
    <td class="l setting">${esc(j.mill)} · ${fmt(s.speed_rpm)} rpm · ${fmt(s.media_diameter_mm)} mm · ${fill}</td>
    <td class="seed">${fmt(s.seed)}</td><td class="l contact">${contactText(s.contact)}</td>
    <td class="l member">${esc(member.get(j.id) || "")}</td>
    <td>${pm(r.collision_frequency_hz, se.collision_frequency_hz)}</td><td>${pm(sen.normal_mean, se.normal_mean)}</td>
    <td>${pm(p.normal, se.power_normal)}</td><td>${pm(p.drive, se.power_drive)}</td>
    <td class="l times">${when(j.created_at)}<br>${when(j.finished_at)}</td>
    <td>${live ? `<button type="button" data-cancel="${j.id}">cancel</button>` : ""}</td></tr>`;
}

views.jobs = {
  async refresh() {
    const { status, data } = await get(jobsUrl());
    if (status !== 200) {
      $("#jobs-page").textContent = (data && data.detail) || "HTTP " + status;
      return;
    }
    await memberships().catch(() => {});
    $("#jobs-table tbody").innerHTML = data.items.map(jobRow).join("") ||
      `<tr><td class="l" colspan="14">no jobs${jobsPages.length > 1 ? " on this page" : " yet: submit one"}</td></tr>`;
    chosenUpdate();
    $("#jobs-older").disabled = !data.next_cursor;
    $("#jobs-older").dataset.cursor = data.next_cursor || "";
    $("#jobs-newer").disabled = jobsPages.length === 1;
    $("#jobs-page").textContent = `page ${jobsPages.length}`;
  },
};

$("#jobs-table").addEventListener("change", (e) => {
  const id = e.target.dataset && +e.target.dataset.compare;
  if (!id) return;
  if (e.target.checked && chosen.size < MAX_CHOSEN) chosen.add(id);
  else { chosen.delete(id); e.target.checked = false; }
  chosenUpdate();
});
$("#compare-go").addEventListener("click", () => { location.hash = "#compare/" + [...chosen].join(","); });
$("#job-filters").addEventListener("input", () => { jobsPages.length = 1; tick(); });
$("#job-filters").addEventListener("submit", (e) => e.preventDefault());
$("#jobs-older").addEventListener("click", (e) => { jobsPages.push(e.target.dataset.cursor); tick(); });
$("#jobs-newer").addEventListener("click", () => { if (jobsPages.length > 1) jobsPages.pop(); tick(); });
$("#jobs-table").addEventListener("click", async (e) => {
  const id = e.target.dataset && e.target.dataset.cancel;
  if (!id) return;
  e.target.disabled = true;
  const { status, data } = await send("DELETE", "/v1/jobs/" + id);
  notice(status < 300 ? `job ${id} ${status === 202 ? "is stopping" : "cancelled"}` : esc(data && data.detail), status >= 300);
  tick();
});

/* ---------------------------------------------------------------- job */

const FINAL = new Set(["done", "failed", "cancelled"]);

function kv(pairs) {
  return pairs.filter(([, v]) => v !== "" && v !== undefined && v !== null)
    .map(([k, v]) => `<span><b>${k}</b> ${v}</span>`).join("");
}

function jobHeader(j) {
  $("#job-title").innerHTML = `Job ${j.id} <span class="state-${esc(j.state)}">${esc(j.state)}</span>`;
  const prog = j.state === "running" ? `<progress value="${j.progress}" max="1"></progress> ${Math.round(100 * j.progress)} %` : "";
  $("#job-state").innerHTML = kv([["mill", esc(j.mill)], ["progress", prog],
    ["ETA", num(j.eta_s) ? duration(j.eta_s) : ""], ["in queue", j.queue_position ? "#" + j.queue_position : ""],
    ["created", when(j.created_at)], ["started", when(j.started_at)], ["finished", when(j.finished_at)],
    ["attempts", j.attempts], ["error", j.error ? esc(j.error) : ""]]);
  const sp = j.spec || {};
  $("#job-notebook").innerHTML = kv([["setting", `${fmt(sp.speed_rpm)} rpm · ${fmt(sp.media_diameter_mm)} mm · φ ${fmt(sp.filling_ratio)}`],
    ["seed", `<span class="seed">${fmt(sp.seed)}</span>`], ["contact", `<span class="contact">${contactText(sp.contact)}</span>`],
    ["chamber", sp.chamber ? esc(sp.chamber.shape) + (num(sp.chamber.volume_ml) ? ` ${fmt(sp.chamber.volume_ml)} mL` : "") : ""],
    ["cost", j.cost ? fmt(j.cost.particle_steps, 3) + " particle-steps" : ""],
    ["member of", member.has(j.id) ? `<span class="member">${esc(member.get(j.id))}</span>` : ""]]);
}

const rows = (list) => list.map((r) => `<tr><th class="l">${r[0]}</th><td>${r[1]}</td><td class="pm">${r[2] ?? ""}</td><td class="l">${r[3] ?? ""}</td></tr>`).join("");

function jobResult(j) {
  const r = j.result, s = j.spec || {};
  $("#job-warnings").innerHTML = warningsBox(r && r.warnings);
  if (!r) {
    ["#job-result", "#job-contacts", "#job-balance"].forEach((t) => { $(t + " tbody").innerHTML = ""; });
    $("#job-spec").textContent = JSON.stringify(s, null, 2);
    return;
  }
  const se = r.stderr || {}, e = r.stressing_energy_j || {}, p = r.power_w || {}, perf = r.performance || {};
  const sef = (x) => (num(x) ? "± " + fmt(x, 2) : "");
  $("#job-result tbody").innerHTML = rows([
    ["collision frequency CF", fmt(r.collision_frequency_hz), sef(se.collision_frequency_hz), "1/s"],
    ["SE<sub>normal</sub>, mean (Eq. 4)", fmt(e.normal_mean), sef(se.normal_mean), "J"],
    ["SE<sub>total</sub>, mean (Eq. 8)", fmt(e.total_mean), "", "J"],
    ["dissipated per event", fmt(e.event_dissipated_mean), "", "J"],
    ["P<sub>normal</sub> (Eq. 5)", fmt(p.normal), sef(se.power_normal), "W"],
    ["P<sub>total</sub>", fmt(p.total), sef(se.power_total), "W"],
    ["P<sub>drive</sub>", fmt(p.drive), sef(se.power_drive), "W"],
    ["media", fmt(r.media_count), "", ""],
    ["time step", fmt(r.timestep_s), "", "s"],
    ["window measured", fmt(r.measured_s), `${fmt(r.batches)} batches`, "s"],
    ["wall time", fmt(perf.wall_s, 3), `${fmt(perf.threads)} thread(s)`, "s"],
    ["steps", fmt(perf.steps), `${fmt(perf.particle_steps_per_s, 3)} particle-steps/s`, ""],
  ]);
  const bc = r.by_contact || {}, mm = bc.media_media || {}, mw = bc.media_wall || {};
  $("#job-contacts tbody").innerHTML = `<tr><th></th><th>CF (1/s)</th><th>SE<sub>n</sub> mean (J)</th><th>P<sub>normal</sub> (W)</th></tr>` +
    [["media–media", mm], ["media–wall", mw]].map(([k, c]) =>
      `<tr><th class="l">${k}</th><td>${fmt(c.collision_frequency_hz)}</td><td>${fmt(c.normal_mean_j)}</td><td>${fmt(c.power_normal_w)}</td></tr>`).join("");
  const b = r.energy_balance || {};
  const resid = num(b.residual_rel) ? fmt(100 * b.residual_rel, 3) + " %" : "";
  $("#job-balance tbody").innerHTML = rows([
    ["drive work", fmt(b.drive_j), "", "J"], ["dissipated", fmt(b.dissipated_j), "", "J"],
    ["Δ kinetic", fmt(b.kinetic_change_j), "", "J"], ["Δ potential", fmt(b.potential_change_j), "", "J"],
    ["Δ elastic", fmt(b.elastic_change_j), "", "J"],
    [`<span class="${b.residual_rel > 0.02 ? "warn" : ""}">residual</span>`, resid, "", "of the drive work"],
  ]);
  $("#job-spec").textContent = JSON.stringify(s, null, 2);
  spectrum(r);
}

/* The spectrum's series (all contacts, then media–media and media–wall,
 * each a plain array of collisions per second per bin as the API gives
 * them), and the bins shown: one below the first non-empty bin to one
 * above the last, so the axis spans the data, not the 60 bins' 12 decades. */
function spectrumSeries(sp) {
  const all = sp.collisions_per_s || [];
  const series = [["all contacts", all]];
  if (Array.isArray(sp.media_media)) series.push(["media–media", sp.media_media]);
  if (Array.isArray(sp.media_wall)) series.push(["media–wall", sp.media_wall]);
  let k0 = all.findIndex((v) => v > 0), k1 = all.length - 1 - all.slice().reverse().findIndex((v) => v > 0);
  if (k0 < 0) [k0, k1] = [0, all.length - 1];
  return { series, k0: Math.max(0, k0 - 1), k1: Math.min(all.length - 1, k1 + 1) };
}

/* Per bin: collisions per second at the bin's geometric centre.
 * Cumulative: collisions per second with SE_n at least the bin's lower
 * edge (the sum of that bin and all above it). */
function spectrumPoints(sp, rate, k0, k1, cumulative) {
  const e = sp.bin_edges_j || [], out = [];
  for (let k = k0; k <= k1; k++) {
    if (!cumulative) out.push({ x: Math.sqrt(e[k] * e[k + 1]), y: rate[k] });
    else out.push({ x: e[k], y: rate.slice(k).reduce((a, v) => a + v, 0) });
  }
  return out;
}

const SPECTRUM_X = "normal stressing energy SE_n (J)";
function spectrumCharts(prefix, list) {
  /* list: [label, sp, rate, colour, k0, k1] */
  for (const cum of [false, true]) {
    const ds = list.map(([label, sp, rate, color, k0, k1]) => ({ label, data: spectrumPoints(sp, rate, k0, k1, cum),
      borderColor: color, backgroundColor: color, stepped: cum ? false : "middle", pointRadius: cum ? 2 : 0, borderWidth: 1.5 }));
    plot(prefix + (cum ? "cumulative-chart" : "spectrum-chart"), { type: "line", data: { datasets: ds },
      options: { parsing: false, scales: scales(ds, SPECTRUM_X, cum ? "collisions per second with SE_n ≥ E (1/s)" :
        "collisions per second in the bin (1/s)", true, false, { yZero: true }),
      plugins: titled(cum ? "cumulative: collisions per second at or above SE_n" : "spectrum per contact class, 5 bins per decade") } });
  }
}

function spectrum(r) {
  const sp = r.spectrum || {}, { series, k0, k1 } = spectrumSeries(sp);
  spectrumCharts("", series.map(([label, rate], i) => [label, sp, rate, COLORS[i], k0, k1]));
}

/* The job's outputs: JSON, the spectrum, and the frames and collision
 * log when its spec keeps them (links.frames, links.collisions), with
 * how much of the log was kept. */
function jobLinks(j) {
  const id = j.id, L = j.links || {};
  let h = `<a href="/v1/jobs/${id}">job JSON</a><a href="/v1/jobs/${id}/spectrum">spectrum JSON</a>` +
    `<a href="/v1/jobs/${id}/spectrum?format=csv">spectrum CSV</a>`;
  if (L.frames) h += `<a href="${esc(L.frames)}" download>frames.tar</a>`;
  if (L.collisions) h += `<a href="${esc(L.collisions)}" download>collisions.csv</a>`;
  $("#job-links").innerHTML = h;
  const c = j.collisions;
  $("#job-outputs").innerHTML = !c ? "" : `collision log: kept <b class="kept">${c.kept}</b> of <b class="events">${c.events}</b> events` +
    (c.truncated ? ' <span class="warn">truncated: output.collisions.max_events</span>' : " (all)") +
    (c.complete ? "" : " · still being written");
}

views.job = {
  enter(id) {
    $("#job-title").textContent = "Job " + id;
    $("#job-links").innerHTML = "";
    $("#job-outputs").innerHTML = "";
  },
  async refresh(id, me) {
    const sum = await get(`/v1/jobs/${id}?view=summary`);
    if (sum.status !== 200) {
      $("#job-state").textContent = (sum.data && sum.data.detail) || "HTTP " + sum.status;
      me.done = sum.status === 404;
      return;
    }
    let j = sum.data;
    if (FINAL.has(j.state)) {
      const full = await get(`/v1/jobs/${id}`); /* once: the result with its spectrum */
      if (full.status === 200) j = full.data;
      me.done = full.status === 200;
    }
    await memberships().catch(() => {});
    jobHeader(j);
    jobLinks(j);
    jobResult(j);
  },
};

/* ------------------------------------------------------------- sweeps */

const GRID = [["speeds_rpm", "speed_rpm", "speed (rpm)"], ["media_diameters_mm", "media_diameter_mm", "media (mm)"],
  ["filling_ratios", "filling_ratio", "filling"]];

function gridText(g) {
  return GRID.map(([list, , label]) => {
    const v = (g && g[list]) || [];
    return v.length > 1 ? `<b>${label}</b> ${fmt(Math.min(...v))}–${fmt(Math.max(...v))} (${v.length})` : `${label} ${fmt(v[0])}`;
  }).join(" · ");
}

views.sweeps = {
  async refresh() {
    const { status, data } = await get("/v1/sweeps");
    if (status !== 200) return;
    $("#sweeps-table tbody").innerHTML = data.items.map((s) => `<tr class="${s.warned ? "warned" : ""}">
      <td><a href="#sweep/${s.id}">${s.id}</a></td><td class="l state-${esc(s.state)}">${esc(s.state)}</td>
      <td class="l">${esc(s.mill)}</td><td class="l">${gridText(s.grid)}</td><td>${s.points}</td>
      <td>${s.counts.done}</td><td class="${s.warned ? "warn" : ""}">${s.warned || ""}</td><td class="l">${when(s.created_at)}</td></tr>`)
      .join("") || `<tr><td class="l" colspan="8">no sweeps yet</td></tr>`;
  },
};

/* What a sweep plots: [chart key, label, value, stderr, fit quantity,
 * model quantity of /v1/predict, what that model curve is]. The paper has
 * no model of the drive power: P_drive is drawn against its P_total (the
 * power dissipated in all contacts, Eqs. 6-7), which equals the drive
 * power only at steady state (docs/physics.md#p_drive-and-the-papers-p_total). */
const SWEEP_Q = [
  ["power_drive", "P_drive (W)", (r) => r.power_w.drive, (r) => r.stderr.power_drive, null, "power_w.total",
    "P_total (dissipated), not P_drive"],
  ["power_normal", "P_normal (W)", (r) => r.power_w.normal, (r) => r.stderr.power_normal, "power_normal", "power_w.normal", "P_normal"],
  ["collision_frequency", "CF (1/s)", (r) => r.collision_frequency_hz, (r) => r.stderr.collision_frequency_hz, "collision_frequency",
    "collision_frequency_hz", "CF"],
  ["se_normal_mean", "mean SE_n (J)", (r) => r.stressing_energy_j.normal_mean, (r) => r.stderr.normal_mean, "se_normal_mean",
    "stressing_energy_j.normal_mean", "mean SE_n"],
];
const pick = (o, path) => path.split(".").reduce((a, k) => (a == null ? a : a[k]), o);

const sweepState = { id: null, sweep: null, fits: {}, model: {}, modelsLoaded: null };

/* The variable that varies (the first with more than one value), and the
 * series: one per combination of the others. */
function sweepAxes(sw) {
  const g = sw.grid || {};
  const x = GRID.find(([list]) => (g[list] || []).length > 1) || GRID[0];
  const series = new Map();
  for (const j of sw.jobs) {
    const key = GRID.filter((v) => v !== x).map(([, f, label]) => `${label} ${fmt(j.spec[f])}`).join(", ");
    if (!series.has(key)) series.set(key, []);
    series.get(key).push(j);
  }
  return { x, series };
}

function sweepCharts() {
  const sw = sweepState.sweep;
  if (!sw) return;
  const { x, series } = sweepAxes(sw);
  const xs = sw.jobs.map((j) => j.spec[x[1]]);
  const lo = Math.min(...xs), hi = Math.max(...xs);
  const dense = Array.from({ length: 24 }, (_, i) => lo * Math.pow(hi / lo, i / 23));
  for (const [key, label, val, err, fitq, modelq, what] of SWEEP_Q) {
    const ds = [];
    let i = 0;
    for (const [name, jobs] of series) {
      const done = jobs.filter((j) => j.state === "done" && j.result);
      ds.push({ label: "DEM" + (series.size > 1 ? ", " + name : ""), type: "scatter", showLine: false,
        data: done.map((j) => ({ x: j.spec[x[1]], y: val(j.result) })), errorBars: done.map((j) => err(j.result)),
        borderColor: COLORS[i], backgroundColor: COLORS[i], pointRadius: 4, jobIds: done.map((j) => j.id) });
      const fit = fitq && sweepState.fits[fitq];
      if (fit && jobs.length) {
        const held = jobs[0].spec;
        const at = (xv) => fit.k * Object.entries(fit.exponents).reduce((a, [v, e]) => a * Math.pow(v === x[1] ? xv : held[v], e), 1);
        ds.push({ label: `fit ${fit.equation}, ${x[1]}^${fmt(fit.exponents[x[1]], 3)} (fit ${fit.id})`, type: "line",
          data: dense.map((xv) => ({ x: xv, y: at(xv) })), borderColor: COLORS[i], borderDash: [6, 4], pointRadius: 0, borderWidth: 1.5 });
      }
      const model = $("#sweep-model").checked && sweepState.model[name];
      if (model) {
        const pts = model.map((m) => ({ x: m.x, y: pick(m.p, modelq) })).filter((p) => num(p.y));
        const out = model.some((m) => m.p.extrapolated) ? ", extrapolated" : "";
        ds.push({ label: `${model.name} ${(model[0] && model[0].p.sources[modelq]) || modelq}: ${what}${out}`, type: "line", data: pts,
          borderColor: "#999", borderDash: [2, 3], pointRadius: 0, borderWidth: 1.5 });
      }
      i++;
    }
    plot("sweep-chart-" + key, { type: "scatter", data: { datasets: ds },
      options: { parsing: false, scales: scales(ds, x[2], label), plugins: titled(label + " against " + x[2] + " (bars: ± 1 standard error)") } });
  }
}

/* The paper's model along the swept variable, once per sweep and series
 * (only for a mill with a built-in model). */
async function sweepModel() {
  const sw = sweepState.sweep;
  if (!sweepState.modelsLoaded) sweepState.modelsLoaded = get("/v1/models");
  const models = (await sweepState.modelsLoaded).data;
  const m = models && models.items.find((it) => it.mill === sw.mill);
  if (!m) {
    $("#sweep-fit-msg").textContent = `no built-in model for the ${sw.mill} mill`;
    return;
  }
  const { x, series } = sweepAxes(sw);
  const xs = sw.jobs.map((j) => j.spec[x[1]]);
  const lo = Math.min(...xs), hi = Math.max(...xs);
  for (const [name, jobs] of series) {
    const s = jobs[0].spec;
    const pts = await Promise.all(Array.from({ length: 16 }, async (_, i) => {
      const xv = lo * Math.pow(hi / lo, i / 15);
      const q = new URLSearchParams({ mill: sw.mill, model: m.name, speed_rpm: s.speed_rpm,
        media_diameter_mm: s.media_diameter_mm, filling_ratio: s.filling_ratio });
      q.set(x[1], xv);
      const r = await get("/v1/predict?" + q);
      return r.status === 200 ? { x: xv, p: r.data } : null;
    }));
    sweepState.model[name] = Object.assign(pts.filter(Boolean), { name: m.name });
  }
}

async function sweepFits(create) {
  const sw = sweepState.sweep;
  if (create) {
    const msgs = [];
    for (const [, , , , q] of SWEEP_Q) {
      if (!q) continue;
      const { status, data } = await send("POST", "/v1/fits", { sweep_id: sw.id, quantity: q });
      if (status === 201 || status === 200) sweepState.fits[q] = data;
      else msgs.push(`${q}: ${(data && data.detail) || status}`);
    }
    $("#sweep-fit-msg").textContent = msgs.join("; ");
    fitWarnings();
    return;
  }
  const { status, data } = await get("/v1/fits?mill=" + encodeURIComponent(sw.mill));
  if (status !== 200) return;
  for (const f of data.items.slice().reverse()) if (f.sweep_id === sw.id) sweepState.fits[f.quantity] = f;
  fitWarnings();
}
/* The fits' warnings (fitted over warned points), where the fits are drawn. */
function fitWarnings() {
  $("#sweep-fit-warnings").innerHTML = Object.values(sweepState.fits)
    .map((f) => conclusionWarnings(f.warnings, `fit ${f.id} (${f.quantity})`)).join("");
}

views.sweep = {
  enter(id) {
    if (sweepState.id !== id) Object.assign(sweepState, { id, sweep: null, fits: {}, model: {} });
    $("#sweep-title").textContent = "Sweep " + id;
    $("#sweep-fit-msg").textContent = "";
  },
  async refresh(id, me) {
    const { status, data } = await get(`/v1/sweeps/${id}?view=summary`);
    if (status !== 200) {
      $("#sweep-state").textContent = (data && data.detail) || "HTTP " + status;
      me.done = status === 404;
      return;
    }
    const first = !sweepState.sweep;
    sweepState.sweep = data;
    const final = data.state !== "queued" && data.state !== "running";
    $("#sweep-title").innerHTML = `Sweep ${data.id} <span class="state-${esc(data.state)}">${esc(data.state)}</span>`;
    $("#sweep-state").innerHTML = kv([["mill", esc(data.mill)], ["grid", gridText(data.grid)],
      ["points", data.points], ...Object.entries(data.counts).filter(([, n]) => n).map(([k, n]) => [k, n]),
      ["created", when(data.created_at)], ["jobs", `<a href="#jobs">list</a> (filter sweep ${data.id})`]]);
    const { x } = sweepAxes(data);
    $("#sweep-table thead").innerHTML = `<tr><th>job</th><th class="l">state</th><th>${x[2]}</th>` +
      SWEEP_Q.map((q) => `<th>${q[1]}</th>`).join("") + `<th class="l">warnings</th></tr>`;
    $("#sweep-table tbody").innerHTML = data.jobs.map((j) => `<tr class="${warningsOf(j).length ? "warned" : ""}">
      <td><a href="#job/${j.id}">${j.id}</a></td>${stateCell(j)}<td>${fmt(j.spec[x[1]])}</td>` +
      SWEEP_Q.map((q) => `<td>${j.result ? pm(q[2](j.result), q[3](j.result)) : ""}</td>`).join("") + warnCell(j) + "</tr>").join("");
    if (first) await sweepModel().catch(() => {});
    if (final) {
      await sweepFits(false).catch(() => {});
      me.done = true;
    }
    $("#sweep-fit").disabled = !final;
    sweepCharts();
  },
};
$("#sweep-fit").addEventListener("click", async () => { await sweepFits(true); sweepCharts(); });
$("#sweep-model").addEventListener("change", sweepCharts);

/* ------------------------------------------------------------- submit */

/* A typed value: a number when it reads as one, else the text (so the
 * service names the field). Empty means "not given". */
function typed(v) {
  const t = v.trim();
  if (t === "") return undefined;
  return /^[-+]?(\d+\.?\d*|\.\d+)([eE][-+]?\d+)?$/.test(t) ? Number(t) : t;
}
const list = (v) => v.split(/[\s,;]+/).filter(Boolean).map(typed);

function setPath(o, path, v) {
  const keys = path.split(".");
  let at = o;
  keys.slice(0, -1).forEach((k) => { at = at[k] = at[k] || {}; });
  at[keys[keys.length - 1]] = v;
}

/* Every named, shown field of form into an object by its dotted name. */
function formObject(form, skip = []) {
  const o = {};
  for (const el of form.elements) {
    if (!el.name || skip.includes(el.name) || el.closest("label[hidden]")) continue;
    const v = el.tagName === "SELECT" ? el.value || undefined : typed(el.value);
    if (v !== undefined) setPath(o, el.name, v);
  }
  return o;
}

function clearErrors(form) {
  $$(".field-error", form).forEach((e) => e.remove());
  $$("[aria-invalid]", form).forEach((e) => e.removeAttribute("aria-invalid"));
  $(".form-error", form).textContent = "";
}

/* Show a problem+json at the field it names ("time.measure_s",
 * "speeds_rpm[2]", a query key), else above the button. */
function showProblem(form, p, alias = {}) {
  const detail = (p && (p.detail || p.title)) || "the service refused the request";
  const field = (p && p.field) || "";
  const base = field.replace(/\[\d+\]$/, "");
  const name = alias[field] || alias[base] || base;
  const el = name && form.elements.namedItem(name);
  if (el && el.closest && !el.closest("label[hidden]")) {
    el.setAttribute("aria-invalid", "true");
    const d = document.createElement("div");
    d.className = "field-error";
    d.dataset.for = field;
    d.textContent = detail;
    el.closest("label").appendChild(d);
    el.focus();
  } else {
    const fe = $(".form-error", form);
    fe.dataset.for = field;
    fe.textContent = detail;
  }
}

function millFields(form) {
  const planetary = form.elements.mill.value === "planetary";
  $$("label.planetary", form).forEach((l) => { l.hidden = !planetary; });
}

const jobForm = $("#job-form"), sweepForm = $("#sweep-form");
for (const f of [jobForm, sweepForm]) {
  f.elements.mill.addEventListener("change", () => millFields(f));
  millFields(f);
}

jobForm.addEventListener("submit", async (e) => {
  e.preventDefault();
  clearErrors(jobForm);
  const { status, data } = await send("POST", "/v1/jobs", formObject(jobForm));
  if (status === 202) notice(`job <a href="#job/${data.id}">${data.id}</a> queued`);
  else if (status === 200)
    notice(`an identical job exists already: <a href="#job/${data.id}">job ${data.id}</a> (${esc(data.state)}); nothing new was queued`, true);
  else showProblem(jobForm, data);
});

/* The daemon's measured rate: the median particle-steps per second of
 * its newest 5 done jobs (result.performance, measured by each run on
 * this machine; /metrics' steps / job seconds is diluted by the wall time
 * of cancelled and failed jobs), re-read on entering the view and at most
 * every 30 s while typing, and its queue and workers from /metrics. */
let rateCache = null;
async function measuredRate() {
  if (!rateCache || !num(rateCache.rate) || Date.now() - rateCache.at > 30000) {
    const done = await get("/v1/jobs?state=done&limit=5");
    const rates = ((done.status === 200 && done.data.items) || [])
      .map((j) => j.result && j.result.performance && j.result.performance.particle_steps_per_s).filter(num).sort((x, y) => x - y);
    const n = rates.length;
    rateCache = { at: Date.now(), rate: n ? (n % 2 ? rates[(n - 1) / 2] : (rates[n / 2 - 1] + rates[n / 2]) / 2) : NaN, n };
  }
  const r = await fetch("/metrics", { cache: "no-store" });
  const text = r.ok ? await r.text() : "";
  const metric = (name) => {
    const m = text.match(new RegExp("^" + name + "(?:\\{[^}]*\\})? ([0-9.eE+-]+)$", "m"));
    return m ? Number(m[1]) : NaN;
  };
  return { rate: rateCache.rate, n: rateCache.n, queued: metric("millsim_queue_depth"),
    workers: metric('millsim_workers\\{status="total"\\}') };
}

/* Before submitting: the cost of the form's spec (POST ?dry_run=true:
 * every check of a submit, nothing queued) and how long it would take at
 * the measured rate, after the queue ahead of it. */
let estimateSeq = 0, estimateTimer = null;
async function estimate() {
  const seq = ++estimateSeq, box = $("#job-estimate");
  const [dry, m] = await Promise.all([send("POST", "/v1/jobs?dry_run=true", formObject(jobForm)), measuredRate()]);
  if (seq !== estimateSeq) return;
  if (dry.status !== 200) {
    box.className = "estimate bad";
    box.textContent = "no estimate: " + ((dry.data && dry.data.detail) || "HTTP " + dry.status);
    return;
  }
  const cost = dry.data.cost.particle_steps, sp = dry.data.spec;
  box.className = "estimate";
  box.dataset.cost = cost;
  box.dataset.rate = num(m.rate) ? m.rate : "";
  let h = `cost <b class="cost">${fmt(cost, 3)}</b> particle-steps (${fmt(sp.media_count)} media)`;
  if (num(m.rate)) {
    const run = cost / m.rate, wait = num(m.queued) && m.workers > 0 ? (m.queued * run) / m.workers : 0;
    box.dataset.eta = run + wait;
    h += ` · about <b class="eta">${duration(run + wait)}</b> (m:ss) at ${fmt(m.rate, 3)} particle-steps/s (the median of the newest ${m.n} done jobs)` +
      (m.queued > 0 ? `, after ${m.queued} queued job(s) on ${m.workers} worker(s), if they cost as much` : "");
  } else {
    box.dataset.eta = "";
    h += " · no rate measured yet (no job is done)";
  }
  box.innerHTML = h;
}
jobForm.addEventListener("input", () => {
  clearTimeout(estimateTimer);
  estimateTimer = setTimeout(() => estimate().catch(() => {}), 300);
});
function chamberFields() {
  $$("label.mesh", jobForm).forEach((l) => { l.hidden = jobForm.elements["chamber.shape"].value !== "mesh"; });
}
jobForm.elements["chamber.shape"].addEventListener("change", chamberFields);
chamberFields();

function sweepVariable() {
  const v = sweepForm.elements.variable.value;
  $$("label[data-var]", sweepForm).forEach((l) => { l.hidden = l.dataset.var === v; });
  return v;
}
sweepForm.elements.variable.addEventListener("change", sweepVariable);
sweepVariable();

function sweepValues() {
  const f = sweepForm.elements;
  if (f.values.value.trim()) return list(f.values.value);
  const a = typed(f.from.value), b = typed(f.to.value), n = typed(f.points.value);
  if (!num(a) || !num(b) || !Number.isInteger(n) || n < 1) return [];
  return Array.from({ length: n }, (_, i) => +(n === 1 ? a : a + ((b - a) * i) / (n - 1)).toPrecision(6));
}

sweepForm.addEventListener("submit", async (e) => {
  e.preventDefault();
  clearErrors(sweepForm);
  const v = sweepVariable();
  const body = formObject(sweepForm, ["variable", "values", "from", "to", "points", ...GRID.map((g) => g[0])]);
  for (const [listName] of GRID) {
    const el = sweepForm.elements[listName];
    body[listName] = listName === v ? sweepValues() : el.value.trim() ? [typed(el.value)] : [];
  }
  const { status, data } = await send("POST", "/v1/sweeps", body);
  if (status === 202) notice(`sweep <a href="#sweep/${data.id}">${data.id}</a> queued: ${data.points} points`);
  else showProblem(sweepForm, data, { [v]: "values" });
});

views.submit = { async refresh(_, me) { me.done = true; rateCache = null; await estimate(); } };

/* ------------------------------------------------------------- models */

const predictForm = $("#predict-form"), transferForm = $("#transfer-form");
let predictSeq = 0, predictTimer = null, transferId = null;

async function modelChoices() {
  const mill = predictForm.elements.mill.value, sel = predictForm.elements.model, keep = sel.value;
  const [models, fits] = await Promise.all([get("/v1/models"), get("/v1/fits?mill=" + mill)]);
  const opts = [["", "the mill's default"]];
  for (const m of (models.data && models.data.items) || []) if (m.mill === mill) opts.push([m.name, m.name]);
  const items = (fits.data && fits.data.items) || [];
  if (items.length) opts.push(["fits", "the newest fits"]);
  for (const f of items) opts.push(["fit:" + f.id, `fit ${f.id}: ${f.quantity} = ${f.equation}`]);
  sel.innerHTML = opts.map(([v, t]) => `<option value="${esc(v)}">${esc(t)}</option>`).join("");
  if (opts.some(([v]) => v === keep)) sel.value = keep;
}

const PREDICT_Q = [["collision_frequency_hz", "CF", "1/s"], ["stressing_energy_j.normal_mean", "SE<sub>normal</sub>", "J"],
  ["stressing_energy_j.total_mean", "SE<sub>total</sub>", "J"], ["power_w.normal", "P<sub>normal</sub>", "W"],
  ["power_w.total", "P<sub>total</sub>", "W"]];

async function predict() {
  const seq = ++predictSeq;
  clearErrors(predictForm);
  const o = formObject(predictForm, ["quantity"]);
  const q = new URLSearchParams(Object.entries(o));
  const one = await get("/v1/predict?" + q);
  if (seq !== predictSeq) return;
  if (one.status !== 200) {
    showProblem(predictForm, one.data);
    return;
  }
  const p = one.data, qty = predictForm.elements.quantity.value;
  $("#predict-table tbody").innerHTML = `<tr><th class="l">model</th><td class="l" colspan="3">${esc(p.model)}${p.extrapolated ? ' <span class="warn">extrapolated</span>' : ""}</td></tr>` +
    PREDICT_Q.map(([k, l, u]) => `<tr><th class="l">${l}</th><td>${fmt(pick(p, k))}</td><td class="l">${u}</td><td class="l hint">${esc((p.sources || {})[k])}</td></tr>`).join("");
  const v = (p.validity && p.validity.speed_rpm) || [100, 1000];
  const lo = Math.max(1, v[0] / 2), hi = Math.min(o.mill === "planetary" ? 1100 : 2000, v[1] * 1.5);
  const speeds = Array.from({ length: 25 }, (_, i) => lo * Math.pow(hi / lo, i / 24));
  const curve = await Promise.all(speeds.map(async (n) => {
    q.set("speed_rpm", n);
    const r = await get("/v1/predict?" + q);
    return r.status === 200 ? { x: n, y: pick(r.data, qty), out: r.data.extrapolated } : null;
  }));
  if (seq !== predictSeq) return;
  const label = predictForm.elements.quantity.selectedOptions[0].textContent;
  const chartData = [
    { label: `${p.model}`, type: "line", data: curve.filter(Boolean), borderColor: COLORS[0], pointRadius: 0,
      segment: { borderDash: (c) => (c.p1.raw.out ? [5, 4] : undefined) } },
    { label: "this setting", data: [{ x: p.speed_rpm, y: pick(p, qty) }], backgroundColor: COLORS[1], borderColor: COLORS[1], pointRadius: 6 },
  ];
  plot("predict-chart", { type: "scatter", data: { datasets: chartData },
    options: { parsing: false, scales: scales(chartData, "speed (rpm)", label), plugins: titled(label + " over speed (dashed: extrapolated)") } });
}

predictForm.addEventListener("input", (e) => {
  if (e.target.name === "mill") modelChoices().then(predict).catch(() => {});
  clearTimeout(predictTimer);
  predictTimer = setTimeout(() => predict().catch(() => {}), 200);
});
predictForm.addEventListener("submit", (e) => e.preventDefault());

transferForm.addEventListener("submit", async (e) => {
  e.preventDefault();
  clearErrors(transferForm);
  const o = formObject(transferForm, ["target.speed_rpm.0", "target.speed_rpm.1", "target.media_diameter_mm"]);
  const f = transferForm.elements;
  o.target.speed_rpm = [typed(f["target.speed_rpm.0"].value), typed(f["target.speed_rpm.1"].value)].filter((x) => x !== undefined);
  o.target.media_diameter_mm = list(f["target.media_diameter_mm"].value);
  const { status, data } = await send("POST", "/v1/transfer", o);
  if (status !== 202 && status !== 201 && status !== 200) {
    showProblem(transferForm, data, { "target.speed_rpm": "target.speed_rpm.0" });
    return;
  }
  transferId = data.id;
  notice(`transfer ${data.id}: ${data.settings.length} setting(s) found`);
  tick();
});

function transferRender(t) {
  $("#transfer-warnings").innerHTML = conclusionWarnings(t.warnings, "transfer");
  $("#transfer-state").innerHTML = kv([["transfer", t.id], ["state", esc(t.state)], ["model", esc(t.target_model)],
    ["source SE<sub>n</sub>", fmt(t.source.se_normal_j) + " J"], ["tolerance", fmt(100 * t.tolerance) + " %"]]);
  $("#transfer-table thead").innerHTML = `<tr><th>n (rpm)</th><th>d (mm)</th><th>filling</th><th>predicted SE<sub>n</sub> (J)</th>
    <th>confirmed SE<sub>n</sub> (J)</th><th>predicted CF (1/s)</th><th>confirmed CF (1/s)</th><th>predicted P<sub>total</sub> (W)</th>
    <th>confirmed P<sub>total</sub> (W)</th><th>SE<sub>n</sub> off by</th><th class="l">job</th></tr>`;
  $("#transfer-table tbody").innerHTML = t.settings.map((s) => {
    const p = s.predicted || {}, c = s.confirmed || null;
    const off = c ? `<span class="${c.within_tolerance ? "state-done" : "warn"}">${fmt(100 * c.se_normal_rel_error, 3)} %</span>` : "";
    return `<tr><td>${fmt(s.speed_rpm)}${s.extrapolated ? ' <span class="warn">extrap.</span>' : ""}</td><td>${fmt(s.media_diameter_mm)}</td>
      <td>${fmt(s.filling_ratio)}</td><td>${fmt(pick(p, "stressing_energy_j.normal_mean"))}</td><td>${c ? fmt(pick(c, "stressing_energy_j.normal_mean")) : ""}</td>
      <td>${fmt(p.collision_frequency_hz)}</td><td>${c ? fmt(c.collision_frequency_hz) : ""}</td><td>${fmt(pick(p, "power_w.total"))}</td>
      <td>${c ? fmt(pick(c, "power_w.total")) : ""}</td><td>${off}</td>
      <td class="l">${s.job_id ? `<a href="#job/${s.job_id}">${s.job_id}</a> ${esc(s.job_state || "")}` : ""}</td></tr>`;
  }).join("");
}

views.models = {
  enter() { modelChoices().then(predict).catch(() => {}); },
  async refresh(_, me) {
    if (!transferId) { me.done = true; return; }
    const { status, data } = await get("/v1/transfer/" + transferId);
    if (status === 200) transferRender(data);
    me.done = status !== 200 || data.state !== "confirming";
  },
};

/* --------------------------------------------------------------- start */

/* What the views of server/web/dashboard_gap.js and dashboard_compare.js
 * (classic scripts run after this module, before DOMContentLoaded) build on. */
window.msapp = { $, $$, views, get, send, notice, kv, when, pm, rows, tick, formObject, showProblem, clearErrors,
  warningsBox, conclusionWarnings, typed, list, pick, stateCell, warningsOf, spectrumSeries, spectrumCharts, SWEEP_Q, FINAL };

window.addEventListener("hashchange", route);
window.addEventListener("DOMContentLoaded", route);
