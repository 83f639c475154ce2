"""``fovcam rig check FILE``: read a rig TOML file, build its platform; exit 0 with a summary, 2 with the error.

The error is the one line of :class:`~controller.rig.RigFileError` (file, key path, problem), on
stderr, without a traceback.
"""

from __future__ import annotations

import sys


def add_parser(subparsers) -> None:
    p = subparsers.add_parser("rig", help="rig files (rigs/<name>.toml): check one")
    sub = p.add_subparsers(dest="rig_command", metavar="ACTION", required=True)
    check = sub.add_parser("check", help="read and check a rig file; exit 0 (good) or 2 (one line why not)")
    check.add_argument("file", help="the rig TOML file")
    check.set_defaults(func=check_main)


def run_view(path):
    """The Foxglove view (:class:`~controller.foxglove.view.RunView`) of the rig file ``path``: its camera's
    intrinsics and view limits, its stage. Only ``[camera]`` and ``[stage]`` are read (light readers, no
    kinematics); :class:`~controller.rig.tables.RigFileError` (one line) on a bad key."""
    from controller.foxglove.view import RunView
    from controller.rig.camera_view import read_camera_view
    from controller.rig.work_area import read_work_area

    (K, limits), (stage, _) = read_camera_view(path), read_work_area(path)
    return RunView(K=K, limits=limits, stage=(stage.radius_m, stage.top_z_m))


def summary(rig, platform) -> list[str]:
    """A few lines describing a checked rig."""
    lines = [f"rig {rig.name!r} ({rig.path}): ok"]
    for spec, branch in zip(rig.branches, platform.branches, strict=True):
        joints = "".join("RP"[t] for t in branch.chain.joint_types)
        prefix = " + ".join(j.name for j in spec.prefix)
        lines.append(f"  {spec.name} ({spec.key}): {branch.chain.n} joints {joints} = "
                     f"{prefix + ' + ' if prefix else ''}{spec.robot.name}; {len(branch.points)} collision points")
    c = rig.camera
    lines.append(f"  camera: {c.info.camera_name} {c.info.width}x{c.info.height} px, fx {c.info.fx:.6g} px, "
                 f"real FoV {c.fov_width_px}x{c.fov_height_px} px, focus {c.view.focus_distance:g} ± "
                 f"{c.view.focus_band:g} m, θ_safe {c.view.theta_safe_deg:g}°; source {c.source_kind}")
    lines.append(f"  stage: radius {rig.stage.radius_m:g} m, top z {rig.stage.top_z_m:g} m; driver {rig.driver_kind}")
    return lines


def check_main(args) -> int:
    from controller.rig import RigFileError, load_rig, make_platform_from_rig

    try:
        rig = load_rig(args.file)
        platform = make_platform_from_rig(rig)
    except RigFileError as e:
        print(str(e), file=sys.stderr)
        return 2
    print("\n".join(summary(rig, platform)))
    return 0
