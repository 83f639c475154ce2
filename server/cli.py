"""``fovcam server``: run the console (FastAPI + uvicorn, one worker, viser inside)."""

from __future__ import annotations

import logging
import os
import sys
from pathlib import Path


def add_parser(subparsers) -> None:
    p = subparsers.add_parser("server", help="run the operator console (HTTP + 3D view) on the Zenoh bus")
    p.add_argument("--system", default="sim", help="system name in fovcam/<system>/... (default sim)")
    p.add_argument("--zenoh-config", default=None, help="Zenoh JSON5 config file (client of a router)")
    p.add_argument(
        "--endpoint",
        default=None,
        help="controller endpoint (default $FOVCAM_ZENOH_ENDPOINT or tcp/127.0.0.1:7447)",
    )
    p.add_argument("--host", default="127.0.0.1", help="HTTP bind address (default 127.0.0.1)")
    p.add_argument("--port", type=int, default=8000, help="HTTP port (default 8000)")
    p.add_argument("--no-viser", action="store_true", help="no 3D view")
    p.add_argument("--labels-dir", default=None, metavar="DIR",
                   help="the Label page's frame folders: its sub-folders (default <runs dir>/frames)")
    p.add_argument("--rig", metavar="FILE", default=None,
                   help="the controller's rig file: the camera overlays are drawn with its [camera] (K, lens, real "
                        "FoV, θ_safe, focus band), uploads are checked against its [workspace] and the 3D view draws "
                        "its stage (default the paper's)")
    p.add_argument("--calibration-out", metavar="FILE", default=None,
                   help="camera_info YAML the Calibrate page's Save writes (default: none, download only)")
    p.add_argument("-v", "--verbose", action="store_true")
    p.set_defaults(func=main)


def main(args) -> int:
    logging.basicConfig(
        level=logging.DEBUG if args.verbose else logging.INFO,
        format="%(asctime)s %(levelname)s %(name)s: %(message)s",
        stream=sys.stderr,
    )
    import uvicorn

    from server import serve
    from server.main import create_app
    from server.settings import Settings

    if args.rig:  # a rig the overlays cannot use is refused before anything starts
        from controller.rig.tables import RigFileError
        from server.config import console_camera, console_work_area

        try:
            console_camera(args.rig)
            console_work_area(args.rig)
        except RigFileError as e:
            print(f"fovcam server: --rig: {e}", file=sys.stderr)
            return 2
    kw = {"zenoh_endpoint": args.endpoint} if args.endpoint else {}
    settings = Settings(
        host=args.host,
        port=args.port,
        system=args.system,
        zenoh_config=args.zenoh_config,
        enable_viser=not args.no_viser,
        labels_dir=Path(args.labels_dir) if args.labels_dir else None,
        calibration_out=Path(args.calibration_out) if args.calibration_out else None,
        rig=Path(args.rig) if args.rig else None,
        **kw,
    )
    if not settings.auth_configured():
        logging.getLogger(__name__).warning(
            "no tokens configured (FOVCAM_OPERATOR_TOKEN / FOVCAM_VIEWER_TOKEN / "
            "FOVCAM_TOKENS_FILE): every request will be refused"
        )
    server = uvicorn.Server(serve.config(create_app(settings), settings))
    try:
        server.run()
    except KeyboardInterrupt:  # uvicorn re-raises the Ctrl-C / SIGINT it shut down on
        pass
    # The lifespan has closed the bus session, the 3D view and every socket: skip the interpreter's
    # teardown (~0.5 s of module finalisation), so a stop signal ends the console in ~0.3 s.
    logging.shutdown()
    sys.stdout.flush()
    sys.stderr.flush()
    os._exit(0 if server.started else 3)
