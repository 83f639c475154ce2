"""Figure of ``fovcam study --plot``: one panel per metric, both controllers, mean line and 95 % band."""

from __future__ import annotations

COLOURS = {"kinematic": "tab:orange", "adaptive": "tab:blue"}


def plot_study(result: dict, path: str) -> None:
    """Real-FoV ratio [%] and max deviation beyond θ_safe [deg] against the axis value: per controller
    the mean over seeds (line), its 95 % t-interval (band) and each seed (dots). ``result``: run_study's."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    panels = (("duration_ratio", "real-FoV ratio [%]", 100.0), ("max_deviation_deg", "max deviation beyond θ_safe [deg]", 1.0))
    fig, axes = plt.subplots(1, 2, figsize=(11, 4.2))
    for ax, (key, ylabel, scale) in zip(axes, panels, strict=True):
        for c, colour in COLOURS.items():
            rows = [s for s in result["summary"] if s["controller"] == c]
            if not rows:
                continue
            x = [s["value"] for s in rows]
            ax.plot(x, [scale * s[key]["mean"] for s in rows], "-o", color=colour, ms=4, label=f"{c} mean")
            lo, hi = ([scale * s[key]["ci95"][i] for s in rows] for i in (0, 1))
            if key == "duration_ratio":  # the t-interval can pass 0 % or 100 %; the band stops there
                lo, hi = [max(0.0, y) for y in lo], [min(100.0, y) for y in hi]
            ax.fill_between(x, lo, hi,
                            color=colour, alpha=0.2, lw=0, label=f"{c} 95 % CI")
            runs = [r for r in result["runs"] if r["controller"] == c]
            ax.plot([r["value"] for r in runs], [scale * r[key] for r in runs], ".", color=colour, ms=3, alpha=0.5)
        if key == "duration_ratio":
            ax.axhline(90, color="gray", ls=":", lw=1)
        else:
            ax.axhline(0, color="r", ls="--", lw=1, label="θ_safe")
        ax.set_xlabel(result["label"])
        ax.set_ylabel(ylabel)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7)
    fig.suptitle(f"sensitivity: {result['axis']} ({result['seeds']} seeds × {result['duration_s']:g} s, dots = seeds)",
                 fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
