// The paper's flight figure, live: one uPlot per panel over a scrolling window.
// Series are keyed ("e1-2", "r3", "d3", ...); a new key adds a series, so drones and edges
// appearing later get their own line. Pausing freezes the view; samples keep arriving.
"use strict";

const Plots = (() => {
  const COLOURS = DRONE_COLOURS;  // from /flags.js: the 3D scene's and the reports' too
  const panels = {};
  let paused = false;
  let windowS = 600;  // the station's history: the last 10 minutes
  const MAX_POINTS = 7000;  // 10 min of history at 1 Hz and live at 10 Hz
  const TRIM_SLACK = 0.1, TRIM_SLACK_S = 30;

  function colour(k) { return COLOURS[k % COLOURS.length]; }

  function make(id) {
    const el = document.getElementById(id);
    const p = { el, keys: [], t: [], cols: {}, plot: null, styles: {} };
    panels[id] = p;
    return p;
  }

  function rebuild(p) {
    if (p.plot) p.plot.destroy();
    p.el.querySelector(".plot-legend")?.remove();
    const series = [{}].concat(p.keys.map(k => Object.assign(
      { label: k, stroke: p.styles[k].stroke, width: 1.5, points: { show: false } },
      p.styles[k].dash ? { dash: [6, 4] } : {})));
    const opts = {
      width: Math.max(p.el.clientWidth, 300), height: 170, series,
      scales: { x: { time: false } }, legend: { show: false },  // ours: one entry per colour
      axes: [{ grid: { stroke: "#eee" }, label: "flight time [s]", labelSize: 14, size: 36,
               values: (u, ticks) => ticks.map(v => v.toFixed(0)) },
             { grid: { stroke: "#eee" }, size: 50 }],
    };
    p.plot = new uPlot(opts, data(p), p.el);
    p.el.appendChild(legend(p));
  }

  // A compact legend: one swatch per colour (a drone's solid and dashed series share one),
  // labelled by the drone's id or the edge, on as few lines as the panel's width allows.
  function legend(p) {
    const el = document.createElement("div");
    el.className = "plot-legend";
    const seen = new Set();
    for (const k of p.keys) {
      const st = p.styles[k];
      if (seen.has(st.stroke)) continue;
      seen.add(st.stroke);
      const label = /\s(\d+)$/.test(k) ? k.match(/(\d+)$/)[1] : k;
      const item = document.createElement("span");
      item.dataset.series = k;
      item.innerHTML = `<i style="border-color:${st.stroke};${st.dash ? "border-style:dashed" : ""}"></i>${label}`;
      el.appendChild(item);
    }
    return el;
  }

  function data(p) {
    return [p.t].concat(p.keys.map(k => p.cols[k]));
  }

  // values: {key: number|null}; styles: {key: {stroke, dash}}
  function push(id, tS, values, styles) {
    const p = panels[id] || make(id);
    let added = false;
    for (const k of Object.keys(values)) {
      if (!(k in p.cols)) {
        p.keys.push(k);
        p.cols[k] = new Array(p.t.length).fill(null);
        p.styles[k] = styles[k] || { stroke: colour(p.keys.length - 1) };
        added = true;
      }
    }
    p.t.push(tS);
    for (const k of p.keys) p.cols[k].push(k in values ? values[k] : null);
    // keep 600 s so a longer window can show; trimmed in batches of TRIM_SLACK (one splice
    // per sample over 200 series of 7000 points was most of the page's time at 100 drones)
    const cutoff = tS - Math.max(windowS, 600);
    if (p.t[0] < cutoff - TRIM_SLACK_S || p.t.length > MAX_POINTS * (1 + TRIM_SLACK)) {
      let drop = 0;
      while (drop < p.t.length && (p.t[drop] < cutoff || p.t.length - drop > MAX_POINTS)) drop++;
      p.t.splice(0, drop);
      for (const k of p.keys) p.cols[k].splice(0, drop);
    }
    p.el.dataset.points = String(p.t.length);
    p.el.dataset.last = String(tS);
    if (added || !p.plot) rebuild(p);
    p.dirty = true;  // drawn by draw(), paced by the page (app.js)
  }

  // Redraw the panels that have new samples (uPlot redraws every series of a panel).
  function draw() {
    if (paused) return;
    for (const p of Object.values(panels)) {
      if (!p.dirty || !p.plot) continue;
      p.dirty = false;
      const tS = p.t[p.t.length - 1];
      p.plot.setData(data(p), false);
      // the window, or the whole flight while it is shorter (no empty space on the left)
      const min = Math.max(tS - windowS, p.t[0]);
      p.plot.setScale("x", { min: min < tS ? min : tS - 1, max: tS });
    }
  }

  // Forget every sample (a replay started, stopped or sought: the old ones are another time).
  function clear() {
    for (const [id, p] of Object.entries(panels)) {
      if (p.plot) p.plot.destroy();
      p.el.querySelector(".plot-legend")?.remove();
      p.el.dataset.points = "0";
      delete panels[id];
    }
  }

  return {
    push,
    draw,
    clear,
    colour,
    setPaused(v) { paused = v; },
    setWindow(s) { windowS = s; },
    get paused() { return paused; },
    // the x range a panel shows and its first sample's time, in flight seconds (for tests)
    view(id) { const p = panels[id]; return p && p.plot ? { min: p.plot.scales.x.min,
      max: p.plot.scales.x.max, first: p.t[0] } : null; },
    resize() { for (const p of Object.values(panels)) if (p.plot) p.plot.setSize({ width: Math.max(p.el.clientWidth, 300), height: 170 }); },
  };
})();
