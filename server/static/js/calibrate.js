// The Calibrate page: the newest camera frame with the board detected in it drawn over it (GET
// /api/v1/calibrate/detect, then that frame from /calibrate/frame.jpg: the corners always belong to
// the image under them), capture, the coverage grid, calibrate, save or download the ROS camera_info
// YAML (server/routes/calibrate.py). Operator role.
import { api } from "./api.js";

const $ = (id) => document.getElementById(id);
const ROW_COLOURS = ["#f85149", "#d29922", "#e3b341", "#3fb950", "#39c5cf", "#58a6ff", "#bc8cff"];
let detection = null, board = null;

function message(text, ok = false) {
  const m = $("cal-message");
  m.textContent = text; m.className = ok ? "ok" : "error";
}

function fail(e) {
  if (e.status === 401) message("Not logged in: open the console and log in first.");
  else if (e.status === 403) message("The Calibrate page needs the operator role.");
  else message(e.message.replace(/^\d+: /, ""));
}

function draw() {
  const c = $("cal-overlay"), g = c.getContext("2d");
  const cw = c.clientWidth, ch = c.clientHeight;
  if (c.width !== cw || c.height !== ch) { c.width = cw; c.height = ch; }
  g.clearRect(0, 0, cw, ch);
  if (!detection || !detection.found) return;
  const sx = cw / detection.width, sy = ch / detection.height, pts = detection.corners;
  const perRow = board && board.kind === "chessboard" ? board.cols : 0;
  g.lineWidth = 2;
  if (perRow) {  // OpenCV's drawChessboardCorners: each row in its colour, joined in detection order
    g.beginPath();
    pts.forEach(([x, y], i) => (i ? g.lineTo(x * sx, y * sy) : g.moveTo(x * sx, y * sy)));
    g.strokeStyle = "rgba(255,255,255,.5)"; g.stroke();
  }
  pts.forEach(([x, y], i) => {
    g.strokeStyle = ROW_COLOURS[perRow ? Math.floor(i / perRow) % ROW_COLOURS.length : 3];
    g.beginPath(); g.arc(x * sx, y * sy, 4, 0, 2 * Math.PI); g.stroke();
  });
}

// the frame a detection looked at, then its corners over it
function showFrame(det) {
  if (detection && detection.seq === det.seq) return Promise.resolve();
  return new Promise((resolve) => {
    const img = $("cal-feed");
    img.onload = img.onerror = resolve;
    img.src = `/api/v1/calibrate/frame.jpg?seq=${det.seq}`;
  });
}

async function poll() {
  try {
    const det = await api("GET", "/calibrate/detect");
    await showFrame(det);
    detection = det;
    $("cal-wrap").style.aspectRatio = `${det.width} / ${det.height}`;
    $("cal-detect").textContent = det.found ? `board found: ${det.corners.length} corners` : "no board in view";
    $("cal-detect").dataset.seq = det.seq;
  } catch (e) {
    detection = null;
    $("cal-detect").textContent = e.status === 409 ? "no camera frame yet" : "–";
    if (e.status === 401 || e.status === 403) { fail(e); return; }
  }
  draw();
  setTimeout(poll, 250);
}

function showCoverage(cov) {
  board = cov.board;
  $("cal-views").textContent = cov.views;
  const body = $("cal-coverage").querySelector("tbody");
  body.textContent = "";
  const max = Math.max(1, ...cov.counts.flat());
  for (const row of cov.counts) {
    const tr = document.createElement("tr");
    for (const n of row) {
      const td = document.createElement("td");
      td.textContent = n; td.className = n ? "" : "empty";
      td.style.background = n ? `rgba(63,185,80,${(0.15 + 0.6 * n / max).toFixed(2)})` : "";
      tr.append(td);
    }
    body.append(tr);
  }
  const pct = (s) => `${Math.round(100 * s[0])}–${Math.round(100 * s[1])} %`;
  $("cal-spans").textContent = cov.x_span
    ? `${cov.cells} of 12 cells; corners span x ${pct(cov.x_span)}, y ${pct(cov.y_span)} of the image` : "no views yet";
}

function showBoard(b) {
  $("b-kind").value = b.kind; $("b-cols").value = b.cols; $("b-rows").value = b.rows;
  $("b-square").value = +(b.square_m * 1000).toFixed(3);
  if (b.marker_m) $("b-marker").value = +(b.marker_m * 1000).toFixed(3);
  $("b-dict").value = b.dictionary;
  kindChanged();
}

function kindChanged() {
  const charuco = $("b-kind").value === "charuco";
  document.querySelectorAll("#cal-board .charuco").forEach((el) => { el.hidden = !charuco; });
  $("b-grid-label").textContent = charuco ? "squares" : "inner corners";
}

async function setBoard(ev) {
  ev.preventDefault();
  const charuco = $("b-kind").value === "charuco";
  const body = { kind: $("b-kind").value, cols: +$("b-cols").value, rows: +$("b-rows").value,
                 square_m: +$("b-square").value / 1000, dictionary: $("b-dict").value };
  if (charuco) body.marker_m = +$("b-marker").value / 1000;
  try { showCoverage(await api("PUT", "/calibrate/board", body)); message("board set", true); } catch (e) { fail(e); }
}

async function capture() {
  try {
    const cov = await api("POST", "/calibrate/capture" + (detection ? `?seq=${detection.seq}` : ""));
    showCoverage(cov); message(`view ${cov.views} captured`, true);
  } catch (e) { fail(e); }
}

async function clearViews() {
  try { showCoverage(await api("DELETE", "/calibrate/captures")); resetResult(); message("views cleared", true); }
  catch (e) { fail(e); }
}

function resetResult() { $("cal-result").hidden = true; $("cal-save").disabled = true; $("cal-download").hidden = true; }

async function solve() {
  message("calibrating…", true);
  try {
    const r = await api("POST", "/calibrate/solve", {
      radial: +$("c-radial").value, zero_tangent: $("c-tangent").checked,
      fix_principal_point: $("c-pp").checked, camera_name: $("c-name").value });
    $("r-rms").textContent = `${r.rms_px.toFixed(4)} px over ${r.view_errors_px.length} views`;
    $("r-f").textContent = `${r.fx.toFixed(2)}, ${r.fy.toFixed(2)} px`;
    $("r-c").textContent = `${r.cx.toFixed(2)}, ${r.cy.toFixed(2)} px`;
    $("r-d").textContent = r.distortion.map((d) => d.toFixed(5)).join("  ");
    $("r-size").textContent = `${r.width} × ${r.height} px`;
    $("cal-result").hidden = false; $("cal-save").disabled = false; $("cal-download").hidden = false;
    message(`calibrated: RMS ${r.rms_px.toFixed(4)} px`, true);
  } catch (e) { resetResult(); fail(e); }
}

async function save() {
  try { const s = await api("POST", "/calibrate/save"); message(`saved ${s.path}`, true); } catch (e) { fail(e); }
}

$("b-kind").onchange = kindChanged;
$("cal-board").onsubmit = setBoard;
$("cal-capture").onclick = capture;
$("cal-clear").onclick = clearViews;
$("cal-solve").onclick = solve;
$("cal-save").onclick = save;
window.addEventListener("resize", draw);
api("GET", "/calibrate/board").then((cov) => { showCoverage(cov); showBoard(cov.board); }).catch(fail);
poll();
