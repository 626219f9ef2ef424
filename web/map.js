// The map card: drones as heading arrows with their sysid, trails, paths with their ±A
// envelopes, graph edges coloured by gap, north up, a scale bar, fit and follow. MapLibre GL JS
// (vendored ES module). Drones, edges and trails move with the live state (app.js hands each
// /ws message to FormationMap.live, 10 Hz); the geometry that changes slowly (paths, envelopes,
// grid, the formation's bounds) comes from GET /api/map once a second, in WGS84. With
// --basemap the station serves a raster PMTiles file by byte range (GET /api/basemap);
// otherwise a metric grid on the local ENU plane. Selection is the fleet table's.
// The drones are WebGL symbols (one GeoJSON source, arrows and labels drawn as images made on a
// canvas, no glyph server needed), not DOM markers: 100 markers moving ten times a second cost
// the page ~14 ms of layout, layerisation and paint per frame (benchmarks/station_web.py).
import * as maplibregl from "/static/vendor/maplibre/maplibre-gl.mjs";

const POLL_MS = 1000;
const TRAIL_S = 120;  // of each drone's track, in the page's own seconds
const EMPTY = { type: "FeatureCollection", features: [] };
const FitMap = { padding: 60, maxZoom: 18, duration: 0 };

let map = null;
let loaded = false;  // the style's first load is done: sources exist
let follow = true;
let fitted = false;
let lastBounds = null;
const polled = {};  // source -> the GeoJSON text applyGeometry() last gave it
const trails = new Map();   // sysid -> [[lon, lat, t_page_s]]
let shown = [];             // the drones drawn last: [{sysid, lngLat, alert, sel, lost}]
const TRAIL_DRAW_S = 1;
let lastTrailDraw = 0;

// Each setData renders a frame when its worker has tiled it, so what moves every draw (the
// drones and the edges between them) is one source, "live" (a feature's "kind" says which),
// and sources that change often are tiled up to zoom 14 only (0.3 m quantisation, overzoomed
// beyond: fewer tiles to re-tile).
const changingSource = () => ({ type: "geojson", data: EMPTY, maxzoom: 14 });
const isDrone = ["==", ["get", "kind"], "drone"];

function style(hasBasemap) {
  const sources = {
    grid: { type: "geojson", data: EMPTY }, paths: { type: "geojson", data: EMPTY },
    envelopes: changingSource(), trails: changingSource(), live: changingSource(),
  };
  const layers = [{ id: "background", type: "background", paint: { "background-color": "#f4f5f2" } }];
  if (hasBasemap) {
    sources.basemap = { type: "raster", url: `pmtiles://${location.origin}/api/basemap`, tileSize: 256 };
    layers.push({ id: "basemap", type: "raster", source: "basemap" });
  }
  layers.push(
    { id: "grid", type: "line", source: "grid", paint: { "line-color": "#c9ccc4", "line-width": 1 } },
    { id: "envelopes", type: "line", source: "envelopes",
      paint: { "line-color": "#78aaff", "line-width": 1, "line-dasharray": [3, 2] } },
    { id: "paths", type: "line", source: "paths", paint: { "line-color": "#555", "line-width": 1.5 } },
    { id: "trails", type: "line", source: "trails",
      paint: { "line-color": ["get", "colour"], "line-width": 2, "line-opacity": 0.7 } },
    { id: "edges", type: "line", source: "live", filter: ["==", ["get", "kind"], "edge"],
      paint: { "line-color": ["get", "colour"], "line-width": 3, "line-opacity": 0.85 } },
    // a drone's worst warning or error rings its arrow, as it colours its fleet row
    { id: "drone-alerts", type: "circle", source: "live",
      filter: ["all", isDrone, ["in", ["get", "alert"], ["literal", ["warning", "error"]]]],
      paint: { "circle-radius": 15, "circle-opacity": 0, "circle-stroke-width": 3,
               "circle-stroke-color": ["match", ["get", "alert"], "error", "#d62728", "#e6a100"] } },
    // the label hangs below the arrow and stays upright; the arrow turns with the course
    { id: "drone-labels", type: "symbol", source: "live", filter: isDrone,
      layout: { "icon-image": ["get", "label"], "icon-anchor": "top", "icon-offset": [0, 11],
                "icon-allow-overlap": true },
      paint: { "icon-opacity": ["case", ["get", "lost"], 0.4, 1] } },
    // drawn over one another, and kept in the collision index (clicks and hovers query it)
    { id: "drone-arrows", type: "symbol", source: "live", filter: isDrone,
      layout: { "icon-image": ["get", "arrow"], "icon-rotate": ["get", "course"],
                "icon-rotation-alignment": "map", "icon-allow-overlap": true },
      paint: { "icon-opacity": ["case", ["get", "lost"], 0.4, 1] } },
  );
  return { version: 8, sources, layers };
}

const PIXEL_RATIO = 2;  // images drawn at twice their size: sharp on high-density screens

// "arrow-<colour index>-<0|1 selected>": a 26 px arrow in its drone's colour, outlined white
// (black when selected), pointing north (the layer turns it by the course)
function arrowImage(colour, sel) {
  const n = 26 * PIXEL_RATIO, c = new OffscreenCanvas(n, n), g = c.getContext("2d");
  g.scale(n / 24, n / 24);
  g.translate(12, 12);
  g.beginPath(); g.moveTo(0, -11); g.lineTo(7, 9); g.lineTo(0, 5); g.lineTo(-7, 9); g.closePath();
  g.fillStyle = colour; g.fill();
  g.lineWidth = sel ? 2.5 : 1.5; g.strokeStyle = sel ? "#000" : "#fff"; g.stroke();
  return g.getImageData(0, 0, n, n);
}

// "label-<sysid>": the sysid on a light rounded box
function labelImage(text) {
  const font = `600 ${11 * PIXEL_RATIO}px sans-serif`;
  const probe = new OffscreenCanvas(1, 1).getContext("2d");
  probe.font = font;
  const w = Math.ceil(probe.measureText(text).width) + 6 * PIXEL_RATIO, h = 15 * PIXEL_RATIO;
  const g = new OffscreenCanvas(w, h).getContext("2d");
  g.fillStyle = "#ffffffcc"; g.beginPath(); g.roundRect(0, 0, w, h, 3 * PIXEL_RATIO); g.fill();
  g.font = font; g.fillStyle = "#222"; g.textBaseline = "middle"; g.textAlign = "center";
  g.fillText(text, w / 2, h / 2 + PIXEL_RATIO);
  return g.getImageData(0, 0, w, h);
}

// images are made when a feature first asks for them: MapLibre 6 awaits this resolver before
// it renders the feature (its older "styleimagemissing" event comes after the image was found
// missing, and it logs a warning for each: 110 on a 100-drone page)
function missingImage(id) {
  let image = null;
  const arrow = /^arrow-(\d+)-([01])$/.exec(id), label = /^label-(\d+)$/.exec(id);
  if (arrow) image = arrowImage(DRONE_COLOURS[Number(arrow[1])], arrow[2] === "1");
  else if (label) image = labelImage(label[1]);
  if (image && !map.hasImage(id)) map.addImage(id, image, { pixelRatio: PIXEL_RATIO });
}

// one live state (the /ws message app.js draws, paced): drones, trails and edges
function live(s) {
  if (!loaded) return;
  applyGeometry();
  const now = performance.now() / 1000;
  const at = new Map();  // sysid -> [lon, lat]
  const selected = window.Dashboard ? window.Dashboard.selected : new Set();
  // sysid -> {worst severity (the station sends errors first), texts}
  const alertsOf = new Map();
  for (const a of s.alerts || []) {
    if (a.sysid === null) continue;
    if (!alertsOf.has(a.sysid)) alertsOf.set(a.sysid, { worst: a.severity, texts: [] });
    alertsOf.get(a.sysid).texts.push(a.text);
  }
  const drones = [];
  for (const v of s.vehicles) {
    const tel = v.telemetry || {};
    if (tel.lat_deg === undefined || tel.lat_deg === null) continue;
    const id = v.sysid, p = [tel.lon_deg, tel.lat_deg];
    at.set(id, p);
    const sel = selected.has(id);
    const alert = v.lost || v.conflict ? "error" : alertsOf.get(id)?.worst || "";
    drones.push({ type: "Feature", geometry: { type: "Point", coordinates: p },
      properties: { kind: "drone", sysid: id, course: tel.course_deg ?? 0, lost: !!v.lost, sel, alert,
                    arrow: `arrow-${(id - 1) % DRONE_COLOURS.length}-${sel ? 1 : 0}`,
                    label: `label-${id}` } });
    const trail = trails.get(id) || [];
    trail.push([p[0], p[1], now]);
    while (trail.length && now - trail[0][2] > TRAIL_S) trail.shift();
    trails.set(id, trail);
  }
  for (const id of trails.keys()) if (!at.has(id)) trails.delete(id);
  shown = drones.map(f => ({ ...f.properties, lngLat: f.geometry.coordinates,
    alerts: alertsOf.get(f.properties.sysid)?.texts || [] }));
  if (now - lastTrailDraw > TRAIL_DRAW_S) {  // trails grow slowly: redrawn once a second
    lastTrailDraw = now;
    map.getSource("trails").setData({ type: "FeatureCollection", features: [...trails].map(([id, t]) => ({
      type: "Feature", properties: { colour: DRONE_COLOURS[(id - 1) % DRONE_COLOURS.length] },
      geometry: { type: "LineString", coordinates: t.map(q => [q[0], q[1]]) } })) });
  }
  const edges = s.edges.filter(e => at.has(e.a) && at.has(e.b)).map(e => ({ type: "Feature",
    properties: { kind: "edge", a: e.a, b: e.b, error_m: e.error_m, colour: Graph.colourOf(e.error_m) },
    geometry: { type: "LineString", coordinates: [at.get(e.a), at.get(e.b)] } }));
  map.getSource("live").setData({ type: "FeatureCollection", features: [...edges, ...drones] });
}

function fit(bounds) {
  if (bounds) map.fitBounds(bounds, FitMap);
}

// The slow geometry, fetched once a second and handed to the map with the next live draw (so
// every setData and fit happens in the paced draw, none between)
let geometry = null;
async function poll() {
  const r = await Api.get("/api/map");
  if (r.ok) geometry = r.data;
}

function applyGeometry() {
  const d = geometry;
  geometry = null;
  if (!d) return;
  // handed to the map only when changed: each setData re-tiles its source and renders a frame
  for (const [k, data] of [["paths", d.paths], ["envelopes", d.envelopes], ["grid", d.grid || EMPTY]]) {
    const text = JSON.stringify(data);
    if (polled[k] !== text) { polled[k] = text; map.getSource(k).setData(data); }
  }
  const moved = JSON.stringify(d.bounds) !== JSON.stringify(lastBounds);
  lastBounds = d.bounds;
  document.getElementById("map-info").textContent = d.basemap ? "basemap: PMTiles"
    : `grid ${d.grid_m >= 1000 ? `${d.grid_m / 1000} km` : `${d.grid_m} m`}`;
  if (!fitted || (follow && moved)) fit(d.bounds);
  fitted = true;
}

async function start() {
  const el = document.getElementById("map");
  if (!el) return;
  const first = await Api.get("/api/map");
  const hasBasemap = first.ok && first.data.basemap;
  if (hasBasemap) {
    const protocol = new pmtiles.Protocol();
    maplibregl.addProtocol("pmtiles", protocol.tile);
    const auth = new Headers({ Authorization: `Bearer ${Api.token()}` });
    protocol.add(new pmtiles.PMTiles(new pmtiles.FetchSource(`${location.origin}/api/basemap`, auth)));
  }
  map = new maplibregl.Map({ container: el, style: style(hasBasemap), attributionControl: false,
    center: first.ok ? first.data.home : [0, 0], zoom: 15, dragRotate: false, pitchWithRotate: false,
    maxPitch: 0, fadeDuration: 0 });
  map.touchZoomRotate.disableRotation();
  map.keyboard.disableRotation();
  map.addControl(new maplibregl.NavigationControl({ showCompass: false }), "top-right");
  map.addControl(new maplibregl.ScaleControl({ unit: "metric", maxWidth: 120 }), "bottom-left");
  map.on("dragstart", () => { setFollow(false); });
  map.setMissingStyleImageResolver(async id => missingImage(id));
  // a click on a drone selects it (as in the fleet table); hovering shows its alerts
  const tip = new maplibregl.Popup({ closeButton: false, closeOnClick: false, className: "map-tip" });
  for (const layer of ["drone-arrows", "drone-labels"]) {
    map.on("click", layer, ev => window.Dashboard?.toggle(ev.features[0].properties.sysid));
    map.on("mousemove", layer, ev => {
      map.getCanvas().style.cursor = "pointer";
      const d = shown.find(x => x.sysid === ev.features[0].properties.sysid);
      if (!d) return;
      tip.setLngLat(d.lngLat).setText([`drone ${d.sysid}`, ...d.alerts].join("\n")).addTo(map);
    });
    map.on("mouseleave", layer, () => { map.getCanvas().style.cursor = ""; tip.remove(); });
  }
  // "loaded" once: isStyleLoaded() is false again while a source re-tiles after setData or
  // tiles load, and drawing only when it was true left the drones unmoved and unfollowed
  map.on("load", () => { loaded = window.mapReady = true; poll(); setInterval(poll, POLL_MS); });
  window.formationMap = map;  // for tests and the console
}

function setFollow(on) {
  follow = on;
  document.getElementById("map-follow").checked = on;
}

// live: app.js's draw. drawn: the arrows the map has rendered (its own query of the drawn
// layer, not what was handed to it), each with its properties, alerts and point on the screen
window.FormationMap = {
  live,
  drawn: () => loaded ? map.queryRenderedFeatures({ layers: ["drone-arrows"] }).map(f => {
    const d = shown.find(x => x.sysid === f.properties.sysid);
    return { ...f.properties, alerts: d ? d.alerts : [],
             point: map.project(f.geometry.coordinates) };
  }) : [],
};
document.getElementById("map-fit")?.addEventListener("click", () => fit(lastBounds));
document.getElementById("map-follow")?.addEventListener("change", ev => {
  setFollow(ev.target.checked);
  if (follow) fit(lastBounds);
});
start();
