// Teleop input devices read into operator *intents*: lin = (right, up, toward) and rot = (tilt right,
// tilt up, spin about the drill axis), each component in [-1, 1]; teleop.js scales them by the speed
// sliders and turns them into the command's axes.
//
// Keys: W/S A/D ↑↓←→ R/F move, I/K J/L tilt, U/O spin (listed in the ? overlay).
// Gamepad (standard mapping): RB (button 5) is the deadman; left stick moves right/up, RT/LT
// (buttons 7/6) toward/away, right stick tilts, D-pad ←/→ (buttons 14/15) spins.
// 3D mouse (a SpaceMouse shows up as a gamepad with 6 axes: 0–2 translation x right,
// y toward you, z down; 3–5 rotation about them, right-handed): pushing the cap moves the tip that
// way (away = up, down = away from the camera), tilting it tilts the drill the same way, twisting
// it clockwise spins the drill clockwise seen from above. The cap springs back to rest when let go,
// which is its release: no deadman button.
export const KEYS = {
  KeyW: ["lin", 1, 1], ArrowUp: ["lin", 1, 1], KeyS: ["lin", 1, -1], ArrowDown: ["lin", 1, -1],
  KeyA: ["lin", 0, -1], ArrowLeft: ["lin", 0, -1], KeyD: ["lin", 0, 1], ArrowRight: ["lin", 0, 1],
  KeyR: ["lin", 2, 1], KeyF: ["lin", 2, -1],
  KeyL: ["rot", 0, 1], KeyJ: ["rot", 0, -1], KeyI: ["rot", 1, 1], KeyK: ["rot", 1, -1],
  KeyO: ["rot", 2, 1], KeyU: ["rot", 2, -1],
};
export const DEAD_ZONE = 0.12;  // of full deflection; the rest is rescaled to [0, 1]

// A stick or cap deflection with its dead zone cut out (continuous at the edge of the zone).
export const dz = (x) => (Math.abs(x ?? 0) < DEAD_ZONE ? 0 : Math.sign(x) * (Math.abs(x) - DEAD_ZONE) / (1 - DEAD_ZONE));

const btn = (gp, i) => (gp.buttons[i] ? gp.buttons[i].value || (gp.buttons[i].pressed ? 1 : 0) : 0);

// A 3D mouse: by its name (3Dconnexion's USB vendor ids 256f and 046d c6xx, or its product names),
// with 6 axes. Not "any non-standard pad with 6 axes": a gamepad without the standard mapping has
// its triggers at rest at −1, which must not move anything without its deadman.
const SPACE_MOUSE = /3dconnexion|spacemouse|space ?navigator|space ?pilot|space ?explorer|vendor: 256f|vendor: 046d product: c6/i;
export const isSpaceMouse = (gp) => SPACE_MOUSE.test(gp.id) && gp.axes.length >= 6;

// Adds the held keys' intents to {lin, rot}; returns whether any was held.
export function addKeys(held, out) {
  for (const code of held) { const [kind, i, s] = KEYS[code]; out[kind][i] += s; }
  return held.size > 0;
}

// Adds one gamepad's intents to {lin, rot}; returns whether it counts as held (deadman or cap moved).
export function addPad(gp, out) {
  const { lin, rot } = out;
  if (isSpaceMouse(gp)) {
    const a = gp.axes.map(dz);
    lin[0] += a[0]; lin[1] += -a[1]; lin[2] += -a[2];
    rot[0] += -a[4]; rot[1] += -a[3]; rot[2] += a[5];
    return a.slice(0, 6).some((x) => x !== 0);
  }
  if (!(gp.buttons[5] && gp.buttons[5].pressed)) return false;
  lin[0] += dz(gp.axes[0]); lin[1] += -dz(gp.axes[1]); lin[2] += btn(gp, 7) - btn(gp, 6);
  rot[0] += dz(gp.axes[2]); rot[1] += -dz(gp.axes[3]); rot[2] += btn(gp, 15) - btn(gp, 14);
  return true;
}
