// REST helpers: same-origin fetch with the HttpOnly session cookie; errors carry the server's detail.

// The same-origin WebSocket URL of an API path (wss:// behind HTTPS), e.g. wsUrl("/ws").
export const wsUrl = (path) => (location.protocol === "https:" ? "wss://" : "ws://") + location.host + "/api/v1" + path;

// A key event meant for a form field (typing), not for the console's shortcuts (a range slider is not typing).
export const typing = (e) => /INPUT|SELECT|TEXTAREA/.test(e.target.tagName) && e.target.type !== "range";
export async function api(method, path, body, isForm = false) {
  const opt = { method, credentials: "same-origin", headers: {} };
  if (body !== undefined) {
    if (isForm) opt.body = body;
    else { opt.body = JSON.stringify(body); opt.headers["Content-Type"] = "application/json"; }
  }
  const r = await fetch("/api/v1" + path, opt);
  let data = null;
  try { data = await r.json(); } catch { data = null; }
  if (!r.ok) {
    let d = data && data.detail !== undefined ? data.detail : r.statusText;
    if (typeof d === "object") d = d.message || JSON.stringify(d);
    const e = new Error(`${r.status}: ${d}`); e.status = r.status; throw e;
  }
  return data;
}
