// The map's live layer: what moves with every /ws state (the drones' arrows and labels, their
// alert rings, the graph's edges, the trails) and the ±A envelopes (which move with the
// amplitudes, polled once a second), painted on a 2D canvas over MapLibre's WebGL canvas.
// MapLibre renders a frame only when its camera or its fixed geometry (grid, paths) changes.
//
// Why not MapLibre's own layers: a GeoJSON setData is re-tiled in MapLibre's worker and a frame
// is rendered as each tile arrives (3-4 per draw at 100 drones), and where the browser
// composites in software (no GPU) every WebGL frame is read back to the page's main thread,
// which waits ~100 ms for it ("GPU stall due to ReadPixels": README, "Station web load"). A 2D
// canvas is drawn on the main thread in a few milliseconds and read back by nobody. Positions
// are exact (the tiles had quantised them to ~0.3 m).
//
// The map is north up with no pitch (map.js forbids both), so Web Mercator maps to the
// canvas by a scale and a shift, taken from two map.project() calls each paint.
import * as maplibregl from "/static/vendor/maplibre/maplibre-gl.mjs";

const TRAIL_S = 120;         // of each drone's track, in the page's own seconds
const TRAIL_STEP_S = 1;      // a trail keeps a point a second (and the drone's newest)
const ARROW_PX = 26, RING_PX = 15, HIT_PX = 13;
const RING = { warning: "#e6a100", error: "#d62728" };
const DASH = [3, 2], DASH_PERIOD_PX = 5, DASH_MARGIN_PX = 10;  // the envelopes' dashes

// The part [t0, t1] of the segment (x0, y0)-(x1, y1) inside box [xmin, ymin, xmax, ymax]
// (Liang-Barsky), or null
function clip(x0, y0, x1, y1, [xmin, ymin, xmax, ymax]) {
  let t0 = 0, t1 = 1;
  const dx = x1 - x0, dy = y1 - y0;
  for (const [p, q] of [[-dx, x0 - xmin], [dx, xmax - x0], [-dy, y0 - ymin], [dy, ymax - y0]]) {
    if (p === 0) { if (q < 0) return null; continue; }
    const r = q / p;
    if (p < 0) { if (r > t1) return null; if (r > t0) t0 = r; }
    else { if (r < t0) return null; if (r < t1) t1 = r; }
  }
  return [t0, t1];
}

const mercator = lngLat => {
  const m = maplibregl.MercatorCoordinate.fromLngLat(lngLat);
  return [m.x, m.y];
};

export function createLive(map) {
  const canvas = document.createElement("canvas");
  canvas.className = "map-live";
  Object.assign(canvas.style, { position: "absolute", left: "0", top: "0",
                                pointerEvents: "none" });
  map.getCanvasContainer().appendChild(canvas);
  // a canvas in memory, drawn by the CPU (chromium keeps a canvas that is read back there):
  // with GPU compositing an accelerated canvas raster went through the GPU process, which
  // on a machine without a GPU is the slowest part of every frame
  const g = canvas.getContext("2d", { willReadFrequently: true });
  let drones = [];   // [{sysid, lngLat, m: [x, y] Mercator, course, sel, lost, alert, alerts}]
  let edges = [];    // [{a, b, colour}]
  const trails = new Map();  // sysid -> [[mx, my, t_page_s]]
  let drawn = [];    // what the last paint drew, each with its point on the canvas
  let placed = [];   // every drone of the last paint, in view or not: [{lngLat, point}]
  let envelopes = [];  // [[[mx, my], ...]]: each path offset by +-A, in Mercator

  // Mercator -> canvas pixels for the camera now: x = ox + k mx, y = oy + k my
  function view() {
    const c = map.getCenter();
    const p0 = map.project(c), q0 = mercator(c);
    const c1 = [c.lng + 0.01, c.lat];
    const p1 = map.project(c1), q1 = mercator(c1);
    const k = (p1.x - p0.x) / (q1[0] - q0[0]);
    return { k, ox: p0.x - k * q0[0], oy: p0.y - k * q0[1] };
  }

  function arrow(x, y, courseDeg, colour, sel) {
    g.save();
    g.translate(x, y);
    g.rotate(courseDeg * Math.PI / 180);
    g.scale(ARROW_PX / 24, ARROW_PX / 24);
    g.beginPath(); g.moveTo(0, -11); g.lineTo(7, 9); g.lineTo(0, 5); g.lineTo(-7, 9); g.closePath();
    g.fillStyle = colour; g.fill();
    g.lineWidth = sel ? 2.5 : 1.5; g.strokeStyle = sel ? "#000" : "#fff"; g.stroke();
    g.restore();
  }

  function label(x, y, text) {  // the sysid on a light rounded box, hung below the arrow
    const w = Math.ceil(g.measureText(text).width) + 6, h = 15, top = y + 11;
    g.fillStyle = "#ffffffcc"; g.beginPath(); g.roundRect(x - w / 2, top, w, h, 3); g.fill();
    g.fillStyle = "#222"; g.fillText(text, x, top + h / 2 + 1);
  }

  // A dashed polyline clipped to the canvas (a margin beyond it): the paths run kilometres
  // past the view, and a dash pattern is laid along all of a line, drawn or not (a path's
  // 5 km at 1 m a pixel is ~1 000 dashes). The pattern keeps its phase along the line.
  function dashed(points, w, h) {
    const box = [-DASH_MARGIN_PX, -DASH_MARGIN_PX, w + DASH_MARGIN_PX, h + DASH_MARGIN_PX];
    let along = 0, open = false, phase = null;
    g.beginPath();
    for (let i = 1; i < points.length; i++) {
      const [x0, y0] = points[i - 1], [x1, y1] = points[i];
      const len = Math.hypot(x1 - x0, y1 - y0), cut = clip(x0, y0, x1, y1, box);
      if (cut) {
        const [t0, t1] = cut;
        if (phase === null) phase = along + t0 * len;
        if (!open || t0 > 0) g.moveTo(x0 + t0 * (x1 - x0), y0 + t0 * (y1 - y0));
        g.lineTo(x0 + t1 * (x1 - x0), y0 + t1 * (y1 - y0));
        open = t1 === 1;
      } else open = false;
      along += len;
    }
    if (phase === null) return;
    g.lineDashOffset = phase % DASH_PERIOD_PX;
    g.stroke();
  }

  function paint() {
    const el = map.getContainer(), w = el.clientWidth, h = el.clientHeight;
    const dpr = window.devicePixelRatio || 1;
    if (canvas.width !== Math.round(w * dpr) || canvas.height !== Math.round(h * dpr)) {
      canvas.width = Math.round(w * dpr); canvas.height = Math.round(h * dpr);
      canvas.style.width = `${w}px`; canvas.style.height = `${h}px`;
    }
    g.setTransform(dpr, 0, 0, dpr, 0, 0);
    g.clearRect(0, 0, w, h);
    const { k, ox, oy } = view();
    const px = m => [ox + k * m[0], oy + k * m[1]];
    g.lineJoin = "round"; g.lineCap = "round";
    g.strokeStyle = "#78aaff"; g.lineWidth = 1; g.setLineDash(DASH);
    for (const line of envelopes) dashed(line.map(px), w, h);
    g.setLineDash([]);
    g.globalAlpha = 0.7; g.lineWidth = 2;
    for (const [id, t] of trails) {
      if (t.length < 2) continue;
      g.strokeStyle = DRONE_COLOURS[(id - 1) % DRONE_COLOURS.length];
      g.beginPath();
      t.forEach((q, i) => { const [x, y] = px(q); if (i) g.lineTo(x, y); else g.moveTo(x, y); });
      g.stroke();
    }
    const at = new Map(drones.map(d => [d.sysid, px(d.m)]));
    placed = drones.map(d => {
      const [x, y] = at.get(d.sysid);
      return { lngLat: d.lngLat, point: { x, y } };
    });
    g.globalAlpha = 0.85; g.lineWidth = 3;
    for (const e of edges) {
      const a = at.get(e.a), b = at.get(e.b);
      if (!a || !b) continue;
      g.strokeStyle = e.colour; g.beginPath(); g.moveTo(...a); g.lineTo(...b); g.stroke();
    }
    g.font = "600 11px sans-serif"; g.textBaseline = "middle"; g.textAlign = "center";
    const now = [];
    for (const d of drones) {  // in sysid order, each over the ones before
      const [x, y] = at.get(d.sysid);
      if (x < -ARROW_PX || y < -ARROW_PX || x > w + ARROW_PX || y > h + ARROW_PX) continue;
      const ring = RING[d.alert] || null;
      g.globalAlpha = d.lost ? 0.4 : 1;
      if (ring) {
        g.globalAlpha = 1; g.lineWidth = 3; g.strokeStyle = ring;
        g.beginPath(); g.arc(x, y, RING_PX, 0, 2 * Math.PI); g.stroke();
        g.globalAlpha = d.lost ? 0.4 : 1;
      }
      label(x, y, String(d.sysid));
      arrow(x, y, d.course, DRONE_COLOURS[(d.sysid - 1) % DRONE_COLOURS.length], d.sel);
      now.push({ sysid: d.sysid, course: d.course, lost: d.lost, sel: d.sel, alert: d.alert,
                 ring: ring ? d.alert : null, alerts: d.alerts, lngLat: d.lngLat,
                 point: { x, y } });
    }
    g.globalAlpha = 1;
    drawn = now;
  }

  // one live state (app.js's paced draw): drones, edges and trails, then a paint
  function update(s, selected, edgeColour) {
    const nowS = performance.now() / 1000;
    const alertsOf = new Map();  // sysid -> {worst severity (errors come first), texts}
    for (const a of s.alerts || []) {
      if (a.sysid === null) continue;
      if (!alertsOf.has(a.sysid)) alertsOf.set(a.sysid, { worst: a.severity, texts: [] });
      alertsOf.get(a.sysid).texts.push(a.text);
    }
    const next = [];
    for (const v of s.vehicles) {
      const tel = v.telemetry || {};
      if (tel.lat_deg === undefined || tel.lat_deg === null) continue;
      const lngLat = [tel.lon_deg, tel.lat_deg], m = mercator(lngLat);
      next.push({ sysid: v.sysid, lngLat, m, course: tel.course_deg ?? 0,
                  sel: selected.has(v.sysid), lost: !!v.lost,
                  alert: v.lost || v.conflict ? "error" : alertsOf.get(v.sysid)?.worst || "",
                  alerts: alertsOf.get(v.sysid)?.texts || [] });
      const t = trails.get(v.sysid) || [];
      if (t.length > 1 && nowS - t[t.length - 2][2] < TRAIL_STEP_S) t.pop();  // the newest moves
      t.push([m[0], m[1], nowS]);
      while (t.length && nowS - t[0][2] > TRAIL_S) t.shift();
      trails.set(v.sysid, t);
    }
    next.sort((a, b) => a.sysid - b.sysid);
    const ids = new Set(next.map(d => d.sysid));
    for (const id of trails.keys()) if (!ids.has(id)) trails.delete(id);
    drones = next;
    edges = s.edges.filter(e => ids.has(e.a) && ids.has(e.b))
      .map(e => ({ a: e.a, b: e.b, colour: edgeColour(e.error_m) }));
    paint();
  }

  // the envelopes of GET /api/map (GeoJSON LineStrings in WGS84), painted from the next paint
  function setEnvelopes(collection) {
    envelopes = collection.features.map(f => f.geometry.coordinates.map(mercator));
  }

  // the drone drawn topmost under a canvas point, or null
  function hit(point) {
    for (let i = drawn.length - 1; i >= 0; i--) {
      const d = drawn[i];
      if (Math.hypot(d.point.x - point.x, d.point.y - point.y) <= HIT_PX) return d;
    }
    return null;
  }

  map.on("move", paint);
  map.on("resize", paint);
  return { update, paint, hit, setEnvelopes, drawn: () => drawn,
           placed: () => placed,
           envelopes: () => envelopes.length };
}
