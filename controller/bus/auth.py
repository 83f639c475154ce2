"""Who may join the bus and what each role may say: Zenoh user/password + access control.

One *secrets file* (JSON, mode 0600, in a 0700 directory) holds a random password per role and
the endpoint; beside it the controller's Zenoh ``dictionary_file`` (``user:password`` lines of
the roles that may connect to it) and, by default, the Unix socket the controller listens on.
What each role may say is :mod:`controller.bus.rights` (the controller's ACL, by username).

A session without a listed user and the right password cannot connect at all (Zenoh closes
the link during the handshake). A credentialed connector also refuses a listener that cannot
verify its password, so a process squatting on the endpoint without the dictionary gets no
console. ``$FOVCAM_BUS_SECRETS`` names the secrets file; without it the controller uses (or
creates) :func:`default_secrets_path` and the other roles use it if it exists.
"""

from __future__ import annotations

import atexit
import json
import logging
import os
import secrets as _secrets
import shutil
import tempfile
from dataclasses import dataclass
from pathlib import Path

from controller.bus.rights import ROLES, peer_access_control

# roles every secrets file has had since version 1; newer roles (robot) may be missing from an older
# file, and then simply cannot join (its dictionary has no line for them)
REQUIRED_ROLES = ("controller", "console", "viewer", "twin")

log = logging.getLogger(__name__)

CLIENT_ROLES = ROLES[1:]
SECRETS_ENV = "FOVCAM_BUS_SECRETS"
SECRETS_NAME, DICT_NAME, SOCKET_NAME = "bus.json", "bus.dict", "bus.sock"
SCHEMA = "fovcam.bus.secrets"


class BusAuthError(RuntimeError):
    """A secrets file or directory that is missing, malformed, or readable by others."""


def runtime_dir(system: str) -> Path:
    """``$XDG_RUNTIME_DIR/fovcam/<system>`` (else ``<tmp>/fovcam-<uid>/<system>``)."""
    base = os.environ.get("XDG_RUNTIME_DIR")
    root = Path(base) / "fovcam" if base and Path(base).is_dir() else Path(tempfile.gettempdir()) / f"fovcam-{os.getuid()}"
    return root / system


def default_secrets_path(system: str) -> Path:
    return runtime_dir(system) / SECRETS_NAME


def private_dir(path: Path) -> Path:
    """Create ``path`` (and missing parents) 0700; refuse one owned by another user or open to others."""
    path = Path(path)
    for p in [*reversed(path.parents[: len(path.parts) - 1]), path]:
        if p.exists():
            continue
        try:
            p.mkdir(mode=0o700)
        except FileExistsError:
            pass
    _check_private(path, dir_=True)
    return path


def _check_private(path: Path, dir_: bool = False) -> None:
    st = path.lstat()
    kind = "directory" if dir_ else "file"
    if path.is_symlink() or (dir_ and not path.is_dir()) or (not dir_ and not path.is_file()):
        raise BusAuthError(f"{path}: not a plain {kind}")
    if st.st_uid != os.getuid():
        raise BusAuthError(f"{path}: owned by uid {st.st_uid}, not by this user ({os.getuid()})")
    if st.st_mode & 0o077:
        raise BusAuthError(f"{path}: mode {st.st_mode & 0o777:o} lets others in; must be 0{700 if dir_ else 600}")


def _write_private(path: Path, text: str) -> None:
    """Write ``text`` to ``path`` atomically, mode 0600 from the start."""
    tmp = path.with_name(f".{path.name}.{_secrets.token_hex(4)}")
    fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL | os.O_NOFOLLOW, 0o600)
    with os.fdopen(fd, "w") as f:
        f.write(text)
    os.replace(tmp, path)


@dataclass(frozen=True)
class BusSecrets:
    """A loaded secrets file: ``endpoint``, ``passwords`` by role, the controller's dictionary."""

    path: Path
    system: str
    endpoint: str
    passwords: dict

    @property
    def directory(self) -> Path:
        return self.path.parent

    @property
    def dictionary_file(self) -> Path:
        return self.directory / DICT_NAME

    def env(self) -> dict[str, str]:
        """The environment that hands these secrets to a child process."""
        return {SECRETS_ENV: str(self.path)}

    def remove(self) -> None:
        """Delete the secrets, the dictionary and the socket (and the directory if then empty)."""
        for name in (SECRETS_NAME, DICT_NAME, SOCKET_NAME):
            (self.directory / name).unlink(missing_ok=True)
        try:
            self.directory.rmdir()
        except OSError:
            pass


def create_secrets(system: str, directory: str | Path | None = None, endpoint: str | None = None) -> BusSecrets:
    """Fresh random passwords for every role in ``directory`` (0700; default :func:`runtime_dir`).

    ``endpoint`` defaults to the Unix socket ``unixsock-stream/<directory>/bus.sock``.
    """
    d = private_dir(Path(directory) if directory is not None else runtime_dir(system))
    endpoint = endpoint or f"unixsock-stream/{d / SOCKET_NAME}"
    passwords = {r: _secrets.token_urlsafe(24) for r in ROLES}
    _write_private(d / DICT_NAME, "".join(f"{r}:{passwords[r]}\n" for r in CLIENT_ROLES))
    doc = {"schema": SCHEMA, "version": 1, "system": system, "endpoint": endpoint, "passwords": passwords}
    _write_private(d / SECRETS_NAME, json.dumps(doc, indent=1) + "\n")
    return BusSecrets(d / SECRETS_NAME, system, endpoint, passwords)


def session_secrets(system: str, endpoint: str | None = None) -> BusSecrets:
    """Secrets for one ``fovcam up`` session in a fresh private directory, removed at exit."""
    d = Path(tempfile.mkdtemp(prefix="up-", dir=private_dir(runtime_dir(system))))
    s = create_secrets(system, d, endpoint)
    atexit.register(shutil.rmtree, d, True)
    return s


def load_secrets(path: str | Path) -> BusSecrets:
    """Read a secrets file; refuse one (or its directory) that others may read."""
    path = Path(path)
    if not path.exists():
        raise BusAuthError(f"{path}: no such secrets file")
    _check_private(path)
    _check_private(path.parent, dir_=True)
    try:
        d = json.loads(path.read_text())
        if d.get("schema") != SCHEMA or d.get("version") != 1:
            raise ValueError(f"schema must be {SCHEMA!r} version 1")
        pw = d["passwords"]
        if not all(isinstance(pw.get(r), str) and len(pw[r]) >= 16 for r in REQUIRED_ROLES):
            raise ValueError(f"passwords: need one of >= 16 characters for each of {REQUIRED_ROLES}")
        if not all(isinstance(pw[r], str) and len(pw[r]) >= 16 for r in pw if r in ROLES):
            raise ValueError("passwords: each must be a string of >= 16 characters")
        return BusSecrets(path, str(d["system"]), str(d["endpoint"]), dict(pw))
    except (ValueError, KeyError, TypeError, AttributeError) as e:
        raise BusAuthError(f"{path}: not a fovcam bus secrets file ({e})") from None


def find_secrets(role: str, system: str, explicit: str | Path | None = None,
                 create: bool = False) -> BusSecrets | None:
    """The secrets a process of ``role`` uses: ``explicit``, else ``$FOVCAM_BUS_SECRETS``, else the
    default file of ``system`` (created when ``create``, i.e. for a controller); None if none."""
    if role not in ROLES:
        raise ValueError(f"role must be one of {ROLES}, got {role!r}")
    path = explicit or os.environ.get(SECRETS_ENV)
    if path:
        return load_secrets(path)
    p = default_secrets_path(system)
    if p.exists():
        return load_secrets(p)
    if create:
        s = create_secrets(system)
        log.info("bus secrets created in %s (hand %s=%s to consoles)", s.directory, SECRETS_ENV, s.path)
        return s
    return None


def credentials(secrets: BusSecrets, role: str) -> dict:
    """``transport/auth/usrpwd`` for ``role`` (the controller's adds its dictionary file)."""
    if role not in secrets.passwords:  # a file made before the role existed: that role cannot join
        raise BusAuthError(f"{secrets.path}: no password for role {role!r} (made by an older fovcam): "
                           "delete it and restart the controller to make a new one")
    up = {"user": role, "password": secrets.passwords[role]}
    if role == "controller":
        up["dictionary_file"] = str(secrets.dictionary_file)
    return up


def role_config(secrets: BusSecrets, role: str, endpoint: str | None = None, mode: str = "peer",
                system: str | None = None, robot_keys=None) -> dict:
    """The whole Zenoh config (a dict for JSON5) of a process of ``role``: the controller listens on
    ``endpoint`` (default the secrets' endpoint) with its dictionary and the ACL of ``system``
    (default the secrets'; ``robot_keys``: the robot bridge's keys, see
    :func:`~controller.bus.rights.role_rights`), the others connect."""
    ep = endpoint or secrets.endpoint
    listen = role == "controller"
    cfg = {
        "mode": mode,
        "listen": {"endpoints": [ep] if listen else []},
        "connect": {"endpoints": [] if listen else [ep]},
        "scouting": {"multicast": {"enabled": False}, "gossip": {"enabled": False}},
        "transport": {"auth": {"usrpwd": credentials(secrets, role)}},
    }
    if listen:
        cfg["access_control"] = peer_access_control(system or secrets.system, robot_keys)
    return cfg


def apply_credentials(cfg, secrets: BusSecrets, role: str, acl: bool = True, system: str | None = None,
                      robot_keys=None) -> None:
    """Add ``role``'s credentials to a loaded ``zenoh.Config`` (``--zenoh-config``); a controller's
    also gets the ACL when ``acl`` (i.e. the file sets no ``access_control`` of its own)."""
    cfg.insert_json5("transport/auth/usrpwd", json.dumps(credentials(secrets, role)))
    if role == "controller" and acl:
        cfg.insert_json5("access_control", json.dumps(peer_access_control(system or secrets.system, robot_keys)))


def remove_stale_socket(endpoint: str) -> None:
    """Before listening on ``unixsock-stream/<path>``: remove a socket left by a killed controller
    (only a socket, only our own, only in a private directory)."""
    if not endpoint.startswith("unixsock-stream/"):
        return
    p = Path(endpoint[len("unixsock-stream/"):].split("#")[0].split("?")[0])
    try:
        st = p.lstat()
    except FileNotFoundError:
        return
    import stat

    if not stat.S_ISSOCK(st.st_mode) or st.st_uid != os.getuid():
        return
    import socket

    _check_private(p.parent, dir_=True)
    with socket.socket(socket.AF_UNIX) as s:
        try:
            s.connect(str(p))
            return  # someone listens: leave it (opening the session will then fail)
        except OSError:
            pass
    p.unlink()


__all__ = ["BusAuthError", "BusSecrets", "CLIENT_ROLES", "ROLES", "SECRETS_ENV",
           "apply_credentials", "create_secrets", "default_secrets_path", "find_secrets", "load_secrets",
           "role_config", "runtime_dir", "session_secrets"]
