"""A replay in the console: ``fovcam runs replay`` takes the controller's place and a real console
(``fovcam server`` as the tests run it) shows the recorded run's state, unchanged; an operator's
e-stop is answered 409 with the replay's refusal."""

import subprocess
import sys

import httpx
import pytest

from controller.experiment.run import ExperimentConfig, run_experiment
from controller.runtime.recording import Recorder
from tests.controller.zenoh_util import authenticated_bus
from tests.server.harness import (
    OP1,
    REPO,
    TOKENS,
    VIEWER,
    ConsoleServer,
    auth,
    free_port,
    stop_process,
    wait_for,
)


@pytest.fixture(scope="module")
def replay_console(tmp_path_factory):
    from server.settings import Settings

    runs = tmp_path_factory.mktemp("runs")
    run_experiment(ExperimentConfig(controller="adaptive", duration=4.0, seed=5, keep_series=False),
                   recorder=Recorder(runs, run_id="exp", metadata={"controller": "adaptive", "rate_hz": 250.0}))
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    with authenticated_bus(endpoint=endpoint):
        p = subprocess.Popen([sys.executable, "-m", "controller.cli", "runs", "--dir", str(runs), "replay", "exp",
                              "--loop", "--endpoint", endpoint], cwd=REPO, stdout=subprocess.DEVNULL,
                             stderr=subprocess.PIPE)
        settings = Settings(port=free_port(), zenoh_endpoint=endpoint, tokens=TOKENS, enable_viser=False,
                            runs_dir=runs)
        try:
            with ConsoleServer(settings) as console:
                wait_for(lambda: console.app.state.store.get("state") is not None, 30.0)
                yield console
        finally:
            stop_process(p)


def test_console_shows_the_replayed_state(replay_console):
    url = replay_console.url + "/api/v1"
    tel = wait_for(lambda: (m := httpx.get(url + "/state", headers=auth(VIEWER), timeout=5).json())["setup"] and
                   m["tip"] and m["param_error"] and m)
    assert tel["online"] and tel["setup"]["driver"] == "replay" and tel["setup"]["rate_hz"] == 250.0
    s = tel["state"]
    assert s["mode"] == "adaptive" and s["motion"] == "running" and s["estop"] is False
    assert 0.0 <= s["t"] < 4.0 and s["tip_position_true"] is not None and s["angle_to_axis_true_deg"] is not None
    assert 0 <= tel["tip"]["confidence"] <= 1 and "camera_translation_mm" in tel["param_error"]


def test_operator_estop_is_refused_naming_the_replay(replay_console):
    r = httpx.post(replay_console.url + "/api/v1/estop", headers=auth(OP1), timeout=10)
    assert r.status_code == 409, r.text
    assert "estop: system 'sim' is a replay of run 'exp': commands are refused" in r.json()["detail"]
