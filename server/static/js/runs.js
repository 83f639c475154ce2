// The Runs page: recorded runs with their metrics, a download link, and a player for a run's camera
// frames (play / pause / seek / speed over GET /api/v1/runs/{id}/timeline and .../camera.jpg?t=).
import { api } from "./api.js";

const $ = (id) => document.getElementById(id);
const fmt = (x, d = 3) => (typeof x === "number" ? x.toFixed(d) : "–");
const player = { id: null, t0: 0, t1: 0, t: 0, playing: false, last: null, frameT: null, frames: [] };

async function listRuns() {
  const body = $("runs").querySelector("tbody");
  body.textContent = "";
  for (const r of await api("GET", "/runs")) {
    const m = await api("GET", `/runs/${encodeURIComponent(r.id)}`).catch(() => ({ metrics: {}, complete: false }));
    const tr = document.createElement("tr");
    tr.dataset.run = r.id;
    const cells = [r.id, `${(r.size_bytes / 1e6).toFixed(2)} MB`, fmt(m.metrics.duration_ratio),
                   fmt(m.metrics.max_deviation_deg), m.complete ? "yes" : "no"];
    for (const c of cells) { const td = document.createElement("td"); td.textContent = c; tr.append(td); }
    const td = document.createElement("td");
    const open = document.createElement("button");
    open.type = "button"; open.textContent = "open"; open.dataset.testid = "open-" + r.id;
    open.onclick = () => openRun(r.id);
    const dl = document.createElement("a");
    dl.href = `/api/v1/runs/${encodeURIComponent(r.id)}/mcap`; dl.textContent = "download (MCAP, opens in Foxglove)";
    td.append(open, " ", dl); tr.append(td); body.append(tr);
  }
}

// the last frame at or before t (the first one before the first frame), as the server picks it
function frameAt(t) {
  const f = player.frames;
  let lo = 0, hi = f.length - 1, k = 0;
  while (lo <= hi) { const mid = (lo + hi) >> 1; if (f[mid] <= t) { k = mid; lo = mid + 1; } else hi = mid - 1; }
  return f.length ? f[k] : null;
}

function show(t) {
  player.t = Math.min(Math.max(t, player.t0), player.t1);
  $("seek").value = player.t; $("seek-t").textContent = `${(player.t - player.t0).toFixed(2)} s`;
  const ft = frameAt(player.t);
  if (ft !== null && ft !== player.frameT) {  // a new request only when the frame changes
    player.frameT = ft;
    $("run-camera").src = `/api/v1/runs/${encodeURIComponent(player.id)}/camera.jpg?t=${ft.toFixed(9)}`;
  }
}

function tick(now) {
  if (!player.playing) return;
  const dt = player.last === null ? 0 : (now - player.last) / 1000;
  player.last = now;
  show(player.t + dt * Number($("speed").value));
  if (player.t >= player.t1) { setPlaying(false); return; }
  requestAnimationFrame(tick);
}

function setPlaying(on) {
  player.playing = on; player.last = null;
  $("play").textContent = on ? "pause" : "play";
  if (on) { if (player.t >= player.t1) show(player.t0); requestAnimationFrame(tick); }
}

async function openRun(id) {
  const tl = await api("GET", `/runs/${encodeURIComponent(id)}/timeline`);
  Object.assign(player, { id, t0: tl.t0, t1: tl.t1, frames: tl.frames, frameT: null });
  setPlaying(false);
  $("player").hidden = false; $("player-title").textContent = id;
  $("seek").min = tl.t0; $("seek").max = tl.t1;
  $("no-camera").hidden = tl.frames.length > 0; $("run-camera").hidden = tl.frames.length === 0;
  $("replay-cmd").textContent = `fovcam runs replay ${id} --system replay`;
  show(tl.t0);
}

$("seek").addEventListener("input", (e) => { setPlaying(false); show(Number(e.target.value)); });
$("play").addEventListener("click", () => setPlaying(!player.playing));
listRuns().catch((e) => { $("runs-error").textContent = e.message; });
