"""Markdown table of docs/results/second_keypoint.md from the sweeps' JSON beside this file: means over the
seeds; the measurement errors over the runs that adapted (≥ 100 updates: the tip was in the image).

python docs/results/second_keypoint/table.py
"""

import json
import sys
from pathlib import Path

HERE = Path(__file__).parent
KINDS = (("camera_translation_mm", "cam t mm"), ("camera_rotation_deg", "cam r °"),
         ("drill_translation_mm", "drill t mm"), ("drill_rotation_deg", "drill r °"))


def mean(xs):
    return sum(xs) / len(xs)


def main(scales=(1, 2, 4)) -> None:
    head = ["scale", "keypoints", "seeds", "in FoV % mean (min)", "max dev ° mean (max)", "in focus % per seed"]
    head += [f"{label} start → end" for _, label in KINDS] + ["tip err ° end", "shaft err ° end", "runs w/o view"]
    print("| " + " | ".join(head) + " |")
    print("|" + "---|" * len(head))
    for s in scales:
        for tag, name in (("tip", "tip"), ("two", "tip + shaft")):
            f = HERE / f"s{s}_{tag}.json"
            if not f.exists():
                continue
            runs = json.loads(f.read_text())["runs"]
            dr = [100 * r["duration_ratio"] for r in runs]
            md = [r["max_deviation_deg"] for r in runs]
            row = [f"× {s}", name, f"{len(runs)}", f"{mean(dr):.1f} ({min(dr):.1f})", f"{mean(md):+.3f} ({max(md):+.3f})",
                   " / ".join(f"{100 * r['focus_kept']:.0f}" for r in runs)]
            for k, _ in KINDS:
                a = mean([r["parameter_error"]["start"][k] for r in runs])
                b = mean([r["parameter_error"]["end"][k] for r in runs])
                row.append(f"{a:.2f} → {b:.2f}")
            seen = [r for r in runs if r["adaptation_updates"] >= 100]  # the tip was in the image
            row.append(f"{mean([r['measurement_error_deg']['end'] for r in seen]):.4f}")
            shaft = [r["shaft_keypoint"]["shaft_error_deg"]["end"] for r in seen if "shaft_keypoint" in r]
            row.append(f"{mean(shaft):.4f}" if shaft else "–")
            row.append(f"{len(runs) - len(seen)}")
            print("| " + " | ".join(row) + " |")


if __name__ == "__main__":
    main(tuple(int(x) for x in sys.argv[1:]) or (1, 2, 4))
