// fovcam console: login, telemetry WebSocket (auto-reconnect), status bar, commands, plots, camera.
import { api, typing, wsUrl } from "/static/js/api.js";
import { startCamera } from "/static/js/camera.js";
import { makePlots } from "/static/js/plots.js";
import { wireScene } from "/static/js/scene.js";
import { startTeleop } from "/static/js/teleop.js";

const $ = (id) => document.getElementById(id);
let me = null, cfg = null, tel = null, ws = null, trajId = null, lastEventsKey = "";
const fmt = (x, d = 3) => (x === null || x === undefined ? "–" : Number(x).toFixed(d));

function msg(text, err = false) { const m = $("cmd-msg"); m.textContent = text; m.classList.toggle("err", err); }

async function command(method, path, body, label) {
  try { const r = await api(method, path, body); msg(`${label}: ok ${r && r.reason ? "(" + r.reason + ")" : ""}`); return r; }
  catch (e) { msg(`${label}: ${e.message}`, true); return null; }
}

function connect() {
  ws = new WebSocket(wsUrl("/ws"));
  ws.onmessage = (ev) => {
    const m = JSON.parse(ev.data);
    if (m.type === "telemetry") { tel = m; render(m); }
    else if (m.type === "error") msg(`${m.command || "ws"}: ${m.reason}`, true);
  };
  ws.onclose = () => { document.body.classList.add("stale"); setTimeout(connect, 1000); };
}
const wsSend = (o) => { if (ws && ws.readyState === 1) ws.send(JSON.stringify(o)); };
setInterval(() => wsSend({ type: "ping" }), 2000);

// this operator holds the lease (by the latest telemetry): the lease-only controls and teleop work
const iHold = () => Boolean(me && me.role !== "viewer" && tel && tel.lease.holder === me.name);

let pushPlot = null;
function render(m) {
  const s = m.state, stale = !m.online || m.stale;
  document.body.classList.toggle("stale", stale);
  const on = $("v-online");
  on.textContent = m.online ? (m.stale ? "controller online (stale data)" : "controller online") : "controller OFFLINE";
  on.className = "pill " + (m.online && !m.stale ? "ok" : "bad");
  const lease = m.lease.holder;
  $("v-lease").textContent = lease ? (me && lease === me.name ? `${lease} (you)` : lease) : "free";
  if (!s) return;
  $("v-mode").textContent = s.mode; $("v-motion").textContent = s.motion;
  const es = $("v-estop");
  es.textContent = s.estop ? "E-STOP LATCHED" : "e-stop clear"; es.className = "pill " + (s.estop ? "bad" : "ok");
  $("estop").classList.toggle("latched", s.estop);
  $("v-progress").textContent = `${(100 * s.progress).toFixed(0)}%`;
  $("v-t").textContent = fmt(s.t, 2);
  $("v-angle").textContent = fmt(s.angle_to_axis_deg, 3);
  $("v-focus").textContent = fmt(s.focus_distance_m, 4);
  $("v-run-ratio").textContent = m.run.in_fov_ratio === null ? "–" : `${(100 * m.run.in_fov_ratio).toFixed(1)}%`;
  $("v-run-samples").textContent = m.run.samples ? `(${m.run.samples} samples${m.run.running ? ", running" : ""})` : "";
  $("v-fov-total").textContent = s.fov_ratio_so_far === null ? "–" : `${(100 * s.fov_ratio_so_far).toFixed(1)}%`;
  $("v-tip").textContent = s.tip_position_est ? s.tip_position_est.map((x) => (1000 * x).toFixed(2)).join(", ") : "–";
  $("v-meas").textContent = fmt(s.measurement_error_deg, 3);
  const su = m.setup;  // what the controller runs (GET /api/v1/health says the same)
  $("v-tracker").textContent = `${su ? su.tracker + " " : ""}${m.rates.tip} Hz` + (m.tip ? `, conf ${fmt(m.tip.confidence, 2)}` : "");
  $("v-source").textContent = su ? `${su.camera} camera, ${su.tracker} tracker, ${su.driver} robots` : "";
  $("v-period").textContent = fmt(1000 * s.period_s, 2); $("v-late").textContent = fmt(1000 * s.lateness_p99_s, 2);
  $("v-overruns").textContent = s.overruns; $("v-qpfail").textContent = s.qp_failures;
  $("v-age").textContent = m.state_age_s === null ? "–" : (1000 * m.state_age_s).toFixed(0);
  $("v-camera-rate").textContent = `${m.rates.camera} fps`;
  const modeSel = $("mode");  // the selector follows the controller's real mode, unless being changed
  if (document.activeElement !== modeSel) modeSel.value = s.mode;
  const holder = iHold();
  document.querySelectorAll(".needs-lease").forEach((el) => { el.disabled = !holder || (el.id === "traj-start" && !trajId); });
  document.querySelectorAll(".needs-operator").forEach((el) => { el.disabled = me.role === "viewer"; });
  const key = `${m.events_total}`;
  if (key !== lastEventsKey) {
    lastEventsKey = key;
    $("events").innerHTML = "";
    for (const g of collapse(m.events.slice().reverse())) {
      const li = document.createElement("li"); li.className = g.e.level;
      const when = g.n > 1 ? `t=${g.last.t.toFixed(2)}…${g.e.t.toFixed(2)} ×${g.n}` : `t=${g.e.t.toFixed(2)}`;
      li.textContent = `${when} [${g.e.level}] ${g.e.kind}: ${g.e.message}`; $("events").appendChild(li);
    }
  }
  if (pushPlot) pushPlot(m);
}

// Consecutive events of the same level, kind and message (newest first) become one line with a count.
function collapse(events) {
  const out = [];
  for (const e of events) {
    const g = out[out.length - 1];
    if (g && g.e.kind === e.kind && g.e.level === e.level && g.e.message === e.message) { g.n += 1; g.last = e; }
    else out.push({ e, n: 1, last: e });
  }
  return out;
}

function drawPreview(p) {
  const c = $("traj-canvas"); c.hidden = false;
  const g = c.getContext("2d"), [x0, y0] = p.bbox_min_m, [x1, y1] = p.bbox_max_m;
  const span = Math.max(x1 - x0, y1 - y0, 1e-3), s = (Math.min(c.width, c.height) - 20) / span;
  g.fillStyle = "#111"; g.fillRect(0, 0, c.width, c.height); g.strokeStyle = "#3fb950"; g.beginPath();
  p.position.forEach(([x, y], i) => { const X = 10 + (x - x0) * s, Y = c.height - 10 - (y - y0) * s;
    i ? g.lineTo(X, Y) : g.moveTo(X, Y); });
  g.stroke();
}

function wire() {
  wireScene($("viser"), $("scene-on"), $("scene-note"));  // off: the iframe unloads, and its CPU with it
  const help = $("help");
  $("help-button").onclick = () => { help.hidden = !help.hidden; };
  help.onclick = () => { help.hidden = true; };
  window.addEventListener("keydown", (e) => {
    if (typing(e)) return;
    if (e.key === "?") { help.hidden = !help.hidden; e.preventDefault(); }
    else if (e.key === "Escape") help.hidden = true;
  });
  $("estop").onclick = () => estop();
  $("estop-reset").onclick = () => command("POST", "/estop/reset", undefined, "e-stop reset");
  $("lease-take").onclick = async () => {
    try { await api("POST", "/lease"); $("lease-msg").textContent = "you have control"; }
    catch (e) { $("lease-msg").textContent = e.message; }
  };
  $("lease-release").onclick = () => command("DELETE", "/lease", undefined, "release lease");
  $("traj-upload").onclick = async () => {
    const f = $("traj-file").files[0];
    if (!f) { msg("choose a CSV file first", true); return; }
    const fd = new FormData(); fd.append("file", f);
    await upload(() => api("POST", "/trajectories" + ($("traj-frame").value ? `?frame=${$("traj-frame").value}` : ""), fd, true));
  };
  $("demo-circle").onclick = async () => {  // one click: the experiment's circle (the rig's), previewed, then started
    if (await upload(() => api("POST", "/trajectories/paper-circle"))) {
      await command("POST", `/trajectories/${trajId}/start`, undefined, "start the circle");
    }
  };
  async function upload(send) {
    try {
      const r = await send();
      trajId = r.id; const p = r.preview;
      const where = p.frame === "tip" ? ` (relative to the tip at ${p.anchor_m.map((v) => v.toFixed(3)).join(", ")} m)` : "";
      $("traj-preview").textContent = `${r.name}${where}: ${p.points} points, ${p.duration_s.toFixed(1)} s, ` +
        `path ${(1000 * p.path_length_m).toFixed(0)} mm, max speed ${(1000 * p.max_speed_m_s).toFixed(1)} mm/s\n` +
        `x ${p.bbox_min_m[0].toFixed(3)}..${p.bbox_max_m[0].toFixed(3)}  y ${p.bbox_min_m[1].toFixed(3)}..` +
        `${p.bbox_max_m[1].toFixed(3)}  z ${p.bbox_min_m[2].toFixed(3)}..${p.bbox_max_m[2].toFixed(3)} m`;
      $("traj-preview").classList.remove("err"); $("traj-start").disabled = false; drawPreview(p);
      msg("trajectory validated: check the preview, then Start");
      return true;
    } catch (e) { $("traj-preview").textContent = e.message; $("traj-preview").classList.add("err"); trajId = null;
      $("traj-start").disabled = true; return false; }
  }
  $("traj-start").onclick = () => trajId && command("POST", `/trajectories/${trajId}/start`, undefined, "start");
  $("m-pause").onclick = () => command("POST", "/motion/pause", undefined, "pause");
  $("m-resume").onclick = () => command("POST", "/motion/resume", undefined, "resume");
  $("m-stop").onclick = () => command("POST", "/motion/stop", undefined, "stop");
  $("mode-set").onclick = () => command("POST", "/mode", { mode: $("mode").value }, "mode");
}

async function estop() {  // REST; if that fails (e.g. HTTP trouble), the WebSocket path as a fallback
  const r = await command("POST", "/estop", undefined, "E-STOP");
  if (r === null) wsSend({ type: "estop" });
}

async function boot() {
  const qs = new URLSearchParams(location.search);
  if (qs.has("token")) { location.replace("/?token=" + encodeURIComponent(qs.get("token"))); return; }
  try { me = await api("GET", "/me"); } catch (e) {
    $("login").hidden = false;
    $("login-form").onsubmit = async (ev) => {
      ev.preventDefault();
      try { await api("POST", "/login", { token: $("login-token").value }); location.reload(); }
      catch (err) { $("login-error").textContent = err.message; }
    };
    return;
  }
  cfg = await api("GET", "/config");  // the controller's constants (θ_safe, FoV, image, caps): never copied here
  const fill = (cls, text) => document.querySelectorAll("." + cls).forEach((e) => { e.textContent = text; });
  fill("c-theta", cfg.theta_safe_deg);
  fill("c-fov", `${cfg.real_fov.width}×${cfg.real_fov.height}`);
  fill("c-focus", `${cfg.focus_distance_m} ± ${cfg.focus_band_m}`);
  $("app").hidden = false;
  $("v-me").textContent = `${me.name} (${me.role})`;
  document.body.classList.toggle("viewer", me.role === "viewer");
  wire();
  pushPlot = makePlots($("plot-grid"), cfg);
  startCamera($("camera"), $("overlay"), () => tel, cfg);
  startTeleop({ estop, onError: (text) => msg(text, true), axesEl: $("teleop-axes"), slider: $("speed"), speedLabel: $("v-speed"), deadmanEl: $("deadman"),
    capMmS: 1000 * cfg.max_teleop_speed_m_s, turnSlider: $("turn"), turnLabel: $("v-turn"), tiltEl: $("v-tilt"),
    capDegS: Math.floor(cfg.max_teleop_angular_rad_s * 1800 / Math.PI) / 10, tiltLimitDeg: cfg.max_drill_tilt_deg,
    telemetry: () => tel && tel.state, enabled: iHold });
  connect();
  if (me.role !== "viewer" && !me.lease.holder) {
    try { await api("POST", "/lease"); $("lease-msg").textContent = "you have control"; } catch (e) { /* shown */ }
  }
}
boot();
