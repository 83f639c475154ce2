"""The wheel, installed non-editable into a fresh venv, serves the console page (what the Dockerfile's
``pip install .`` gives): ``pip wheel . --no-deps``, a new venv, ``pip install --no-deps`` the wheel,
then ``fovcam server`` from a directory outside the repo; GET / and every module the page imports.

The heavy dependencies are not installed again: after the wheel is in, a ``.pth`` file adds this
interpreter's site-packages behind the venv's own (``site.addsitedir``, so their ``.pth`` files run:
proxsuite is found through cmeel's). An editable install of the repo there is found after the
venv's own packages; the test checks that ``controller`` and ``server`` come from the wheel.
"""

from __future__ import annotations

import os
import re
import shutil
import signal
import site as site_mod
import socket
import subprocess
import sys
import sysconfig
import time
from pathlib import Path

import httpx
import pytest

pytestmark = pytest.mark.slow

REPO = Path(__file__).resolve().parents[2]
# what the build needs; the rest (tests, bench, deploy, docs, caches) stays out, as in .dockerignore
SKIP = {".git", ".venv", "build", "dist", "runs", "tests", "bench", "deploy", "docs", ".pytest_cache",
        ".hypothesis", "test-artifacts", "out", "node_modules"}


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _run(cmd: list[str], timeout: float, **kw) -> subprocess.CompletedProcess:
    r = subprocess.run(cmd, capture_output=True, text=True, timeout=timeout, **kw)
    assert r.returncode == 0, f"{' '.join(map(str, cmd))} exited {r.returncode}:\n{r.stdout[-2000:]}\n{r.stderr[-3000:]}"
    return r


def _build_wheel(tmp: Path) -> Path:
    src = tmp / "src"
    shutil.copytree(REPO, src, ignore=lambda d, names: [
        n for n in names if (Path(d) == REPO and n in SKIP) or n == "__pycache__" or n.endswith(".egg-info")])
    try:  # no network needed when this interpreter can build (setuptools ≥ 68 builds wheels itself)
        import setuptools

        offline = int(setuptools.__version__.split(".")[0]) >= 68
    except ImportError:
        offline = False
    cmd = [sys.executable, "-m", "pip", "wheel", str(src), "--no-deps", "-q", "-w", str(tmp / "dist")]
    _run(cmd + (["--no-build-isolation"] if offline else []), timeout=300)
    (wheel,) = (tmp / "dist").glob("fovcam-*.whl")
    return wheel


def _venv(tmp: Path, wheel: Path) -> Path:
    venv = tmp / "venv"
    _run([sys.executable, "-m", "venv", str(venv)], timeout=120)
    py = venv / "bin" / "python"
    _run([str(venv / "bin" / "pip"), "install", "--no-deps", "--no-index", "-q", str(wheel)], timeout=300,
         env=_clean_env())
    site = _run([str(py), "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])"], timeout=60,
                env=_clean_env()).stdout.strip()
    # this interpreter's site-packages (a venv's own, or the system's): `venv --system-site-packages`
    # would only reach the base interpreter's, which lacks the dependencies when they live in a venv
    deps = dict.fromkeys([*site_mod.getsitepackages(), *(sysconfig.get_paths()[k] for k in ("purelib", "platlib"))])
    (Path(site) / "zz_fovcam_test_deps.pth").write_text("".join(f"import site; site.addsitedir({p!r})\n" for p in deps))
    return venv


def _clean_env() -> dict:
    env = {k: v for k, v in os.environ.items()
           if not k.startswith(("FOVCAM_", "PYTHON", "VIRTUAL_ENV")) and k != "PIP_REQUIRE_VIRTUALENV"}
    return dict(env, PYTHONUNBUFFERED="1", PYTHONDONTWRITEBYTECODE="1")


def _stop_group(p: subprocess.Popen) -> None:
    """SIGTERM the process group the server leads (children included), SIGKILL what is left after 10 s."""
    for sig, wait in ((signal.SIGTERM, 10), (signal.SIGKILL, 5)):
        try:
            os.killpg(p.pid, sig)
        except ProcessLookupError:
            return
        try:
            p.wait(wait)
        except subprocess.TimeoutExpired:
            continue
        try:  # the leader is gone: take any child still in the group with it
            os.killpg(p.pid, signal.SIGKILL)
        except ProcessLookupError:
            pass
        return


def test_wheel_serves_the_console(tmp_path):
    t0 = time.monotonic()
    wheel = _build_wheel(tmp_path)
    venv = _venv(tmp_path, wheel)
    env = _clean_env()
    where = _run([str(venv / "bin" / "python"), "-c",
                  "import controller, server.settings as s; print(controller.__file__); print(s.STATIC_DIR)"],
                 timeout=60, env=env, cwd=tmp_path).stdout.split()
    assert all(Path(p).is_relative_to(venv) for p in where), f"not imported from the wheel: {where}"

    run = tmp_path / "run"  # outside the repo: the page must come from the installed package
    run.mkdir()
    port, zport = free_port(), free_port()
    log = tmp_path / "server.log"
    with open(log, "wb") as out:
        p = subprocess.Popen([str(venv / "bin" / "fovcam"), "server", "--host", "127.0.0.1", "--port", str(port),
                              "--endpoint", f"tcp/127.0.0.1:{zport}", "--no-viser"],
                             cwd=run, env=env, stdout=out, stderr=subprocess.STDOUT, start_new_session=True)
    url = f"http://127.0.0.1:{port}"
    try:
        deadline, page = time.monotonic() + 90, None
        while time.monotonic() < deadline and p.poll() is None:
            try:
                page = httpx.get(url + "/", timeout=2)
                break
            except httpx.TransportError:
                time.sleep(0.2)
        assert page is not None, f"server did not answer (exit {p.poll()}):\n{log.read_text(errors='replace')[-3000:]}"
        assert page.status_code == 200 and "<title>fovcam console</title>" in page.text
        # every module the page loads, and what they import, transitively
        todo = re.findall(r'<script[^>]*type="module"[^>]*src="([^"]+)"', page.text)
        assert todo, "no module script in the page"
        seen: set[str] = set()
        while todo:
            path = todo.pop()
            if path in seen:
                continue
            seen.add(path)
            r = httpx.get(url + path, timeout=5)
            assert r.status_code == 200, f"GET {path}: {r.status_code}"
            assert "javascript" in r.headers["content-type"], (path, r.headers["content-type"])
            todo += re.findall(r'^\s*import\s[^"\']*["\'](/static/[^"\']+)["\']', r.text, re.M)
        assert {"/static/app.js", "/static/js/api.js"} <= seen
        css = re.findall(r'<link[^>]*href="(/static/[^"]+\.css)"', page.text)
        assert css and all(httpx.get(url + c, timeout=5).status_code == 200 for c in css)
    finally:
        _stop_group(p)
    assert p.poll() is not None
    print(f"wheel test: {time.monotonic() - t0:.1f} s, modules {sorted(seen)}")
