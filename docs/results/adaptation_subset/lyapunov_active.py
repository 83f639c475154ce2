"""How often the adaptation's Lyapunov row x̃ᵀ J_x,â ȧ ≤ 0 binds in one 60 s run.

    PYTHONPATH=$PWD OMP_NUM_THREADS=1 /work/main/.venv/bin/python docs/results/adaptation_subset/lyapunov_active.py \
        ADAPT SEED SCALE

An update counts as binding when its QP solution has |x̃ᵀ J ȧ| < 1e-6 ‖x̃ᵀ J‖ ‖ȧ‖ (an inactive
inequality leaves it strictly negative). Prints the counts, the real-FoV ratio and the change of three
parameter errors (end − start) [mm].
"""

import sys

import numpy as np

import controller.control.adaptive as ad
from controller.experiment.run import ExperimentConfig, run_experiment

adapt, seed, scale = sys.argv[1], int(sys.argv[2]), float(sys.argv[3])
stats = {"n": 0, "active": 0}
orig = ad.DenseQP.solve


def solve(self, H, g, A=None, b=None, C=None, u=None, l=None, lb=None, ub=None):  # noqa: E741
    res = orig(self, H, g, A=A, b=b, C=C, u=u, l=l, lb=lb, ub=ub)
    if self.n != 16 and res.status == "solved":  # the adaptation QP (the task QP has 16; row 0 of C: Lyapunov)
        stats["n"] += 1
        c, z = C[0], res.z
        if np.linalg.norm(c) > 0 and abs(c @ z) < 1e-6 * np.linalg.norm(c) * np.linalg.norm(z):
            stats["active"] += 1
    return res


ad.DenseQP.solve = solve
r = run_experiment(ExperimentConfig(controller="adaptive", duration=60.0, seed=seed, mismatch_scale=scale, adapt=adapt,
                                    keep_series=False))
d = {k: round(r["parameter_error"]["end"][k] - r["parameter_error"]["start"][k], 3)
     for k in ("base_translation_mm", "dh_length_mm", "drill_translation_mm")}
print(adapt, seed, scale, stats, round(r["duration_ratio"], 4), d)
