import importlib.util
from pathlib import Path

import pytest


@pytest.mark.slow
def test_loop_bench_runs():
    spec = importlib.util.spec_from_file_location("loop_bench", Path(__file__).parents[2] / "bench" / "loop_bench.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    r = mod.run(1.0)
    assert r["ticks"] > 150 and r["state_msgs_received"] > 100
    for k in ("lateness_ms_p99", "overruns", "state_latency_ms_median", "state_latency_ms_p99"):
        assert k in r
    ref = r["reference_null_loop"]  # the machine's floor: same period, work per tick, put and background
    assert ref["ticks"] > 150 and ref["work_ms"] == pytest.approx(r["tick_ms_p50"])
    assert ref["state_msgs_received"] > 100 and ref["payload_bytes"] > 500 and ref["state_latency_ms_p99"] > 0
    assert "vision process" in r["tracker"] and "vision process" in ref["background"]
    assert set(ref["meets_targets"]) == set(r["meets_targets"])
