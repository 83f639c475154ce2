"""``fovcam calibrate``: camera calibration.

- ``fovcam calibrate intrinsics --images DIR|VIDEO --board COLSxROWS --square METRES [--out FILE]``:
  chessboard intrinsics (``controller.calibration``), the report on stdout, the ROS camera_info YAML
  to ``--out`` (without ``--out`` the YAML goes to stdout and the report to stderr).
- ``fovcam calibrate check FILE``: read a camera_info YAML and print its intrinsics.

Bad input: one line on stderr naming the option, file or limit, exit 2, nothing written.
"""

from __future__ import annotations

import sys


def add_parser(subparsers) -> None:
    from controller.calibration.detect import DEFAULT_MAX_EDGE_WIDTH_PX, DEFAULT_MIN_MOVE

    p = subparsers.add_parser("calibrate", help="camera calibration: intrinsics from a chessboard, check a file")
    sub = p.add_subparsers(dest="calibrate_command", metavar="ACTION", required=True)
    i = sub.add_parser("intrinsics", help="calibrate intrinsics + plumb-bob distortion from chessboard views; "
                                          "write ROS camera_info YAML")
    i.add_argument("--images", required=True, metavar="DIR|VIDEO",
                   help="a folder of images (sorted by name) or a video file")
    i.add_argument("--board", required=True, metavar="COLSxROWS", help="inner corners per row x per column, e.g. 9x6")
    i.add_argument("--square", required=True, type=float, metavar="METRES", help="square side [m], > 0")
    i.add_argument("--out", metavar="FILE", help="camera_info YAML to write (default: YAML to stdout, report to "
                                                 "stderr)")
    i.add_argument("--camera-name", default="camera", help="the file's camera_name (default: camera)")
    i.add_argument("--fix-k3", action="store_true", help="hold k3 = 0 (ROS camera_calibration's default)")
    i.add_argument("--step", type=int, default=1, help="use every STEP-th video frame (default 1)")
    i.add_argument("--max-edge-width", type=float, default=DEFAULT_MAX_EDGE_WIDTH_PX, metavar="PX",
                   help=f"reject a board whose mean edge width exceeds PX as blurred (default "
                        f"{DEFAULT_MAX_EDGE_WIDTH_PX:g})")
    i.add_argument("--min-move", type=float, default=DEFAULT_MIN_MOVE, metavar="FRACTION",
                   help="reject a view whose corners moved less than FRACTION of the image diagonal from a kept "
                        f"view as a duplicate (default {DEFAULT_MIN_MOVE:g})")
    i.set_defaults(func=intrinsics_main)
    c = sub.add_parser("check", help="read a camera_info YAML; exit 0 with its intrinsics or 2 with why not")
    c.add_argument("file", help="the camera_info YAML file")
    c.set_defaults(func=check_main)


def _options(args) -> None:
    from controller.calibration import CalibrationError

    if not args.max_edge_width > 0:
        raise CalibrationError(f"--max-edge-width: must be > 0 px, got {args.max_edge_width!r}")
    if not args.min_move >= 0:
        raise CalibrationError(f"--min-move: must be >= 0, got {args.min_move!r}")
    if not args.camera_name.strip():
        raise CalibrationError("--camera-name: must not be empty")


def intrinsics_main(args) -> int:
    from controller.calibration import CalibrationError, parse_board
    from controller.calibration.coverage import coverage
    from controller.calibration.detect import select_views
    from controller.calibration.frames import read_frames
    from controller.calibration.intrinsics import calibrate_intrinsics
    from controller.calibration.report import intrinsics_report
    from controller.rig.camera_info import CameraInfoError, dump_camera_info, write_camera_info

    try:
        board = parse_board(args.board, args.square)
        _options(args)
        frames = read_frames(args.images, args.step)
        views, rejected = select_views(frames, board, args.max_edge_width, args.min_move)
        if not views:
            reasons = sorted({r.reason.split(" (")[0] for r in rejected})
            raise CalibrationError(f"--images: no usable {board.cols}x{board.rows} board in {len(frames)} frame(s) "
                                   f"of {args.images} ({', '.join(reasons)})")
        h, w = frames[0][1].shape[:2]
        cal = calibrate_intrinsics(views, board, (w, h), fix_k3=args.fix_k3)
        info = cal.camera_info(args.camera_name)
        report = intrinsics_report(len(frames), views, rejected, cal, coverage([v.corners for v in views], (w, h)))
        if args.out:
            write_camera_info(info, args.out)
    except (CalibrationError, CameraInfoError) as e:
        print(str(e), file=sys.stderr)
        return 2
    if args.out:
        print("\n".join([*report, f"wrote {args.out}"]))
    else:
        print("\n".join(report), file=sys.stderr)
        sys.stdout.write(dump_camera_info(info))
    return 0


def check_main(args) -> int:
    from controller.rig.camera_info import CameraInfoError, load_camera_info

    try:
        info = load_camera_info(args.file)
    except CameraInfoError as e:
        print(str(e), file=sys.stderr)
        return 2
    d = ", ".join(f"{x:.6g}" for x in info.D)
    print(f"{info.path}: ok: {info.camera_name} {info.width}x{info.height} px, fx {info.fx:.6g}, fy {info.fy:.6g}, "
          f"cx {info.cx:.6g}, cy {info.cy:.6g} px, skew {info.skew:.6g}; {info.distortion_model} [{d}]")
    return 0
