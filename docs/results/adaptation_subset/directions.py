"""The strongest observable directions of one run: each right singular vector's weight per parameter group.

    PYTHONPATH=$PWD OMP_NUM_THREADS=1 /work/main/.venv/bin/python docs/results/adaptation_subset/directions.py \
        [SEED] [SCALE] > docs/results/adaptation_subset/directions_r2_s0_x1.txt

Runs `--adapt r2` for 60 s (oracle tracker), stacks the projected measurement Jacobian of every 10th
update as ``fovcam experiment --observability`` does, and prints, for the first 8 singular directions
v_k (σ-scaled parameters), the singular value, what 1 σ along v_k moves the tip's image [px], and the
groups holding ≥ 10 % of ‖v_k‖² (v_k's squared entries summed per group).
"""

import sys

import numpy as np

import controller.control.observability as obs
from controller.experiment.run import ExperimentConfig, run_experiment
from controller.kinematics.camera import DEFAULT_INTRINSICS

seed = int(sys.argv[1]) if len(sys.argv) > 1 else 0
scale = float(sys.argv[2]) if len(sys.argv) > 2 else 1.0
kept = {}
original = obs.run_observability


def keep(platform, samples, mask=None, sigma=None, **kw):
    kept.update(platform=platform, samples=samples, mask=mask, sigma=sigma)
    return original(platform, samples, mask, sigma, **kw)


obs.run_observability = keep
run_experiment(ExperimentConfig(controller="adaptive", duration=60.0, seed=seed, mismatch_scale=scale, adapt="r2",
                                observability_every=10, keep_series=False))
J = obs.stacked_jacobian(kept["platform"], kept["samples"], kept["mask"], kept["sigma"])
labels = obs.parameter_groups()[kept["mask"]]
_, s, Vt = np.linalg.svd(J)
print(f"seed {seed}, mismatch scale {scale}, --adapt r2, {len(kept['samples'])} samples; "
      f"fx = {DEFAULT_INTRINSICS.fx:.0f} px")
print("k  s_k [rad/σ]  1σ along v_k [px]  groups (share of ‖v_k‖²)")
for k in range(8):
    w = {g: float(np.sum(Vt[k, labels == g] ** 2)) for g in dict.fromkeys(labels)}
    top = ", ".join(f"{g} {v:.2f}" for g, v in sorted(w.items(), key=lambda x: -x[1]) if v >= 0.1)
    print(f"{k + 1}  {s[k]:.2e}     {s[k] * DEFAULT_INTRINSICS.fx:10.2f}         {top}")
