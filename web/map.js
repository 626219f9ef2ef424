// The map card: drones as heading arrows with their sysid, trails, paths with their ±A
// envelopes, graph edges coloured by gap, north up, a scale bar, fit and follow. MapLibre GL JS
// (vendored ES module). Drones, edges and trails move with the live state (app.js hands its
// paced draw of the newest /ws message to FormationMap.live); the geometry that changes slowly
// (paths, envelopes, grid, the formation's first bounds) comes from GET /api/map once a second,
// in WGS84. With --basemap the station serves a raster PMTiles file by byte range (GET
// /api/basemap); otherwise a metric grid on the local ENU plane. Selection is the fleet table's.
// What moves (drones, alert rings, edges, trails, envelopes) is painted by map_live.js on a 2D
// canvas over the map; MapLibre draws the basemap, grid and paths only.
import * as maplibregl from "/static/vendor/maplibre/maplibre-gl.mjs";
import { createLive } from "/static/map_live.js";

const POLL_MS = 1000;
const EMPTY = { type: "FeatureCollection", features: [] };
const FitMap = { padding: 60, maxZoom: 18, duration: 0 };
// follow re-fits when a drone comes this close to the map's edge, or when the formation has
// shrunk below this share of the view (each re-fit is a WebGL frame: with software compositing
// one costs the page's main thread ~100 ms)
const FOLLOW_MARGIN_PX = 20, FOLLOW_MIN_SHARE = 0.3;

let map = null;
let loaded = false;  // the style's first load is done: sources exist
let follow = true;
let fitted = false;
let lastBounds = null;
const polled = {};  // source -> the GeoJSON text applyGeometry() last gave it
let live = null;    // the live layer (map_live.js)

function style(hasBasemap) {
  const sources = {
    grid: { type: "geojson", data: EMPTY }, paths: { type: "geojson", data: EMPTY },
  };
  const layers = [{ id: "background", type: "background", paint: { "background-color": "#f4f5f2" } }];
  if (hasBasemap) {
    sources.basemap = { type: "raster", url: `pmtiles://${location.origin}/api/basemap`, tileSize: 256 };
    layers.push({ id: "basemap", type: "raster", source: "basemap" });
  }
  layers.push(
    { id: "grid", type: "line", source: "grid", paint: { "line-color": "#c9ccc4", "line-width": 1 } },
    { id: "paths", type: "line", source: "paths", paint: { "line-color": "#555", "line-width": 1.5 } },
  );
  return { version: 8, sources, layers };
}

// one live state (the /ws message app.js draws, paced): drones, trails and edges
function drawLive(s) {
  if (!loaded) return;
  applyGeometry();
  live.update(s, window.Dashboard ? window.Dashboard.selected : new Set(), Graph.colourOf);
  if (follow) keepInView();
}

// follow: fitted again only when a drone nears the edge or the formation has shrunk in the
// view (where the live layer has just painted them)
function keepInView() {
  const p = live.placed().map(d => d.point);
  if (!p.length) return;
  const el = map.getContainer(), w = el.clientWidth, h = el.clientHeight;
  const xs = p.map(q => q.x), ys = p.map(q => q.y);
  const [x0, x1, y0, y1] = [Math.min(...xs), Math.max(...xs), Math.min(...ys), Math.max(...ys)];
  const near = x0 < FOLLOW_MARGIN_PX || y0 < FOLLOW_MARGIN_PX || x1 > w - FOLLOW_MARGIN_PX
    || y1 > h - FOLLOW_MARGIN_PX;
  const small = x1 - x0 < FOLLOW_MIN_SHARE * w && y1 - y0 < FOLLOW_MIN_SHARE * h
    && map.getZoom() < FitMap.maxZoom - 0.01;
  if (near || small) fit(droneBounds());
}

// [[west, south], [east, north]] of the drones as last painted, else the polled bounds (the
// paths' before any fix)
function droneBounds() {
  const at = live ? live.placed().map(d => d.lngLat) : [];
  if (!at.length) return lastBounds;
  const lon = at.map(q => q[0]), lat = at.map(q => q[1]);
  return [[Math.min(...lon), Math.min(...lat)], [Math.max(...lon), Math.max(...lat)]];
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
  for (const [k, data] of [["paths", d.paths], ["grid", d.grid || EMPTY]]) {
    const text = JSON.stringify(data);
    if (polled[k] !== text) { polled[k] = text; map.getSource(k).setData(data); }
  }
  live.setEnvelopes(d.envelopes);  // they move with the amplitudes: the live layer's
  lastBounds = d.bounds;
  document.getElementById("map-info").textContent = d.basemap ? "basemap: PMTiles"
    : `grid ${d.grid_m >= 1000 ? `${d.grid_m / 1000} km` : `${d.grid_m} m`}`;
  if (!fitted) fit(d.bounds);  // then follow keeps the drones in view (keepInView)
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
  live = createLive(map);
  // a click on a drone selects it (as in the fleet table); hovering shows its alerts
  const tip = new maplibregl.Popup({ closeButton: false, closeOnClick: false, className: "map-tip" });
  map.on("click", ev => {
    const d = live.hit(ev.point);
    if (d) window.Dashboard?.toggle(d.sysid);
  });
  map.on("mousemove", ev => {
    const d = live.hit(ev.point);
    map.getCanvas().style.cursor = d ? "pointer" : "";
    if (d) tip.setLngLat(d.lngLat).setText([`drone ${d.sysid}`, ...d.alerts].join("\n")).addTo(map);
    else tip.remove();
  });
  map.on("mouseout", () => { map.getCanvas().style.cursor = ""; tip.remove(); });
  // "loaded" once: isStyleLoaded() is false again while a source re-tiles after setData or
  // tiles load, and drawing only when it was true left the drones unmoved and unfollowed
  map.on("load", () => { loaded = window.mapReady = true; poll(); setInterval(poll, POLL_MS); });
  window.formationMap = map;  // for tests and the console
}

function setFollow(on) {
  follow = on;
  document.getElementById("map-follow").checked = on;
}

// live: app.js's draw. drawn: the arrows the live layer painted last, each with its
// properties, alerts, ring (the alert it was ringed for) and point on the map's canvas
window.FormationMap = {
  live: drawLive,
  drawn: () => loaded ? live.drawn() : [],
  envelopes: () => loaded ? live.envelopes() : 0,  // the ±A lines the live layer paints
};
document.getElementById("map-fit")?.addEventListener("click", () => fit(droneBounds()));
document.getElementById("map-follow")?.addEventListener("change", ev => {
  setFollow(ev.target.checked);
  if (follow) fit(droneBounds());
});
start();
