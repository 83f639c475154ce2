// Teleoperation: hold-to-move keys, the Gamepad API (RB = deadman) and a 3D mouse (teleop_input.js).
// The held velocity goes to the teleop worker (teleop_worker.js), which sends {type: "teleop", linear
// [m/s], angular [rad/s], axes} on a WebSocket of its own at 50 Hz (five messages inside the
// controller's 100 ms deadman, whatever the page's main thread is busy with); on release it sends one
// zero-velocity message that stops the tip and the drill at once, and then nothing: if that message is
// lost, the deadman stops it. `angular` holds the drill rates (tilt toward the axes' +x, tilt toward
// their +y, spin about the drill axis; controller/control/drill_teleop.py). Speed sliders in mm/s and
// °/s, hard caps from GET /api/v1/config (max_teleop_speed_m_s, max_teleop_angular_rad_s; the
// controller clamps again and keeps the drill within max_drill_tilt_deg of its start axis).
import { typing, wsUrl } from "/static/js/api.js";
import { KEYS, addKeys, addPad } from "/static/js/teleop_input.js";

const POLL_HZ = 20;  // keys and gamepad read, badge drawn, worker told the page is alive
const DEG = Math.PI / 180;

// A scaled intent (each axis in [-1, 1]): its direction at `speed`, or slower (norm ≤ 1 keeps its length).
const scaled = (v, speed) => { const n = Math.hypot(...v); return n > 0 ? v.map((x) => (x / Math.max(1, n)) * speed) : [0, 0, 0]; };

function capSlider(slider, label, cap) {
  slider.max = String(cap);
  if (Number(slider.value) > cap) slider.value = String(cap);
  label.textContent = slider.value;
  slider.addEventListener("input", () => { label.textContent = slider.value; });
}

// Intents (right, up, toward) and (tilt right, tilt up, spin): world axes read them as (+x, +y, +z)
// and tilts toward (+x, +y); camera axes as the camera frame's (+x image right, −y image up, +z toward
// the camera). The controller turns camera axes into the world by its estimated camera pose.
export function startTeleop({ estop, slider, speedLabel, turnSlider, turnLabel, deadmanEl, tiltEl, capMmS, capDegS,
  tiltLimitDeg, telemetry, enabled, onError, axesEl }) {
  const worker = new Worker("/static/js/teleop_worker.js");
  worker.postMessage({ url: wsUrl("/ws?telemetry=0") });
  worker.onmessage = (ev) => ev.data.error && onError && onError(ev.data.error);
  const held = new Set();
  capSlider(slider, speedLabel, capMmS);
  capSlider(turnSlider, turnLabel, capDegS);
  window.addEventListener("keydown", (e) => {
    if (e.code === "Space" && !typing(e)) { e.preventDefault(); estop(); return; }
    if (KEYS[e.code] && !typing(e)) { e.preventDefault(); held.add(e.code); }
  });
  window.addEventListener("keyup", (e) => held.delete(e.code));
  window.addEventListener("blur", () => held.clear());
  document.addEventListener("visibilitychange", () => held.clear());
  if (axesEl) axesEl.addEventListener("change", () => axesEl.blur());  // the keys drive teleop again

  function command() {
    const out = { lin: [0, 0, 0], rot: [0, 0, 0] };
    let live = addKeys(held, out);
    // every connected pad, read each poll (one that disconnects drops out of the list: it stops)
    for (const gp of navigator.getGamepads ? navigator.getGamepads() : []) if (gp && gp.connected && addPad(gp, out)) live = true;
    const camera = axesEl && axesEl.value === "camera";
    if (camera) { out.lin[1] = -out.lin[1]; out.rot[1] = -out.rot[1]; }  // image up is the camera's −y
    const v = Math.min(capMmS, Number(slider.value)) / 1000, w = Math.min(capDegS, Number(turnSlider.value)) * DEG;
    return { live, axes: camera ? "camera" : "world", linear: scaled(out.lin, v), angular: scaled(out.rot, w) };
  }
  let last = "null";
  function update() {
    const { live, linear, angular, axes } = command();
    const on = live && enabled();
    const mm = linear.map((x) => (1000 * x).toFixed(1)).join(", "), deg = angular.map((x) => (x / DEG).toFixed(1)).join(", ");
    deadmanEl.classList.toggle("live", on);
    deadmanEl.textContent = on ? `deadman: HELD  v = [${mm}] mm/s  ω = [${deg}] °/s (${axes})` : "deadman: released";
    const s = telemetry(), tilt = s && s.drill_tilt_deg;
    tiltEl.textContent = typeof tilt === "number" ? `${tilt.toFixed(1)}° of ${tiltLimitDeg}°` : "–";
    tiltEl.classList.toggle("limit", typeof tilt === "number" && tilt > tiltLimitDeg - 0.5);
    const msg = on ? { held: { linear, angular }, axes } : { held: null, axes }, key = JSON.stringify(msg);
    worker.postMessage(key !== last ? msg : { alive: true });
    last = key;
  }
  window.addEventListener("keydown", update);
  window.addEventListener("keyup", update);
  setInterval(update, 1000 / POLL_HZ);
}
