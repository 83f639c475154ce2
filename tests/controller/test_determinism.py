"""One experiment gives the same numbers, bit for bit, in different processes (proxsuite's SSE build:
``controller/control/_proxsuite.py``). Before, 2 of 6 processes of this run took another trajectory."""

from __future__ import annotations

import json
import subprocess
import sys

from tests.server.harness import REPO

RUN = ("import json; from controller.experiment.run import ExperimentConfig, run_experiment; "
       "r = run_experiment(ExperimentConfig(controller='adaptive', duration=4, seed=2, keep_series=False, "
       "true_focal_error=0.03, true_k1=-0.2, adapt_intrinsics=True)); "
       "import proxsuite; r.pop('wall_s'); r.pop('realtime_factor'); r.pop('cycle_ms'); "
       "print(json.dumps([proxsuite._submodule.__name__, r], default=float))")


def test_the_same_experiment_in_three_processes_gives_identical_results():
    procs = [subprocess.Popen([sys.executable, "-c", RUN], cwd=REPO, stdout=subprocess.PIPE, text=True) for _ in range(3)]
    outs = [json.loads(p.communicate(timeout=300)[0]) for p in procs]
    assert all(o[0] == "proxsuite.proxsuite_pywrap" for o in outs), [o[0] for o in outs]  # the SSE build
    assert outs[0][1] == outs[1][1] == outs[2][1]
    assert outs[0][1]["qp_failures"] == 0 and outs[0][1]["adaptation_updates"] > 100
