"""``fovcam calibrate handeye``: the camera → flange transform from board views at several robot poses.

- ``--poses CSV``: board images and the flange pose of each (``controller.calibration.poses``);
- ``--run ID|FILE``: a recorded run (``fovcam runs``, the console's Record button): each camera frame of
  a still robot with the flange pose of the nearest joint state through the camera branch's nominal
  chain (``controller.calibration.run_views``; the chain of ``--rig``, else of ``--write-rig``, else
  the paper's platform).

Then ``cv2.calibrateHandEye`` by Tsai, Park and Daniilidis side by side
(``controller.calibration.handeye``), the rig file's camera ``effector`` line of ``--method``, and with
``--write-rig FILE`` that line written into the rig file (``controller.calibration.rig_effector``).
Bad input: one line on stderr naming the option, file or limit, exit 2, nothing written.
"""

from __future__ import annotations

import sys
from pathlib import Path


def add_handeye_parser(sub) -> None:
    from controller.calibration.run_views import DEFAULT_MAX_DT_S, DEFAULT_MAX_SPEED

    h = sub.add_parser("handeye", help="camera -> flange transform from board views at robot poses "
                                       "(cv2.calibrateHandEye: Tsai, Park, Daniilidis); print or write the rig's effector")
    src = h.add_mutually_exclusive_group(required=True)
    src.add_argument("--poses", metavar="CSV",
                     help="image,x_m,y_m,z_m,qw,qx,qy,qz per row: each image and the flange pose in the base frame")
    src.add_argument("--run", metavar="ID|FILE", help="a recorded run (its id in --runs-dir, or an .mcap file)")
    h.add_argument("--runs-dir", metavar="DIR", help="where --run ids are (default $FOVCAM_RUNS_DIR or ./runs)")
    h.add_argument("--intrinsics", metavar="FILE",
                   help="the camera's camera_info YAML (plumb_bob); default the rig's [camera] intrinsics")
    h.add_argument("--board", required=True, metavar="COLSxROWS", help="inner corners, e.g. 9x6")
    h.add_argument("--square", required=True, type=float, metavar="METRES", help="square side [m], > 0")
    h.add_argument("--method", choices=("Tsai", "Park", "Daniilidis"), default="Park",
                   help="the solution written as the rig's effector (default Park)")
    h.add_argument("--rig", metavar="FILE", help="with --run: the rig whose camera branch gives the flange poses "
                                                 "(default --write-rig's file, else the paper's platform)")
    h.add_argument("--write-rig", metavar="FILE",
                   help="write the result as [branches.camera] effector of this rig file (atomically, the rest kept)")
    h.add_argument("--max-dt", type=float, default=DEFAULT_MAX_DT_S, metavar="S",
                   help=f"with --run: largest frame to joint-state time gap [s] (default {DEFAULT_MAX_DT_S:g})")
    h.add_argument("--max-joint-speed", type=float, default=DEFAULT_MAX_SPEED, metavar="SPEED",
                   help=f"with --run: a frame with a camera joint faster than this [rad/s | m/s] is left out "
                        f"(default {DEFAULT_MAX_SPEED:g})")
    h.set_defaults(func=handeye_main)


def _run_path(args) -> Path:
    from controller.calibration import CalibrationError
    from controller.runtime.recording import runs_dir

    p = Path(args.run)
    if p.suffix == ".mcap" or p.is_file():
        if not p.is_file():
            raise CalibrationError(f"--run: {p}: no such file")
        return p
    d = Path(args.runs_dir) if args.runs_dir else runs_dir()
    f = d / f"{args.run}.mcap"
    if "/" in args.run or not f.is_file():
        raise CalibrationError(f"--run: no run {args.run!r} in {d} (fovcam runs list)")
    return f


def _read_run(path: Path):
    """``(images [(t, JPEG)], joint states [(t, q, q̇)])`` of the run at ``path``."""
    from controller.calibration import CalibrationError
    from controller.runtime.recording import read_run

    try:
        run = read_run(path, topics={"/joint_states", "/camera/compressed"})
    except OSError as e:
        raise CalibrationError(f"--run: {path}: cannot read ({e.strerror or type(e).__name__})") from None
    if not run.channels and run.error:
        raise CalibrationError(f"--run: {path}: not an MCAP run ({run.error})")

    def stamp(m: dict) -> float:
        return m["timestamp"]["sec"] + m["timestamp"]["nsec"] * 1e-9

    images = [(stamp(m), m["data"]) for topic, _, m in run.messages if topic == "/camera/compressed"]
    states = [(stamp(m), [j["position"] for j in m["joints"]], [j["velocity"] for j in m["joints"]])
              for topic, _, m in run.messages if topic == "/joint_states"]
    return images, states


def _rig(args):
    from controller.calibration import CalibrationError
    from controller.rig.rig_file import RigFileError, load_rig

    path = args.rig or args.write_rig
    if path is None:
        return None
    try:
        return load_rig(path)
    except RigFileError as e:
        raise CalibrationError(f"--{'rig' if args.rig else 'write-rig'}: {e}") from None


def _camera(args, rig):
    from controller.calibration import CalibrationError
    from controller.rig.camera_info import intrinsics_from_camera_info, load_camera_info

    if args.intrinsics:
        info = load_camera_info(args.intrinsics)
    elif rig is not None:
        info = rig.camera.info
    else:
        raise CalibrationError("--intrinsics: required without --rig or --write-rig (the camera's camera_info)")
    intrinsics_from_camera_info(info, info.width, info.height)  # plumb_bob, no skew
    return info


def _observations(args, rig, info, board):
    """``(views, flange poses, names without a board, other rejections)`` of --poses or --run."""
    import cv2

    from controller.calibration import CalibrationError
    from controller.calibration.detect import View, detect_chessboard, edge_width

    if args.poses:
        from controller.calibration.poses import read_poses

        items = []
        for image, R, t in read_poses(args.poses):
            gray = cv2.imread(str(image), cv2.IMREAD_GRAYSCALE)
            if gray is None:
                raise CalibrationError(f"--poses: {image}: cannot read as an image")
            items.append((image.name, gray, (R, t)))
        other, option = [], "--poses"
    else:
        from controller.calibration.run_views import run_frames
        from controller.kinematics.platform import make_platform
        from controller.rig.build import make_platform_from_rig

        if not args.max_dt > 0 or not args.max_joint_speed >= 0:
            raise CalibrationError("--max-dt: must be > 0 s and --max-joint-speed >= 0")
        branch = (make_platform_from_rig(rig) if rig is not None else make_platform()).r2
        path = _run_path(args)
        images, states = _read_run(path)
        try:
            frames, other = run_frames(images, states, branch, args.max_dt, args.max_joint_speed)
        except CalibrationError as e:
            raise CalibrationError(str(e).replace("--run: ", f"--run: {path}: ", 1)) from None
        items, option = [(f.name, f.gray, f.flange) for f in frames], "--run"
    views, flange, no_board = [], [], []
    for name, gray, pose in items:
        if gray.shape[:2] != (info.height, info.width):
            raise CalibrationError(f"{option}: {name} is {gray.shape[1]}x{gray.shape[0]} px, the camera_info "
                                   f"{info.path} is for {info.width}x{info.height}")
        corners = detect_chessboard(gray, board)
        if corners is None:
            no_board.append(name)
            continue
        views.append(View(name, corners, edge_width(gray, board, corners)))
        flange.append(pose)
    return views, flange, no_board, other


def handeye_main(args) -> int:
    import numpy as np

    from controller.calibration import CalibrationError, parse_board
    from controller.calibration.handeye import board_in_camera, board_spread, calibrate_hand_eye, rig_effector
    from controller.calibration.rig_effector import effector_line, write_camera_effector
    from controller.kinematics.chain import pose_from_xyz_rpy
    from controller.rig.camera_info import CameraInfoError

    try:
        board = parse_board(args.board, args.square)
        rig = _rig(args)
        info = _camera(args, rig)
        views, flange, no_board, other = _observations(args, rig, info, board)
        board_cam = board_in_camera(views, board, info.K, info.D)
        results = calibrate_hand_eye(flange, board_cam)
        spreads = {n: board_spread(flange, board_cam, X) for n, X in results.items()}
        trans, euler = rig_effector(results[args.method])
        source = args.poses or args.run
        if args.write_rig:
            pose = pose_from_xyz_rpy(np.concatenate([trans, np.deg2rad(euler)]))
            write_camera_effector(args.write_rig, pose, f"fovcam calibrate handeye ({args.method}) from {source}")
    except (CalibrationError, CameraInfoError) as e:
        print(str(e), file=sys.stderr)
        return 2
    print(f"views: {len(views)} used" + (f", {len(no_board)} without a board: {', '.join(no_board)}" if no_board else "")
          + (f", {len(other)} left out" if other else ""))
    for r in other:
        print(f"  left out {r.name}: {r.reason}")
    print(f"{'method':<11} {'x mm':>9} {'y mm':>9} {'z mm':>9} {'rx°':>9} {'ry°':>9} {'rz°':>9}   board spread")
    for name, X in results.items():
        t_m, e_deg = rig_effector(X)
        d, a = spreads[name]
        print(f"{name:<11} " + " ".join(f"{1e3 * v:9.3f}" for v in t_m) + " " + " ".join(f"{v:9.3f}" for v in e_deg)
              + f"   {1e3 * d:.3f} mm, {np.rad2deg(a):.3f}°")
    print("(camera optical frame, -k = optical axis, in the flange frame; rotation t · r_x r_y r_z as rig files)")
    print(f"# [branches.camera] of the rig file, from fovcam calibrate handeye ({args.method}):")
    print(effector_line(trans, euler))
    if args.write_rig:
        print(f"wrote [branches.camera] effector of {args.write_rig}")
    return 0
