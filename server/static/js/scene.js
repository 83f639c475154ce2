// The 3D view's iframe: on or off per browser (kept in localStorage). A browser that draws WebGL in
// software (no GPU: SwiftShader, llvmpipe) starts with it off and says why: its rendering would take
// the CPU the page needs, and the page's controls (E-STOP's key included) would answer late.

const SOFTWARE = /swiftshader|llvmpipe|softpipe|software|microsoft basic render/i;

/** This browser's WebGL renderer string, or null where WebGL is missing. */
export function webglRenderer() {
  try {
    const gl = document.createElement("canvas").getContext("webgl");
    if (!gl) return null;
    const ext = gl.getExtension("WEBGL_debug_renderer_info");
    const name = String(gl.getParameter(ext ? ext.UNMASKED_RENDERER_WEBGL : gl.RENDERER));
    const lose = gl.getExtension("WEBGL_lose_context");
    if (lose) lose.loseContext();
    return name;
  } catch (e) { return null; }
}

/** Wire the checkbox ``box`` to the iframe ``frame`` (its URL in data-src) and the note ``note``. */
export function wireScene(frame, box, note) {
  const src = frame.dataset.src, renderer = webglRenderer();
  const software = renderer === null || SOFTWARE.test(renderer);
  const show = (on, why = "") => {
    if (on && frame.getAttribute("src") !== src) frame.setAttribute("src", src);
    if (!on) frame.setAttribute("src", "about:blank");
    frame.hidden = !on; box.checked = on; note.textContent = why; note.hidden = !why;
  };
  box.onchange = () => { localStorage.setItem("fovcam.scene", box.checked ? "on" : "off"); show(box.checked); };
  const saved = localStorage.getItem("fovcam.scene");
  if (saved) show(saved === "on");
  else if (software) show(false, `off: this browser draws 3D in software (${renderer === null ? "no WebGL" : "no GPU"}), `
    + "which would slow the console's controls; tick show to draw it anyway");
  else show(true);
}
