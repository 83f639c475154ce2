"""Wiring: the core, driver and sources that ``fovcam controller`` runs, built from explicit choices.

The simulated stack: a :class:`~controller.sim.world.SimWorld` (seed, mismatch and rig file from the settings) drives a
:class:`~controller.runtime.core.ControllerCore` (true parameters for sim-only metrics), a
:class:`~controller.sim.world.SimDriver`, and by ``camera``:

- ``synthetic``: oracle tracker (true tip through the true camera, 32 Hz) and a light synthetic
  JPEG test pattern for the console;
- ``render``: oracle tracker and the rendered microscope view (child process);
- ``unet``: the rendered view, and the U-Net's tip pixels drive the adaptation.
"""

from __future__ import annotations

from controller.runtime.core import ControllerCore
from controller.sim.world import OracleTrackerSource, SimDriver, SimWorld

__all__ = ["CAMERAS", "sim_core", "sim_sources", "sim_stack"]

CAMERAS = ("synthetic", "render", "unet")


def sim_core(w: SimWorld, mode: str = "adaptive") -> ControllerCore:
    """The controller core on ``w``'s nominal platform, with ``w``'s truth for sim-only metrics."""
    return ControllerCore(w.platform, w.q0, w.a_true, mode=mode, workspace=w.workspace, prior=w.prior, view=w.view)


def sim_sources(w: SimWorld, driver: SimDriver, camera: str = "synthetic", fault_file=None):
    """``(tracker, camera source)`` for ``camera`` (one of :data:`CAMERAS`); ``fault_file``: the oracle
    tracker's fault injection (:class:`~controller.sim.world.OracleTrackerSource`)."""
    if camera not in CAMERAS:
        raise ValueError(f"camera must be one of {CAMERAS}, got {camera!r}")
    if camera == "synthetic":
        from controller.sim.synthetic import SyntheticCamera

        return OracleTrackerSource(driver, fault_file=fault_file), SyntheticCamera()
    from controller.sim.vision import VisionProcess

    rig = w.setup.rig  # its [camera] tracker_weights, as in the hardware mode (None: the shipped weights)
    vision = VisionProcess(driver, w.platform, w.a_true, tracker=camera == "unet",
                           weights=rig.camera.tracker_weights if rig is not None else None,
                           focus_m=w.view.focus_distance)  # the rig camera's focus: its frames are sharp there
    return (vision.tracker() if camera == "unet" else OracleTrackerSource(driver, fault_file=fault_file)), vision


def sim_stack(w: SimWorld, dt: float, camera: str = "synthetic", fault_file=None):
    """``(core, driver, tracker, camera source)`` of the simulated rig, loop period ``dt`` [s]."""
    core, driver = sim_core(w), SimDriver(w, dt)
    tracker, source = sim_sources(w, driver, camera, fault_file)
    return core, driver, tracker, source
