/*
 * dashboard_gap_size.js — a diagnosis's size data
 * (docs/gap.md#size-distributions, docs/dashboard.md#diagnoses): for a set with psd or
 * x50_um measurements, per condition the measured cumulative passing with
 * its σ as error bars against the simulated curve of the raw DEM and of
 * the named cause at each measured time, and x50(t) measured against
 * simulated. A classic deferred script; server/web/dashboard_gap.js calls
 * window.msgapsize.draw(report, measurements) for every report.
 *
 * Invariant: every number drawn is the API's — measured passing and σ of
 * the stored set (GET /v1/experiments/{id}), simulated passing and x50 of
 * the report's gap.per_measurement (simulated_passing, cause_passing,
 * simulated, cause_simulated, measured, sigma_log) — never recomputed
 * here; a chart is named by its condition (rpm · mm · φ), a curve by its
 * time, one colour a time in every chart.
 */
(function () {
  "use strict";
  const { num, esc, fmt, COLORS, plot, scales, titled } = window.msplot;
  const SIZE_OBS = new Set(["psd", "x50_um"]);

  const condText = (c) => !c ? "" :
    `${fmt(c.speed_rpm)} rpm · ${fmt(c.media_diameter_mm)} mm · φ ${num(c.filling_ratio) ? fmt(c.filling_ratio) : "–"}`;
  /* A condition's key: its conditions as stored, the DEM windows aside. */
  const condKey = (c) => JSON.stringify(c ? Object.assign({}, c, { time: undefined }) : null);

  /* The size measurements of the report grouped by condition, in order of
   * appearance: [{key, text, rows: [{p (report row), m (set's)}]}]. */
  function groups(rep, meas) {
    const out = new Map();
    for (const p of rep.gap.per_measurement) {
      if (!SIZE_OBS.has(p.observable)) continue;
      const m = meas.get(p.id) || {};
      const k = condKey(m.conditions);
      if (!out.has(k)) out.set(k, { key: k, text: condText(m.conditions) || p.id, rows: [] });
      out.get(k).rows.push({ p, m });
    }
    return [...out.values()];
  }

  /* One colour a grinding time, the same in every chart. */
  function timeColours(gs) {
    const ts = [...new Set(gs.flatMap((g) => g.rows.map((r) => r.p.t_s)))].sort((a, b) => a - b);
    return new Map(ts.map((t, k) => [t, COLORS[k % COLORS.length]]));
  }

  /* The datasets of one condition's psd chart: per time the measured
   * points (bars ± σ), the raw DEM curve and the cause's (dashed). */
  function psdSets(g, colour, cause) {
    const sets = [];
    for (const { p, m } of g.rows) {
      if (p.observable !== "psd" || !Array.isArray(p.sizes_um)) continue;
      const c = colour.get(p.t_s), t = `t = ${fmt(p.t_s)} s`;
      const at = (ys) => p.sizes_um.map((x, k) => ({ x, y: ys ? ys[k] : null })).filter((q) => num(q.y));
      sets.push({ label: `${t} measured`, msKind: "measured", msId: p.id, msT: p.t_s, type: "scatter",
        data: p.sizes_um.map((x, k) => ({ x, y: (m.passing || [])[k] })),
        errorBars: (m.sigma || []).slice(), backgroundColor: c, borderColor: c, pointRadius: 4 });
      sets.push({ label: `${t} raw DEM`, msKind: "dem", msId: p.id, msT: p.t_s, type: "line",
        data: at(p.simulated_passing), borderColor: c, backgroundColor: c, pointRadius: 0, borderWidth: 1.5 });
      if (Array.isArray(p.cause_passing))
        sets.push({ label: `${t} ${cause}`, msKind: "cause", msId: p.id, msT: p.t_s, type: "line",
          data: at(p.cause_passing), borderColor: c, backgroundColor: c, borderDash: [5, 4], pointRadius: 0,
          borderWidth: 1.5 });
    }
    return sets;
  }

  /* x50(t): per condition the measured x50 (bars: measured × σ of its ln,
   * the report's sigma_log), the raw DEM's and the cause's. */
  function x50Sets(gs, cause) {
    const sets = [];
    gs.forEach((g, k) => {
      const c = COLORS[k % COLORS.length], rows = g.rows.slice().sort((a, b) => a.p.t_s - b.p.t_s);
      const line = (f) => rows.map(({ p }) => ({ x: p.t_s, y: f(p) })).filter((q) => num(q.x) && q.x > 0 && num(q.y) && q.y > 0);
      const meas = rows.filter(({ p }) => num(p.measured) && p.t_s > 0);
      sets.push({ label: `${g.text} measured`, msKind: "measured", msCond: g.text, type: "scatter",
        data: meas.map(({ p }) => ({ x: p.t_s, y: p.measured, id: p.id })),
        errorBars: meas.map(({ p }) => (num(p.sigma_log) ? p.measured * p.sigma_log : null)),
        backgroundColor: c, borderColor: c, pointRadius: 4 });
      sets.push({ label: `${g.text} raw DEM`, msKind: "dem", msCond: g.text, type: "line",
        data: line((p) => p.simulated), borderColor: c, backgroundColor: c, pointRadius: 2, borderWidth: 1.5 });
      if (rows.some(({ p }) => num(p.cause_simulated)))
        sets.push({ label: `${g.text} ${cause}`, msKind: "cause", msCond: g.text, type: "line",
          data: line((p) => p.cause_simulated), borderColor: c, backgroundColor: c, borderDash: [5, 4],
          pointRadius: 2, borderWidth: 1.5 });
    });
    return sets;
  }

  /* The title and a legend of the measured sets only (one entry a time
   * or a condition; the title says which line is which). */
  const legendOf = (text) => {
    const p = titled(text);
    p.legend.labels = { filter: (item, data) => data.datasets[item.datasetIndex].msKind === "measured" };
    return p;
  };

  /* Draw the size charts of report rep (meas: the set's measurements by
   * id); hide the section when the set has no size data. */
  function draw(rep, meas) {
    const box = document.getElementById("diagnosis-sizes");
    const gs = groups(rep, meas);
    box.hidden = gs.length === 0;
    if (!gs.length) return;
    const cause = rep.cause && rep.cause !== "none" ? `after ${rep.cause}` : "";
    const colour = timeColours(gs);
    const holder = document.getElementById("diagnosis-psd-charts");
    const psdGroups = gs.filter((g) => g.rows.some(({ p }) => p.observable === "psd"));
    const ids = psdGroups.map((g, k) => `diagnosis-psd-${k}`);
    if (holder.dataset.ids !== ids.join(",")) { /* new canvases only when the conditions change */
      holder.innerHTML = ids.map((id, k) => `<div class="chart" data-condition="${esc(psdGroups[k].text)}"><canvas id="${id}"></canvas></div>`).join("");
      holder.dataset.ids = ids.join(",");
    }
    psdGroups.forEach((g, k) => {
      const sets = psdSets(g, colour, cause);
      plot(ids[k], { type: "scatter", data: { datasets: sets },
        options: { parsing: false, scales: scales(sets, "particle size x (µm)", "passing Q (mass fraction)", true, false),
          plugins: legendOf(`${g.text}: measured (± σ), raw DEM (solid)${cause ? ", " + cause + " (dashed)" : ""}`) } });
    });
    const xs = x50Sets(gs, cause);
    plot("diagnosis-x50-chart", { type: "scatter", data: { datasets: xs },
      options: { parsing: false, scales: scales(xs, "grinding time t (s)", "median size x50 (µm)"),
        plugins: legendOf(`x50(t): measured (± σ), raw DEM (solid)${cause ? ", " + cause + " (dashed)" : ""}`) } });
    const m = rep.material;
    document.getElementById("diagnosis-material").innerHTML = m ? `material ${esc(m.source)}: f<sub>mat</sub> ${fmt(m.f_mat_kg_per_j_m)} kg/(J m)` +
      `, x·W<sub>m,min</sub> ${fmt(m.x_wmin_j_m_per_kg)} J m/kg` : "";
  }

  window.msgapsize = { draw };
})();
