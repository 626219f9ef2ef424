// Token handling and the REST calls. The token comes from ?token= once, then lives in
// sessionStorage (never in a cookie, never sent to another origin).
"use strict";

const Api = (() => {
  const params = new URLSearchParams(location.search);
  if (params.get("token")) {
    sessionStorage.setItem("fgcs-token", params.get("token"));
    history.replaceState(null, "", location.pathname);  // keep it out of the address bar
  }
  const token = () => sessionStorage.getItem("fgcs-token") || "";

  async function call(method, path, body, isForm) {
    const headers = { Authorization: `Bearer ${token()}` };
    let payload;
    if (isForm) {
      payload = body;
    } else if (body !== undefined) {
      headers["Content-Type"] = "application/json";
      payload = JSON.stringify(body);
    }
    const r = await fetch(path, { method, headers, body: payload });
    let data = null;
    try { data = await r.json(); } catch (_) { data = null; }
    return { ok: r.ok, status: r.status, data };
  }

  // FastAPI errors: {detail: "text"} or {detail: {message, problems: [{loc, msg}]}}
  function problems(res) {
    const d = res.data && res.data.detail;
    if (!d) return [`HTTP ${res.status}`];
    if (typeof d === "string") return [d];
    if (Array.isArray(d)) return d.map(p => `${(p.loc || []).join(".")}: ${p.msg}`);
    return (d.problems || []).map(p => (p.loc ? `${p.loc}: ${p.msg}` : p.msg))
      .concat(d.problems && d.problems.length ? [] : [d.message || JSON.stringify(d)]);
  }

  function setToken(value) { sessionStorage.setItem("fgcs-token", value); }

  return {
    token,
    setToken,
    get: p => call("GET", p),
    post: (p, b) => call("POST", p, b),
    put: (p, b) => call("PUT", p, b),
    del: p => call("DELETE", p),
    upload: (p, file) => { const f = new FormData(); f.append("file", file); return call("POST", p, f, true); },
    problems,
    wsUrl: () => `${location.protocol === "https:" ? "wss" : "ws"}://${location.host}/ws?token=${encodeURIComponent(token())}`,
  };
})();
