/*
 * dashboard_gap.js — the dashboard's sim-to-real views (#diagnoses,
 * #diagnosis/N): the list, a form that stores an experiment set and
 * diagnoses it, and a diagnosis with its conditions, units and error bars
 * (docs/gap.md). A classic deferred script run after server/web/
 * dashboard.js, whose helpers it takes from window.msapp.
 *
 * Invariant: a run or a measurement is named by its conditions (rpm, mm,
 * φ, read from its job's spec or the set's own measurement), never by the
 * plan's condition index; every plot names the unit of each axis; a
 * reply's warnings (the conclusion rests on warned results) are shown
 * next to the conclusion, amber.
 */
(function () {
  "use strict";
  const { num, esc, fmt, COLORS, plot, scales, titled } = window.msplot;
  const A = window.msapp, { $, views, get, send, kv, when, pm } = A;

  /* The unit of an observable of a set (docs/gap.md). */
  const UNITS = { power_w: "W", collision_frequency_hz: "1/s", temperature_series: "W (from the series)",
    x50_um: "µm", psd: "µm (its x50)" };
  const unitOf = (obs) => UNITS[obs] || obs;

  /* "800 rpm · 10 mm · φ 0.3" of a spec or a measurement's conditions. */
  const condText = (c) => !c ? "" :
    `${fmt(c.speed_rpm)} rpm · ${fmt(c.media_diameter_mm)} mm · φ ${num(c.filling_ratio) ? fmt(c.filling_ratio) : "–"}`;

  /* Job summaries by id, fetched once each (their specs do not change). */
  const jobSpecs = new Map();
  async function specsOf(ids) {
    await Promise.all(ids.filter((id) => !jobSpecs.has(id)).map(async (id) => {
      const r = await get(`/v1/jobs/${id}?view=summary`);
      if (r.status === 200) jobSpecs.set(id, r.data.spec);
    }));
    return jobSpecs;
  }
  /* The measurements of experiment set id by their ids, once. */
  const sets = new Map();
  async function setOf(id) {
    if (!sets.has(id)) {
      const r = await get("/v1/experiments/" + id);
      if (r.status !== 200) return new Map();
      sets.set(id, new Map(((r.data.set || {}).measurements || []).map((m) => [m.id, m])));
    }
    return sets.get(id);
  }

  /* What a run of a diagnosis is: its kind ("base", "friction",
   * "restitution") and the value it re-runs at. */
  const runText = (r) => r.kind === "base" || r.kind === "baseline" ? "baseline" :
    `${r.kind === "friction" ? "static friction" : r.kind} ${fmt(r.value)} re-run`;
  A.runText = runText;

  /* ------------------------------------------------------------- list */

  views.diagnoses = {
    async refresh() {
      const { status, data } = await get("/v1/diagnoses");
      if (status !== 200) return;
      $("#diagnoses-table tbody").innerHTML = data.items.map((d) => `<tr>
        <td><a href="#diagnosis/${d.id}">${d.id}</a></td><td>${d.experiment_id}</td>
        <td class="l state-${esc(d.state)}">${esc(d.state)}${d.state === "running" ? ` <progress value="${d.progress}" max="1"></progress>` : ""}${d.error ? ": " + esc(d.error) : ""}</td>
        <td>${d.jobs.done} / ${d.jobs.total}</td><td class="l">${esc(d.cause || "")}${Array.isArray(d.warnings) && d.warnings.length ? ' <span class="warn">⚠ warned</span>' : ""}</td>
        <td>${num(d.shrink) ? fmt(100 * d.shrink, 3) + " %" : ""}</td><td class="l">${when(d.created_at)}</td></tr>`).join("") ||
        `<tr><td class="l" colspan="7">no diagnoses yet: store a set below</td></tr>`;
    },
  };

  /* ------------------------------------------------------ a new set */

  const setForm = $("#set-form");
  const numbers = (v) => A.list(v).filter((x) => x !== undefined);

  /* The set of the form: one measurement a line, "id, observable, value,
   * sigma, rpm, mm, filling[, holdout]", the mill of the form. */
  function setBody() {
    const f = setForm.elements, mill = f.mill.value;
    const measurements = f.measurements.value.split("\n").map((l) => l.trim()).filter(Boolean).map((l) => {
      const c = l.split(/\s*,\s*/);
      const m = { id: c[0], observable: c[1], value: A.typed(c[2] || ""), sigma: A.typed(c[3] || ""),
        conditions: { mill, speed_rpm: A.typed(c[4] || ""), media_diameter_mm: A.typed(c[5] || ""),
          filling_ratio: A.typed(c[6] || "") } };
      if (/^(holdout|held out|true|yes)$/i.test(c[7] || "")) m.holdout = true;
      return m;
    });
    return { name: f.name.value.trim() || undefined, measurements };
  }
  function diagnosisOptions() {
    const f = setForm.elements, o = { windows: {}, replicates: {} };
    for (const k of ["settle_s", "warmup_s", "measure_s"]) {
      const v = A.typed(f["windows." + k].value);
      if (v !== undefined) o.windows[k] = v;
    }
    for (const k of ["baseline", "friction", "restitution"]) {
      const v = A.typed(f["replicates." + k].value);
      if (v !== undefined) o.replicates[k] = v;
    }
    for (const k of ["friction_grid", "restitution_grid"])
      if (f[k].value.trim()) o[k] = f[k].value.trim() === "none" ? [] : numbers(f[k].value);
    return o;
  }

  async function storeSet(diagnose) {
    A.clearErrors(setForm);
    const s = await send("POST", "/v1/experiments", setBody());
    if (s.status !== 201 && s.status !== 200) {
      A.showProblem(setForm, s.data, { measurements: "measurements" });
      return;
    }
    const setId = s.data.id;
    if (!diagnose) {
      A.notice(`set ${setId} stored${s.status === 200 ? " (an identical set existed)" : ""}`, s.status === 200);
      return;
    }
    const d = await send("POST", "/v1/diagnoses", { experiment_id: setId, options: diagnosisOptions() });
    if (d.status !== 202 && d.status !== 200) {
      A.showProblem(setForm, d.data, { "options.friction_grid": "friction_grid",
        "options.restitution_grid": "restitution_grid" });
      return;
    }
    A.notice(`set ${setId} stored; diagnosis <a href="#diagnosis/${d.data.id}">${d.data.id}</a> ` +
      (d.status === 202 ? `queued: ${d.data.jobs.total} DEM jobs` : "exists already"), d.status === 200);
    A.tick();
  }
  setForm.addEventListener("submit", (e) => {
    e.preventDefault();
    storeSet(e.submitter && e.submitter.name === "diagnose").catch(() => {});
  });

  /* -------------------------------------------------------- a report */

  function diagnosisReport(rep, meas) {
    const g = rep.gap, h = rep.holdout, held = new Set(h.ids);
    const after = new Map(h.per_measurement.map((m) => [m.id, m]));
    $("#diagnosis-gap").innerHTML = kv([["gap rms (log)", fmt(g.rms_log, 3)], ["bias (log)", fmt(g.bias_log, 3)],
      ["χ²", `${fmt(g.chi2, 4)} for ${g.dof} dof`], ["p", fmt(g.p_value, 3)],
      ["significant", g.significant ? '<span class="warn">yes</span>' : "no"], ["cause", `<b>${esc(rep.cause)}</b>`],
      ["where", esc(rep.where.location)], ["held out", `${esc(h.mode)}, ${h.folds} folds`],
      ["held-out rms", `${fmt(h.rms_log_before, 3)} → ${fmt(h.rms_log_after, 3)}`], ["shrink", fmt(100 * h.shrink, 3) + " %"]]);
    const obs = [...new Set(g.per_measurement.map((m) => m.observable))];
    const unit = obs.length === 1 ? `${obs[0]}, ${unitOf(obs[0])}` : "each in its observable's unit";
    /* A point's bar: the log ratio's σ (measurement and DEM) at the simulated value. */
    const pts = (keep) => g.per_measurement.filter((m) => held.has(m.id) === keep && num(m.measured) && num(m.simulated));
    const ds = (keep, label, color, style, r) => {
      const ms = pts(keep);
      return { label, data: ms.map((m) => ({ x: m.measured, y: m.simulated, id: m.id })),
        errorBars: ms.map((m) => (num(m.sigma_log) ? m.simulated * m.sigma_log : null)),
        backgroundColor: color, borderColor: color, pointRadius: r, pointStyle: style };
    };
    const all = g.per_measurement.flatMap((m) => [m.measured, m.simulated]).filter((v) => num(v) && v > 0);
    const lo = Math.min(...all), hi = Math.max(...all);
    const sets1 = [ds(false, "fitted", COLORS[0], "circle", 5), ds(true, "held out", COLORS[1], "triangle", 7),
      { label: "simulated = measured", type: "line", data: [{ x: lo, y: lo }, { x: hi, y: hi }], borderColor: "#999",
        borderDash: [4, 4], pointRadius: 0 }];
    plot("diagnosis-chart", { type: "scatter", data: { datasets: sets1 },
      options: { parsing: false, scales: scales(sets1, `measured (${unit})`, `simulated, raw DEM (${unit})`),
        plugins: titled("measured against simulated (bars: ± σ of ln ratio)") } });
    const ids = g.per_measurement.map((m) => m.id);
    const labels = ids.map((id) => { /* three lines: id, speed, the rest */
      const c = meas.has(id) && meas.get(id).conditions;
      return c ? [id, `${fmt(c.speed_rpm)} rpm`, `${fmt(c.media_diameter_mm)} mm · φ ${fmt(c.filling_ratio)}`] : id;
    });
    const before = g.per_measurement.map((m) => m.error_log), aft = ids.map((id) => (after.has(id) ? after.get(id).after : null));
    const top = Math.max(...before.map((v, k) => v + (num(g.per_measurement[k].sigma_log) ? g.per_measurement[k].sigma_log : 0)),
      ...aft.filter(num));
    plot("diagnosis-errors-chart", { type: "bar", data: { labels, datasets: [
      { label: "before: |ln(measured / DEM)|", data: before, backgroundColor: COLORS[0],
        errorBars: g.per_measurement.map((m) => m.sigma_log), errorColor: "#222" },
      { label: `after: ${rep.cause} (held out only)`, data: aft, backgroundColor: COLORS[2] },
    ] }, options: { scales: { x: { title: { display: true, text: "measurement: conditions (rpm · mm · φ)" },
      ticks: { autoSkip: false, maxRotation: 0, font: { size: 10 } } },
    y: { min: 0, max: num(top) ? top * 1.08 : undefined, title: { display: true, text: "|ln ratio| (no unit; bars ± σ)" } } },
    plugins: titled("before and after the cause") } });
    $("#diagnosis-measurements thead").innerHTML = `<tr><th class="l">id</th><th class="l">conditions</th><th class="l">observable</th>
      <th>measured</th><th>simulated</th><th class="l">unit</th><th>ln ratio ± σ</th><th class="l">held out</th><th>before</th><th>after</th></tr>`;
    $("#diagnosis-measurements tbody").innerHTML = g.per_measurement.map((m) => {
      const a = after.get(m.id);
      return `<tr><td class="l">${esc(m.id)}</td><td class="l cond">${esc(condText(meas.has(m.id) && meas.get(m.id).conditions))}</td>
        <td class="l">${esc(m.observable)}</td><td>${fmt(m.measured)}</td><td>${fmt(m.simulated)}</td><td class="l">${esc(unitOf(m.observable))}</td>
        <td>${pm(m.log_ratio, m.sigma_log)}</td><td class="l">${held.has(m.id) ? "held out" : ""}</td>
        <td>${a ? fmt(a.before, 3) : fmt(m.error_log, 3)}</td><td>${a ? fmt(a.after, 3) : ""}</td></tr>`;
    }).join("");
    const dep = rep.where.dependence;
    $("#diagnosis-where tbody").innerHTML = Object.entries(dep).map(([k, s]) =>
      `<tr><th class="l">d ln(gap) / ${k === "time_s" ? "dt (1/s)" : k === "filling_ratio" ? "dφ" : "d ln " + esc(k)}</th>
        <td>${num(s.slope) ? pm(s.slope, s.stderr) : "not varied"}</td></tr>`).join("") +
      `<tr><th class="l">location</th><td class="wrap">${esc(rep.where.location)}: ${esc(rep.where.summary)}</td></tr>`;
    $("#diagnosis-candidates thead").innerHTML = `<tr><th class="l">effect</th><th class="l">where</th><th class="l">parameters</th>
      <th>train rms</th><th>held-out rms</th><th>score</th><th>λ</th><th class="l">identifiable</th><th class="l">note</th></tr>`;
    $("#diagnosis-candidates tbody").innerHTML = rep.candidates.map((c) => `<tr class="${c.effect === rep.cause ? "cause" : ""}">
      <td class="l">${c.effect === rep.cause ? "<b>" + esc(c.effect) + "</b>" : esc(c.effect)}</td><td class="l">${esc(c.location)}</td>
      <td class="l">${Object.entries(c.params).map(([k, v]) => `${esc(k)} = ${pm(v, c.param_stderr[k])}`).join("<br>")}</td>
      <td>${fmt(c.train_rms_log, 3)}</td><td>${fmt(c.holdout_rms_log, 3)}</td><td>${fmt(c.score, 3)}</td><td>${fmt(c.lambda, 3)}</td>
      <td class="l ${c.identifiable ? "" : "warn"}">${c.identifiable ? "yes" : "no"}</td><td class="wrap">${esc(c.note)}</td></tr>`).join("");
    window.msgapsize.draw(rep, meas); /* the size data, server/web/dashboard_gap_size.js */
  }

  views.diagnosis = {
    enter(id) {
      $("#diagnosis-title").textContent = "Diagnosis " + id;
      $("#diagnosis-report").hidden = true;
      $("#diagnosis-warnings").innerHTML = "";
    },
    async refresh(id, me) {
      const { status, data } = await get("/v1/diagnoses/" + id);
      if (status !== 200) {
        $("#diagnosis-state").textContent = (data && data.detail) || "HTTP " + status;
        me.done = status === 404;
        return;
      }
      const d = data;
      $("#diagnosis-title").innerHTML = `Diagnosis ${d.id} <span class="state-${esc(d.state)}">${esc(d.state)}</span>`;
      $("#diagnosis-state").innerHTML = kv([["set", `<a href="${esc(d.links.experiment)}">${d.experiment_id}</a>`],
        ["progress", `<progress value="${d.progress}" max="1"></progress> ${fmt(100 * d.progress, 3)} %`],
        ["jobs", Object.entries(d.jobs).map(([k, n]) => `${k} ${n}`).join(", ")],
        ["created", when(d.created_at)], ["finished", when(d.finished_at)], ["error", d.error ? esc(d.error) : ""]]);
      const specs = await specsOf(d.job_ids || []);
      $("#diagnosis-jobs thead").innerHTML = `<tr><th>run</th><th class="l">conditions</th><th class="l">what</th><th>seed</th>
        <th>job</th><th class="l">state</th></tr>`;
      $("#diagnosis-jobs tbody").innerHTML = d.runs.map((r) => {
        const s = specs.get(r.job_id);
        return `<tr><td>${r.run}</td><td class="l cond">${esc(condText(s))}</td><td class="l">${esc(runText(r))}</td>
          <td>${s ? fmt(s.seed) : ""}</td><td><a href="#job/${r.job_id}">${r.job_id}</a></td>
          <td class="l state-${esc(r.job_state)}">${esc(r.job_state)}</td></tr>`;
      }).join("");
      $("#diagnosis-warnings").innerHTML = A.conclusionWarnings(d.warnings || (d.report && d.report.warnings), "diagnosis");
      if (d.report) {
        $("#diagnosis-report").hidden = false;
        diagnosisReport(d.report, await setOf(d.experiment_id));
      }
      me.done = d.state === "done" || d.state === "failed";
    },
  };
})();
