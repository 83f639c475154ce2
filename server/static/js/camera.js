// Camera overlays drawn in the browser over the MJPEG <img>, in full-resolution pixel units
// (cfg.image, from GET /api/v1/config): the centred real FoV rectangle (cfg.real_fov), the θ_safe
// cone's image (an ellipse of radii f·tan θ_safe), tracked tip (+ confidence), tip predicted by the
// estimated model, recent tip path, the planned trajectory (dashed). Pixels arrive centre-adjusted
// (u right, v down from the centre). With a lens (cfg.lens_overlay, fovcam server --rig) the
// rectangle and the cone are the server's polylines through it (server/overlays.py), in image pixels.
export function startCamera(img, canvas, getTelemetry, cfg) {
  const W = cfg.image.width, H = cfg.image.height, FOV_W = cfg.real_fov.width, FOV_H = cfg.real_fov.height;
  const tanSafe = Math.tan((cfg.theta_safe_deg * Math.PI) / 180);
  const CONE_RX = cfg.focal_length_px.fx * tanSafe, CONE_RY = cfg.focal_length_px.fy * tanSafe;
  const LENS = cfg.lens_overlay;  // with a lens: the FoV rectangle and cone as the distorted image shows them
  img.src = "/api/v1/camera.mjpeg";
  img.onerror = () => setTimeout(() => { img.src = "/api/v1/camera.mjpeg?r=" + Date.now(); }, 1000);
  const ctx = canvas.getContext("2d");
  function draw() {
    const cw = canvas.clientWidth, ch = canvas.clientHeight;
    if (canvas.width !== cw || canvas.height !== ch) { canvas.width = cw; canvas.height = ch; }
    ctx.clearRect(0, 0, cw, ch);
    const sx = cw / W, sy = ch / H, px = (u) => (W / 2 + u) * sx, py = (v) => (H / 2 + v) * sy;
    ctx.lineWidth = 2;
    if (LENS) {  // through the lens: closed polylines of image pixels (server/overlays.py)
      for (const [pts, colour] of [[LENS.fov, "#3fb950"], [LENS.cone, "#d29922"]]) {
        ctx.strokeStyle = colour; ctx.beginPath();
        pts.forEach(([x, y], i) => (i ? ctx.lineTo(x * sx, y * sy) : ctx.moveTo(x * sx, y * sy)));
        ctx.closePath(); ctx.stroke();
      }
    } else {
      ctx.strokeStyle = "#3fb950";
      ctx.strokeRect(px(-FOV_W / 2), py(-FOV_H / 2), FOV_W * sx, FOV_H * sy);
      ctx.strokeStyle = "#d29922";
      ctx.beginPath(); ctx.ellipse(px(0), py(0), CONE_RX * sx, CONE_RY * sy, 0, 0, 2 * Math.PI); ctx.stroke();
    }
    ctx.strokeStyle = "rgba(255,255,255,.3)"; ctx.lineWidth = 1;
    ctx.beginPath(); ctx.moveTo(px(-20), py(0)); ctx.lineTo(px(20), py(0));
    ctx.moveTo(px(0), py(-20)); ctx.lineTo(px(0), py(20)); ctx.stroke();
    const tel = getTelemetry();
    if (!tel) { requestAnimationFrame(draw); return; }
    const planned = tel.planned_px || [];  // the uploaded / running trajectory, by the estimated model
    if (planned.length > 1) {
      ctx.strokeStyle = "#3fb950"; ctx.setLineDash([6, 4]); ctx.lineWidth = 1.5; ctx.beginPath();
      let pen = false;
      for (const p of planned) {
        if (!p) { pen = false; continue; }
        if (pen) ctx.lineTo(px(p[0]), py(p[1])); else { ctx.moveTo(px(p[0]), py(p[1])); pen = true; }
      }
      ctx.stroke(); ctx.setLineDash([]);
    }
    const path = tel.tip_path || [];
    if (path.length > 1) {
      ctx.strokeStyle = "#79c0ff"; ctx.lineWidth = 1.5; ctx.beginPath();
      path.forEach(([u, v], i) => (i ? ctx.lineTo(px(u), py(v)) : ctx.moveTo(px(u), py(v)))); ctx.stroke();
    }
    const s = tel.state;
    if (s && s.tip_pixel_est) {
      const [u, v] = s.tip_pixel_est;
      ctx.strokeStyle = "#f778ba"; ctx.lineWidth = 2;
      ctx.beginPath(); ctx.arc(px(u), py(v), 9, 0, 2 * Math.PI); ctx.stroke();
    }
    const tip = tel.tip;
    if (tip && tip.visible && tip.u !== null && tip.age_s < 1.0) {
      const x = px(tip.u), y = py(tip.v);
      ctx.strokeStyle = "#58a6ff"; ctx.lineWidth = 2; ctx.beginPath();
      ctx.moveTo(x - 10, y); ctx.lineTo(x + 10, y); ctx.moveTo(x, y - 10); ctx.lineTo(x, y + 10); ctx.stroke();
      ctx.fillStyle = "#58a6ff"; ctx.font = "12px sans-serif";
      ctx.fillText(`tip ${(100 * tip.confidence).toFixed(0)}%`, x + 12, y - 8);
    }
    ctx.fillStyle = "rgba(255,255,255,.7)"; ctx.font = "11px sans-serif";
    const cam = tel.camera || {};
    ctx.fillText(`frame ${cam.seq ?? "–"}  ${cam.width ?? "?"}×${cam.height ?? "?"}  ` +
      `age ${cam.age_s != null ? (1000 * cam.age_s).toFixed(0) : "–"} ms`, 6, ch - 6);
    requestAnimationFrame(draw);
  }
  requestAnimationFrame(draw);
}
