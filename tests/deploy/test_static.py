"""Static checks of deploy/: compose, Zenoh configs, systemd units, Dockerfile, Caddyfile."""

from __future__ import annotations

import configparser
import re
import shlex
import subprocess
import sys

import json5
import pytest
import yaml
import zenoh

from tests.deploy.procs import DEPLOY

ROOT = DEPLOY.parent
GENERATED = {"certs", "secrets"}  # made by make-certs.sh / the operator, never committed


@pytest.fixture(scope="module")
def subcommands() -> set[str]:
    out = subprocess.run([sys.executable, "-m", "controller.cli", "--help"], capture_output=True, text=True,
                         timeout=60).stdout
    return set(re.findall(r"^    (\w+)", out, re.M))


@pytest.fixture(scope="module")
def compose() -> dict:
    return yaml.safe_load((DEPLOY / "compose.yaml").read_text())


def zcfg(name: str) -> dict:
    return json5.loads((DEPLOY / "zenoh" / name).read_text())


def test_compose_services_commands_ports(compose, subcommands):
    s = compose["services"]
    assert set(s) == {"zenohd", "controller", "server"}
    assert s["zenohd"]["image"].startswith("eclipse/zenoh:")
    assert s["controller"]["command"][:2] == ["controller", "--sim"]
    assert s["server"]["command"][0] == "server"
    srv = s["server"]["command"]
    assert srv[srv.index("--host") + 1] == "0.0.0.0" and srv[srv.index("--port") + 1] == "8000"
    assert any(p.endswith(":8000:8000") for p in s["server"]["ports"])
    assert any("7448" in p for p in s["zenohd"]["ports"])
    assert s["controller"]["network_mode"] == "service:zenohd"  # reaches the router over loopback TLS
    for name in ("controller", "server"):
        hc = s[name]["healthcheck"]
        assert hc["test"][0] == "CMD" and hc["interval"] and hc["retries"] >= 1
        assert s[name]["restart"] == "unless-stopped"
        assert s[name]["command"][0] in subcommands | {"server"}, s[name]["command"]
    assert "health" in s["controller"]["healthcheck"]["test"] and "health" in subcommands
    assert "/api/v1/health" in " ".join(s["server"]["healthcheck"]["test"])


def test_compose_commands_exist_and_files_are_in_deploy(compose, subcommands):
    """Every fovcam sub-command compose runs exists; every mounted file is in deploy/."""
    for name, svc in compose["services"].items():
        cmd = svc.get("command", [])
        if name != "zenohd" and cmd[0] != "server":
            assert cmd[0] in subcommands, (name, cmd)
        mounts = {v.split(":")[1]: v.split(":")[0] for v in svc.get("volumes", []) if v.startswith("./")}
        for _inside, host in mounts.items():
            rel = host[2:]
            if rel.split("/")[0] in GENERATED:
                continue
            assert (DEPLOY / rel).exists(), f"{name}: {host} is not in deploy/"
        for i, arg in enumerate(cmd):  # config paths passed on the command line are mounted from deploy/
            if arg in ("--zenoh-config", "-c"):
                assert cmd[i + 1] in mounts, (name, cmd[i + 1])
                assert (DEPLOY / mounts[cmd[i + 1]][2:]).is_file()


def test_controller_health_command_parses(subcommands):
    out = subprocess.run([sys.executable, "-m", "controller.cli", "health", "--help"], capture_output=True,
                         text=True, timeout=60)
    assert out.returncode == 0 and "--zenoh-config" in out.stdout


@pytest.mark.parametrize("name", ["router.json5", "robot-pc.json5", "console-pc.json5"])
def test_zenoh_configs_load_in_zenoh(name):
    zenoh.Config.from_file(str(DEPLOY / "zenoh" / name))  # the 1.10.2 schema validates every field and enum
    c = zcfg(name)
    assert c["scouting"]["multicast"]["enabled"] is False and c["scouting"]["gossip"]["enabled"] is False


def test_zenoh_configs_are_what_fovcam_bus_prints():
    """deploy/zenoh/*.json5 are the output of ``fovcam bus``: the rights have one home."""
    for name, argv in (("router.json5", ["router-config", "--certs", "/etc/fovcam/certs"]),
                       ("robot-pc.json5", ["config", "--role", "controller", "--certs", "/etc/fovcam/certs",
                                           "--connect", "tls/localhost:7448"]),
                       ("console-pc.json5", ["config", "--role", "console", "--certs", "/etc/fovcam/certs",
                                             "--connect", "tls/robot-pc:7448"])):
        out = subprocess.run([sys.executable, "-m", "controller.cli", "bus", *argv], capture_output=True,
                             text=True, timeout=60, check=True).stdout
        assert zcfg(name) == json5.loads(out), name


def test_zenoh_modes_and_endpoints():
    r, robot, console = zcfg("router.json5"), zcfg("robot-pc.json5"), zcfg("console-pc.json5")
    assert r["mode"] == "router" and robot["mode"] == "client" and console["mode"] == "client"
    assert r["listen"]["endpoints"] == ["tls/0.0.0.0:7448"]  # no plain tcp listener, not even on loopback
    assert robot["connect"]["endpoints"] == ["tls/localhost:7448"]
    assert console["connect"]["endpoints"] == ["tls/robot-pc:7448"]
    tls = r["transport"]["link"]["tls"]
    assert tls["enable_mtls"] and all(tls[k].startswith("/etc/fovcam/certs/") for k in
                                      ("root_ca_certificate", "listen_certificate", "listen_private_key"))
    for c, role in ((robot, "controller"), (console, "console")):
        ctls = c["transport"]["link"]["tls"]
        assert ctls["enable_mtls"] and ctls["connect_certificate"] == f"/etc/fovcam/certs/{role}.pem"
        assert c["connect"]["timeout_ms"] == -1 and c["connect"]["exit_on_failure"] is False  # re-join a router


def test_router_acl_gives_each_role_only_its_rights():
    acl = zcfg("router.json5")["access_control"]
    assert acl["enabled"] is True and acl["default_permission"] == "deny"
    rules = {r["id"]: r for r in acl["rules"]}
    subjects = {s["id"]: s for s in acl["subjects"]}
    granted: dict[str, set] = {}
    for pol in acl["policies"]:
        for sid in pol["subjects"]:
            granted.setdefault(sid, set()).update(pol["rules"])
    assert set(subjects) == {"controller", "console", "viewer", "twin", "robot"}
    assert all(s["link_protocols"] == ["tls"] and s["cert_common_names"] and set(s) == {
        "id", "link_protocols", "cert_common_names"} for s in subjects.values())  # by certificate only

    def who(message: str, flow: str, key: str) -> set[str]:
        return {sid for sid, rids in granted.items() for rid in rids
                if message in rules[rid]["messages"] and flow in rules[rid]["flows"] and key in rules[rid]["key_exprs"]}

    assert who("query", "ingress", "fovcam/*/cmd/**") == {"console"}
    assert who("declare_queryable", "ingress", "fovcam/*/cmd/**") == {"controller"}
    assert who("put", "ingress", "fovcam/*/**") == {"controller"}
    assert who("liveliness_token", "ingress", "fovcam/*/**") == {"controller"}
    assert who("put", "ingress", "fovcam/*/twin/**") == {"twin"}
    assert who("declare_subscriber", "ingress", "fovcam/*/**") == set(subjects) - {"robot"}  # all but the robot read
    for k in ("r1/joint_states", "r2/joint_states"):  # only the robot publishes joint states, only the controller reads them
        assert who("put", "ingress", k) == {"robot"} and who("declare_subscriber", "ingress", k) == {"controller"}
    for k in ("r1/forward_velocity_controller/commands", "r2/forward_velocity_controller/commands"):
        assert who("put", "ingress", k) == {"controller"} and who("declare_subscriber", "ingress", k) == {"robot"}


def _unit(name: str) -> configparser.ConfigParser:
    cp = configparser.ConfigParser(strict=False, interpolation=None)
    cp.optionxform = str
    cp.read_string((DEPLOY / "systemd" / name).read_text())
    return cp


@pytest.mark.parametrize("name,sub", [("fovcam-controller.service", "controller"),
                                      ("fovcam-server.service", "server")])
def test_systemd_units(name, sub, subcommands):
    u = _unit(name)
    svc = u["Service"]
    argv = shlex.split(svc["ExecStart"])
    assert argv[0].endswith("/bin/fovcam") and argv[1] == sub
    assert sub in subcommands or sub == "server"  # server: the other branch
    if "--zenoh-config" in argv:
        cfg = argv[argv.index("--zenoh-config") + 1]
        assert (DEPLOY / "zenoh" / cfg.rsplit("/", 1)[-1]).is_file(), cfg
    assert svc["User"] == "fovcam" and svc["Restart"] == "on-failure" and float(svc["RestartSec"]) > 0
    for k in ("NoNewPrivileges", "ProtectSystem", "ProtectHome", "PrivateTmp", "RestrictSUIDSGID"):
        assert svc[k] in ("yes", "strict"), k
    assert svc["KillSignal"] == "SIGTERM" and u["Install"]["WantedBy"] == "multi-user.target"
    if sub == "server":
        assert "--host 127.0.0.1" in svc["ExecStart"]  # behind Caddy; widened only by config


def test_dockerfile():
    text = (ROOT / "Dockerfile").read_text()
    lines = [ln.strip() for ln in text.splitlines() if ln.strip() and not ln.strip().startswith("#")]
    assert lines[0].startswith("FROM python:3.11-slim")
    users = [ln.split()[1] for ln in lines if ln.startswith("USER ")]
    assert users and users[-1] not in ("root", "0")
    assert re.search(r"torch==2\.13\.0", text) and "download.pytorch.org/whl/cpu" in text
    assert "torchvision" not in text.replace("never torchvision", "")
    hc = " ".join(ln for ln in lines if ln.startswith("HEALTHCHECK") or ln.startswith("CMD ["))
    assert "HEALTHCHECK" in text and "fovcam\", \"health" in hc
    assert (ROOT / ".dockerignore").read_text().count(".venv")


def test_caddyfile_proxies_viser_and_websockets():
    text = (DEPLOY / "caddy" / "Caddyfile").read_text()
    assert "reverse_proxy 127.0.0.1:8000" in text and "/viser*" in text and "flush_interval -1" in text


def test_readme_covers_operations():
    text = (DEPLOY / "README.md").read_text()
    for word in ("FOVCAM_OPERATOR_TOKEN", "FOVCAM_VIEWER_TOKEN", "FOVCAM_TOKENS_FILE", "7447", "7448", "8000",
                 "rotate", "viewer", "Faults"):
        assert word in text, word


def _exported_series() -> set[str]:
    """Sample names of one /metrics rendering of an app whose store holds a controller state."""
    from controller.bus.messages import State
    from server.main import create_app
    from server.settings import Settings

    app = create_app(Settings(tokens={}, enable_viser=False))
    app.state.store.put("state", State(t=1.0, q=[0.0] * 16, q_dot=[0.0] * 16).to_json().encode())
    app.state.metrics.command("mode", "accepted")
    app.state.metrics.http.labels("GET", "/metrics", "200").inc()
    return set(re.findall(r"^(\w+)", app.state.metrics.render().decode(), re.M))


def test_prometheus_scrape_config_and_alerts_use_real_series():
    cfg = yaml.safe_load((DEPLOY / "prometheus" / "prometheus.yml").read_text())
    jobs = cfg["scrape_configs"]
    assert jobs and all(j["metrics_path"] == "/metrics" and j["authorization"]["type"] == "Bearer" for j in jobs)
    assert {t for j in jobs for sc in j["static_configs"] for t in sc["targets"]} >= {"127.0.0.1:8000"}
    rules = yaml.safe_load((DEPLOY / "prometheus" / "alerts.yml").read_text())["groups"][0]["rules"]
    used = {m for r in rules for m in re.findall(r"\bfovcam_\w+", r["expr"])}
    exported = _exported_series()
    assert used and used <= exported, used - exported
    readme = (DEPLOY / "README.md").read_text()
    documented = set(re.findall(r"`(fovcam_\w+?)(?:\{[^}]*\})?`", readme))
    assert {s for s in exported if s.startswith("fovcam_")} <= documented, exported - documented
