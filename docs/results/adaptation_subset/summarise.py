"""The tables of docs/results/adaptation_subset.md from the JSON files in this folder.

    /work/main/.venv/bin/python docs/results/adaptation_subset/summarise.py
"""

import json
import re
from pathlib import Path

import numpy as np

HERE = Path(__file__).parent
KINDS = ("camera_translation_mm", "camera_rotation_deg", "base_translation_mm", "base_rotation_deg",
         "dh_length_mm", "dh_angle_deg", "drill_translation_mm", "drill_rotation_deg")
RUNS = [("kinematic", None)] + [("adaptive", a) for a in ("all", "r2", "camera", "r1")]


def _load(name):
    p = HERE / f"{name}.json"
    return json.loads(p.read_text())["runs"] if p.exists() else None


def performance():
    print("| scale | controller | adapt | in FoV per seed 0–4 [%] | mean | min | max dev mean / max [°] "
          "| meas. error start → end [°] (mean) | Lyapunov row max | max ‖N_a ȧ‖∞ |")
    print("|---|---|---|---|---|---|---|---|---|---|")
    for s in (1, 2):
        for c, a in RUNS:
            runs = _load(f"{c}_x{s}" if a is None else f"{c}_{a}_x{s}")
            if runs is None:
                continue
            dr = [100 * r["duration_ratio"] for r in runs]
            md = [r["max_deviation_deg"] for r in runs]
            row = f"| ×{s} | {c} | {a or '–'} | {' '.join(f'{v:.1f}' for v in dr)} | {np.mean(dr):.1f} | {min(dr):.1f} " \
                  f"| {np.mean(md):+.3f} / {max(md):+.3f} |"
            if c == "adaptive":
                ms = np.mean([r["measurement_error_deg"]["start"] for r in runs])
                me = np.mean([r["measurement_error_deg"]["end"] for r in runs])
                ly = max(r["lyapunov_max"] for r in runs)
                eq = max(r["equality_max"] for r in runs)
                row += f" {ms:.3f} → {me:.4f} | {ly:.1e} | {eq:.1e} |"
            else:
                row += " – | – | – |"
            print(row)


def parameters():
    print("| scale | adapt | " + " | ".join(k.replace("_mm", " [mm]").replace("_deg", " [°]") for k in KINDS) + " |")
    print("|---|---|" + "---|" * len(KINDS))
    for s in (1, 2):
        for a in ("all", "r2", "camera", "r1"):
            runs = _load(f"adaptive_{a}_x{s}")
            if runs is None:
                continue
            cells = []
            for k in KINDS:
                st = np.mean([r["parameter_error"]["start"][k] for r in runs])
                en = np.mean([r["parameter_error"]["end"][k] for r in runs])
                cells.append(f"{st:.3f} → {en:.3f}")
            print(f"| ×{s} | {a} | " + " | ".join(cells) + " |")


def observability():
    print("| scale | adapt | columns | samples | rank (rtol 1e-6) | > 1 px per σ | > 0.1 px per σ | s₁, s₂ | s₃ … s₆ "
          "| condition (rtol 1e-6) |")
    print("|---|---|---|---|---|---|---|---|---|---|")
    shares = {}
    for s in (1, 2):
        for a in ("all", "r2", "camera", "r1"):
            p = HERE / f"observability_{a}_x{s}.json"
            if not p.exists():
                continue
            runs = json.loads(p.read_text())["runs"]
            o = runs[0]

            def rng(f, runs=runs):
                v = [f(r) for r in runs]
                return f"{min(v)}" if min(v) == max(v) else f"{min(v)}–{max(v)}"
            sv = np.array([r["singular_values"][:6] for r in runs]).mean(axis=0)
            cond = [r["condition_observable"] for r in runs if r["condition_observable"] is not None]
            print(f"| ×{s} | {a} | {o['columns']} | {rng(lambda r: r['samples'])} | {rng(lambda r: r['rank'])} "
                  f"| {rng(lambda r: r['visible']['1px']['rank'])} | {rng(lambda r: r['visible']['0.1px']['rank'])} "
                  f"| {sv[0]:.1e}, {sv[1]:.1e} | {', '.join(f'{v:.1e}' for v in sv[2:6])} "
                  f"| {(f'{min(cond):.1e}–{max(cond):.1e}') if cond else '–'} |")
            shares[(s, a)] = runs
    print()
    print("Unobservable share per group (mean over seeds; 1 = no direction of the group is seen, 0 = all are), "
          "at rtol 1e-6 / at 1 px per σ, and the group's own rank at rtol 1e-6:")
    print()
    for (s, a), runs in shares.items():
        if a not in ("all", "r2", "camera") or s != 1:
            continue
        print(f"`--adapt {a}`, ×{s}:")
        print()
        print("| group | n | unobservable (rtol 1e-6) | unobservable (1 px) | own rank |")
        print("|---|---|---|---|---|")
        for g, v in runs[0]["groups"].items():
            u = np.mean([r["groups"][g]["unobservable"] for r in runs])
            u1 = np.mean([r["visible"]["1px"]["unobservable"][g] for r in runs])
            dims = [r["groups"][g]["observable_dims"] for r in runs]
            d = f"{min(dims)}" if min(dims) == max(dims) else f"{min(dims)}–{max(dims)}"
            print(f"| {g} | {v['n']} | {u:.3f} | {u1:.3f} | {d} |")
        print()


def lyapunov():
    """lyapunov_active.txt (lines ``ADAPT SEED SCALE {'n': N, 'active': K} RATIO {...}``) as a table."""
    p = HERE / "lyapunov_active.txt"
    rows = {}
    for line in p.read_text().splitlines() if p.exists() else []:
        if line.startswith(("all", "r2", "camera")):
            a, seed, scale = line.split()[:3]
            n, k = (int(v) for v in re.findall(r"'(?:n|active)': (\d+)", line))
            rows.setdefault((float(scale), a), {})[int(seed)] = (k, n)
    print("| scale | adapt | updates whose Lyapunov row binds, seeds 0–4 (of 1920 each) | total |")
    print("|---|---|---|---|")
    for (scale, a), per in sorted(rows.items(), key=lambda x: (-x[0][0], ("all", "r2", "camera").index(x[0][1]))):
        cells = " ".join(f"{per[s][0]}" if s in per else "–" for s in range(5))
        k, n = sum(v[0] for v in per.values()), sum(v[1] for v in per.values())
        print(f"| ×{scale:g} | {a} | {cells} | {k} / {n} ({100 * k / n:.0f} %) |")


if __name__ == "__main__":
    performance()
    print()
    parameters()
    print()
    observability()
    lyapunov()
