"""Console settings: one frozen dataclass, built from CLI arguments and the environment.

Environment: ``FOVCAM_ZENOH_ENDPOINT`` (controller endpoint, default ``tcp/127.0.0.1:7447``),
``FOVCAM_TOKENS_FILE``, ``FOVCAM_OPERATOR_TOKEN``, ``FOVCAM_VIEWER_TOKEN``, ``FOVCAM_ADMIN_TOKEN``
(see :mod:`server.auth`), ``FOVCAM_RUNS_DIR`` (MCAP runs, default ``./runs``),
``FOVCAM_ALLOWED_ORIGINS`` (comma-separated extra origins, e.g. ``https://console.lab:8443``, that
may send cookie-authenticated commands and open WebSockets besides the server's own; see
:mod:`server.origin`).
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field
from pathlib import Path

from server.origin import parse_allowed

STATIC_DIR = Path(__file__).resolve().parent / "static"


@dataclass(frozen=True)
class Settings:
    """Args (units in names): ``host``/``port`` of HTTP; ``system`` key chunk; ``zenoh_endpoint`` the
    controller's locator (we connect as a peer) or ``zenoh_config`` a Zenoh JSON5 file (client mode);
    ``telemetry_hz`` WebSocket push rate (≤ 30); ``scene_hz`` 3D update rate (≤ 30); ``frustum_image_hz``
    live image on the 3D frustum; ``lease_ttl_s`` operator lease lifetime without a heartbeat;
    ``stale_after_s`` state age after which the UI greys data; ``command_timeout_s`` Zenoh query
    timeout; ``max_body_bytes`` largest accepted trajectory upload, ``max_command_body_bytes`` largest
    body of any other route (both hold for chunked bodies, :mod:`server.guard`); ``body_timeout_s``
    time for a whole body to arrive (else 408); ``header_timeout_s`` time for a request's headers,
    ``keep_alive_s`` idle keep-alive, ``max_header_bytes`` request line + headers (:mod:`server.serve`);
    ``session_ttl_s`` lifetime of a browser session, ``max_sessions`` sessions kept (oldest dropped);
    ``allowed_origins`` extra origins besides the server's own; ``enable_viser`` off for light API tests;
    ``labels_dir`` the Label page's frame folders (its sub-folders; None: ``runs_dir / "frames"``).
    ``calibration_out`` the camera_info YAML the Calibrate page's Save writes (None: download only);
    ``rig`` the rig file whose ``[camera]`` (K, lens, real FoV, θ_safe) the camera overlays are drawn with.
    """

    host: str = "127.0.0.1"
    port: int = 8000
    system: str = "sim"
    zenoh_endpoint: str = field(
        default_factory=lambda: os.environ.get("FOVCAM_ZENOH_ENDPOINT") or "tcp/127.0.0.1:7447"
    )
    zenoh_config: str | None = None
    tokens: dict[str, tuple[str, str]] | None = None  # token -> (role, name); None = from environment
    telemetry_hz: float = 30.0
    scene_hz: float = 30.0
    frustum_image_hz: float = 4.0
    lease_ttl_s: float = 15.0
    stale_after_s: float = 0.5
    command_timeout_s: float = 2.0
    max_body_bytes: int = 64 * 1024 * 1024
    max_command_body_bytes: int = 64 * 1024
    body_timeout_s: float = 10.0
    header_timeout_s: float = 10.0
    keep_alive_s: float = 5.0
    max_header_bytes: int = 16 * 1024
    session_ttl_s: float = 12 * 3600.0
    max_sessions: int = 256
    allowed_origins: tuple[str, ...] = field(
        default_factory=lambda: parse_allowed(os.environ.get("FOVCAM_ALLOWED_ORIGINS", ""))
    )
    enable_viser: bool = True
    viser_port: int = 0  # 0 = any free loopback port (the browser only sees /viser/)
    runs_dir: Path = field(default_factory=lambda: Path(os.environ.get("FOVCAM_RUNS_DIR") or "runs"))
    labels_dir: Path | None = None  # the Label page's frame folders (None: <runs_dir>/frames)
    rig: Path | None = None  # the rig file whose [camera] the overlays are drawn with (None: the paper's camera)
    calibration_out: Path | None = None  # the Calibrate page's Save writes camera_info YAML here (None: download only)
    static_dir: Path = STATIC_DIR

    def __post_init__(self) -> None:
        if not 0 < self.telemetry_hz <= 30:
            raise ValueError(f"telemetry_hz must be in (0, 30], got {self.telemetry_hz}")
        if not 0 < self.scene_hz <= 30:
            raise ValueError(f"scene_hz must be in (0, 30], got {self.scene_hz}")
        for name in (
            "max_body_bytes",
            "max_command_body_bytes",
            "body_timeout_s",
            "header_timeout_s",
            "keep_alive_s",
            "max_header_bytes",
            "session_ttl_s",
            "max_sessions",
        ):
            if not getattr(self, name) > 0:
                raise ValueError(f"{name} must be > 0, got {getattr(self, name)}")

    def auth_configured(self) -> bool:
        """True if any token is configured (explicitly or in the environment)."""
        if self.tokens is not None:
            return bool(self.tokens)
        return any(
            os.environ.get(k)
            for k in (
                "FOVCAM_TOKENS_FILE",
                "FOVCAM_OPERATOR_TOKEN",
                "FOVCAM_VIEWER_TOKEN",
                "FOVCAM_ADMIN_TOKEN",
            )
        )
