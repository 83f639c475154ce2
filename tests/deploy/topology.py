"""The router topology as separate processes: ``fovcam router`` + ``fovcam controller --sim`` + N
``fovcam server``, every one a Zenoh client of the router (configs generated from
``deploy/zenoh/robot-pc.json5`` and ``console-pc.json5`` with the router's free loopback port, TLS
removed). Used by tests/deploy/test_topology.py, test_load.py and ``python -m bench load``.

Tokens: :data:`OPERATOR` and :data:`VIEWER` (environment of the servers; any token file is ignored).
"""

from __future__ import annotations

import json
import time
import urllib.error
import urllib.request
from pathlib import Path

from tests.deploy.procs import (
    DEPLOY,
    client_config,
    fovcam,
    free_port,
    start_router,
    stop,
    tail,
    write_config,
)

OPERATOR = "topology-operator-token-0123456789"
VIEWER = "topology-viewer-token-0123456789"


class Topology:
    """Args: ``workdir`` (configs, logs, runs), ``servers`` (how many), ``viser`` (3D view in the
    servers; off by default to spare CPU), ``record`` (controller ``--record``), ``controller_nice``
    (−5: deploy/systemd/fovcam-controller.service's ``Nice=``). Context manager: everything is up
    (state flowing into every server) on enter and stopped on exit."""

    def __init__(self, workdir: Path, servers: int = 2, viser: bool = False, record: str = "off",
                 controller_nice: int = -5):
        self.dir, self.n_servers, self.viser, self.record = Path(workdir), servers, viser, record
        self.controller_nice = controller_nice
        self.endpoint = f"tcp/127.0.0.1:{free_port()}"
        self.router = self.controller = None
        self.servers: list = []
        self.ports: list[int] = []

    # ------------------------------------------------------------ lifecycle
    def __enter__(self) -> Topology:
        self.dir.mkdir(parents=True, exist_ok=True)
        try:
            self.router = start_router(self.endpoint, self.dir / "router.log")
            ctrl_cfg = write_config(client_config(self.endpoint), self.dir / "robot-pc.json5")
            env = {"FOVCAM_RUNS_DIR": str(self.dir / "runs")}
            self.controller = fovcam("controller", "--sim", "--zenoh-config", str(ctrl_cfg), "--record",
                                     self.record, env=env, log=self.dir / "controller.log",
                                     nice=self.controller_nice)
            srv_cfg = write_config(client_config(self.endpoint, DEPLOY / "zenoh" / "console-pc.json5"),
                                   self.dir / "console-pc.json5")
            env.update(FOVCAM_OPERATOR_TOKEN=OPERATOR, FOVCAM_VIEWER_TOKEN=VIEWER, FOVCAM_TOKENS_FILE="")
            for i in range(self.n_servers):
                port = free_port()
                args = ["server", "--zenoh-config", str(srv_cfg), "--port", str(port)]
                self.servers.append(fovcam(*args, *([] if self.viser else ["--no-viser"]), env=env,
                                           log=self.dir / f"server{i}.log"))
                self.ports.append(port)
            self.wait_ready(120.0)
        except BaseException:
            self.__exit__(None, None, None)
            raise
        return self

    def wait_ready(self, timeout_s: float) -> None:
        """Until every server sees the controller online with state at > 50 Hz (rates over 2 s)."""
        deadline = time.monotonic() + timeout_s
        for i in range(self.n_servers):
            while True:
                try:
                    h = self.get(i, "/api/v1/health")
                    if h["controller_online"] and h["state_rate_hz"] > 50:
                        break
                except (OSError, ValueError):
                    pass
                for name, p in self.processes().items():
                    if p.poll() is not None:
                        raise RuntimeError(f"{name} exited {p.returncode}: {tail(self.log(name))}")
                if time.monotonic() > deadline:
                    raise RuntimeError(f"server{i} not ready: {tail(self.log(f'server{i}'))}")
                time.sleep(0.2)

    def __exit__(self, *exc) -> None:
        for p in reversed(self.servers):
            stop(p)
        stop(self.controller)
        stop(self.router)

    def processes(self) -> dict:
        procs = {"router": self.router, "controller": self.controller}
        procs.update({f"server{i}": p for i, p in enumerate(self.servers)})
        return {k: p for k, p in procs.items() if p is not None}

    def log(self, name: str) -> Path:
        return self.dir / f"{name}.log"

    # ------------------------------------------------------------ HTTP
    def url(self, i: int = 0) -> str:
        return f"http://127.0.0.1:{self.ports[i]}"

    def request(self, i: int, method: str, path: str, body: bytes | dict | str | None = None,
                token: str = OPERATOR, content_type: str = "application/json") -> tuple[int, object]:
        """(status, decoded JSON or text) of one request to server ``i``."""
        if isinstance(body, dict):
            body = json.dumps(body)
        data = body.encode() if isinstance(body, str) else body
        headers = {"Authorization": f"Bearer {token}", "Content-Type": content_type}
        req = urllib.request.Request(self.url(i) + path, data=data, method=method, headers=headers)
        try:
            with urllib.request.urlopen(req, timeout=10) as r:
                status, raw, ctype = r.status, r.read(), r.headers.get("content-type", "")
        except urllib.error.HTTPError as e:
            status, raw, ctype = e.code, e.read(), e.headers.get("content-type", "")
        return status, json.loads(raw) if ctype.startswith("application/json") else raw.decode()

    def get(self, i: int, path: str, token: str = VIEWER):
        status, out = self.request(i, "GET", path, token=token)
        if status != 200:
            raise ValueError(f"GET {path} on server{i}: {status} {out}")
        return out

    def post(self, i: int, path: str, body=None, **kw):
        return self.request(i, "POST", path, body, **kw)

    def state(self, i: int) -> dict:
        return self.get(i, "/api/v1/state")
