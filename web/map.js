// The map card: drones as heading arrows with their sysid, trails, paths with their ±A
// envelopes, graph edges coloured by gap, north up, a scale bar, fit and follow. MapLibre GL JS
// (vendored ES module). Drones, edges and trails move with the live state (app.js hands each
// /ws message to FormationMap.live, 10 Hz); the geometry that changes slowly (paths, envelopes,
// grid, the formation's bounds) comes from GET /api/map once a second, in WGS84. With
// --basemap the station serves a raster PMTiles file by byte range (GET /api/basemap);
// otherwise a metric grid on the local ENU plane. Selection is the fleet table's.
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
const trails = new Map();   // sysid -> [[lon, lat, t_page_s]]
const markers = new Map();  // sysid -> maplibregl.Marker
const TRAIL_DRAW_S = 0.5;
let lastTrailDraw = 0;

function style(hasBasemap) {
  const sources = {
    grid: { type: "geojson", data: EMPTY }, paths: { type: "geojson", data: EMPTY },
    envelopes: { type: "geojson", data: EMPTY }, trails: { type: "geojson", data: EMPTY },
    edges: { type: "geojson", data: EMPTY },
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
    { id: "edges", type: "line", source: "edges",
      paint: { "line-color": ["get", "colour"], "line-width": 3, "line-opacity": 0.85 } },
  );
  return { version: 8, sources, layers };
}

function marker(id) {
  const el = document.createElement("div");
  el.className = "map-drone";
  el.dataset.sysid = id;
  el.innerHTML = `<svg viewBox="-12 -12 24 24" width="26" height="26"><path d="M0,-11 L7,9 L0,5 L-7,9 Z"/></svg><span>${id}</span>`;
  el.addEventListener("click", ev => { ev.stopPropagation(); window.Dashboard?.toggle(id); });
  // anchored at the arrow's centre (the element's top 26 px), the label hangs below it
  return new maplibregl.Marker({ element: el, anchor: "top", offset: [0, -13] })
    .setLngLat([0, 0]).addTo(map);
}

// one live state (the /ws message app.js renders): markers, trails and edges
function live(s) {
  if (!loaded) return;
  const now = performance.now() / 1000;
  const at = new Map();  // sysid -> [lon, lat]
  const selected = window.Dashboard ? window.Dashboard.selected : new Set();
  const alertOf = new Map();  // sysid -> worst severity (the station sends errors first)
  for (const a of s.alerts || []) if (a.sysid !== null && !alertOf.has(a.sysid)) alertOf.set(a.sysid, a.severity);
  for (const v of s.vehicles) {
    const tel = v.telemetry || {};
    if (tel.lat_deg === undefined || tel.lat_deg === null) continue;
    const id = v.sysid, p = [tel.lon_deg, tel.lat_deg];
    at.set(id, p);
    const m = markers.get(id) || marker(id);
    markers.set(id, m);
    m.setLngLat(p);
    const el = m.getElement();
    // the arrow turns with the course (the map stays north up), the label stays upright
    const course = tel.course_deg ?? 0;
    if (el.dataset.course !== String(course)) {
      el.querySelector("svg").style.transform = `rotate(${course}deg)`;
      el.dataset.course = course;
    }
    el.style.color = DRONE_COLOURS[(id - 1) % DRONE_COLOURS.length];
    el.classList.toggle("lost", !!v.lost);
    el.classList.toggle("sel", selected.has(id));
    // a drone's worst alert rings its arrow, as it colours its fleet row
    const worst = v.lost || v.conflict ? "error" : alertOf.get(id) || "";
    if (el.dataset.alert !== worst) {
      el.dataset.alert = worst;
      el.title = (s.alerts || []).filter(a => a.sysid === id).map(a => a.text).join("\n");
    }
    const trail = trails.get(id) || [];
    trail.push([p[0], p[1], now]);
    while (trail.length && now - trail[0][2] > TRAIL_S) trail.shift();
    trails.set(id, trail);
  }
  for (const [id, m] of markers) if (!at.has(id)) { m.remove(); markers.delete(id); trails.delete(id); }
  if (now - lastTrailDraw > TRAIL_DRAW_S) {  // trails grow slowly: redrawn twice a second
    lastTrailDraw = now;
    map.getSource("trails").setData({ type: "FeatureCollection", features: [...trails].map(([id, t]) => ({
      type: "Feature", properties: { colour: DRONE_COLOURS[(id - 1) % DRONE_COLOURS.length] },
      geometry: { type: "LineString", coordinates: t.map(q => [q[0], q[1]]) } })) });
  }
  map.getSource("edges").setData({ type: "FeatureCollection", features: s.edges
    .filter(e => at.has(e.a) && at.has(e.b)).map(e => ({
      type: "Feature", properties: { a: e.a, b: e.b, error_m: e.error_m, colour: Graph.colourOf(e.error_m) },
      geometry: { type: "LineString", coordinates: [at.get(e.a), at.get(e.b)] } })) });
}

function fit(bounds) {
  if (bounds) map.fitBounds(bounds, FitMap);
}

async function poll() {
  const r = await Api.get("/api/map");
  if (!r.ok || !loaded) return;
  const d = r.data;
  for (const k of ["paths", "envelopes"]) map.getSource(k).setData(d[k]);
  map.getSource("grid").setData(d.grid || EMPTY);
  lastBounds = d.bounds;
  document.getElementById("map-info").textContent = d.basemap ? "basemap: PMTiles"
    : `grid ${d.grid_m >= 1000 ? `${d.grid_m / 1000} km` : `${d.grid_m} m`}`;
  if (!fitted || follow) fit(d.bounds);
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
    maxPitch: 0 });
  map.touchZoomRotate.disableRotation();
  map.keyboard.disableRotation();
  map.addControl(new maplibregl.NavigationControl({ showCompass: false }), "top-right");
  map.addControl(new maplibregl.ScaleControl({ unit: "metric", maxWidth: 120 }), "bottom-left");
  map.on("dragstart", () => { setFollow(false); });
  // "loaded" once: isStyleLoaded() is false again while a source re-tiles after setData or
  // tiles load, and drawing only when it was true left the drones unmoved and unfollowed
  map.on("load", () => { loaded = window.mapReady = true; poll(); setInterval(poll, POLL_MS); });
  window.formationMap = map;  // for tests and the console
}

function setFollow(on) {
  follow = on;
  document.getElementById("map-follow").checked = on;
}

window.FormationMap = { live };
document.getElementById("map-fit")?.addEventListener("click", () => fit(lastBounds));
document.getElementById("map-follow")?.addEventListener("change", ev => {
  setFollow(ev.target.checked);
  if (follow) fit(lastBounds);
});
start();
