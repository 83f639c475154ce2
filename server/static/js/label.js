// The Label page: one image of a frame folder at a time; a click on the image labels the drill tip (its
// COCO pixel: the click's offset scaled by the image's natural size over its displayed size), A marks
// "tip absent"; every change is a PUT/DELETE of /api/v1/label/folders/{folder}/images/{file}, which saves
// the folder's labels.coco.json at once. Undo restores the previous label of the last changed image.
import { api, typing } from "./api.js";

const $ = (id) => document.getElementById(id);
const st = { folder: null, list: [], i: 0, history: [], counts: null, fit: 0 };
const enc = encodeURIComponent;
const path = (file) => `/label/folders/${enc(st.folder)}/images/${enc(file)}`;

function err(e) { $("label-error").textContent = e ? (e.message || String(e)) : ""; }

function showProgress() {
  const c = st.counts;
  $("progress").innerHTML = c ? `<b>${c.labelled}</b> of <b>${c.images}</b> labelled · <b>${c.absent}</b> absent` : "–";
  const opt = [...$("folder").options].find((o) => o.value === st.folder);
  if (opt && c) opt.textContent = `${st.folder} (${c.labelled}/${c.images})`;
  $("position").textContent = st.list.length ? `image ${st.i + 1} / ${st.list.length}: ${st.list[st.i].file}` : "";
}

function placeMarker() {
  const img = $("frame"), item = st.list[st.i];
  const lab = item ? item.label : null;
  $("absent-flag").hidden = lab !== "absent";
  const s = $("state");
  s.className = lab === null ? "none" : (lab === "absent" ? "absent" : "visible");
  s.textContent = lab === null ? "not labelled" : (lab === "absent" ? "tip absent"
    : `tip at (${lab[0].toFixed(1)}, ${lab[1].toFixed(1)}) px`);
  if (!Array.isArray(lab) || !img.naturalWidth) { $("marker").hidden = true; return; }
  const sx = img.clientWidth / img.naturalWidth, sy = img.clientHeight / img.naturalHeight;
  Object.assign($("marker").style, { left: `${lab[0] * sx}px`, top: `${lab[1] * sy}px` });
  $("marker").hidden = false;
}

function applyZoom() {
  const img = $("frame");
  img.style.width = "";
  img.classList.remove("zoom");
  if ($("zoom").checked && img.naturalWidth) {
    const w = img.clientWidth;  // the fitted width
    img.classList.add("zoom"); img.style.width = `${2 * w}px`;
  }
  placeMarker();
}

function show(i) {
  if (!st.list.length) { $("frame").removeAttribute("src"); showProgress(); placeMarker(); return; }
  st.i = Math.min(Math.max(i, 0), st.list.length - 1);
  const src = "/api/v1" + path(st.list[st.i].file);
  if ($("frame").getAttribute("src") !== src) { $("marker").hidden = true; $("frame").src = src; } else applyZoom();
  showProgress(); placeMarker();
}

async function setLabel(i, label, record = true) {
  const item = st.list[i];
  const before = item.label;
  st.counts = label === null ? await api("DELETE", path(item.file)) : await api("PUT", path(item.file), { label });
  item.label = label;
  if (record) st.history.push({ i, before });
  $("saved").textContent = `saved ${new Date().toLocaleTimeString()} → labels.coco.json`;
  err(null);
}

const act = (f) => (...a) => f(...a).catch(err);
const labelAndAdvance = act(async (label) => { const i = st.i; await setLabel(i, label); show(i + 1); });
const undo = act(async () => {
  const h = st.history.pop();
  if (!h) return;
  await setLabel(h.i, h.before, false);
  show(h.i);
});
function nextUnlabelled() {
  for (let k = 1; k <= st.list.length; k++) {
    const j = (st.i + k) % st.list.length;
    if (st.list[j].label === null) { show(j); return; }
  }
  show(st.i + 1);
}

async function openFolder(name) {
  const d = await api("GET", `/label/folders/${enc(name)}`);
  Object.assign(st, { folder: name, list: d.image_list, history: [],
                      counts: { images: d.images, labelled: d.labelled, absent: d.absent } });
  const first = st.list.findIndex((x) => x.label === null);
  show(first < 0 ? 0 : first);
}

async function init() {
  const folders = await api("GET", "/label/folders");
  const sel = $("folder");
  sel.textContent = "";
  for (const f of folders) {
    const o = document.createElement("option");
    o.value = f.name; o.textContent = `${f.name} (${f.labelled}/${f.images})`;
    sel.append(o);
  }
  if (!folders.length) {
    err("No frame folders: write a run's frames with `fovcam runs frames RUN_ID` (into <runs dir>/frames/RUN_ID), "
        + "or start the server with --labels-dir DIR.");
    return;
  }
  const want = new URLSearchParams(location.search).get("folder");
  sel.value = folders.some((f) => f.name === want) ? want : folders[0].name;
  await openFolder(sel.value);
  const me = await api("GET", "/me").catch(() => null);
  if (me && me.role === "viewer") {
    document.querySelectorAll(".needs-operator").forEach((b) => { b.disabled = true; });
    err("Read-only: labelling needs an operator token.");
  }
}

$("frame").addEventListener("load", applyZoom);
$("frame").addEventListener("click", (e) => {
  const img = $("frame"), r = img.getBoundingClientRect();
  if (!img.naturalWidth) return;
  const x = (e.clientX - r.left) * img.naturalWidth / r.width, y = (e.clientY - r.top) * img.naturalHeight / r.height;
  labelAndAdvance([Math.min(Math.max(x, 0), img.naturalWidth), Math.min(Math.max(y, 0), img.naturalHeight)]);
});
$("folder").addEventListener("change", (e) => openFolder(e.target.value).catch(err));
$("prev").onclick = () => show(st.i - 1);
$("next").onclick = () => show(st.i + 1);
$("skip").onclick = nextUnlabelled;
$("absent").onclick = () => labelAndAdvance("absent");
$("clear").onclick = act(async () => { await setLabel(st.i, null); show(st.i); });
$("undo").onclick = undo;
$("zoom").addEventListener("change", applyZoom);
window.addEventListener("resize", applyZoom);
document.addEventListener("keydown", (e) => {
  if (typing(e) || !st.list.length || e.altKey || e.metaKey) return;
  const k = e.key.toLowerCase();
  if (e.ctrlKey) { if (k === "z") { e.preventDefault(); undo(); } return; }
  const keys = { arrowright: () => show(st.i + 1), n: () => show(st.i + 1), arrowleft: () => show(st.i - 1),
    p: () => show(st.i - 1), s: nextUnlabelled, u: undo, z: () => { $("zoom").checked = !$("zoom").checked; applyZoom(); },
    delete: () => $("clear").onclick() };
  if (k === "a" && !$("absent").disabled) { e.preventDefault(); labelAndAdvance("absent"); return; }
  if (keys[k]) { e.preventDefault(); keys[k](); }
});
init().catch((e) => err(e.status === 401 ? new Error("Not logged in: log in on the console first (/).") : e));
