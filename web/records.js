// Recorded sessions, sweeps and replay: the Sessions card and the replay bar. Uses the
// dashboard's helpers ($, esc, fmt, Api) from app.js, which wires these up at start.
"use strict";

// ---- sessions and sweeps ----------------------------------------------------------------
async function loadSessions() {
  const r = await Api.get("/api/sessions");
  const body = $("sessions").querySelector("tbody");
  if (!r.ok) { body.innerHTML = `<tr><td colspan="6">${esc(Api.problems(r).join("; "))}</td></tr>`; return; }
  const tok = encodeURIComponent(Api.token());
  body.innerHTML = r.data.slice().reverse().map(s => `<tr data-session="${s.id}">
    <td>${s.id}${s.current ? " (now)" : ""}</td>
    <td>${new Date(s.started_unix_s * 1000).toISOString().slice(0, 19).replace("T", " ")}</td>
    <td>${esc(s.config)}</td><td>${s.status_rows}</td>
    <td>${s.ended_unix_s === null ? "open" : s.clean ? "clean" : "unclean"}</td>
    <td><a target="_blank" href="/api/sessions/${s.id}/report?token=${tok}">report</a>
        <a href="/api/sessions/${s.id}/export?format=csv&token=${tok}">csv</a>
        ${s.current ? "" : `<button class="small write" data-replay="${s.id}">replay</button>`}</td></tr>`).join("");
}

async function loadSweeps() {
  const r = await Api.get("/api/sweeps");
  const body = $("sweeps").querySelector("tbody");
  if (!r.ok) { body.innerHTML = `<tr><td colspan="6">${esc(Api.problems(r).join("; "))}</td></tr>`; return; }
  const tok = encodeURIComponent(Api.token());
  body.innerHTML = r.data.length ? r.data.map(s => `<tr data-sweep="${esc(s.folder)}">
    <td title="${esc(s.description)}">${esc(s.name)}</td>
    <td>${s.created_unix_s ? new Date(s.created_unix_s * 1000).toISOString().slice(0, 19).replace("T", " ") : ""}</td>
    <td>${esc(s.base)}</td><td>${s.runs_done}/${s.runs}${s.chunks_done < s.chunks ? " (stopped or running)" : ""}</td>
    <td>${esc(s.axes.join(", "))}</td>
    <td>${s.report ? `<a target="_blank" href="/api/sweeps/${encodeURIComponent(s.folder)}/report?token=${tok}">report</a>`
                   : "<span class=\"hint\">fgcs sweep report</span>"}</td></tr>`).join("")
    : `<tr><td colspan="6" class="hint">no sweeps (fgcs sweep SPEC writes them to sweeps/)</td></tr>`;
}

// ---- replay -----------------------------------------------------------------------------
const clock = t => `${Math.floor(t / 60)}:${String(Math.floor(t % 60)).padStart(2, "0")}`;
let seeking = false;  // the operator holds the slider: do not move it under them

function renderReplay(r) {
  $("replay-bar").hidden = $("replay-pill").hidden = !r;
  document.body.dataset.replay = r ? "on" : "off";
  if (!r) return;
  $("replay-source").textContent = `replay of ${r.source}`;
  $("replay-play").textContent = r.paused ? "Play" : "Pause";
  if (document.activeElement !== $("replay-speed")) $("replay-speed").value = String(r.speed);
  const seek = $("replay-seek");
  seek.max = String(Math.max(r.duration_s, 0.1));
  if (!seeking) seek.value = String(r.t_s);
  $("replay-time").textContent = `${clock(r.t_s)} / ${clock(r.duration_s)}`;
  $("replay-note").textContent = r.stopped_at !== null
    ? `tlog damaged at byte ${r.stopped_at}: ${r.stop_reason} (replayed up to it)`
    : r.finished ? "end of recording" : r.behind ? "cannot keep up with this speed" : "";
}

async function replayControl(body) {
  const r = await Api.put("/api/replay", body);
  $("replay-note").textContent = r.ok ? "" : Api.problems(r).join("; ");
  if (r.ok) renderReplay(r.data);
}

async function replayStart(body) {
  const r = await Api.post("/api/replay", body);
  $("replay-error").textContent = r.ok ? "" : Api.problems(r).join("; ");
}

async function replayUpload(file) {
  const up = await Api.upload("/api/replay/upload", file);
  if (!up.ok) { $("replay-error").textContent = Api.problems(up).join("; "); return; }
  await replayStart({ upload: up.data.upload });
}

function wireReplay() {
  $("replay-play").onclick = () => last && last.replay && replayControl({ paused: !last.replay.paused });
  $("replay-speed").onchange = ev => replayControl({ speed: Number(ev.target.value) });
  const seek = $("replay-seek");
  seek.addEventListener("pointerdown", () => { seeking = true; });
  seek.addEventListener("input", () => { $("replay-time").textContent = clock(Number(seek.value)); });
  seek.addEventListener("change", async () => { await replayControl({ seek_s: Number(seek.value) }); seeking = false; });
  $("replay-stop").onclick = async () => {
    const r = await Api.del("/api/replay");
    $("replay-error").textContent = r.ok ? "" : Api.problems(r).join("; ");
  };
  $("replay-file").onchange = ev => ev.target.files[0] && replayUpload(ev.target.files[0]);
  $("sessions").addEventListener("click", ev => {
    const id = ev.target.dataset.replay;
    if (id) replayStart({ session_id: Number(id) });
  });
}
