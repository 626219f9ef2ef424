// The dashboard's operations through /api: config upload, diff and apply, the edge and gain
// editors, commands (mode, engage) to the selected drones, links and the swarm. A classic
// script loaded before app.js, whose page state (`last`, `selected`, `configIds`, `$`, `esc`)
// and wiring (`wire`) it shares; nothing here runs until the page calls it.

// ---- config, edges, gains -----------------------------------------------------------
let editedRevision = null;  // the running revision the edit fields were loaded from

async function loadFormation() {
  const r = await Api.get("/api/formation");
  if (!r.ok) return;
  const cfg = r.data.config;
  editedRevision = r.data.revision;
  configIds = cfg.drones.map(d => d.id);
  nominalV = cfg.gains.v_mps;
  $("edges").value = cfg.graph.edges.map(e => `${e[0]}-${e[1]}`).join(", ");
  $("gains").value = JSON.stringify(cfg.gains, null, 1);
}

function showDiff(el, d) {
  if (d.empty) { el.innerHTML = "<p>no change for the drones</p>"; return; }
  const items = [];
  if (d.added.length) items.push(`drones added: ${d.added.join(", ")}`);
  if (d.removed.length) items.push(`drones removed: ${d.removed.join(", ")}`);
  for (const [id, p] of Object.entries(d.paths)) items.push(`drone ${id} path: ${esc(JSON.stringify(p.old))} → ${esc(JSON.stringify(p.new))}`);
  for (const e of d.edges_added) items.push(`edge added ${e[0]}-${e[1]}`);
  for (const e of d.edges_removed) items.push(`edge removed ${e[0]}-${e[1]}`);
  for (const [k, g] of Object.entries(d.gains)) items.push(`${k}: ${g.old} → ${g.new}`);
  if (d.home_moved) items.push("home moved (refused in flight)");
  el.innerHTML = `<ul>${items.map(i => `<li>${i}</li>`).join("")}</ul>`;
}

function showErrors(el, res) { el.innerHTML = `<ul>${Api.problems(res).map(p => `<li>${esc(p)}</li>`).join("")}</ul>`; }

function showResults(el, data) {
  if (!data.drones) { el.textContent = JSON.stringify(data); return; }
  el.innerHTML = `<p>${esc(data.outcome)}: revision ${data.revision}</p><table>${
    Object.entries(data.drones).map(([id, r]) => `<tr data-drone="${id}" class="${r.state === "acked" ? "ok" : r.state === "pending" ? "warn" : "bad"}"><td>drone ${id}</td><td>${esc(r.state)}</td><td>${esc(r.reason || "")}${r.rollback ? ` (rollback ${esc(r.rollback)})` : ""}</td></tr>`).join("")}</table>`;
}

async function checkConfig(file) {
  $("config-errors").innerHTML = ""; $("config-diff").innerHTML = ""; $("apply-results").innerHTML = "";
  $("apply").disabled = true; pendingConfig = null;
  const r = await Api.upload("/api/formation/validate", file);
  if (!r.ok) { showErrors($("config-errors"), r); return; }
  showDiff($("config-diff"), r.data.diff);
  pendingConfig = file;
  $("apply").disabled = false;
}

async function applyConfig() {
  if (!pendingConfig) return;
  $("apply").disabled = true;
  $("apply-results").innerHTML = `<p>applying to ${configIds.length} drones…</p>`;
  const base = Number.isInteger(editedRevision) ? `&base_revision=${editedRevision}` : "";
  const r = await Api.upload(`/api/formation/apply?force=${$("force").checked}${base}`, pendingConfig);
  if (!r.ok) { showErrors($("apply-results"), r); $("apply").disabled = false; return; }
  showResults($("apply-results"), r.data);
  pendingConfig = null;
  loadFormation();
}

function parseEdges(text) {
  return text.split(/[,;\s]+/).filter(Boolean).map(p => p.split("-").map(Number));
}

async function edit(kind, apply) {
  const out = $(`${kind}-result`);
  let body;
  try {
    body = kind === "edges" ? { edges: parseEdges($("edges").value) } : { gains: JSON.parse($("gains").value) };
  } catch (err) { out.innerHTML = `<p class="error">${esc(err.message)}</p>`; return; }
  if (kind === "edges") proposed = proposedEdges(body.edges);
  const check = await Api.put(`/api/formation/${kind}`, Object.assign({ apply: false }, body));
  if (!check.ok) { showErrors(out, check); out.classList.add("error"); return; }
  out.classList.remove("error");
  showDiff(out, check.data.diff);
  if (!apply) return;
  if (!confirm(`Apply these ${kind} changes to every drone?`)) return;
  const r = await Api.put(`/api/formation/${kind}`,
    Object.assign({ apply: true, base_revision: Number.isInteger(editedRevision) ? editedRevision : null }, body));
  if (!r.ok) { showErrors(out, r); return; }
  showResults(out, r.data);
  proposed = null;
  loadFormation();
}

function proposedEdges(edges) {
  const key = e => `${Math.min(e[0], e[1])}-${Math.max(e[0], e[1])}`;
  const now = new Set((last ? last.edges : []).map(e => key([e.a, e.b])));
  const next = new Set(edges.map(key));
  return {
    added: edges.filter(e => !now.has(key(e))),
    removed: (last ? last.edges : []).filter(e => !next.has(key([e.a, e.b]))).map(e => [e.a, e.b]),
  };
}

// ---- commands and links -----------------------------------------------------------------
function commandResults(r) {
  $("command-results").innerHTML = r.ok ? Object.entries(r.data.results).map(([id, x]) =>
    `<span class="${x.state === "acked" ? "ok" : "bad"}">${id}: ${esc(x.state)}${x.reason ? ` (${esc(x.reason)})` : ""}</span>`).join(" ")
    : Api.problems(r).map(esc).join("; ");
}

async function setMode() {
  const sysids = selected.size ? [...selected].sort((a, b) => a - b) : null;
  commandResults(await Api.post("/api/commands/mode", { mode: $("ap-mode").value, sysids }));
}

async function engage(on) {
  const sysids = selected.size ? [...selected].sort((a, b) => a - b) : null;
  commandResults(await Api.post("/api/commands/engage", { engage: on, sysids }));
}

async function addLink(ev) {
  ev.preventDefault();
  const scheme = $("link-scheme").value;
  const addr = scheme === "serial" && $("serial-ports").value ? `${$("serial-ports").value}:57600` : $("link-address").value;
  const url = `${scheme}:${addr}${$("link-options").value}`;
  const r = await Api.post("/api/links", { url });
  $("link-error").textContent = r.ok ? "" : Api.problems(r).join("; ");
}

async function serialPicker() {
  const show = $("link-scheme").value === "serial";
  $("serial-ports").hidden = !show;
  if (!show) return;
  const r = await Api.get("/api/links/serial-ports");
  const ports = r.ok ? r.data : [];
  $("serial-ports").innerHTML = `<option value="">type DEVICE:BAUD →</option>` +
    ports.map(p => `<option value="${esc(p.device)}">${esc(p.device)} ${esc(p.description)}</option>`).join("");
}

async function swarm(on) {
  const r = on ? await Api.post("/api/swarm", { speedup: Number($("swarm-speedup").value) || 1 })
               : await Api.del("/api/swarm");
  $("swarm-state").textContent = r.ok ? (r.data.running ? `running (pid ${r.data.pid})` : "stopped")
                                      : Api.problems(r).join("; ");
}
