// Live uPlot charts over a sliding 30 s window of controller time t [s].
import uPlot from "/static/vendor/uplot/uPlot.esm.js";

const WINDOW_S = 30, MAX_PTS = 30 * 30;
// cfg: GET /api/v1/config (θ_safe, focus distance and band)
const specs = (cfg) => [
  { title: "angle to optical axis [deg]", series: [["angle", "#58a6ff"], ["θ_safe", "#f85149"]],
    get: (s) => [s.angle_to_axis_deg, cfg.theta_safe_deg] },
  { title: "focus distance [m]", series: [["focus", "#58a6ff"], ["band −", "#d29922"], ["band +", "#d29922"]],
    get: (s) => [s.focus_distance_m, cfg.focus_distance_m - cfg.focus_band_m, cfg.focus_distance_m + cfg.focus_band_m] },
  { title: "in-FoV ratio", series: [["this run", "#3fb950"], ["since start", "#8a8f98"]],
    get: (s, tel) => [tel.run.in_fov_ratio, s.fov_ratio_so_far], range: [0, 1.05] },
  { title: "measurement error [deg]", series: [["meas", "#f778ba"]], get: (s) => [s.measurement_error_deg] },
  { title: "parameter error (sim)", series: [["lengths [mm]", "#d29922"], ["angles [deg]", "#79c0ff"]],
    get: (s, tel) => paramErr(tel.param_error) },
  { title: "loop timing [ms]", series: [["period", "#58a6ff"], ["p99 late", "#f85149"]],
    get: (s) => [1000 * s.period_s, 1000 * s.lateness_p99_s] },
];

// Params.error: kind -> norm of the estimation error, the unit in the name (…_mm, …_deg)
export function paramErr(e) {
  if (!e) return [null, null];
  let tr = 0, an = 0, nt = 0, na = 0;
  for (const [k, v] of Object.entries(e)) {
    if (k.endsWith("_mm")) { tr += v * v; nt++; } else if (k.endsWith("_deg")) { an += v * v; na++; }
  }
  return [nt ? Math.sqrt(tr) : null, na ? Math.sqrt(an) : null];
}

export function makePlots(root, cfg) {
  const plots = specs(cfg).map((spec) => {
    const div = document.createElement("div"); root.appendChild(div);
    const data = [[], ...spec.series.map(() => [])];
    const u = new uPlot({
      title: spec.title, width: 300, height: 150, legend: { show: true },
      scales: { x: { time: false }, y: spec.range ? { range: spec.range } : { auto: true } },
      // spanGaps: params (10 Hz) and measurements (per frame) arrive slower than telemetry (30 Hz);
      // a sample without a new value is null, and the line runs on to the next value
      series: [{ label: "t [s]" }, ...spec.series.map(([label, stroke]) => ({ label, stroke, width: 1.5,
        spanGaps: true }))],
      axes: [{ stroke: "#8a8f98", grid: { stroke: "#2d333b" } }, { stroke: "#8a8f98", grid: { stroke: "#2d333b" },
        size: 50 }],
    }, data, div);
    return { spec, data, u, div };
  });
  let lastT = null, lastDraw = 0;
  function resize() {  // column width from the grid itself (the charts must not widen their cells)
    const cols = getComputedStyle(root).gridTemplateColumns.split(" ").length || 3;
    const w = Math.max(160, Math.floor((root.clientWidth - 6 * (cols - 1)) / cols) - 4);
    for (const p of plots) p.u.setSize({ width: w, height: 150 });
  }
  window.addEventListener("resize", resize); setTimeout(resize, 50);
  return function push(tel) {
    const s = tel.state; if (!s) return;
    if (lastT !== null && s.t < lastT) for (const p of plots) p.data.forEach((a) => (a.length = 0));
    if (s.t === lastT) return;
    lastT = s.t;
    for (const p of plots) {
      const ys = p.spec.get(s, tel);
      p.data[0].push(s.t); ys.forEach((y, i) => p.data[i + 1].push(y ?? null));
      while (p.data[0].length > MAX_PTS || p.data[0][0] < s.t - WINDOW_S) p.data.forEach((a) => a.shift());
    }
    const now = performance.now();
    if (now - lastDraw > 100) { lastDraw = now; for (const p of plots) p.u.setData(p.data); }
  };
}
