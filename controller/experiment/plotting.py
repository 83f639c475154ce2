"""Figures of ``fovcam experiment --plot`` (matplotlib, Agg): the paper's image-path figure."""

from __future__ import annotations

import numpy as np

from controller.kinematics import camera


def plot_runs(results: list[dict], path: str) -> None:
    """Tip path in the camera image with the real-FoV rectangle; angle to the optical axis vs θ_safe;
    for adaptive runs also the measurement error over time."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    K = camera.DEFAULT_INTRINSICS
    adaptive = [r for r in results if r["controller"] == "adaptive"]
    ncols = 3 if adaptive else 2
    fig, ax = plt.subplots(1, ncols, figsize=(6 * ncols, 4.8))
    fw, fh = K.fov_width / 2, K.fov_height / 2
    ax[0].add_patch(plt.Rectangle((-fw, -fh), 2 * fw, 2 * fh, fill=False, color="k", lw=1.5, label="real FoV"))
    ax[0].add_patch(plt.Circle((0, 0), K.fx * np.tan(camera.THETA_SAFE_RAD), fill=False, ls="--", color="gray",
                               label="θ_safe cone"))
    for r in results:
        s = r["series"]
        label = f"{r['controller']} (seed {r['seed']}): {100 * r['duration_ratio']:.1f} % in FoV"
        ax[0].plot(s["u"], s["v"], lw=0.8, label=label)
        ax[1].plot(s["t"], s["angle_deg"], lw=0.8, label=f"{r['controller']} true angle")
    ax[0].set_xlim(-K.width / 2, K.width / 2)
    ax[0].set_ylim(K.height / 2, -K.height / 2)  # image rows grow downwards
    ax[0].set_aspect("equal")
    ax[0].set_xlabel("u [px]")
    ax[0].set_ylabel("v [px]")
    ax[0].set_title("drill tip in the camera image")
    ax[0].legend(fontsize=7, loc="upper right")
    ax[1].axhline(np.rad2deg(camera.THETA_SAFE_RAD), color="r", ls="--", label="θ_safe")
    ax[1].set_xlabel("t [s]")
    ax[1].set_ylabel("angle to optical axis [deg]")
    ax[1].legend(fontsize=7)
    if adaptive:
        for r in adaptive:
            s = r["series"]
            ax[2].semilogy(s["adapt_t"], s["measurement_error_deg"], lw=0.8, label="measurement error [deg]")
            if s.get("param_err"):
                cam = [p["camera_rotation_deg"] for p in s["param_err"]]
                ax[2].semilogy(s["adapt_t"], cam, lw=0.8, label="camera rotation error [deg]")
        ax[2].set_xlabel("t [s]")
        ax[2].set_title("adaptation")
        ax[2].legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
