"""``fovcam calibrate``: camera calibration.

- ``fovcam calibrate intrinsics --images DIR|VIDEO --board COLSxROWS --square METRES [--out FILE]``:
  chessboard intrinsics (``controller.calibration``), the report on stdout, the ROS camera_info YAML
  to ``--out`` (without ``--out`` the YAML goes to stdout and the report to stderr); with
  ``--charuco --marker METRES [--dictionary DICT]`` a ChArUco board (``controller.calibration.charuco``).
- ``fovcam calibrate check FILE``: read a camera_info YAML and print its intrinsics.
- ``fovcam calibrate handeye --poses CSV | --run ID ...``: the camera → flange transform from board
  images at robot poses (:mod:`controller.cli.calibrate_handeye`).
- ``fovcam calibrate render --camera FILE --board COLSxROWS --square METRES --out DIR``: chessboard views
  rendered through a known camera (``controller.calibration.sim_board``), optionally that camera with
  a focal error and a k1 (``--focal-error``, ``--k1``, as ``fovcam experiment --true-focal-error``,
  ``--true-k1``), for calibration in simulation; ``--truth FILE`` writes that camera's camera_info.

Bad input: one line on stderr naming the option, file or limit, exit 2, nothing written.
"""

from __future__ import annotations

import sys


def add_parser(subparsers) -> None:
    from controller.calibration.charuco import DEFAULT_DICTIONARY
    from controller.calibration.detect import DEFAULT_MAX_EDGE_WIDTH_PX, DEFAULT_MIN_MOVE
    from controller.cli.calibrate_handeye import add_handeye_parser

    p = subparsers.add_parser("calibrate", help="camera calibration: intrinsics from a chessboard or ChArUco board, "
                                                 "hand-eye, check a file")
    sub = p.add_subparsers(dest="calibrate_command", metavar="ACTION", required=True)
    i = sub.add_parser("intrinsics", help="calibrate intrinsics + plumb-bob distortion from chessboard views; "
                                          "write ROS camera_info YAML")
    i.add_argument("--images", required=True, metavar="DIR|VIDEO",
                   help="a folder of images (sorted by name) or a video file")
    i.add_argument("--board", required=True, metavar="COLSxROWS",
                   help="inner corners per row x per column, e.g. 9x6 (with --charuco: squares, e.g. 8x6)")
    i.add_argument("--square", required=True, type=float, metavar="METRES", help="square side [m], > 0")
    i.add_argument("--charuco", action="store_true", help="a ChArUco board (cv2.aruco.CharucoDetector)")
    i.add_argument("--marker", type=float, metavar="METRES",
                   help="with --charuco: the ArUco marker's side [m], > 0 and < --square")
    i.add_argument("--dictionary", default=DEFAULT_DICTIONARY,
                   help=f"with --charuco: the OpenCV ArUco dictionary (default {DEFAULT_DICTIONARY})")
    i.add_argument("--legacy-pattern", action="store_true",
                   help="with --charuco: the pre-4.6 OpenCV layout of boards with an even row count (calib.io's)")
    i.add_argument("--out", metavar="FILE", help="camera_info YAML to write (default: YAML to stdout, report to "
                                                 "stderr)")
    i.add_argument("--camera-name", default="camera", help="the file's camera_name (default: camera)")
    i.add_argument("--radial", type=int, default=3, choices=(1, 2, 3),
                   help="radial coefficients estimated: 3 = k1 k2 k3 (default), 2 = k3 held at 0 (ROS "
                   "camera_calibration's default), 1 = k1 only (a narrow field)")
    i.add_argument("--zero-tangent", action="store_true", help="hold p1 = p2 = 0")
    i.add_argument("--fix-principal-point", action="store_true", help="keep cx, cy at the image centre")
    i.add_argument("--step", type=int, default=1, help="use every STEP-th video frame (default 1)")
    i.add_argument("--max-edge-width", type=float, default=DEFAULT_MAX_EDGE_WIDTH_PX, metavar="PX",
                   help=f"reject a board whose mean edge width exceeds PX as blurred (default "
                        f"{DEFAULT_MAX_EDGE_WIDTH_PX:g})")
    i.add_argument("--min-move", type=float, default=DEFAULT_MIN_MOVE, metavar="FRACTION",
                   help="reject a view whose corners moved less than FRACTION of the image diagonal from a kept "
                        f"view as a duplicate (default {DEFAULT_MIN_MOVE:g})")
    i.set_defaults(func=intrinsics_main)
    r = sub.add_parser("render", help="render chessboard views through a known camera (calibration in simulation)")
    r.add_argument("--camera", required=True, metavar="FILE", help="the camera's camera_info YAML (plumb_bob)")
    r.add_argument("--focal-error", type=float, default=0.0, metavar="F",
                   help="render with fx, fy x (1 + F) (default 0), in (-0.5, 0.5)")
    r.add_argument("--k1", type=float, default=None, metavar="K1",
                   help="render with the lens replaced by plumb-bob k1 alone, in [-1, 1] (default: the file's lens)")
    r.add_argument("--board", required=True, metavar="COLSxROWS", help="inner corners, e.g. 9x6")
    r.add_argument("--square", required=True, type=float, metavar="METRES", help="square side [m], > 0")
    r.add_argument("--out", required=True, metavar="DIR", help="a new (or empty) folder for view00.png ...")
    r.add_argument("--tilt-deg", type=float, default=30.0, help="board tilts ± this [deg] (default 30), in (0, 80]")
    r.add_argument("--supersample", type=int, default=4, help="samples per pixel and axis (default 4), 1..8")
    r.add_argument("--truth", metavar="FILE", help="also write the rendering camera's camera_info YAML")
    r.set_defaults(func=render_main)
    add_handeye_parser(sub)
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
    if not args.charuco and (args.marker is not None or args.legacy_pattern):
        raise CalibrationError("--marker, --legacy-pattern: only with --charuco")


def intrinsics_main(args) -> int:
    from controller.calibration import CalibrationError, parse_board
    from controller.calibration.charuco import parse_charuco, select_charuco_views
    from controller.calibration.coverage import coverage
    from controller.calibration.detect import select_views
    from controller.calibration.frames import read_frames
    from controller.calibration.intrinsics import calibrate_intrinsics, calibration_flags
    from controller.calibration.report import intrinsics_report
    from controller.rig.camera_info import CameraInfoError, dump_camera_info, write_camera_info

    try:
        if args.charuco:
            board = parse_charuco(args.board, args.square, args.marker, args.dictionary, args.legacy_pattern)
        else:
            board = parse_board(args.board, args.square)
        _options(args)
        frames = read_frames(args.images, args.step)
        if args.charuco:
            views, rejected = select_charuco_views(frames, board, args.min_move)
        else:
            views, rejected = select_views(frames, board, args.max_edge_width, args.min_move)
        if not views:
            reasons = sorted({r.reason.split(" (")[0] for r in rejected})
            kind = f"ChArUco {board.dictionary}" if args.charuco else ""
            raise CalibrationError(f"--images: no usable {board.cols}x{board.rows} {kind + ' ' if kind else ''}board "
                                   f"in {len(frames)} frame(s) of {args.images} ({', '.join(reasons)})")
        h, w = frames[0][1].shape[:2]
        flags = calibration_flags(args.radial, args.zero_tangent, args.fix_principal_point)
        cal = calibrate_intrinsics(views, None if args.charuco else board, (w, h), flags)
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


def _render_camera(args):
    from controller.calibration import CalibrationError
    from controller.kinematics.camera import perturbed
    from controller.rig.camera_info import intrinsics_from_camera_info, load_camera_info

    if not -0.5 < args.focal_error < 0.5:
        raise CalibrationError(f"--focal-error: must be in (-0.5, 0.5), got {args.focal_error!r}")
    if args.k1 is not None and not -1 <= args.k1 <= 1:
        raise CalibrationError(f"--k1: must be in [-1, 1], got {args.k1!r}")
    if not 0 < args.tilt_deg <= 80:
        raise CalibrationError(f"--tilt-deg: must be in (0, 80], got {args.tilt_deg!r}")
    if not 1 <= args.supersample <= 8:
        raise CalibrationError(f"--supersample: must be in 1..8, got {args.supersample}")
    info = load_camera_info(args.camera)
    return info.camera_name, perturbed(intrinsics_from_camera_info(info, info.width, info.height),
                                       args.focal_error, args.k1)


def render_main(args) -> int:
    from pathlib import Path

    import cv2

    from controller.calibration import CalibrationError, parse_board
    from controller.calibration.sim_board import calibration_poses, render_board_views
    from controller.rig.camera_info import CameraInfoError, camera_info_from_intrinsics, write_camera_info

    out = Path(args.out)
    try:
        board = parse_board(args.board, args.square)
        name, K = _render_camera(args)
        if out.exists() and (not out.is_dir() or any(out.iterdir())):
            raise CalibrationError(f"--out: {out} exists and is not an empty folder")
        size = (K.width, K.height)
        poses = calibration_poses(board, K.matrix, size, tilt_deg=args.tilt_deg)
        images = render_board_views(board, K.matrix, K.distortion, size, poses, args.supersample)
        try:
            out.mkdir(parents=True, exist_ok=True)
        except OSError as e:
            raise CalibrationError(f"--out: {out}: cannot create ({e.strerror or type(e).__name__})") from None
        for i, img in enumerate(images):
            cv2.imwrite(str(out / f"view{i:02d}.png"), img)
        if args.truth:
            write_camera_info(camera_info_from_intrinsics(K, name), args.truth)
    except (CalibrationError, CameraInfoError) as e:
        print(str(e), file=sys.stderr)
        return 2
    d = ", ".join(f"{x:.6g}" for x in K.distortion)
    print(f"rendered {len(images)} views of a {board.cols}x{board.rows} board ({board.square_m:g} m squares) "
          f"through fx {K.fx:.6g}, fy {K.fy:.6g}, cx {K.cx:.6g}, cy {K.cy:.6g} px, plumb_bob [{d}] into {out}"
          + (f"; camera in {args.truth}" if args.truth else ""))
    return 0
