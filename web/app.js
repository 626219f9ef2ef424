// The dashboard: live state from /ws, operations through /api (their calls: edit.js).
"use strict";

const $ = id => document.getElementById(id);
const selected = new Set();
// the map card (map.js, a module) shares the fleet table's selection
window.Dashboard = {
  selected,
  draws: 0,  // paced draws of the views so far (benchmarks/station_web.py reads their rate)
  toggle(id) {
    if (selected.has(id)) selected.delete(id); else selected.add(id);
    if (last) renderFleet(last);
  },
};
let last = null;        // newest state from the WebSocket
let configIds = [];
let nominalV = null;
let pendingConfig = null;  // a validated upload, waiting for Apply
let proposed = null;       // edge edit being checked: {added, removed}, drawn on the graph

const fmt = (x, d = 1) => (x === null || x === undefined || Number.isNaN(x)) ? "-" : Number(x).toFixed(d);
const esc = s => String(s).replace(/[&<>"]/g, c => ({ "&": "&amp;", "<": "&lt;", ">": "&gt;", '"': "&quot;" }[c]));

// Views redrawn ten times a second touch the page only where something changed: rewriting a
// card's HTML made the browser lay out and repaint it even when nothing in it moved.
function setText(el, text) { if (el.textContent !== text) el.textContent = text; }
function setHTML(el, html) { if (el._html !== html) { el._html = html; el.innerHTML = html; } }

// A table whose rows ({key, cls, tds: [cell HTML]}) are patched cell by cell: a row or cell
// that did not change is not rebuilt (so a checkbox being clicked is not replaced under the
// pointer). Rows are rebuilt only when their keys or order change.
const cellTemplate = document.createElement("template");
const TEXT_CELL = /^<td>([^<&]*)<\/td>$/;  // a bare cell of plain text (most numbers)
function patchCell(tr, k, html) {
  const td = tr.cells[k], text = TEXT_CELL.exec(html);
  const only = td.childNodes.length === 1 && td.firstChild.nodeType === Node.TEXT_NODE
    ? td.firstChild : null;
  if (text && !td.attributes.length && only) { only.nodeValue = text[1]; return; }
  // else the cell is kept and made like the new one (attributes, then its content): a new
  // element for each of the ~800 cells a 100-drone draw changes cost ~30 ms of script
  cellTemplate.innerHTML = html;
  const fresh = cellTemplate.content.firstChild;
  for (const a of [...td.attributes]) if (!fresh.hasAttribute(a.name)) td.removeAttribute(a.name);
  for (const a of fresh.attributes) if (td.getAttribute(a.name) !== a.value) td.setAttribute(a.name, a.value);
  if (td.innerHTML !== fresh.innerHTML) td.replaceChildren(...fresh.childNodes);
}

function patchRows(body, rows) {
  const keys = rows.map(r => r.key).join(",");
  if (body._keys !== keys) {
    body._keys = keys;
    body.innerHTML = rows.map(r => `<tr data-sysid="${r.key}" class="${r.cls}">${r.tds.join("")}</tr>`).join("");
    [...body.rows].forEach((tr, i) => { tr._tds = rows[i].tds; });
    return;
  }
  rows.forEach((r, i) => {
    const tr = body.rows[i];
    if (tr.className !== r.cls) tr.className = r.cls;
    r.tds.forEach((html, k) => {
      if (tr._tds[k] !== html) patchCell(tr, k, html);
    });
    tr._tds = r.tds;
  });
}

// ---- live state ----------------------------------------------------------------------
let wsAttempts = 0;  // WebSocket connections tried (a refused token stops them)

function badToken() {
  $("conn").textContent = "bad token";
  $("conn").className = "pill bad";
  $("token-banner").hidden = false;
}

function connect() {
  wsAttempts += 1;
  const ws = new WebSocket(Api.wsUrl());
  let opened = false;
  ws.onopen = () => { opened = true; $("conn").textContent = "live"; $("conn").className = "pill ok"; };
  ws.onclose = async ev => {
    if (ev.code === 4401) { badToken(); return; }
    $("conn").textContent = "offline";
    $("conn").className = "pill bad";
    if (!opened) {  // refused at the handshake: a wrong token, or the station is down
      const who = await Api.get("/api/whoami").catch(() => null);
      if (who && who.status === 401) { badToken(); return; }  // never retried: ask instead
    }
    setTimeout(connect, 1000);
  };
  ws.onmessage = ev => render(JSON.parse(ev.data));
}

$("token-form").addEventListener("submit", ev => {
  ev.preventDefault();
  Api.setToken($("token-input").value.trim());
  location.reload();
});

let shownEpoch = null;  // "live", or the replay's source and epoch: a change clears the plots
let lastPlotT = null;  // a paused replay repeats its time: plot each instant once
let historyLoading = null;  // the station's history being drawn (GET /api/history)

function render(s) {
  last = s;
  const epoch = s.replay ? `${s.replay.source}#${s.replay.epoch}` : "live";
  if (shownEpoch !== null && epoch !== shownEpoch) { Plots.clear(); lastPlotT = null; }
  if (shownEpoch === null || (epoch === "live") !== (shownEpoch === "live")) loadFormation();
  const opening = epoch === "live" && shownEpoch !== "live";
  shownEpoch = epoch;
  if (opening) historyLoading = loadHistory().finally(() => { historyLoading = null; });
  renderReplay(s.replay);
  setText($("config-name"), s.config_name);
  setText($("revision"), String(s.revision));
  setText($("state"), s.state);
  if ($("state").dataset.state !== s.state) $("state").dataset.state = s.state;
  setText($("max-gap"), s.max_gap_m === null ? "-" : `${fmt(s.max_gap_m, 2)} m`);
  renderAlerts(s.alerts);
  renderLinks(s.links);
  plot(s);  // every sample is kept; the drawing is paced
  drawViews();
}

// The views that cost with many drones (the fleet table, the graph, the plots, the map) are
// drawn from the newest state at most every 100 ms, never before the previous draw has been
// shown, and so that their script, style and layout (forced inside the draw, so that they
// are measured) take at most a tenth of the page's main thread: at 100 drones a draw on every
// /ws message kept the page's renderer at ~70 % of a core (the map's live canvas is painted in
// the draw, so it is counted). Not counted: the page's paint and MapLibre's frames (on camera
// moves and changed paths or grid). The cost used to be
// the wall time to the next frame, at a fifth: with a busy GPU process (or, in software
// compositing, the map's frame read back) that is mostly waiting, and it held the views to
// 0.4-0.7 draws a second at 100 drones on the two-core machine (README, "Station web load").
const DRAW_SHARE = 0.1, DRAW_MIN_GAP_MS = 100;
let drawAt = 0, drawQueued = false;
function drawViews() {
  if (drawQueued) return;
  drawQueued = true;
  setTimeout(() => {
    const t0 = performance.now();
    const s = last;
    renderFleet(s);
    Graph.draw($("graph"), configIds.length ? configIds : s.vehicles.map(v => v.sysid),
               s.edges, s.vehicles, selected, proposed);
    Plots.draw();
    window.FormationMap?.live(s);  // the map card (map.js)
    window.Dashboard.draws += 1;
    void $("fleet").offsetHeight;  // style and layout now, in the cost, not in the next frame
    const cost = performance.now() - t0;
    const earliest = t0 + Math.max(DRAW_MIN_GAP_MS, cost / DRAW_SHARE);
    requestAnimationFrame(() => setTimeout(() => {  // not before the frame that shows it
      drawAt = earliest;
      drawQueued = false;
    }));
  }, Math.max(0, drawAt - performance.now()));
}

function modeOf(v) {
  if (v.lost) return "lost";
  if (v.conflict) return "conflict";
  if (!v.status) return "no status";
  return (v.status.flags & FLAGS.ENGAGED) ? "formation" : "path only";
}

const GPS_FIX = ["no GPS", "no fix", "2D", "3D", "DGPS", "RTK float", "RTK fixed", "static", "PPP"];
const gpsText = tel => tel.gps_fix_type === null || tel.gps_fix_type === undefined ? "-"
  : `${GPS_FIX[tel.gps_fix_type] || tel.gps_fix_type}${tel.satellites ? ` (${tel.satellites})` : ""}`;
const batteryText = tel => tel.battery_pct === null || tel.battery_pct === undefined
  ? (tel.battery_v ? `${fmt(tel.battery_v, 1)} V` : "-")
  : `${tel.battery_pct}%${tel.battery_v ? ` ${fmt(tel.battery_v, 1)} V` : ""}`;

function renderFleet(s) {
  const body = $("fleet").querySelector("tbody");
  const gapOf = new Map();  // sysid -> largest |x̄ gap| to its neighbours [m]
  for (const e of s.edges) {
    if (e.error_m === null || e.error_m === undefined) continue;
    for (const id of [e.a, e.b]) gapOf.set(id, Math.max(gapOf.get(id) ?? 0, Math.abs(e.error_m)));
  }
  const alertOf = new Map();  // sysid -> worst severity (alerts come errors first)
  for (const a of s.alerts) if (a.sysid !== null && !alertOf.has(a.sysid)) alertOf.set(a.sysid, a.severity);
  const rows = s.vehicles.map(v => {
    const st = v.status || {};
    const tel = v.telemetry || {};
    const hb = v.heartbeat || {};
    const worst = alertOf.get(v.sysid);  // the row takes its drone's worst shown alert
    const cls = v.lost || v.conflict || worst === "error" ? "bad"
      : worst === "warning" || (st.flags & FLAGS.STALE_NEIGHBOUR) ? "warn" : "ok";
    return { key: v.sysid, cls: `${cls}${selected.has(v.sysid) ? " sel" : ""}`, tds: [
      `<td class="pin"><input type="checkbox" data-select="${v.sysid}" ${selected.has(v.sysid) ? "checked" : ""}></td>`,
      `<td class="pin pin2" data-col="sysid"><span class="swatch" style="background:${Plots.colour(v.sysid - 1)}"></span>${v.sysid}</td>`,
      `<td>${fmt(st.x_bar_m)}</td>`, `<td data-gap="${gapOf.get(v.sysid) ?? ""}">${fmt(gapOf.get(v.sysid), 2)}</td>`,
      `<td>${fmt(st.amplitude_m, 2)}</td>`, `<td>${fmt(st.phi_m, 2)}</td>`, `<td>${fmt(st.e_m, 2)}</td>`,
      `<td>${modeOf(v)}</td>`,
      `<td data-mode="${esc(hb.mode || "")}">${esc(hb.mode || "-")}${hb.armed === false ? " (disarmed)" : ""}</td>`,
      `<td data-control="${v.in_control === null ? "" : v.in_control}">${v.in_control === null ? "on board" : v.in_control ? "agent" : "autopilot"}</td>`,
      `<td>${fmt(tel.alt_m, 0)}</td>`, `<td>${fmt(tel.groundspeed_mps, 2)}</td>`,
      `<td data-battery="${tel.battery_pct ?? ""}" class="${tel.sensors_unhealthy ? "warn" : ""}"
        title="${tel.sensors_unhealthy ? "sensors enabled but unhealthy: 0x" + tel.sensors_unhealthy.toString(16) : ""}">${batteryText(tel)}</td>`,
      `<td data-gps="${tel.gps_fix_type ?? ""}">${gpsText(tel)}</td>`,
      `<td class="link" title="${esc(v.link || "")}">${esc(v.link || "-")}</td>`, `<td>${fmt(v.heartbeat_age_s)}</td>`,
      `<td>${fmt(v.loss_pct)}%</td>`, `<td>${esc(hb.autopilot_name || "-")}</td>`,
      `<td data-rev="${st.revision ?? ""}">${st.revision ?? "-"}</td>`] };
  });
  patchRows(body, rows);
  setText($("fleet-count"), `${s.vehicles.filter(v => !v.lost).length} live / ${s.vehicles.length}`);
}

function renderAlerts(alerts) {
  // errors first, then warnings, then info; per drone within each (the station sorts them)
  setHTML($("alerts"), alerts.map(a =>
    `<li class="${a.severity}" data-kind="${a.kind}" data-sysid="${a.sysid ?? ""}"
         title="raised ${a.times} time${a.times === 1 ? "" : "s"} this session">${esc(a.text)}${
      a.times > 1 ? ` <small>(×${a.times})</small>` : ""}</li>`).join("") ||
    "<li class='none'>none</li>");
  setText($("alert-count"), alerts.length ? `(${alerts.length})` : "");
}

function renderLinks(links) {
  setHTML($("links").querySelector("tbody"), links.map(l =>
    `<tr class="${l.up ? "ok" : "bad"}"><td title="${esc(l.error || "")}">${esc(l.name)}${l.forward ? " (forward)" : ""}</td>
     <td>${l.up ? "yes" : "no"}</td><td>${fmt(l.rate_in_hz, 0)}</td><td>${fmt(l.rate_out_hz, 0)}</td>
     <td>${fmt(l.loss_pct)}%</td><td>${l.bad_frames}</td><td>${l.signed ? "yes" : "no"}</td>
     <td><button class="small write" data-remove="${esc(l.name)}">remove</button></td></tr>`).join(""));
}

function plot(s) {
  const t = s.flight_s;  // the formation's time: flight seconds, not clock labels
  if (historyLoading) return;  // the history goes first: plots run left to right
  if (lastPlotT !== null && t <= lastPlotT) return;
  lastPlotT = t;
  const drones = {};
  for (const v of s.vehicles) {
    if (!v.status) continue;
    drones[v.sysid] = { x_bar_dot_mps: v.status.x_bar_dot_mps,
                        x_bar_dot_d_mps: v.status.x_bar_dot_d_mps,
                        amplitude_m: v.status.amplitude_m,
                        groundspeed_mps: (v.telemetry || {}).groundspeed_mps ?? null };
  }
  const edges = {};
  for (const e of s.edges) edges[`${e.a}-${e.b}`] = e.error_m;
  plotSample(t, edges, drones);
}

// One instant of the plots, live or from the station's history (GET /api/history).
function plotSample(t, edges, drones) {
  const rate = {}, amp = {}, speed = {}, styles = {};
  for (const [sysid, d] of Object.entries(drones)) {
    const id = Number(sysid);
    if (selected.size && !selected.has(id)) continue;
    const c = Plots.colour(id - 1);
    rate[`x̄̇ ${id}`] = d.x_bar_dot_mps; styles[`x̄̇ ${id}`] = { stroke: c };
    rate[`x̄̇d ${id}`] = d.x_bar_dot_d_mps; styles[`x̄̇d ${id}`] = { stroke: c, dash: true };
    amp[`A ${id}`] = d.amplitude_m; styles[`A ${id}`] = { stroke: c };
    speed[`gs ${id}`] = d.groundspeed_mps ?? null; styles[`gs ${id}`] = { stroke: c };
  }
  if (nominalV !== null) { speed.v = nominalV; styles.v = { stroke: "#000", dash: true }; }
  Plots.push("plot-error", t, edges, {});
  Plots.push("plot-rate", t, rate, styles);
  Plots.push("plot-amp", t, amp, styles);
  Plots.push("plot-speed", t, speed, styles);
}

// A page opened mid-flight starts from the station's last 10 minutes.
async function loadHistory() {
  const r = await Api.get("/api/history");
  if (!r.ok) return;
  for (const sample of r.data.samples) {
    if (lastPlotT !== null && sample.flight_s <= lastPlotT) continue;
    lastPlotT = sample.flight_s;
    plotSample(sample.flight_s, sample.edges, sample.drones);
  }
  Plots.draw();  // at once: the history shows as one piece, not at the next paced draw
}

// ---- wiring ---------------------------------------------------------------------------
function wire() {
  wireReplay();
  $("fleet").addEventListener("change", ev => {
    const id = Number(ev.target.dataset.select);
    if (!id) return;
    if (ev.target.checked) selected.add(id); else selected.delete(id);
  });
  $("select-all").addEventListener("change", ev => {
    selected.clear();
    if (ev.target.checked && last) last.vehicles.forEach(v => selected.add(v.sysid));
  });
  $("engage").onclick = () => engage(true);
  $("disengage").onclick = () => engage(false);
  $("set-mode").onclick = setMode;
  $("pause").onclick = () => { Plots.setPaused(!Plots.paused); $("pause").textContent = Plots.paused ? "Resume" : "Pause"; };
  $("window").onchange = ev => Plots.setWindow(Number(ev.target.value));
  $("config-file").onchange = ev => ev.target.files[0] && checkConfig(ev.target.files[0]);
  const drop = $("drop");
  drop.addEventListener("dragover", ev => { ev.preventDefault(); drop.classList.add("over"); });
  drop.addEventListener("dragleave", () => drop.classList.remove("over"));
  drop.addEventListener("drop", ev => { ev.preventDefault(); drop.classList.remove("over"); if (ev.dataTransfer.files[0]) checkConfig(ev.dataTransfer.files[0]); });
  $("apply").onclick = applyConfig;
  $("edges-check").onclick = () => edit("edges", false);
  $("edges-apply").onclick = () => edit("edges", true);
  $("gains-check").onclick = () => edit("gains", false);
  $("gains-apply").onclick = () => edit("gains", true);
  $("link-form").addEventListener("submit", addLink);
  $("link-scheme").onchange = serialPicker;
  $("swarm-start").onclick = () => swarm(true);
  $("sessions-refresh").onclick = () => { loadSessions(); loadSweeps(); };
  $("swarm-stop").onclick = () => swarm(false);
  $("links").addEventListener("click", async ev => {
    const name = ev.target.dataset.remove;
    if (!name || !confirm(`Close link ${name}?`)) return;
    const r = await Api.del(`/api/links/${encodeURIComponent(name)}`);
    $("link-error").textContent = r.ok ? "" : Api.problems(r).join("; ");
  });
  window.addEventListener("resize", () => Plots.resize());
}

async function start() {
  wire();
  const who = await Api.get("/api/whoami");
  const role = who.ok ? who.data.role : null;
  $("role").textContent = role ? `${role} token` : "no valid token";
  document.body.dataset.role = role || "none";
  $("viser-link").href = `/viser/?token=${encodeURIComponent(Api.token())}`;
  await loadFormation();
  loadSessions();
  loadSweeps();
  connect();
}

start();
