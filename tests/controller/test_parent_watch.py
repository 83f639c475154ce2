"""A spawned child (the twin's camera, the vision child, the decoder, pool workers) ends when its parent
is killed outright (controller/tracker/parent_watch.py), and not before."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

from controller.tracker.parent_watch import exit_with_parent
from tests.procs import alive

REPO = Path(__file__).resolve().parents[2]
PARENT = """
import multiprocessing as mp, sys, time
from tests.controller.test_parent_watch import _child
if __name__ == "__main__":
    p = mp.get_context("spawn").Process(target=_child, args=(sys.argv[1],), daemon=True)
    p.start()
    print(p.pid, flush=True)
    time.sleep(60)
"""


def _child(ready: str) -> None:  # runs in the spawned child
    exit_with_parent(0.05)
    Path(ready).write_text("watching")
    time.sleep(60)


def test_child_ends_when_its_parent_is_killed(tmp_path):
    ready = tmp_path / "ready"
    env = {**os.environ, "PYTHONPATH": str(REPO)}
    parent = subprocess.Popen([sys.executable, "-c", PARENT, str(ready)], cwd=REPO, env=env,
                              stdout=subprocess.PIPE, text=True)
    child = int(parent.stdout.readline())
    try:
        deadline = time.monotonic() + 30
        while not ready.exists():
            assert time.monotonic() < deadline and parent.poll() is None, "the child did not start"
            time.sleep(0.05)
        time.sleep(0.3)
        assert alive(child)  # its parent alive: it stays
        parent.kill()  # SIGKILL: the parent cannot tell it anything
        parent.wait(5)
        t0 = time.monotonic()
        while alive(child) and time.monotonic() - t0 < 5:
            time.sleep(0.02)
        assert not alive(child), "the child outlived its killed parent"
        assert time.monotonic() - t0 < 1.0
    finally:
        if parent.poll() is None:
            parent.kill()
            parent.wait(5)
        if alive(child):
            os.kill(child, signal.SIGKILL)
