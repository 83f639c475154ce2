"""Hardware-in-the-loop on loopback (bench/hil_fov.py's :class:`HilRig`): ``fovcam twin``, ``fovcam controller
--rig rigs/paper.toml`` (hardware mode: ROS 2 driver and camera, U-Net tracker) and ``fovcam server`` as
separate processes on an authenticated bus. A REST client takes the lease, switches to adaptive, uploads
the paper's circle as CSV and starts it; over 60 s after the first 5 the twin's truth must show the real
tip in the real FoV ≥ 99 % of the time. Then the twin is killed (SIGKILL): the controller's watchdog
must fault and command zero within 100 ms, and the twin's camera renderer must end with it."""

from __future__ import annotations

import time

import pytest

from bench.hil_fov import HilRig, bus_secrets
from tests.procs import alive, descendants


@pytest.mark.slow
def test_twin_hardware_mode_adaptive_circle_and_twin_kill(tmp_path):
    with bus_secrets(), HilRig(tmp_path, seed=0, mismatch="typical") as rig:
        h = rig.health
        assert h["driver"] == "ros2" and h["camera"] == "ros2" and h["tracker"] == "unet", h
        # separate processes: no Python object is shared between the twin and the controller
        assert not descendants(rig.procs["twin"].pid) & descendants(rig.procs["controller"].pid)
        r = rig.run_circle("adaptive", 60.0)
        print("HIL adaptive:", r)
        assert r["truth_samples"] >= 30 * 60  # the truth at ≥ 30 Hz
        assert r["mode_at_end"] == "adaptive" and r["motion_at_end"] == "running", (r, rig.tail())
        assert not r["faults_during_run"], r
        assert r["real_fov_ratio"] >= 0.99, (r, rig.tail())
        twin_tree = descendants(rig.procs["twin"].pid)  # the twin and its camera renderer
        assert len(twin_tree) >= 2, twin_tree
        k = rig.kill_twin()
        print("twin SIGKILL:", k)
        assert k["moving_before"]
        assert k["fault_ms"] <= 100.0 and k["zero_command_ms"] <= 100.0, k
        # the renderer notices and ends too (controller/tracker/parent_watch.py): nothing of the twin is left
        deadline = time.monotonic() + 5
        while (left := {p for p in twin_tree - {rig.procs["twin"].pid} if alive(p)}) and time.monotonic() < deadline:
            time.sleep(0.05)
        assert not left, f"the killed twin's children still run: {left}"
