// Teleoperation: hold-to-move keys and the Gamepad API (RB = deadman). The held velocity [m/s] goes
// to the teleop worker (teleop_worker.js), which sends {type: "teleop", linear} on a WebSocket of its
// own at 50 Hz (five messages inside the controller's 100 ms deadman, whatever the page's main thread
// is busy with); on release it sends one zero-velocity message that stops the tip at once, and then
// nothing: if that message is lost, the deadman stops it. Speed slider in mm/s, hard cap capMmS
// (GET /api/v1/config max_teleop_speed_m_s; the controller clamps again).
import { typing, wsUrl } from "/static/js/api.js";

const POLL_HZ = 20;  // keys and gamepad read, badge drawn, worker told the page is alive
const KEYS = { KeyW: [0, 1, 0], ArrowUp: [0, 1, 0], KeyS: [0, -1, 0], ArrowDown: [0, -1, 0],
  KeyA: [-1, 0, 0], ArrowLeft: [-1, 0, 0], KeyD: [1, 0, 0], ArrowRight: [1, 0, 0], KeyR: [0, 0, 1], KeyF: [0, 0, -1] };

// Keys give an intent (right, up, toward): world axes read it as (+x, +y, +z), camera axes as the
// camera frame's (+x image right, −y image up, +z toward the camera); the controller turns camera
// axes into the world by its estimated camera pose.
export function startTeleop({ estop, slider, speedLabel, deadmanEl, capMmS, enabled, onError, axesEl }) {
  const worker = new Worker("/static/js/teleop_worker.js");
  worker.postMessage({ url: wsUrl("/ws?telemetry=0") });
  worker.onmessage = (ev) => ev.data.error && onError && onError(ev.data.error);
  const held = new Set();
  slider.max = String(capMmS);
  if (Number(slider.value) > capMmS) { slider.value = String(capMmS); speedLabel.textContent = slider.value; }
  window.addEventListener("keydown", (e) => {
    if (e.code === "Space" && !typing(e)) { e.preventDefault(); estop(); return; }
    if (KEYS[e.code] && !typing(e)) { e.preventDefault(); held.add(e.code); }
  });
  window.addEventListener("keyup", (e) => held.delete(e.code));
  window.addEventListener("blur", () => held.clear());
  document.addEventListener("visibilitychange", () => held.clear());
  slider.addEventListener("input", () => { speedLabel.textContent = slider.value; });
  if (axesEl) axesEl.addEventListener("change", () => axesEl.blur());  // the keys drive teleop again
  let pad = null;
  window.addEventListener("gamepadconnected", (e) => { pad = e.gamepad.index; });
  window.addEventListener("gamepaddisconnected", () => { pad = null; });  // disconnect = stop

  function vector() {
    const v = [0, 0, 0];
    for (const k of held) KEYS[k].forEach((x, i) => (v[i] += x));
    let live = held.size > 0;
    const gp = pad !== null && navigator.getGamepads ? navigator.getGamepads()[pad] : null;
    if (gp && gp.buttons[5] && gp.buttons[5].pressed) {
      const dz = (x) => (Math.abs(x) < 0.12 ? 0 : x);
      v[0] += dz(gp.axes[0]); v[1] += -dz(gp.axes[1]); v[2] += -dz(gp.axes[3] ?? 0); live = true;
    }
    const camera = axesEl && axesEl.value === "camera";
    if (camera) v[1] = -v[1];  // image up is the camera's −y
    const n = Math.hypot(...v), speed = Math.min(capMmS, Number(slider.value)) / 1000;
    return { live, axes: camera ? "camera" : "world", lin: n > 0 ? v.map((x) => (x / Math.max(1, n)) * speed) : [0, 0, 0] };
  }
  let last = "null";
  function update() {
    const { live, lin, axes } = vector();
    const on = live && enabled();
    deadmanEl.classList.toggle("live", on);
    deadmanEl.textContent = on ? `deadman: HELD  v = [${lin.map((x) => (1000 * x).toFixed(1)).join(", ")}] mm/s (${axes})`
      : "deadman: released";
    const held = on ? lin : null, key = JSON.stringify([held, axes]);
    worker.postMessage(key !== last ? { held, axes } : { alive: true });
    last = key;
  }
  window.addEventListener("keydown", update);
  window.addEventListener("keyup", update);
  setInterval(update, 1000 / POLL_HZ);
}
