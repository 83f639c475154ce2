"""fovcam operator console: FastAPI + uvicorn + viser, fed by the controller over Zenoh.

The server imports only ``controller.bus`` (wire contract), ``controller.kinematics.dq`` (pose conversion)
and ``controller.runtime.commands`` (the controller's own trajectory validation, numpy-only), never the
control core. Entry points: :func:`server.main.create_app`, ``fovcam server``, ``fovcam up``.
"""

from server.settings import Settings

__all__ = ["Settings", "create_app"]


def create_app(settings: Settings | None = None):
    """Lazy alias of :func:`server.main.create_app`."""
    from server.main import create_app as _create

    return _create(settings)
