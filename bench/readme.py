"""The README's speed table, generated from ``bench/results/speed.json`` (``python -m bench speed``).

``python -m bench.readme`` rewrites the table between the README's ``speed-table`` markers;
``--check`` exits 1 when the README's table is not the one the file gives (the tests run that).
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
RESULTS = ROOT / "bench" / "results" / "speed.json"
README = ROOT / "README.md"
BEGIN, END = "<!-- speed-table:begin (python -m bench.readme) -->", "<!-- speed-table:end -->"


def _yes(ok) -> str:
    return "–" if ok is None else ("yes" if ok else "**no**")


def table(res: dict) -> str:
    """The markdown table of one ``speed.json``."""
    ref, up, tick = res["reference_tro2022_step"], res["adaptation_update"], res["tick_with_update"]
    met, target = res["meets_targets"], res["adaptation_target_ratio"]
    ref_txt = (f"tro2022 step {ref['median_ms']:.3f} / {ref['p99_ms']:.3f} ms ({ref['parameters']} parameters)"
               if isinstance(ref, dict) else "tro2022 reference not installed")

    def ratio(r):
        return "–" if r is None else f"{r['median']:.2f}× / {r['p99']:.2f}×"

    c, p = up["closed_form"], up["proxsuite_only"]
    ex, rd, tr = res["experiment"], res["rendered"], res.get("tracker")
    rows = [
        ("adaptation update (88 parameters), median / p99", f"{c['median_ms']:.3f} / {c['p99_ms']:.3f} ms",
         ref_txt, ratio(up["ratio_to_reference"]), f"≤ {target}×", _yes(met["adaptation_update"])),
        ("the same, every QP through proxsuite (previous path)", f"{p['median_ms']:.3f} / {p['p99_ms']:.3f} ms",
         "the same", ratio(up["ratio_proxsuite_only_to_reference"]), "", ""),
        ("control tick carrying an update (task QP too)", f"{tick['median_ms']:.3f} / {tick['p99_ms']:.3f} ms",
         "the same", ratio(tick["ratio_to_reference"]), "", ""),
    ]
    floor = ex["sim_only_realtime_factor"]
    for name in ("kinematic", "adaptive"):
        e = ex[name]
        rows.append((f"headless {ex['duration_s']:.0f} s experiment, {name}", f"{e['realtime_factor']:.1f}× real time",
                     f"simulator alone {floor:.1f}×", f"{e['share_of_sim_only']:.2f} of it", f"≥ {e['target']:.0f}×",
                     _yes(met[f"experiment_{name}"])))
        if "tick" in e:  # bench.tick_floor: what of the tick is compiled arithmetic, what is Python around it
            k = e["tick"]
            rows.append((f"its {name} tick", f"{k['wall_us_per_tick']:.0f} µs",
                         f"its kernels alone, in a compiled loop: {k['arithmetic_us_per_tick']:.1f} µs",
                         f"{k['wall_us_per_tick'] / k['arithmetic_us_per_tick']:.1f}×", "", ""))
    if "sweep" in res:
        s = res["sweep"]
        rows.append((f"sweep of {s['seeds']} seeds × {s['duration_s']:.0f} s, adaptive", f"{s['jobs_2_wall_s']:.1f} s with --jobs 2",
                     f"{s['jobs_1_wall_s']:.1f} s with --jobs 1", f"{s['speedup']:.2f}× faster", "", ""))
    if tr is not None:
        full = tr.get("full_frame")
        rows.append(("U-Net frame in, pixel out (window around the last tip), 250 Hz loop beside it",
                     f"{tr['fps']:.1f} frames/s", f"the paper's {tr['paper_fps']:.0f} Hz"
                     + ("" if full is None else f"; full-frame tracker {full['fps']:.1f}"),
                     f"{tr['fps'] / tr['paper_fps']:.2f} of it" + ("" if full is None else f"; {tr['ratio_to_full_frame']:.2f}×"),
                     f"≥ {tr['target_fps']:.0f}", _yes(met["tracker"])))
        photo = tr.get("photo_refined")
        if photo is not None:
            rows.append(("the same with the photo weights and their refiner (lite_photo.pt)", f"{photo['fps']:.1f} frames/s",
                         f"the paper's {tr['paper_fps']:.0f} Hz", f"{photo['fps'] / tr['paper_fps']:.2f} of it",
                         f"≥ {tr['target_fps']:.0f}", _yes(photo["fps"] >= tr["target_fps"])))
    full_rt = rd.get("full_frame_realtime_factor")
    rows.append((f"experiment with rendered frames and the U-Net ({rd['duration_s']:.0f} s)",
                 f"{rd['unet_realtime_factor']:.2f}× real time", f"oracle tracker {rd['oracle_realtime_factor']:.1f}×"
                 + ("" if full_rt is None else f"; whole frames (--render full) {full_rt:.2f}×"),
                 f"{rd['ratio_to_oracle']:.3f} of it" + ("" if full_rt is None else f"; {rd['ratio_to_full_frame']:.2f}×"),
                 f"≥ {rd['target']:.0f}×", _yes(met["rendered"])))
    meta = res.get("_meta", {})
    head = ["| figure | ours | reference, same run | ratio | target | met |", "|---|---|---|---|---|---|"]
    foot = f"\n\n`python -m bench speed`, {meta.get('date', 'undated')}, {meta.get('machine', '')}; file: " \
           "[bench/results/speed.json](bench/results/speed.json)."
    return "\n".join(head + ["| " + " | ".join(r) + " |" for r in rows]) + foot


def rendered(readme: str, res: dict) -> str:
    """``readme`` with its speed table replaced by the one of ``res``."""
    i, j = readme.index(BEGIN), readme.index(END)
    return readme[:i + len(BEGIN)] + "\n" + table(res) + "\n" + readme[j:]


def main(argv: list[str]) -> int:
    res = json.loads(RESULTS.read_text())
    text = README.read_text()
    new = rendered(text, res)
    if "--check" in argv:
        if new != text:
            print(f"README.md: the speed table is not the one {RESULTS.name} gives: run python -m bench.readme",
                  file=sys.stderr)
            return 1
        return 0
    README.write_text(new)
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
