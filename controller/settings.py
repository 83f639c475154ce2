"""Settings of ``fovcam controller``: one typed, frozen object, resolved once at start.

Each setting comes from its command-line flag, else its environment variable, else its default
(:data:`FIELDS` is the table; ``fovcam controller --help`` prints it). :func:`resolve` reads a
parsed ``argparse`` namespace and an environment mapping and returns a :class:`ControllerSettings`;
a bad value raises :class:`SettingsError` with one line naming the flag or variable and what is
allowed. Modules below the CLI take these values as arguments and never read the environment.
"""

from __future__ import annotations

import re
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

__all__ = ["ControllerSettings", "FIELDS", "Field", "SettingsError", "add_arguments", "from_env", "resolve",
           "TRACKER_FAULT_ENV"]

CAMERAS = ("synthetic", "render", "unet")
RECORD_MODES = ("runs", "session", "off")
TRACKER_FAULT_ENV = "FOVCAM_SIM_TRACKER_FAULT_FILE"


class SettingsError(ValueError):
    """A bad setting; ``str(e)`` is one line naming its flag or environment variable."""


@dataclass(frozen=True)
class ControllerSettings:
    """What ``fovcam controller`` runs with.

    Attributes:
        sim: simulated robot and camera; False: the hardware mode (``rig`` with ``[driver] kind = "ros2"``).
        camera: sim camera, one of ``synthetic`` | ``render`` | ``unet``.
        sim_seed: seed of the simulated robots' true parameters (integer ≥ 0).
        sim_mismatch: error profile of the true parameters (``platform.MISMATCH_PROFILES``; with a rig file,
            the scale of its prior).
        tracker_fault_file: fault-injection file of the sim oracle tracker (tests), or None.
        endpoint: Zenoh locator the controller listens on, ``<protocol>/<address>``.
        zenoh_config: Zenoh JSON5 config file (client of a router unless it sets ``mode``), or None.
        system: system name in the keys ``fovcam/<system>/...``.
        rate_hz: control loop rate [Hz], 1 to 2000.
        rt_priority: SCHED_FIFO priority of the loop thread, 0 (off) to 99.
        runs_dir: directory of the MCAP recordings.
        record: ``runs`` (one MCAP per trajectory run) | ``session`` (one for the process) | ``off``.
        rig: the rig file (``rigs/*.toml``, ``docs/rig.md``) of the platform (simulated or hardware), or None for the
            paper's (``make_platform()``, = ``rigs/paper.toml``); checked when the settings resolve.
    """

    sim: bool = False
    camera: str = "synthetic"
    sim_seed: int = 0
    sim_mismatch: str = "typical"
    tracker_fault_file: Path | None = None
    endpoint: str = "tcp/127.0.0.1:7447"
    zenoh_config: Path | None = None
    system: str = "sim"
    rate_hz: float = 250.0
    rt_priority: int = 50
    runs_dir: Path = Path("runs")
    record: str = "runs"
    rig: Path | None = None  # last: keeps the positional order of the fields before it


# ---------------------------------------------------------------------------- parsers: str -> value
# each raises ValueError("<what is allowed>"), which resolve() prefixes with the flag or variable


def _choice(allowed: tuple[str, ...] | Callable[[], tuple[str, ...]]) -> Callable[[str], str]:
    def parse(s: str) -> str:
        options = allowed() if callable(allowed) else allowed
        if s not in options:
            raise ValueError(f"must be one of {', '.join(options)}")
        return s

    return parse


def _int_in(lo: int, hi: int | None = None) -> Callable[[str], int]:
    def parse(s: str) -> int:
        try:
            v = int(s)
        except ValueError:
            v = None
        if v is None or v < lo or (hi is not None and v > hi):
            raise ValueError(f"must be an integer {lo} to {hi}" if hi is not None else f"must be an integer ≥ {lo}")
        return v

    return parse


def _float_in(lo: float, hi: float) -> Callable[[str], float]:
    def parse(s: str) -> float:
        try:
            v = float(s)
        except ValueError:
            v = float("nan")
        if not lo <= v <= hi:  # also refuses nan
            raise ValueError(f"must be a number {lo:g} to {hi:g}")
        return v

    return parse


def _mismatch_profiles() -> tuple[str, ...]:
    from controller.kinematics.platform import MISMATCH_PROFILES

    return tuple(sorted(MISMATCH_PROFILES))


_LOCATOR = re.compile(r"^[a-z][a-z0-9-]*/\S+$")
_PORT = re.compile(r":(\d{1,5})$")


def _rig_file(s: str) -> Path:
    """A rig file the simulation can use (loaded and checked here; the error is the loader's one line)."""
    from controller.rig import RigFileError
    from controller.sim.setup import check_rig

    try:
        check_rig(s)
    except RigFileError as e:
        raise ValueError(str(e)) from None
    return Path(s)


def _endpoint(s: str) -> str:
    if not _LOCATOR.match(s):
        raise ValueError("must be a Zenoh locator <protocol>/<address>, e.g. tcp/127.0.0.1:7447")
    proto, addr = s.split("/", 1)
    if proto in ("tcp", "udp", "tls", "quic", "ws"):
        m = _PORT.search(addr.split("#", 1)[0])
        if m is None or int(m.group(1)) > 65535:
            raise ValueError(f"must end in :<port 0 to 65535> for {proto}, e.g. tcp/127.0.0.1:7447")
    return s


def _existing_file(s: str) -> Path:
    p = Path(s)
    if not p.is_file():
        raise ValueError("must name an existing file")
    return p


def _system(s: str) -> str:
    from controller.bus.keys import validate_system

    try:
        return validate_system(s)
    except ValueError:
        raise ValueError("must be 1 to 64 letters, digits, '_' or '-' (one key chunk)") from None


def _nonempty_path(s: str) -> Path:
    if not s.strip():
        raise ValueError("must be a directory path")
    return Path(s)


# ---------------------------------------------------------------------------- the table


@dataclass(frozen=True)
class Field:
    """One setting: attribute ``name``, ``flag`` (None: none), ``env`` (None: none), ``parse``."""

    name: str
    flag: str | None
    env: str | None
    parse: Callable[[str], Any]
    help: str
    metavar: str | None = None


FIELDS: tuple[Field, ...] = (
    Field("camera", "--camera", "FOVCAM_SIM_CAMERA", _choice(CAMERAS),
          "sim camera: synthetic test pattern + oracle tracker, rendered microscope view + oracle, or rendered "
          "view tracked by the U-Net; rendering and the U-Net run in a child process at SCHED_IDLE",
          "{" + ",".join(CAMERAS) + "}"),
    Field("sim_seed", "--seed", "FOVCAM_SIM_SEED", _int_in(0), "seed of the sim robots' true parameters", "N"),
    Field("sim_mismatch", "--mismatch", "FOVCAM_SIM_MISMATCH", _choice(_mismatch_profiles),
          "error profile of the sim robots' true parameters (with --rig: its prior x 1, 0.5 or 0)", "PROFILE"),
    Field("rig", "--rig", "FOVCAM_RIG", _rig_file,
          "rig file of the simulated platform (rigs/*.toml, docs/rig.md); none: the paper's (= rigs/paper.toml)",
          "FILE"),
    Field("tracker_fault_file", None, TRACKER_FAULT_ENV, Path,
          "sim oracle tracker fault injection (tests): file holding 'stall' or 'garbage'"),
    Field("endpoint", "--endpoint", "FOVCAM_ZENOH_ENDPOINT", _endpoint, "Zenoh endpoint to listen on", "LOCATOR"),
    Field("zenoh_config", "--zenoh-config", "FOVCAM_ZENOH_CONFIG", _existing_file,
          "Zenoh JSON5 config file: client of a router unless it sets mode; --endpoint is then ignored", "FILE"),
    Field("system", "--system", "FOVCAM_SYSTEM", _system, "system name in the keys fovcam/<system>/...", "NAME"),
    Field("rate_hz", "--rate", "FOVCAM_RATE_HZ", _float_in(1.0, 2000.0), "loop rate [Hz]", "HZ"),
    Field("rt_priority", "--rt-priority", "FOVCAM_RT_PRIORITY", _int_in(0, 99),
          "SCHED_FIFO priority of the loop thread (0: normal priority; needs CAP_SYS_NICE)", "N"),
    Field("runs_dir", "--runs-dir", "FOVCAM_RUNS_DIR", _nonempty_path, "directory of the MCAP recordings", "DIR"),
    Field("record", "--record", "FOVCAM_RECORD", _choice(RECORD_MODES),
          "MCAP recording: one file per trajectory run, one for the whole session, or off",
          "{" + ",".join(RECORD_MODES) + "}"),
)

_DEFAULTS = ControllerSettings()


def _default_text(f: Field) -> str:
    v = getattr(_DEFAULTS, f.name)
    return "none" if v is None else str(v)


def add_arguments(parser) -> None:
    """Add every flag of :data:`FIELDS` (and ``--sim``) to ``parser``, defaults None so that
    :func:`resolve` can tell a given flag from an absent one."""
    parser.add_argument("--sim", action="store_true", default=None, help="simulated robot and camera (flag only)")
    for f in FIELDS:
        if f.flag is None:
            continue
        parser.add_argument(f.flag, dest=f.name, default=None, metavar=f.metavar,
                            help=f"{f.help} (env {f.env}; default {_default_text(f)})")


def settings_epilog() -> str:
    """The settings with no flag, for the parser's epilog."""
    return "environment only: " + "; ".join(f"{f.env}: {f.help} (default {_default_text(f)})"
                                            for f in FIELDS if f.flag is None)


def resolve(args=None, environ: Mapping[str, str] | None = None) -> ControllerSettings:
    """Flags in ``args`` (attributes that are not None) > ``environ[env]`` (non-empty) > defaults.

    Raises :class:`SettingsError` (one line) on the first bad value.
    """
    environ = {} if environ is None else environ
    values: dict[str, Any] = {}
    for f in FIELDS:
        raw, source = None, None
        given = getattr(args, f.name, None) if args is not None and f.flag is not None else None
        if given is not None:
            raw, source = given, f.flag
        elif f.env is not None and environ.get(f.env):
            raw, source = environ[f.env], f.env
        if raw is None:
            continue
        if not isinstance(raw, str):  # a caller's namespace may hold typed values already
            raw = str(raw)
        try:
            values[f.name] = f.parse(raw)
        except ValueError as e:
            sep = " " if source.startswith("-") else "="
            raise SettingsError(f"{source}{sep}{raw!r}: {e}") from None
    if args is not None and getattr(args, "sim", None):
        values["sim"] = True
    return ControllerSettings(**values)


def from_env(environ: Mapping[str, str]) -> ControllerSettings:
    """Settings from the environment and defaults only."""
    return resolve(None, environ)
