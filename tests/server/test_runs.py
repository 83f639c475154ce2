"""Runs are served only as regular files directly inside the runs folder: symlinks (even pointing
inside), FIFOs, directories and path tricks are 404, and listing hides them."""

from __future__ import annotations

import os

import httpx

from tests.server.harness import VIEWER, auth, light_console

MCAP = b"\x89MCAP0\r\n" + b"\x00" * 100


def test_runs_only_regular_files_inside_the_folder(tmp_path):
    runs, outside = tmp_path / "runs", tmp_path / "secret.mcap"
    runs.mkdir()
    (runs / "real.mcap").write_bytes(MCAP)
    outside.write_bytes(b"operator secrets")
    (runs / "inside-link.mcap").symlink_to(runs / "real.mcap")
    (runs / "outside-link.mcap").symlink_to(outside)
    (runs / "dir-link.mcap").symlink_to(tmp_path)
    os.mkfifo(runs / "fifo.mcap")
    (runs / "folder.mcap").mkdir()
    (runs / ".hidden.mcap").write_bytes(MCAP)
    with light_console(runs_dir=runs) as c, httpx.Client(base_url=c.url, headers=auth(VIEWER)) as h:
        assert [r["id"] for r in h.get("/api/v1/runs").json()] == ["real"]
        r = h.get("/api/v1/runs/real/mcap")
        assert r.status_code == 200 and r.content == MCAP and r.headers["content-length"] == str(len(MCAP))
        assert h.get("/api/v1/runs/real").json()["size_bytes"] == len(MCAP)
        bad = ["inside-link", "outside-link", "dir-link", "fifo", "folder", ".hidden", "..%2Fsecret",
               "%2E%2E%2Fsecret", "..", "real.mcap%00", "runs%2Freal"]
        for rid in bad:
            for suffix in ("", "/mcap"):
                r = h.get(f"/api/v1/runs/{rid}{suffix}")
                assert r.status_code == 404, (rid, suffix, r.status_code, r.text)
                assert b"operator secrets" not in r.content
