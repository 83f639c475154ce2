"""Structural redundancy of R2's 44 parameters: the projected measurement Jacobian stacked over 60 widely
varied configurations (circle points, every joint jittered by N(0, 0.05) rad or m), nominal â, unscaled.

    PYTHONPATH=$PWD OMP_NUM_THREADS=1 /work/main/.venv/bin/python docs/results/adaptation_subset/redundancy.py
"""

import numpy as np

from controller.control.observability import stacked_jacobian
from controller.control.scenario import initial_configuration
from controller.kinematics.platform import make_platform, mismatch

P = make_platform()
rng = np.random.default_rng(0)
samples = []
for k in range(60):
    t = rng.uniform(0, 2 * np.pi)
    q = initial_configuration(P, mismatch(k % 5, "typical", P), [0.04 * np.cos(t), 0.04 * np.sin(t), 0.12])
    samples.append((q + rng.normal(0, 0.05, 16), P.a_nominal))
names = ["base_tx", "base_ty", "base_tz", "base_rx", "base_ry", "base_rz"]
for j in range(8):
    names += [f"theta{j}", f"d{j}", f"a{j}", f"alpha{j}"]
names += ["eff_tx", "eff_ty", "eff_tz", "eff_rx", "eff_ry", "eff_rz"]
J = stacked_jacobian(P, samples, np.arange(88) >= 44)
_, s, Vt = np.linalg.svd(J)
print("singular values:", " ".join(f"{v:.1e}" for v in s))
r = int(np.sum(s > 1e-10 * s[0]))
print(f"rank (rtol 1e-10): {r} of 44; the gap: s[{r - 1}] = {s[r - 1]:.1e}, s[{r}] = {s[r]:.1e}")
null = Vt[r:].T
share = np.sum(null**2, axis=1)
print("parameters with a share > 0.05 of the exact null space (‖P_null e_i‖²):")
print(", ".join(f"{n} {v:.2f}" for n, v in zip(names, share, strict=True) if v > 0.05))
