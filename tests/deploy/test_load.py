"""Load through the router topology (router + controller --sim + server, separate processes):
50 telemetry WebSockets + 10 MJPEG viewers. ``python -m bench load`` is the 60 s figure; this test
runs the same code with a **20 s** window (after a 5 s baseline without viewers and 5 s warm-up)
to keep CI time down, and asserts the same properties.

Loop overruns are asserted against a bound (5 % of ticks), not 0: on this 2-core machine the
router, controller, server and 60 viewer clients share the cores; the number is printed and the
60 s bench reports it (0.013 % to 0.68 % measured idle, from 25 % before the loop thread ran at SCHED_FIFO).
"""

from __future__ import annotations

import json

import pytest

from bench.load_bench import MODE_EVERY_S, run

pytestmark = pytest.mark.slow
SECONDS = 20.0
OVERRUN_FRACTION_MAX = 0.05  # of the window's ticks (idle 2-core machine, 60 s bench: 0.013–0.68 %)


@pytest.mark.timeout(240)
def test_50_websockets_10_mjpeg_through_the_router(tmp_path):
    r = run(seconds=SECONDS, ws_viewers=50, mjpeg_viewers=10, warmup_s=5.0, baseline_s=5.0, reference=False,
            workdir=tmp_path)  # the logs in pytest's tmp_path, not a new folder in /tmp each run
    print("\nload: " + json.dumps(r))
    assert r["ws_viewers_connected"] == 50 and r["mjpeg_viewers_connected"] == 10
    assert r["viewer_errors_at_close"] == 0
    assert r["telemetry_hz_min"] >= 25, r["telemetry_hz_min"]  # every viewer
    assert r["mjpeg_fps_min"] >= 10, r["mjpeg_fps_min"]  # flowing (latest frame wins; ~21-25 fps measured)
    assert r["server_rss_growth_percent"] <= 10, (r["server_rss_mib_after_warmup"], r["server_rss_mib_end"])
    # events: nothing lost between controller, router and server
    assert r["event_seq_gaps"] == 0 and r["events_lost_server"] == 0
    assert r["mode_toggles_accepted"] >= 0.8 * SECONDS / MODE_EVERY_S, r["mode_toggles_accepted"]
    assert r["mode_events"] == r["mode_toggles_accepted"]
    assert r["overrun_fraction"] <= OVERRUN_FRACTION_MAX, (r["overruns"], r["ticks"])
