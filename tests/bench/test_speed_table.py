"""The README's speed table is the one ``bench/results/speed.json`` gives (``python -m bench.readme``)."""

from __future__ import annotations

import json

from bench import readme


def test_readme_speed_table_is_generated_from_the_committed_results():
    assert readme.RESULTS.exists(), "bench/results/speed.json is committed: python -m bench speed"
    assert readme.main(["--check"]) == 0


def test_table_puts_each_figure_beside_its_reference_and_ratio():
    res = json.loads(readme.RESULTS.read_text())
    text = readme.table(res)
    lines = [line for line in text.splitlines() if line.startswith("| ")]
    assert lines[0].startswith("| figure | ours | reference, same run | ratio | target | met |")
    up = res["adaptation_update"]["closed_form"]
    assert f"{up['median_ms']:.3f} / {up['p99_ms']:.3f} ms" in lines[1]  # the figure, as measured
    ex = res["experiment"]
    assert f"{ex['adaptive']['realtime_factor']:.1f}× real time" in text
    assert f"simulator alone {ex['sim_only_realtime_factor']:.1f}×" in text
    # a change of a figure changes the README's table: the check fails until it is regenerated
    res["experiment"]["adaptive"]["realtime_factor"] += 1.0
    assert readme.rendered(readme.README.read_text(), res) != readme.README.read_text()
