// The communication graph: drones on a circle in sysid order, edges coloured by the ground
// monitor's |x̄_i − x̄_j| and dashed where an end is lost or absent.
"use strict";

const Graph = (() => {
  const NS = "http://www.w3.org/2000/svg";

  function el(name, attrs, text) {
    const e = document.createElementNS(NS, name);
    for (const [k, v] of Object.entries(attrs)) e.setAttribute(k, v);
    if (text !== undefined) e.textContent = text;
    return e;
  }

  function colourOf(err) {
    if (err === null || err === undefined) return "#999";
    const a = Math.abs(err);
    return a < 1 ? "#2ca02c" : a < 5 ? "#e6a100" : "#d62728";
  }

  // proposed: {added: [[a, b]], removed: [[a, b]]} from an edge edit being checked
  function draw(svg, ids, edges, vehicles, selected, proposed) {
    const key = (a, b) => `${Math.min(a, b)}-${Math.max(a, b)}`;
    const removed = new Set((proposed && proposed.removed || []).map(e => key(e[0], e[1])));
    const up = new Set(vehicles.filter(v => !v.lost).map(v => v.sysid));
    const n = Math.max(ids.length, 1);
    const pos = {};
    ids.forEach((id, k) => {
      const a = -Math.PI / 2 + 2 * Math.PI * k / n;
      pos[id] = [160 + 120 * Math.cos(a), 160 + 120 * Math.sin(a)];
    });
    svg.replaceChildren();
    for (const e of edges) {
      const [x1, y1] = pos[e.a] || [0, 0];
      const [x2, y2] = pos[e.b] || [0, 0];
      const stale = !up.has(e.a) || !up.has(e.b);
      const line = el("line", {
        x1, y1, x2, y2, stroke: stale ? "#999" : colourOf(e.error_m), "stroke-width": 3,
        "data-edge": `${e.a}-${e.b}`, "data-stale": String(stale),
      });
      if (stale) line.setAttribute("stroke-dasharray", "6 4");
      if (removed.has(key(e.a, e.b))) {
        line.setAttribute("data-proposed", "removed");
        line.setAttribute("stroke-dasharray", "2 5");
        line.setAttribute("stroke-width", 5);
      }
      const title = el("title", {}, stale ? `${e.a}-${e.b}: an end is lost`
        : `${e.a}-${e.b}: ${e.error_m === null ? "-" : e.error_m.toFixed(2)} m`);
      line.appendChild(title);
      svg.appendChild(line);
    }
    for (const [a, b] of (proposed && proposed.added) || []) {
      if (!pos[a] || !pos[b]) continue;
      const line = el("line", { x1: pos[a][0], y1: pos[a][1], x2: pos[b][0], y2: pos[b][1],
        stroke: "#1565c0", "stroke-width": 3, "stroke-dasharray": "8 4",
        "data-edge": `${a}-${b}`, "data-proposed": "added" });
      line.appendChild(el("title", {}, `${a}-${b}: proposed`));
      svg.appendChild(line);
    }
    for (const id of ids) {
      const [x, y] = pos[id];
      const g = el("g", { "data-node": String(id) });
      g.appendChild(el("circle", { cx: x, cy: y, r: 14,
        fill: !up.has(id) ? "#ddd" : selected.has(id) ? "#ffe08a" : "#fff",
        stroke: "#333", "stroke-width": 1.5 }));
      g.appendChild(el("text", { x, y: y + 4, "text-anchor": "middle", "font-size": 12 }, String(id)));
      svg.appendChild(g);
    }
  }

  return { draw, colourOf };
})();
