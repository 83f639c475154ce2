"""Who may say what on the bus: one table of role rights, two Zenoh ACLs made from it.

=========== ==================================================================================
role        rights (keys under ``fovcam/<system>/``)
=========== ==================================================================================
controller  publishes ``**`` (state, frames, camera, tip, params, events, lease), holds ``alive``,
            serves ``cmd/**``
console     queries ``cmd/**``
viewer      nothing beyond reading
twin        publishes ``twin/**``
robot       the ROS 2 bridge (zenoh-bridge-ros2dds) of the robots and the camera: publishes only
            the joint-state keys and the camera's image key and subscribes only to the
            velocity-command keys, all *outside* ``fovcam/`` (``r1/joint_states``,
            ``camera/image_raw/compressed``, ``r1/forward_velocity_controller/commands``, ...: the
            rig's ``[driver]`` and ``[camera.source]``); reads nothing of the bus
=========== ==================================================================================

Every role but ``robot`` reads (subscribes to, and sees the liveliness of) ``fovcam/<system>/**``.
Only the controller may publish the command keys and subscribe to the joint states and images. Nothing else
is allowed: both ACLs are default deny. The robot keys default to the conventions of
:mod:`controller.bus.keys` (:data:`DEFAULT_ROBOT_STATE_KEYS`, :data:`DEFAULT_ROBOT_COMMAND_KEYS`);
a rig with other keys passes them as ``robot_keys`` (:func:`role_rights`).

- :func:`peer_access_control`: the controller's own session on one machine (``fovcam up``), which
  the other roles join as peers; subjects are the authenticated usernames
  (:mod:`controller.bus.auth`). The controller is the listener, so its rules are the others'.
- :func:`router_access_control`: a Zenoh router (``zenohd``, ``fovcam router``) between hosts;
  subjects are the certificate common names of mutual-TLS links (deploy/make-certs.sh), one list per
  role, so a viewer's certificate can neither query nor serve ``cmd/**`` nor publish telemetry.

Flows are the ACL owner's: *ingress* is what a subject sends in, *egress* what is sent out to it.
"""

from __future__ import annotations

from dataclasses import dataclass

from controller.bus.keys import CAMERA_IMAGE_KEY, ROBOT_NAMESPACES, joint_state_key, velocity_command_key

ROLES = ("controller", "console", "viewer", "twin", "robot")
DEFAULT_ROBOT_STATE_KEYS = (*(joint_state_key(ns) for ns in ROBOT_NAMESPACES), CAMERA_IMAGE_KEY)  # what the robot side puts
DEFAULT_ROBOT_COMMAND_KEYS = tuple(velocity_command_key(ns) for ns in ROBOT_NAMESPACES)
READ_IN = ("declare_subscriber", "declare_liveliness_subscriber", "liveliness_query")
READ_OUT = ("put", "delete", "liveliness_token")


@dataclass(frozen=True)
class Rights:
    """Keys (relative to ``fovcam/<system>/``) a role may publish (put, delete, liveliness token),
    serve (declare a queryable and reply) and query; whether it reads the bus (``reads_bus``); and,
    for the robot bridge, the absolute keys of the joint states it publishes (``states``) and of the
    commands it subscribes to (``commands``)."""

    publish: tuple[str, ...] = ()
    serve: tuple[str, ...] = ()
    query: tuple[str, ...] = ()
    reads_bus: bool = True
    states: tuple[str, ...] = ()
    commands: tuple[str, ...] = ()


ROLE_RIGHTS: dict[str, Rights] = {
    "controller": Rights(publish=("**",), serve=("cmd/**",)),
    "console": Rights(query=("cmd/**",)),
    "viewer": Rights(),
    "twin": Rights(publish=("twin/**",)),
    "robot": Rights(reads_bus=False, states=DEFAULT_ROBOT_STATE_KEYS, commands=DEFAULT_ROBOT_COMMAND_KEYS),
}


def role_rights(robot_keys: tuple[tuple[str, ...], tuple[str, ...]] | None = None) -> dict[str, Rights]:
    """:data:`ROLE_RIGHTS`, the robot's keys replaced by ``robot_keys = (state keys, command keys)``
    (a rig's ``[driver]``; None: the defaults)."""
    table = dict(ROLE_RIGHTS)
    if robot_keys is not None:
        states, commands = (tuple(k) for k in robot_keys)
        for k in (*states, *commands):
            if k.split("/")[0] == "fovcam" or "*" in k or "$" in k:
                raise ValueError(f"robot key {k!r}: must be a plain key outside fovcam/")
        table["robot"] = Rights(reads_bus=False, states=states, commands=commands)
    return table

DEFAULT_COMMON_NAMES: dict[str, tuple[str, ...]] = {
    "controller": ("controller.fovcam.lan",),
    "console": ("console-1.fovcam.lan",),
    "viewer": ("viewer-1.fovcam.lan",),
    "twin": ("twin-1.fovcam.lan",),
    "robot": ("robot-1.fovcam.lan",),
}
"""The certificate common names deploy/make-certs.sh gives each role by default."""


def _rule(rid: str, flow: str, messages, keys) -> dict:
    return {"id": rid, "permission": "allow", "flows": [flow], "messages": list(messages), "key_exprs": list(keys)}


def _keys(base: str, rel: tuple[str, ...]) -> list[str]:
    return [f"{base}/{k}" for k in rel]


def _acl(rules: list[dict], subjects: list[dict], policies: list[dict]) -> dict:
    return {"enabled": True, "default_permission": "deny", "rules": rules, "subjects": subjects,
            "policies": policies}


def peer_access_control(system: str, robot_keys: tuple[tuple[str, ...], tuple[str, ...]] | None = None) -> dict:
    """The controller session's ACL (default deny, subjects by authenticated username): every
    other role but the robot reads; each one's publish/query rights of :data:`ROLE_RIGHTS` come in
    as ingress, the controller's own serving goes out to those who may query; the robot's joint
    states come in and the commands go out to it, on its keys only (``robot_keys``: see
    :func:`role_rights`)."""
    table = role_rights(robot_keys)
    base = f"fovcam/{system}"
    rules = [_rule("read-in", "ingress", READ_IN, ["fovcam/**"]),
             _rule("read-out", "egress", READ_OUT, [f"{base}/**"])]
    readers = [r for r in ROLES if r != "controller" and table[r].reads_bus]
    subjects, policies = [{"id": "readers", "usernames": readers}], []
    policies.append({"id": "read", "rules": ["read-in", "read-out"], "subjects": ["readers"]})
    served = _keys(base, table["controller"].serve)
    for role in ROLES[1:]:
        r, ids = table[role], []
        if r.publish:
            rules.append(_rule(f"{role}-publish-in", "ingress", ("put", "delete"), _keys(base, r.publish)))
            ids.append(f"{role}-publish-in")
        if r.query:
            rules += [_rule(f"{role}-query-in", "ingress", ("query",), _keys(base, r.query)),
                      _rule(f"{role}-query-out", "egress", ("declare_queryable", "reply"), served)]
            ids += [f"{role}-query-in", f"{role}-query-out"]
        if r.states:  # its puts in; the controller's subscriber out (so the bridge routes them here)
            rules += [_rule(f"{role}-states-in", "ingress", ("put",), r.states),
                      _rule(f"{role}-states-out", "egress", ("declare_subscriber",), r.states)]
            ids += [f"{role}-states-in", f"{role}-states-out"]
        if r.commands:  # its subscriber in; the controller's command puts out
            rules += [_rule(f"{role}-commands-in", "ingress", ("declare_subscriber",), r.commands),
                      _rule(f"{role}-commands-out", "egress", ("put",), r.commands)]
            ids += [f"{role}-commands-in", f"{role}-commands-out"]
        if ids:
            subjects.append({"id": f"{role}s", "usernames": [role]})
            policies.append({"id": role, "rules": ids, "subjects": [f"{role}s"]})
    return _acl(rules, subjects, policies)


def router_access_control(common_names: dict[str, tuple[str, ...] | list[str]] | None = None,
                          system: str = "*") -> dict:
    """A router's ACL (default deny) with one subject per role: the mutual-TLS links whose
    certificate common name is in ``common_names[role]`` (default :data:`DEFAULT_COMMON_NAMES`).
    ``system``: the system name, or ``*`` for every system this router carries."""
    cns = dict(DEFAULT_COMMON_NAMES if common_names is None else common_names)
    base = f"fovcam/{system}"
    rules = [_rule("read-in", "ingress", READ_IN, [f"{base}/**"]),
             _rule("read-out", "egress", READ_OUT, [f"{base}/**"])]
    subjects, policies = [], []
    robot = ROLE_RIGHTS["robot"]
    for role in ROLES:
        names = list(cns.get(role) or ())
        if not names:
            continue
        r = ROLE_RIGHTS[role]
        ids = ["read-in", "read-out"] if r.reads_bus else []
        if role == "controller" and (robot.states or robot.commands):
            # the robot link: commands in and the robot's subscriber out; the joint states out, its subscriber in
            rules += [_rule("controller-robot-in", "ingress", ("put",), robot.commands),
                      _rule("controller-robot-in-sub", "ingress", ("declare_subscriber",), robot.states),
                      _rule("controller-robot-out", "egress", ("put",), robot.states),
                      _rule("controller-robot-out-sub", "egress", ("declare_subscriber",), robot.commands)]
            ids += ["controller-robot-in", "controller-robot-in-sub", "controller-robot-out",
                    "controller-robot-out-sub"]
        if r.states:
            rules += [_rule(f"{role}-states-in", "ingress", ("put",), r.states),
                      _rule(f"{role}-states-out", "egress", ("declare_subscriber",), r.states)]
            ids += [f"{role}-states-in", f"{role}-states-out"]
        if r.commands:
            rules += [_rule(f"{role}-commands-in", "ingress", ("declare_subscriber",), r.commands),
                      _rule(f"{role}-commands-out", "egress", ("put",), r.commands)]
            ids += [f"{role}-commands-in", f"{role}-commands-out"]
        if r.publish:  # in: the data; out: who subscribes to it (so the publisher's writes are routed)
            keys = _keys(base, r.publish)
            rules += [_rule(f"{role}-publish-in", "ingress", ("put", "delete", "liveliness_token"), keys),
                      _rule(f"{role}-publish-out", "egress", ("declare_subscriber",), keys)]
            ids += [f"{role}-publish-in", f"{role}-publish-out"]
        if r.serve:
            keys = _keys(base, r.serve)
            rules += [_rule(f"{role}-serve-in", "ingress", ("declare_queryable", "reply"), keys),
                      _rule(f"{role}-serve-out", "egress", ("query",), keys)]
            ids += [f"{role}-serve-in", f"{role}-serve-out"]
        if r.query:
            keys = _keys(base, r.query)
            rules += [_rule(f"{role}-query-in", "ingress", ("query",), keys),
                      _rule(f"{role}-query-out", "egress", ("declare_queryable", "reply"), keys)]
            ids += [f"{role}-query-in", f"{role}-query-out"]
        subjects.append({"id": role, "link_protocols": ["tls"], "cert_common_names": names})
        policies.append({"id": role, "rules": ids, "subjects": [role]})
    return _acl(rules, subjects, policies)


__all__ = ["DEFAULT_COMMON_NAMES", "DEFAULT_ROBOT_COMMAND_KEYS", "DEFAULT_ROBOT_STATE_KEYS", "ROLES", "ROLE_RIGHTS",
           "Rights", "peer_access_control", "role_rights", "router_access_control"]
