"""Console settings: one frozen dataclass, built from CLI arguments and the environment.

Environment: ``FOVCAM_ZENOH_ENDPOINT`` (controller endpoint, default ``tcp/127.0.0.1:7447``),
``FOVCAM_TOKENS_FILE``, ``FOVCAM_OPERATOR_TOKEN``, ``FOVCAM_VIEWER_TOKEN``, ``FOVCAM_ADMIN_TOKEN``
(see :mod:`server.auth`), ``FOVCAM_RUNS_DIR`` (MCAP runs, default ``./runs``).
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field
from pathlib import Path

STATIC_DIR = Path(__file__).resolve().parent / "static"


@dataclass(frozen=True)
class Settings:
    """Args (units in names): ``host``/``port`` of HTTP; ``system`` key chunk; ``zenoh_endpoint`` the
    controller's locator (we connect as a peer) or ``zenoh_config`` a Zenoh JSON5 file (client mode);
    ``telemetry_hz`` WebSocket push rate (≤ 30); ``scene_hz`` 3D update rate (≤ 30); ``frustum_image_hz``
    live image on the 3D frustum; ``lease_ttl_s`` operator lease lifetime without a heartbeat;
    ``stale_after_s`` state age after which the UI greys data; ``command_timeout_s`` Zenoh query
    timeout; ``max_body_bytes`` largest accepted upload; ``enable_viser`` off for light API tests.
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
    enable_viser: bool = True
    viser_port: int = 0  # 0 = any free loopback port (the browser only sees /viser/)
    runs_dir: Path = field(default_factory=lambda: Path(os.environ.get("FOVCAM_RUNS_DIR") or "runs"))
    static_dir: Path = STATIC_DIR

    def __post_init__(self) -> None:
        if not 0 < self.telemetry_hz <= 30:
            raise ValueError(f"telemetry_hz must be in (0, 30], got {self.telemetry_hz}")
        if not 0 < self.scene_hz <= 30:
            raise ValueError(f"scene_hz must be in (0, 30], got {self.scene_hz}")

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
