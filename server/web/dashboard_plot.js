/*
 * dashboard_plot.js — the formats and the plots of the millsim dashboard
 * (server/web/dashboard.js uses them through window.msplot). A classic
 * deferred script, run after Debian's Chart.js and before the page's
 * module, so that the module finds both.
 *
 * Invariant of every plot: each axis is ranged to the data it shows
 * (error bars included) and padded by a twentieth of its span on both
 * sides, so no point or bar touches the border; a log axis ticks at 1, 2
 * and 5 times the powers of ten inside that range (only at the powers
 * when there are more than 12 of those), and at a linear step of 1, 2 or
 * 5 times a power of ten when the data span less than about a decade.
 * Chart.js's own log range, which snaps to whole decades, is never used.
 */
(function () {
  "use strict";
  const num = (x) => typeof x === "number" && isFinite(x);
  const esc = (s) => String(s ?? "").replace(/[&<>"']/g, (c) => "&#" + c.charCodeAt(0) + ";");

  /* x with `digits` significant digits; integers below 1e6 as they are. */
  function fmt(x, digits = 4) {
    if (x === null || x === undefined) return "";
    if (typeof x !== "number") return esc(x);
    if (!isFinite(x)) return "";
    if (Number.isInteger(x) && Math.abs(x) < 1e6) return String(x);
    const a = Math.abs(x);
    return a !== 0 && (a < 1e-3 || a >= 1e6) ? x.toExponential(digits - 1) : String(+x.toPrecision(digits));
  }

  const COLORS = ["#2b5d8a", "#c0392b", "#27864a", "#8e44ad", "#d68910", "#555"];

  Chart.defaults.animation = false;
  Chart.defaults.maintainAspectRatio = false;
  Chart.defaults.font.family = "system-ui, sans-serif";

  const yOf = (d) => (typeof d === "number" ? d : d && d.y);

  /* Vertical error bars from dataset.errorBars[i] (one standard error),
   * for points ({x, y}) and bars (plain numbers) alike. */
  const errorBars = {
    id: "errorBars",
    afterDatasetsDraw(chart) {
      const { ctx } = chart;
      chart.data.datasets.forEach((ds, i) => {
        if (!ds.errorBars || !chart.isDatasetVisible(i)) return;
        const y = chart.scales[ds.yAxisID || "y"];
        ctx.save();
        ctx.strokeStyle = ds.errorColor || ds.borderColor || "#333";
        ctx.lineWidth = 1.2;
        chart.getDatasetMeta(i).data.forEach((pt, k) => {
          const se = ds.errorBars[k], v = yOf(ds.data[k]);
          if (!num(se) || !num(v)) return;
          const lo = y.getPixelForValue(Math.max(v - se, y.min)), hi = y.getPixelForValue(Math.min(v + se, y.max));
          ctx.beginPath();
          ctx.moveTo(pt.x, lo); ctx.lineTo(pt.x, hi);
          ctx.moveTo(pt.x - 4, lo); ctx.lineTo(pt.x + 4, lo);
          ctx.moveTo(pt.x - 4, hi); ctx.lineTo(pt.x + 4, hi);
          ctx.stroke();
        });
        ctx.restore();
      });
    },
  };
  Chart.register(errorBars);

  /* Draw (or redraw in place) the chart of canvas id. */
  function plot(id, config) {
    const canvas = document.getElementById(id);
    const old = Chart.getChart(canvas);
    if (old && old.config.type === config.type) {
      old.data = config.data;
      old.options = config.options;
      old.update("none");
      return old;
    }
    if (old) old.destroy();
    return new Chart(canvas, config);
  }

  const clean = (v) => +v.toPrecision(12);

  /* A step of 1, 2 or 5 times a power of ten near span / n. */
  function niceStep(span, n = 5) {
    const raw = span / n, p = Math.pow(10, Math.floor(Math.log10(raw)));
    const m = raw / p;
    return (m < 1.5 ? 1 : m < 3.5 ? 2 : m < 7.5 ? 5 : 10) * p;
  }

  /* The tick values of an axis from lo to hi (see the file's invariant). */
  function ticksFor(lo, hi, log) {
    const linear = () => {
      const step = niceStep(hi - lo);
      const out = [];
      for (let v = Math.ceil(lo / step - 1e-9) * step; v <= hi + step * 1e-9; v += step) out.push(clean(v));
      return out;
    };
    if (!log || !(lo > 0)) return linear();
    const decades = (marks) => {
      const out = [];
      for (let k = Math.floor(Math.log10(lo)); k <= Math.ceil(Math.log10(hi)); k++)
        for (const m of marks) {
          const v = clean(m * Math.pow(10, k));
          if (v >= lo * (1 - 1e-9) && v <= hi * (1 + 1e-9)) out.push(v);
        }
      return out;
    };
    let t = decades([1, 2, 5]);
    if (t.length > 12) {
      t = decades([1]);
      const every = Math.ceil(t.length / 8); /* at most 8 labels */
      t = t.filter((v) => Math.round(Math.log10(v)) % every === 0);
    }
    return t.length >= 3 ? t : linear();
  }

  /* [lo, hi] of values (finite; positive only on a log axis), padded by
   * pad of the span each side (in log10 on a log axis); null if none. */
  function extent(values, log, pad = 0.05, zero = false) {
    const v = values.filter((x) => num(x) && (!log || x > 0));
    if (!v.length) return null;
    let lo = Math.min(...v), hi = Math.max(...v);
    if (log) {
      let a = Math.log10(lo), b = Math.log10(hi);
      const s = b - a || 0.2;
      a -= pad * s; b += pad * s;
      return [Math.pow(10, a), Math.pow(10, b)];
    }
    if (zero && lo >= 0) lo = 0;
    const s = hi - lo || Math.abs(hi) * 0.2 || 1;
    return [zero && lo === 0 ? 0 : lo - pad * s, hi + pad * s];
  }

  /* A tick's label: as short as its value allows ("2e-5", "0.05", "600"). */
  function tickLabel(v) {
    const a = Math.abs(v);
    if (a !== 0 && (a < 1e-3 || a >= 1e5)) return v.toExponential().replace(/\.?0+e/, "e").replace("e+", "e");
    return String(+v.toPrecision(6));
  }

  /* One axis over values: its range and its readable ticks. */
  function axis(title, values, log, opts = {}) {
    const r = extent(values, log, 0.05, opts.zero);
    const a = { type: log ? "logarithmic" : "linear", title: { display: true, text: title },
      ticks: { callback: tickLabel, autoSkip: false, maxRotation: 0 } };
    if (r) {
      a.min = r[0];
      a.max = r[1];
      const t = ticksFor(r[0], r[1], log);
      a.afterBuildTicks = (scale) => { scale.ticks = t.map((value) => ({ value })); };
    }
    return a;
  }

  /* The x and y axes of datasets ({x, y} points, optional errorBars). */
  function scales(datasets, xTitle, yTitle, xLog = true, yLog = true, opts = {}) {
    const xs = [], ys = [];
    for (const ds of datasets)
      (ds.data || []).forEach((p, k) => {
        if (!p) return;
        xs.push(p.x);
        ys.push(p.y);
        const se = ds.errorBars && ds.errorBars[k];
        if (num(se) && num(p.y)) ys.push(p.y + se, p.y - se);
      });
    return { x: axis(xTitle, xs, xLog), y: axis(yTitle, ys, yLog, { zero: opts.yZero }) };
  }

  const titled = (text) => ({ title: { display: true, text }, legend: { position: "bottom" } });

  window.msplot = { num, esc, fmt, COLORS, plot, ticksFor, tickLabel, extent, axis, scales, titled };
})();
