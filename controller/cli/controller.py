"""``fovcam controller``: run the control loop as a process on the Zenoh bus.

``--sim`` runs the controller core on the simulated rig (:mod:`controller.cli.stack`), the paper's
platform or ``--rig FILE`` (env ``FOVCAM_RIG``; a bad file exits 2 with one line). Without
``--sim`` it is the hardware mode (:mod:`controller.cli.hardware`): ``--rig FILE`` with
``[driver] kind = "ros2"``, the robots behind zenoh-bridge-ros2dds on the controller's own session
(role ``robot``); a failed start-up check exits 2 with one line.
"""

from __future__ import annotations

import logging
import os
import signal
import sys
import threading

log = logging.getLogger(__name__)


def add_parser(subparsers) -> None:
    from controller.settings import add_arguments, settings_epilog

    p = subparsers.add_parser("controller", help="run the controller process (loop + Zenoh bus)",
                              description="Run the controller process. Each setting: its flag, else its "
                                          "environment variable, else its default.", epilog=settings_epilog())
    add_arguments(p)
    p.add_argument("--duration", type=float, default=None, help="stop after S seconds (default: run until signal)")
    p.add_argument("--load-circle", action="store_true",
                   help="load the experiment's circle at start-up (the rig's [workspace] circle; without one the paper's)")
    p.add_argument("-v", "--verbose", action="store_true")
    p.set_defaults(func=main)


def build(settings):
    """Construct (core, driver, tracker, camera) of the simulation for ``settings``
    (:class:`~controller.settings.ControllerSettings`); the hardware mode's is :func:`_hardware`."""
    from controller.cli.stack import sim_stack
    from controller.sim.world import SimWorld

    w = SimWorld(settings.sim_seed, settings.sim_mismatch, rig=settings.rig)
    return sim_stack(w, 1.0 / settings.rate_hz, settings.camera, fault_file=settings.tracker_fault_file)


def _hardware(s, open_session):
    """``(session, stack)`` of the hardware mode, or exit status 2 after one line on stderr."""
    from controller.cli.hardware import HardwareModeError, hardware_stack, robot_keys
    from controller.hardware.startup import StartupError
    from controller.rig import RigFileError, load_rig

    try:
        rig = load_rig(s.rig) if s.rig is not None else None
        keys = robot_keys(rig)
    except (HardwareModeError, RigFileError) as e:
        print(f"fovcam controller: {e}", file=sys.stderr)
        return 2
    session = open_session(listen=True, endpoint=s.endpoint, config_file=s.zenoh_config, role="controller",
                           system=s.system, robot_keys=keys)
    try:
        return session, hardware_stack(rig, session)
    except (HardwareModeError, StartupError) as e:
        session.close()
        print(f"fovcam controller: start-up check: {e}", file=sys.stderr)
        return 2
    except BaseException:
        session.close()
        raise


def main(args) -> int:
    logging.basicConfig(level=logging.DEBUG if args.verbose else logging.INFO,
                        format="%(asctime)s %(levelname)s %(name)s: %(message)s", stream=sys.stderr)
    sys.setswitchinterval(0.0005)  # the loop thread must get the GIL back quickly after a sleep
    from controller.settings import SettingsError, resolve

    try:
        s = resolve(args, os.environ)
    except SettingsError as e:
        print(f"fovcam controller: {e}", file=sys.stderr)
        return 2
    from controller.bus.session import open_session
    from controller.runtime.loop import ControlLoop

    if s.sim:
        core, driver, tracker, camera = build(s)
        session = open_session(listen=True, endpoint=s.endpoint, config_file=s.zenoh_config, role="controller",
                               system=s.system)
    else:
        got = _hardware(s, open_session)
        if isinstance(got, int):
            return got
        session, (core, driver, tracker, camera) = got
    loop = ControlLoop(core, driver, tracker=tracker, camera=camera, rate_hz=s.rate_hz, system=s.system,
                       record=None if s.record == "off" else s.record, runs_dir=s.runs_dir,
                       rt_priority=s.rt_priority)
    from controller.bus.messages import Setup

    if s.sim:
        loop.setup = Setup(driver="sim", camera="render" if s.camera == "unet" else s.camera,
                           tracker="unet" if s.camera == "unet" else "oracle", rate_hz=s.rate_hz,
                           rig=s.rig.stem if s.rig is not None else "paper")
    else:
        loop.setup = Setup(driver="ros2", camera=getattr(camera, "kind", "none"),
                           tracker="none" if camera is None else "unet", rate_hz=s.rate_hz, rig=s.rig.stem)
    stop = threading.Event()
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda *_: stop.set())
    try:
        loop.attach_bus(session)
        if args.load_circle:
            from controller.control.trajectory import rig_circle
            from controller.rig.work_area import read_work_area

            ws = None if s.rig is None else read_work_area(s.rig)[1]
            loop.handle_command("load_trajectory", rig_circle(ws).to_payload())
        log.info("controller up: system %s, %g Hz, keys %s/*", s.system, s.rate_hz, loop.keys.base)
        stats = loop.run(args.duration, stop)
        log.info("controller stopped: %s", stats)
    finally:
        loop.close()
        if camera is not None and hasattr(camera, "close"):
            camera.close()
        session.close()
    return 0
