// The console's teleop sender, in a Worker: its own timer and its own WebSocket
// (/api/v1/ws?telemetry=0, same origin, the session cookie), so a busy page (the 3D view drawing
// in software, a slow tablet) cannot stretch the 20 ms between teleop messages past the
// controller's 100 ms deadman. The page posts {held: {linear [m/s], angular [rad/s]} or null, axes}
// on every change and {alive: true} otherwise, 20 times a second; the worker sends at 50 Hz while a
// velocity is held and the page was heard from within PAGE_TIMEOUT_MS (a frozen page stops the tip
// like released keys), and one zero-velocity message when it stops sending.
const RATE_HZ = 50, PAGE_TIMEOUT_MS = 1000;
let ws = null, held = null, axes = "world", heard = 0, sending = false;

function connect(url) {
  ws = new WebSocket(url);
  ws.onclose = () => setTimeout(() => connect(url), 1000);
  ws.onmessage = (ev) => {
    const m = JSON.parse(ev.data);
    if (m.type === "error") postMessage({ error: `${m.command || "ws"}: ${m.reason}` });
  };
}
const send = (o) => { if (ws && ws.readyState === 1) ws.send(JSON.stringify(o)); };

onmessage = (ev) => {
  const m = ev.data;
  if (m.url) connect(m.url);
  if ("held" in m) { held = m.held; axes = m.axes || "world"; }
  heard = performance.now();
};

setInterval(() => {
  const on = held !== null && performance.now() - heard < PAGE_TIMEOUT_MS;
  if (on) send({ type: "teleop", linear: held.linear, angular: held.angular, axes });
  else if (sending) send({ type: "teleop", linear: [0, 0, 0], angular: [0, 0, 0], axes });  // released: stop now
  sending = on;
}, 1000 / RATE_HZ);
