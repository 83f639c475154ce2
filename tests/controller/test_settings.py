"""Controller settings: flags > environment > defaults, one-line errors, no environment writes."""

from __future__ import annotations

import argparse
import dataclasses
import math
import re
import sys
from pathlib import Path
from types import SimpleNamespace

import pytest

from controller.settings import FIELDS, ControllerSettings, SettingsError, add_arguments, from_env, resolve

ROOT = Path(__file__).resolve().parents[2]


def parse(*argv: str) -> argparse.Namespace:
    p = argparse.ArgumentParser()
    add_arguments(p)
    return p.parse_args(list(argv))


def test_table_covers_every_field():
    assert {f.name for f in FIELDS} | {"sim"} == {f.name for f in dataclasses.fields(ControllerSettings)}
    assert len({f.env for f in FIELDS}) == len(FIELDS) and all(f.env.startswith("FOVCAM_") for f in FIELDS)


def test_defaults():
    s = resolve(parse(), {})
    assert s == ControllerSettings() == from_env({})
    assert (s.sim, s.camera, s.sim_seed, s.sim_mismatch, s.tracker_fault_file) == (False, "synthetic", 0, "typical", None)
    assert (s.endpoint, s.zenoh_config, s.system, s.rate_hz) == ("tcp/127.0.0.1:7447", None, "sim", 250.0)
    assert (s.rt_priority, s.runs_dir, s.record) == (50, Path("runs"), "runs")
    with pytest.raises(dataclasses.FrozenInstanceError):
        s.rate_hz = 1.0  # type: ignore[misc]


def test_precedence_flags_over_env_over_defaults(tmp_path):
    cfg = tmp_path / "z.json5"
    cfg.write_text("{}")
    env = {"FOVCAM_SIM_CAMERA": "render", "FOVCAM_SIM_SEED": "7", "FOVCAM_SIM_MISMATCH": "small",
           "FOVCAM_SIM_TRACKER_FAULT_FILE": str(tmp_path / "fault"), "FOVCAM_ZENOH_ENDPOINT": "tcp/127.0.0.1:9000",
           "FOVCAM_ZENOH_CONFIG": str(cfg), "FOVCAM_SYSTEM": "rig1", "FOVCAM_RATE_HZ": "500",
           "FOVCAM_RT_PRIORITY": "0", "FOVCAM_RUNS_DIR": str(tmp_path / "r"), "FOVCAM_RECORD": "off"}
    s = from_env(env)
    assert s == ControllerSettings(False, "render", 7, "small", tmp_path / "fault", "tcp/127.0.0.1:9000", cfg,
                                   "rig1", 500.0, 0, tmp_path / "r", "off")
    args = parse("--sim", "--camera", "unet", "--seed", "8", "--mismatch", "none", "--endpoint", "tcp/[::1]:9001",
                 "--system", "rig2", "--rate", "100", "--rt-priority", "10", "--runs-dir", "elsewhere",
                 "--record", "session")
    s = resolve(args, env)
    assert s == ControllerSettings(True, "unet", 8, "none", tmp_path / "fault", "tcp/[::1]:9001", cfg, "rig2",
                                   100.0, 10, Path("elsewhere"), "session")
    # one flag given: the others still come from the environment; an empty variable counts as unset
    s = resolve(parse("--seed", "3"), {"FOVCAM_SIM_SEED": "7", "FOVCAM_RATE_HZ": "125", "FOVCAM_SYSTEM": ""})
    assert (s.sim_seed, s.rate_hz, s.system) == (3, 125.0, "sim")


BAD = [
    ("--camera", "FOVCAM_SIM_CAMERA", "webcam", "must be one of synthetic, render, unet"),
    ("--seed", "FOVCAM_SIM_SEED", "-1", "must be an integer ≥ 0"),
    ("--seed", "FOVCAM_SIM_SEED", "1.5", "must be an integer ≥ 0"),
    ("--mismatch", "FOVCAM_SIM_MISMATCH", "huge", "must be one of none, small, typical"),
    ("--endpoint", "FOVCAM_ZENOH_ENDPOINT", "127.0.0.1:7447", "must be a Zenoh locator <protocol>/<address>"),
    ("--endpoint", "FOVCAM_ZENOH_ENDPOINT", "tcp/127.0.0.1", "must end in :<port 0 to 65535> for tcp"),
    ("--endpoint", "FOVCAM_ZENOH_ENDPOINT", "tcp/127.0.0.1:70000", "must end in :<port 0 to 65535> for tcp"),
    ("--zenoh-config", "FOVCAM_ZENOH_CONFIG", "/nonexistent/z.json5", "must name an existing file"),
    ("--system", "FOVCAM_SYSTEM", "a/b", "must be 1 to 64 letters, digits, '_' or '-'"),
    ("--rate", "FOVCAM_RATE_HZ", "0", "must be a number 1 to 2000"),
    ("--rate", "FOVCAM_RATE_HZ", "nan", "must be a number 1 to 2000"),
    ("--rate", "FOVCAM_RATE_HZ", "fast", "must be a number 1 to 2000"),
    ("--rt-priority", "FOVCAM_RT_PRIORITY", "100", "must be an integer 0 to 99"),
    ("--runs-dir", "FOVCAM_RUNS_DIR", " ", "must be a directory path"),
    ("--record", "FOVCAM_RECORD", "always", "must be one of runs, session, off"),
]


@pytest.mark.parametrize("flag,env,value,allowed", BAD, ids=[f"{b[0]}={b[2]}" for b in BAD])
def test_bad_value_is_one_line_naming_its_source(flag, env, value, allowed):
    with pytest.raises(SettingsError) as e:
        from_env({env: value})
    assert str(e.value).startswith(f"{env}={value!r}: {allowed}") and "\n" not in str(e.value)
    with pytest.raises(SettingsError) as e:
        resolve(parse(flag, value), {})
    assert str(e.value).startswith(f"{flag} {value!r}: {allowed}") and "\n" not in str(e.value)


def test_cli_reports_a_bad_setting_in_one_line(capsys, monkeypatch):
    from controller.cli import main

    monkeypatch.setenv("FOVCAM_RT_PRIORITY", "high")
    interval = sys.getswitchinterval()
    try:
        assert main(["controller", "--sim"]) == 2
    finally:
        sys.setswitchinterval(interval)
    assert capsys.readouterr().err.strip() == "fovcam controller: FOVCAM_RT_PRIORITY='high': must be an integer 0 to 99"


def test_help_lists_each_flag_with_env_and_default():
    from controller.cli import build_parser

    sub = next(a for a in build_parser()._actions if isinstance(a, argparse._SubParsersAction))
    text = " ".join(sub.choices["controller"].format_help().split())
    for f in FIELDS:
        default = getattr(ControllerSettings(), f.name)
        default = "none" if default is None else str(default)
        if f.flag is None:
            assert f"{f.env}:" in text and f"(default {default})" in text
        else:
            assert re.search(rf"{re.escape(f.flag)} .*?\(env {f.env}; default {re.escape(default)}\)", text), f.flag


def test_oracle_tracker_fault_file_is_a_parameter(tmp_path):
    from controller.sim.world import OracleTrackerSource

    fault = tmp_path / "fault"
    fault.write_text("garbage")
    driver = SimpleNamespace(sim=SimpleNamespace(t=0.0))  # garbage and stall never look at the robots
    tip, _ = OracleTrackerSource(driver, fault_file=fault).latest()
    assert tip.visible and not math.isfinite(tip.u)  # the first garbage pixel
    fault.write_text("stall")
    assert OracleTrackerSource(driver, fault_file=fault).latest() == (None, None)


_WRITES = re.compile(r"os\.environ\[[^\]]*\]\s*=[^=]|os\.environ\.(setdefault|update|pop|clear)\(|"
                     r"\bputenv\(|del\s+os\.environ")
_READS = re.compile(r"os\.environ|getenv\(")
# the CLI reads the environment once (into the settings); the bus and recording helpers keep their
# documented fallbacks for the other commands (fovcam health, fovcam runs, fovcam experiment --record);
# the bus credentials come from the file `fovcam up` hands its children ($FOVCAM_BUS_SECRETS) in the
# user's runtime directory ($XDG_RUNTIME_DIR), read where the session is opened
_READERS = {"controller/cli/controller.py", "controller/bus/session.py", "controller/runtime/recording.py",
            "controller/bus/auth.py"}


def test_no_environment_writes_and_reads_only_at_the_edges():
    writes, reads = [], []
    for path in sorted((ROOT / "controller").rglob("*.py")):
        rel = path.relative_to(ROOT).as_posix()
        for i, line in enumerate(path.read_text().splitlines(), 1):
            if _WRITES.search(line):
                writes.append(f"{rel}:{i}: {line.strip()}")
            if _READS.search(line) and rel not in _READERS:
                reads.append(f"{rel}:{i}: {line.strip()}")
    assert not writes, "environment written:\n" + "\n".join(writes)
    assert not reads, "environment read below the CLI (take it from controller.settings):\n" + "\n".join(reads)
