// The communication graph: drones on a circle in sysid order, edges coloured by the ground
// monitor's |x̄_i − x̄_j| and dashed where an end is lost or absent.
"use strict";

const Graph = (() => {
  const NS = "http://www.w3.org/2000/svg";

  // An element described as [tag, attrs, text or child descriptions]: made once, then only
  // its changed attributes and texts are touched. Rebuilding the ~600 elements of a 100-drone
  // graph on every draw cost ~9 ms of script a draw, and their style, layout and paint besides.
  function make([tag, attrs, inner]) {
    const e = document.createElementNS(NS, tag);
    e._attrs = {};
    sync(e, [tag, attrs, inner]);
    return e;
  }

  function sync(e, desc) {
    const [, attrs, inner] = desc, old = e._attrs;
    for (const k in old) if (!(k in attrs)) e.removeAttribute(k);
    for (const k in attrs) if (old[k] !== attrs[k]) e.setAttribute(k, attrs[k]);
    e._attrs = attrs;
    if (Array.isArray(inner)) {
      inner.forEach((kid, i) => {
        const have = e.children[i];
        if (have && have.tagName === kid[0]) sync(have, kid);
        else if (have) e.replaceChild(make(kid), have);
        else e.appendChild(make(kid));
      });
      while (e.children.length > inner.length) e.lastChild.remove();
    } else if (inner !== undefined && e.textContent !== inner) e.textContent = inner;
  }

  // the SVG's children to the descriptions, keyed: kept where the key and tag are the same
  function patch(svg, descs) {
    const keyOf = d => `${d[0]}:${d[1]["data-edge"] ?? d[1]["data-node"]}`;
    const keys = descs.map(keyOf).join(",");
    if (svg._keys !== keys) {
      svg._keys = keys;
      svg.replaceChildren(...descs.map(make));
      return;
    }
    descs.forEach((d, i) => sync(svg.children[i], d));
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
    const descs = [];
    for (const e of edges) {
      const [x1, y1] = pos[e.a] || [0, 0];
      const [x2, y2] = pos[e.b] || [0, 0];
      const stale = !up.has(e.a) || !up.has(e.b);
      const attrs = { x1, y1, x2, y2, stroke: stale ? "#999" : colourOf(e.error_m),
        "stroke-width": 3, "data-edge": `${e.a}-${e.b}`, "data-stale": String(stale) };
      if (stale) attrs["stroke-dasharray"] = "6 4";
      if (removed.has(key(e.a, e.b))) {
        Object.assign(attrs, { "data-proposed": "removed", "stroke-dasharray": "2 5",
                               "stroke-width": 5 });
      }
      descs.push(["line", attrs, [["title", {}, stale ? `${e.a}-${e.b}: an end is lost`
        : `${e.a}-${e.b}: ${e.error_m === null ? "-" : e.error_m.toFixed(2)} m`]]]);
    }
    for (const [a, b] of (proposed && proposed.added) || []) {
      if (!pos[a] || !pos[b]) continue;
      descs.push(["line", { x1: pos[a][0], y1: pos[a][1], x2: pos[b][0], y2: pos[b][1],
        stroke: "#1565c0", "stroke-width": 3, "stroke-dasharray": "8 4",
        "data-edge": `${a}-${b}`, "data-proposed": "added" }, [["title", {}, `${a}-${b}: proposed`]]]);
    }
    for (const id of ids) {
      const [x, y] = pos[id];
      descs.push(["g", { "data-node": String(id) }, [
        ["circle", { cx: x, cy: y, r: 14,
          fill: !up.has(id) ? "#ddd" : selected.has(id) ? "#ffe08a" : "#fff",
          stroke: "#333", "stroke-width": 1.5 }],
        ["text", { x, y: y + 4, "text-anchor": "middle", "font-size": 12 }, String(id)]]]);
    }
    patch(svg, descs);
  }

  return { draw, colourOf };
})();
