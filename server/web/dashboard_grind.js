/*
 * dashboard_grind.js — the dashboard's grinding views (docs/grinding.md,
 * docs/dashboard.md#grinding): #grinding (the newest results, chosen for
 * the overlay as jobs are, and a fit by id), #grinding/N (one result: its
 * size distributions over time), #grindings/
 * 3,5,7 (x50 over time of up to 6 results overlaid) and #grinding-fit/N (a
 * fit's measured points with their σ against the fitted model's curves).
 * A classic deferred script run after server/web/dashboard.js, whose
 * helpers it takes from window.msapp.
 *
 * Invariant: every number drawn is the API's (GET /v1/grinding/{id},
 * GET /v1/grinding/fits/{id}), never recomputed here; a curve is named by
 * its time or its grinding's id, and its colour is the same in the chart
 * and in the table.
 */
(function () {
  "use strict";
  const { num, esc, fmt, COLORS, plot, scales, titled } = window.msplot;
  const A = window.msapp, { $, views, get, kv, when } = A;
  const MAX = 6;
  const PASSING_Y = "cumulative passing Q (mass fraction)";
  const SIZE_X = "particle size x (µm)";

  /* The ids of "3, 5,7" (at most MAX, positive). */
  const idsOf = (s) => String(s || "").split(/[\s,]+/).map((x) => parseInt(x, 10)).filter((x) => x > 0).slice(0, MAX);

  /* The points of a psd entry above zero passing (a log axis cannot show
   * 0), smallest size first. */
  function psdPoints(p) {
    const out = [];
    (p.sizes_um || []).forEach((x, k) => {
      const q = (p.passing || [])[k];
      if (num(x) && num(q) && q > 0) out.push({ x, y: q });
    });
    return out.sort((a, b) => a.x - b.x);
  }

  function stateText(g) {
    return `<span class="state-${esc(g.state)}">${esc(g.state)}</span>` + (g.error ? ": " + esc(g.error) : "");
  }

  /* ------------------------------------------ the list, one result */

  /* The results chosen for the overlay (at most MAX), kept while the page
   * lives. */
  const chosen = new Set();
  function chosenUpdate() {
    $("#grinds-go").disabled = chosen.size < 1;
    $("#grinds-go").textContent = `x50(t) of ${chosen.size} chosen` + (chosen.size >= MAX ? " (at most 6)" : "");
    document.querySelectorAll("#grinds-list input[data-grind]").forEach((c) => { c.disabled = !c.checked && chosen.size >= MAX; });
  }

  async function list(me) {
    const { status, data } = await get("/v1/grinding?limit=50");
    if (status !== 200) return;
    $("#grinds-list tbody").innerHTML = data.items.map((g) => `<tr>
      <td><input type="checkbox" data-grind="${+g.id}" aria-label="choose grinding ${+g.id}"${chosen.has(g.id) ? " checked" : ""}></td>
      <td><a href="#grinding/${+g.id}">${+g.id}</a></td><td><a href="#job/${+g.job_id}">${+g.job_id}</a></td>
      <td class="l">${stateText(g)}</td><td class="l">${when(g.created_at)}</td><td class="l">${when(g.finished_at)}</td></tr>`).join("") ||
      `<tr><td class="l" colspan="6">no grinding results yet (POST /v1/grinding)</td></tr>`;
    chosenUpdate();
    me.done = data.items.every((g) => A.FINAL.has(g.state));
  }

  views.grinding = {
    async refresh(arg, me) {
      const id = parseInt(arg, 10);
      $("#grind-one").hidden = !(id > 0);
      $("#grind-list").hidden = id > 0;
      if (!(id > 0)) return list(me);
      const { status, data: g } = await get("/v1/grinding/" + id);
      if (status !== 200) { $("#grind-title").textContent = `No grinding ${id}`; me.done = true; return; }
      const k = g.kinetics || {}, psd = Array.isArray(k.psd) ? k.psd : [];
      $("#grind-title").innerHTML = `Grinding ${g.id} ${stateText(g)}`;
      $("#grind-state").innerHTML = kv([["DEM job", `<a href="#job/${+g.job_id}">${+g.job_id}</a>`],
        ["target x50", num(k.target_x50_um) ? fmt(k.target_x50_um) + " µm" : ""],
        ["time to target", num(k.time_to_target_s) ? fmt(k.time_to_target_s) + " s" : ""],
        ["E<sub>m</sub> to target", num(k.energy_to_target_j_per_kg) ? fmt(k.energy_to_target_j_per_kg / 1e3) + " kJ/kg" : ""],
        ["created", when(g.created_at)], ["finished", when(g.finished_at)]]);
      $("#grind-warnings").innerHTML = A.conclusionWarnings(g.warnings, "grinding") +
        (Array.isArray(k.warnings) && k.warnings.length ? A.warningsBox(k.warnings) : "");
      const ds = psd.map((p, i) => ({ label: `t = ${fmt(p.t_s)} s`, data: psdPoints(p), t_s: p.t_s,
        borderColor: COLORS[i % COLORS.length], backgroundColor: COLORS[i % COLORS.length], pointRadius: 2, borderWidth: 1.5 }));
      plot("grind-psd-chart", { type: "line", data: { datasets: ds },
        options: { parsing: false, scales: scales(ds, SIZE_X, PASSING_Y, true, false, { yZero: true }),
          plugins: titled("size distribution at each time (cumulative passing)") } });
      $("#grind-psd-table tbody").innerHTML = psd.map((p, i) => `<tr><th class="l c${i % COLORS.length}">t = ${fmt(p.t_s)} s</th>
        <td>${fmt(p.x10_um)}</td><td>${fmt(p.x50_um)}</td><td>${fmt(p.x90_um)}</td>
        <td>${num(p.specific_energy_j_per_kg) ? fmt(p.specific_energy_j_per_kg / 1e3) : ""}</td>
        <td>${fmt(p.stressing_number)}</td></tr>`).join("");
      me.done = A.FINAL.has(g.state);
    },
  };

  /* ----------------------------------------------- x50 of several */

  views.grindings = {
    async refresh(arg, me) {
      const ids = idsOf(arg);
      const got = await Promise.all(ids.map((id) => get("/v1/grinding/" + id)));
      const gs = got.filter((r) => r.status === 200).map((r) => r.data);
      $("#grinds-title").textContent = `x50 over time: grinding ${gs.map((g) => g.id).join(", ")}`;
      /* t = 0 has no place on a log time axis: the feed's x50 is in the
       * table. */
      const ds = gs.map((g, i) => ({ label: `grinding ${g.id} (job ${g.job_id})`, grinding: g.id,
        data: ((g.kinetics || {}).psd || []).filter((p) => p.t_s > 0 && num(p.x50_um)).map((p) => ({ x: p.t_s, y: p.x50_um })),
        borderColor: COLORS[i % COLORS.length], backgroundColor: COLORS[i % COLORS.length], pointRadius: 3, borderWidth: 1.5 }));
      plot("grinds-x50-chart", { type: "line", data: { datasets: ds },
        options: { parsing: false, scales: scales(ds, "grinding time t (s)", "median size x50 (µm)", true, true),
          plugins: titled("x50(t), one curve a grinding result") } });
      $("#grinds-table tbody").innerHTML = gs.map((g, i) => {
        const psd = (g.kinetics || {}).psd || [];
        return `<tr><th class="l c${i % COLORS.length}"><a href="#grinding/${g.id}">grinding ${g.id}</a></th>
          <td class="l">${stateText(g)}</td><td><a href="#job/${+g.job_id}">${+g.job_id}</a></td>
          <td class="l">${psd.map((p) => `${fmt(p.t_s)} s: ${fmt(p.x50_um)} µm`).join(" · ")}</td></tr>`;
      }).join("");
      me.done = gs.every((g) => A.FINAL.has(g.state));
    },
  };

  /* ------------------------------------------------------- a fit */

  views["grinding-fit"] = {
    async refresh(arg, me) {
      const id = parseInt(arg, 10);
      const { status, data: g } = await get("/v1/grinding/fits/" + id);
      if (status !== 200) { $("#gfit-title").textContent = `No grinding fit ${id}`; me.done = true; return; }
      const f = g.fit || {}, meas = ((g.request || {}).measurements) || [];
      const curves = Array.isArray(f.curves) ? f.curves : [];
      $("#gfit-title").innerHTML = `Grinding fit ${g.id} ${stateText(g)}`;
      const se = f.stderr || {}, bf = f.breakage_function || {}, fitted = new Set(f.fitted || []);
      const pmOf = (name, v) => num(v) ? A.pm(v, fitted.has(name) ? se[name] : null) + (fitted.has(name) ? "" : " (held)") : "";
      $("#gfit-state").innerHTML = kv([["jobs", (g.job_ids || []).map((j) => `<a href="#job/${+j}">${+j}</a>`).join(", ")],
        ["f<sub>mat</sub> (kg/(J m))", pmOf("f_mat_kg_per_j_m", f.f_mat_kg_per_j_m)],
        ["x W<sub>min</sub> (J m/kg)", pmOf("x_wmin_j_m_per_kg", f.x_wmin_j_m_per_kg)],
        ["φ", pmOf("phi", bf.phi)], ["γ", pmOf("gamma", bf.gamma)], ["β", pmOf("beta", bf.beta)],
        ["χ² / dof", num(f.reduced_chi2) ? fmt(f.reduced_chi2) : ""],
        ["identifiable", f.identifiable === undefined ? "" : f.identifiable ? "yes" : `<span class="warn">no: ${esc(f.not_identifiable)}</span>`]]);
      /* One colour a measurement: its points (σ as error bars) and the
       * fitted model's curve for the same powder, mill and time. */
      const ds = [];
      meas.forEach((m, i) => {
        const c = COLORS[i % COLORS.length], name = `#${i}: job ${m.conditions}, t = ${fmt(m.t_s)} s`;
        const sig = Array.isArray(m.sigma) ? m.sigma : (m.sizes_um || []).map(() => m.sigma);
        ds.push({ label: name + " measured", kind: "measured", measurement: i, type: "scatter", showLine: false,
          data: (m.sizes_um || []).map((x, k) => ({ x, y: m.passing[k] })), errorBars: sig,
          borderColor: c, backgroundColor: c, pointRadius: 3 });
      });
      curves.forEach((cv) => {
        const c = COLORS[cv.measurement % COLORS.length];
        ds.push({ label: `#${cv.measurement} fitted`, kind: "fitted", measurement: cv.measurement,
          data: psdPoints(cv), borderColor: c, backgroundColor: c, pointRadius: 0, borderWidth: 1.5 });
      });
      plot("gfit-chart", { type: "line", data: { datasets: ds },
        options: { parsing: false, scales: scales(ds, SIZE_X, PASSING_Y, true, false, { yZero: true }),
          plugins: titled("measured passing ± σ and the fitted model") } });
      $("#gfit-heldout tbody").innerHTML = (f.heldout || []).map((h) => `<tr><td>${+h.condition}</td>
        <td><a href="#job/${+(g.job_ids || [])[h.condition]}">${+(g.job_ids || [])[h.condition]}</a></td>
        <td>${fmt(h.rms_passing)}</td><td>${num(h.x50_rel_error) ? fmt(100 * h.x50_rel_error, 3) + " %" : ""}</td></tr>`).join("");
      me.done = A.FINAL.has(g.state);
    },
  };

  $("#grinds-list").addEventListener("change", (e) => {
    const id = e.target.dataset && +e.target.dataset.grind;
    if (!id) return;
    if (e.target.checked && chosen.size < MAX) chosen.add(id);
    else { chosen.delete(id); e.target.checked = false; }
    chosenUpdate();
  });
  $("#grinds-go").addEventListener("click", () => { location.hash = "#grindings/" + [...chosen].join(","); });
  $("#grind-open").addEventListener("submit", (ev) => {
    ev.preventDefault();
    const fit = parseInt(ev.target.elements.fit.value, 10);
    if (fit > 0) location.hash = "#grinding-fit/" + fit;
  });
})();
