"""``fovcam up``: simulator + controller + console on loopback, the main job.

Starts ``fovcam controller --sim`` (Zenoh peer listening on a Unix socket in a private runtime
directory, or ``$FOVCAM_ZENOH_ENDPOINT``, with this session's bus passwords, see
:mod:`controller.bus.auth`) and ``fovcam server`` (peer connecting to it) as two child processes,
so the 250 Hz loop never shares a GIL with the web server. Prints
``Console: http://127.0.0.1:<port>/?token=<TOKEN>`` with a one-time operator token (or
``$FOVCAM_OPERATOR_TOKEN``) once the console answers.

Stops both children on any exit: Ctrl-C, SIGTERM and SIGHUP (the terminal closed) stop each
child's whole process group (SIGINT, then SIGKILL after :data:`STOP_TIMEOUT_S`), and each child is
started with ``prctl(PR_SET_PDEATHSIG, SIGTERM)`` (Linux) so the kernel stops it when ``fovcam up``
itself dies, even by SIGKILL (the child's own SIGTERM handler then stops the robot and its
children).
"""

from __future__ import annotations

import ctypes
import os
import secrets
import signal
import subprocess
import sys
import threading
import time
import urllib.request

STOP_TIMEOUT_S = 5.0  # graceful stop of a child's process group before SIGKILL
PR_SET_PDEATHSIG = 1
STOP_SIGNALS = (signal.SIGINT, signal.SIGTERM, signal.SIGHUP)
try:  # loaded here, not in the forked child
    _LIBC = ctypes.CDLL(None, use_errno=True) if sys.platform.startswith("linux") else None
except OSError:
    _LIBC = None


def add_parser(subparsers) -> None:
    p = subparsers.add_parser(
        "up", help="run simulator + controller + console on 127.0.0.1 and print the URL"
    )
    p.add_argument("--port", type=int, default=8000, help="console HTTP port (default 8000)")
    p.add_argument("--system", default="sim", help="system name (default sim)")
    p.add_argument(
        "--record", choices=("runs", "session", "off"), default="runs", help="controller recording"
    )
    p.add_argument(
        "--camera", choices=("synthetic", "render", "unet"), default="unet",
        help="sim camera: rendered microscope view tracked by the U-Net in the controller's vision "
        "process (default, the paper's pipeline), rendered view with the oracle tracker, or the "
        "synthetic test pattern with the oracle tracker (light, for tests)",
    )
    p.add_argument(
        "--rig", default=None, metavar="FILE",
        help="rig file of the simulated platform (rigs/*.toml, docs/rig.md; default the paper's, "
        "rigs/paper.toml); checked before anything starts",
    )
    p.add_argument(
        "--priority",
        choices=("rt", "nice", "none"),
        default="rt",
        help="controller CPU priority: rt = SCHED_FIFO 10 where permitted, else nice -10 (default rt)",
    )
    p.set_defaults(func=main)


def _wait_http(url: str, proc: subprocess.Popen, timeout_s: float, stop: threading.Event) -> bool:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline and proc.poll() is None and not stop.is_set():
        try:
            with urllib.request.urlopen(url, timeout=1.0) as r:
                if r.status == 200:
                    return True
        except OSError:
            time.sleep(0.2)
    return False


def _killpg(pgid: int, sig: int) -> None:
    try:
        os.killpg(pgid, sig)
    except (ProcessLookupError, PermissionError):
        pass


def _stop(procs: dict[str, subprocess.Popen], timeout_s: float = STOP_TIMEOUT_S) -> None:
    """SIGINT to every child at once (each stops what it started), wait up to ``timeout_s`` [s] in
    all, then SIGKILL what is left of each child's process group (the child or its stragglers)."""
    for p in procs.values():
        if p.poll() is None:
            p.send_signal(signal.SIGINT)
    deadline = time.monotonic() + timeout_s
    for name, p in procs.items():
        try:
            p.wait(max(0.0, deadline - time.monotonic()))
        except subprocess.TimeoutExpired:
            print(f"{name} did not stop in {timeout_s} s: killing", file=sys.stderr)
        _killpg(p.pid, signal.SIGKILL)  # start_new_session: the group id is the child's pid
        p.wait()


def die_with_parent(parent_pid: int) -> None:
    """Pre-exec of every child: SIGTERM when ``fovcam up``'s thread that started it exits
    (``prctl(PR_SET_PDEATHSIG)``, kept across exec); exit at once if the parent is already gone."""
    if _LIBC is not None:
        _LIBC.prctl(PR_SET_PDEATHSIG, signal.SIGTERM, 0, 0, 0)
    if os.getppid() != parent_pid:
        os._exit(1)


def controller_priority(kind: str = "rt") -> None:
    """Pre-exec of the controller child: ``rt`` = SCHED_FIFO priority 10 (falls back to nice −10),
    ``nice`` = nice −10, ``none`` = inherit. The 250 Hz loop comes before the web server and any
    browser on the same machine; the kernel's RT throttling still leaves others ≥ 5 % of each core.
    """
    if kind == "rt":
        try:
            os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(10))
            return
        except (OSError, AttributeError):
            kind = "nice"
    if kind == "nice":
        try:
            os.nice(-10)
        except OSError:
            pass


def main(args) -> int:
    from controller.bus.auth import session_secrets

    if args.rig:  # the controller would refuse it too, but after the console started: say it first
        # (in a child: the rig loader pulls in the kinematics, which the console never imports)
        r = subprocess.run([sys.executable, "-m", "controller.cli", "rig", "check", args.rig],
                           capture_output=True, text=True, timeout=120)
        if r.returncode != 0:
            print(f"fovcam up: --rig: {(r.stderr.strip().splitlines() or ['invalid rig'])[-1]}", file=sys.stderr)
            return 2

    # fresh bus passwords per role (0600 file, 0700 dir, removed at exit); a Unix socket in that dir
    # unless $FOVCAM_ZENOH_ENDPOINT asks for TCP (then authenticated all the same)
    bus = session_secrets(args.system, os.environ.get("FOVCAM_ZENOH_ENDPOINT"))
    endpoint = bus.endpoint
    token = os.environ.get("FOVCAM_OPERATOR_TOKEN") or secrets.token_urlsafe(24)
    env = dict(os.environ, **bus.env(), FOVCAM_ZENOH_ENDPOINT=endpoint, FOVCAM_OPERATOR_TOKEN=token)
    py = [sys.executable, "-m", "controller.cli"]
    stop = threading.Event()
    for sig in STOP_SIGNALS:
        signal.signal(sig, lambda *_: stop.set())
    me = os.getpid()

    def ctrl_setup() -> None:
        die_with_parent(me)
        controller_priority(args.priority)

    # own process groups: a terminal Ctrl-C reaches us once, and we stop each child's whole group
    ctrl = subprocess.Popen(
        [
            *py,
            "controller",
            "--sim",
            "--system",
            args.system,
            "--endpoint",
            endpoint,
            "--record",
            args.record,
            "--camera",
            args.camera,
            *(["--rig", args.rig] if args.rig else []),
        ],
        env=env,
        start_new_session=True,
        preexec_fn=ctrl_setup,
    )
    procs = {"server": None, "controller": ctrl}
    try:
        if stop.wait(0.5):
            return 0
        srv = subprocess.Popen(
            [
                *py,
                "server",
                "--system",
                args.system,
                "--endpoint",
                endpoint,
                "--host",
                "127.0.0.1",
                "--port",
                str(args.port),
                *(["--rig", args.rig] if args.rig else []),  # the rig's camera, workspace and stage
            ],
            env=env,
            start_new_session=True,
            preexec_fn=lambda: die_with_parent(me),
        )
        procs["server"] = srv
        if not _wait_http(f"http://127.0.0.1:{args.port}/api/v1/health", srv, 60.0, stop):
            if stop.is_set():
                return 0
            print("console did not come up (see its log above)", file=sys.stderr)
            return 1
        print(f"Console: http://127.0.0.1:{args.port}/?token={token}", flush=True)
        while not stop.is_set():
            if ctrl.poll() is not None or srv.poll() is not None:
                print(
                    f"a child exited (controller {ctrl.poll()}, server {srv.poll()}): shutting down",
                    file=sys.stderr,
                )
                return 1
            stop.wait(0.5)
        return 0
    finally:
        _stop({k: p for k, p in procs.items() if p is not None})
        print("fovcam up: stopped", file=sys.stderr, flush=True)
