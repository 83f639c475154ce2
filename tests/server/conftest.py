import pytest

from tests.controller.zenoh_util import authenticated_bus
from tests.server.harness import TOKENS, ConsoleServer, free_port, start_controller, stop_process, wait_for


@pytest.fixture(scope="module")
def live(tmp_path_factory):
    """(console, controller process): a real controller --sim and the console on free ports, on an
    authenticated bus."""
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    runs = tmp_path_factory.mktemp("runs")
    with authenticated_bus(endpoint=endpoint):
        yield from _live(endpoint, runs)


def _live(endpoint, runs):
    from server.settings import Settings

    ctrl = start_controller(endpoint, runs)
    settings = Settings(
        port=free_port(),
        zenoh_endpoint=endpoint,
        tokens=TOKENS,
        enable_viser=True,
        runs_dir=runs,
        lease_ttl_s=30.0,
    )
    try:
        with ConsoleServer(settings) as console:
            wait_for(
                lambda: console.app.state.store.online and console.app.state.store.get("state") is not None,
                20.0,
            )
            yield console, ctrl
    finally:
        stop_process(ctrl)
