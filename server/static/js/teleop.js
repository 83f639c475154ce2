// Teleoperation: hold-to-move keys and the Gamepad API (RB = deadman). While input is held, send
// {type: "teleop", linear [m/s]} over the telemetry WebSocket at 20 Hz; on release nothing is sent
// and the controller's 100 ms deadman stops motion. Speed slider in mm/s, hard cap capMmS
// (GET /api/v1/config max_teleop_speed_m_s; the controller clamps again).
const RATE_HZ = 20;
const KEYS = { KeyW: [0, 1, 0], ArrowUp: [0, 1, 0], KeyS: [0, -1, 0], ArrowDown: [0, -1, 0],
  KeyA: [-1, 0, 0], ArrowLeft: [-1, 0, 0], KeyD: [1, 0, 0], ArrowRight: [1, 0, 0], KeyR: [0, 0, 1], KeyF: [0, 0, -1] };

export function startTeleop({ send, estop, slider, speedLabel, deadmanEl, capMmS, enabled }) {
  const held = new Set();
  slider.max = String(capMmS);
  if (Number(slider.value) > capMmS) { slider.value = String(capMmS); speedLabel.textContent = slider.value; }
  const typing = (e) => /INPUT|SELECT|TEXTAREA/.test(e.target.tagName) && e.target.type !== "range";
  window.addEventListener("keydown", (e) => {
    if (e.code === "Space" && !typing(e)) { e.preventDefault(); estop(); return; }
    if (KEYS[e.code] && !typing(e)) { e.preventDefault(); held.add(e.code); }
  });
  window.addEventListener("keyup", (e) => held.delete(e.code));
  window.addEventListener("blur", () => held.clear());
  document.addEventListener("visibilitychange", () => held.clear());
  slider.addEventListener("input", () => { speedLabel.textContent = slider.value; });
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
    const n = Math.hypot(...v), speed = Math.min(capMmS, Number(slider.value)) / 1000;
    return { live, lin: n > 0 ? v.map((x) => (x / Math.max(1, n)) * speed) : [0, 0, 0] };
  }
  setInterval(() => {
    const { live, lin } = vector();
    const on = live && enabled();
    deadmanEl.classList.toggle("live", on);
    deadmanEl.textContent = on ? `deadman: HELD  v = [${lin.map((x) => (1000 * x).toFixed(1)).join(", ")}] mm/s`
      : "deadman: released";
    if (on) send({ type: "teleop", linear: lin, angular: [0, 0, 0] });
  }, 1000 / RATE_HZ);
}
