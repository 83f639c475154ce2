"""``fovcam up``: simulator + controller + console on loopback, the main job.

Starts ``fovcam controller --sim`` (Zenoh peer listening on a Unix socket in a private runtime
directory, or ``$FOVCAM_ZENOH_ENDPOINT``, with this session's bus passwords, see
:mod:`controller.bus.auth`) and ``fovcam server`` (peer connecting to it) as two child processes,
so the 250 Hz loop never shares a GIL with the web server. Prints
``Console: http://127.0.0.1:<port>/?token=<TOKEN>`` with a one-time operator token (or
``$FOVCAM_OPERATOR_TOKEN``) once the console answers, and stops both on Ctrl-C / SIGTERM.
"""

from __future__ import annotations

import os
import secrets
import signal
import subprocess
import sys
import threading
import time
import urllib.request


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
        "--camera", choices=("synthetic", "render", "unet"), default="synthetic",
        help="sim camera: synthetic pattern + oracle tracker (default), rendered microscope view, "
        "or rendered view tracked by the U-Net (needs a spare core)",
    )
    p.add_argument(
        "--priority",
        choices=("rt", "nice", "none"),
        default="rt",
        help="controller CPU priority: rt = SCHED_FIFO 10 where permitted, else nice -10 (default rt)",
    )
    p.set_defaults(func=main)


def _wait_http(url: str, proc: subprocess.Popen, timeout_s: float) -> bool:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline and proc.poll() is None:
        try:
            with urllib.request.urlopen(url, timeout=1.0) as r:
                if r.status == 200:
                    return True
        except OSError:
            time.sleep(0.2)
    return False


def _stop(proc: subprocess.Popen, name: str, timeout_s: float = 10.0) -> None:
    if proc.poll() is None:
        proc.send_signal(signal.SIGINT)
        try:
            proc.wait(timeout_s)
        except subprocess.TimeoutExpired:
            print(f"{name} did not stop in {timeout_s} s: killing", file=sys.stderr)
            proc.kill()
            proc.wait()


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

    # fresh bus passwords per role (0600 file, 0700 dir, removed at exit); a Unix socket in that dir
    # unless $FOVCAM_ZENOH_ENDPOINT asks for TCP (then authenticated all the same)
    bus = session_secrets(args.system, os.environ.get("FOVCAM_ZENOH_ENDPOINT"))
    endpoint = bus.endpoint
    token = os.environ.get("FOVCAM_OPERATOR_TOKEN") or secrets.token_urlsafe(24)
    env = dict(os.environ, **bus.env(), FOVCAM_ZENOH_ENDPOINT=endpoint, FOVCAM_OPERATOR_TOKEN=token)
    py = [sys.executable, "-m", "controller.cli"]
    stop = threading.Event()
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda *_: stop.set())
    # own process groups: a terminal Ctrl-C reaches us once, and we stop the children in order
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
        ],
        env=env,
        start_new_session=True,
        preexec_fn=lambda: controller_priority(args.priority),
    )
    srv = None
    try:
        time.sleep(0.5)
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
            ],
            env=env,
            start_new_session=True,
        )
        if not _wait_http(f"http://127.0.0.1:{args.port}/api/v1/health", srv, 60.0):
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
        if srv is not None:
            _stop(srv, "server")
        _stop(ctrl, "controller")
        print("fovcam up: stopped", file=sys.stderr, flush=True)
