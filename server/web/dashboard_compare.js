/*
 * dashboard_compare.js — the overlay view (#compare/3,7,12): up to 6 jobs
 * chosen in the jobs list, their spectra (of one contact class, or all)
 * and cumulative spectra overlaid, one colour a job, beside their results
 * in one table, a column a job. A classic deferred script run after
 * server/web/dashboard.js, whose helpers it takes from window.msapp.
 *
 * Invariant: a job's column and its curves have the same colour and the
 * same name ("job N"), and the values are the API's, never recomputed.
 */
(function () {
  "use strict";
  const { esc, fmt, COLORS } = window.msplot;
  const A = window.msapp, { $, views, get, pm, pick } = A;
  const MAX = 6;
  let jobs = [];

  /* [label, value path, stderr path, unit] of a table row. */
  const ROWS = [
    ["setting", null, null, ""], ["seed", "spec.seed", null, ""],
    ["restitution e", "spec.contact.restitution", null, ""], ["static friction μ<sub>s</sub>", "spec.contact.static_friction", null, ""],
    ["rolling friction μ<sub>r</sub>", "spec.contact.rolling_friction", null, ""],
    ["media", "result.media_count", null, ""], ["window measured", "result.measured_s", null, "s"],
    ["CF", "result.collision_frequency_hz", "result.stderr.collision_frequency_hz", "1/s"],
    ["CF media–media", "result.by_contact.media_media.collision_frequency_hz", null, "1/s"],
    ["CF media–wall", "result.by_contact.media_wall.collision_frequency_hz", null, "1/s"],
    ["SE<sub>normal</sub> mean", "result.stressing_energy_j.normal_mean", "result.stderr.normal_mean", "J"],
    ["SE<sub>total</sub> mean", "result.stressing_energy_j.total_mean", null, "J"],
    ["P<sub>normal</sub>", "result.power_w.normal", "result.stderr.power_normal", "W"],
    ["P<sub>total</sub>", "result.power_w.total", "result.stderr.power_total", "W"],
    ["P<sub>drive</sub>", "result.power_w.drive", "result.stderr.power_drive", "W"],
    ["warnings", null, null, ""],
  ];

  function table() {
    $("#compare-table thead").innerHTML = `<tr><th class="l">quantity</th>` +
      jobs.map((j, i) => `<th class="job c${i}" data-id="${j.id}"><a href="#job/${j.id}">job ${j.id}</a></th>`).join("") + `<th class="l">unit</th></tr>`;
    $("#compare-table tbody").innerHTML = ROWS.map(([label, path, se, unit]) => `<tr><th class="l">${label}</th>` + jobs.map((j) => {
      if (label === "setting") {
        const s = j.spec || {};
        return `<td class="l">${esc(j.mill)} · ${fmt(s.speed_rpm)} rpm · ${fmt(s.media_diameter_mm)} mm · φ ${fmt(s.filling_ratio)}</td>`;
      }
      if (label === "warnings") {
        const w = (j.result && j.result.warnings) || [];
        return `<td class="l ${w.length ? "warn" : ""}">${w.map((x) => esc(x.code)).join(", ")}</td>`;
      }
      return `<td>${j.state === "done" || path.startsWith("spec") ? pm(pick(j, path), se ? pick(j, se) : null) : esc(j.state)}</td>`;
    }).join("") + `<td class="l">${unit}</td></tr>`).join("");
  }

  function charts() {
    const key = $("#compare-class").value;
    const done = jobs.filter((j) => j.result && j.result.spectrum);
    let k0 = Infinity, k1 = -Infinity;
    for (const j of done) {
      const r = A.spectrumSeries(j.result.spectrum);
      k0 = Math.min(k0, r.k0);
      k1 = Math.max(k1, r.k1);
    }
    A.spectrumCharts("compare-", done.map((j) => {
      const sp = j.result.spectrum, rate = Array.isArray(sp[key]) ? sp[key] : [];
      return [`job ${j.id}: ${fmt(j.spec.speed_rpm)} rpm, seed ${fmt(j.spec.seed)}`, sp, rate,
        COLORS[jobs.indexOf(j) % COLORS.length], k0, k1];
    }));
  }

  views.compare = {
    enter() {
      jobs = [];
      $("#compare-title").textContent = "Jobs side by side";
    },
    async refresh(arg, me) {
      const ids = String(arg || "").split(",").map((x) => parseInt(x, 10)).filter((x) => x > 0).slice(0, MAX);
      const got = await Promise.all(ids.map((id) => get("/v1/jobs/" + id)));
      jobs = got.filter((r) => r.status === 200).map((r) => r.data);
      $("#compare-title").textContent = `Jobs ${jobs.map((j) => j.id).join(", ")} side by side`;
      table();
      charts();
      me.done = jobs.every((j) => A.FINAL.has(j.state));
    },
  };
  $("#compare-class").addEventListener("change", () => { if (jobs.length) charts(); });
})();
