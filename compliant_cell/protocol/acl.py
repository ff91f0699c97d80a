"""Who may do what on the wire: credentials and Zenoh access-control rules, per service.

Every session of a cell authenticates with Zenoh's user/password authentication
(``transport/auth/usrpwd``), and the router of the cell (the sim in ``cell up``, ``cell router``
in compose) enforces Zenoh's ``access_control`` with ``default_permission: deny``: each user may
put only on the keys of :data:`ROLES` it publishes, and receives only the keys it subscribes to.
A controller may command only its own arm; nobody but the sim publishes states or ``truth``;
nobody but the dashboard reads ``truth``; a session without a password cannot open at all.

Credentials are files in a directory (``keys/`` in the data directory by default, ``--keys``,
``CELL_KEYS``), written by ``cell keys`` (or by the first router or launcher that needs them):
``passwords`` (the router's dictionary, one ``user:password`` per line) and ``<user>.key`` (that
user's password alone). The directory is ``0700`` and the files ``0600``. ``--keys off`` runs an
open cell (no authentication, no access control), for a cell of one's own on loopback only.

A session authenticates as its service when the service has a role here (``sim``, ``master``,
``slave``, ``learner``, ``dashboard``, ``teleop``, ``router``) and as ``operator`` otherwise
(launchers, ``cell run``, ``cell topics``...); ``--user`` overrides it. To admit a process of
your own, give it the credentials of the role it takes (``cell up --without master``, then
your controller with ``user: master`` and the password in ``keys/master.key``).
"""

from __future__ import annotations

import os
import secrets
from dataclasses import dataclass
from pathlib import Path

from .errors import UserError
from .keys import (
    CLOCK,
    COMMAND,
    DEMO_RECORDED,
    EPISODE_CONTROL,
    EVENTS,
    LEADER,
    LEARNED,
    MOTION,
    PARAMS,
    PARAMS_ACK,
    STATE,
    STATUS,
    TELEMETRY,
    TOOLTIP,
    TOPICS,
    TRUTH,
    Topic,
    alive_key,
    alive_pattern,
)
from .messages import ARMS, SCHEMA_VERSION

__all__ = ["Role", "ROLES", "OPERATOR", "ROUTER", "DEFAULT_KEYS", "ensure_keys", "password",
           "user_for", "receives", "router_acl", "keys_dir_from", "KeysMissing"]

#: Where credentials live unless ``--keys``/``CELL_KEYS`` says otherwise (relative to the working
#: directory: compose's ``/data`` volume).
DEFAULT_KEYS = "keys"
#: The user of every session without a role of its own.
OPERATOR = "operator"
#: The user of a router of another machine (``cell router --connect``).
ROUTER = "router"
#: Random bytes per password (``secrets.token_urlsafe``): 192 bits.
_PASSWORD_BYTES = 24

_ALL = "all"
_OWN = "own"
_OTHER = "other"


@dataclass(frozen=True)
class Role:
    """What one user may publish and receive, as (topic, arms) pairs; ``arms`` is ``all``,
    ``own`` or ``other`` (for a role that is an arm's controller), and the liveliness tokens it
    may declare (service names)."""

    publishes: tuple[tuple[Topic, str], ...] = ()
    subscribes: tuple[tuple[Topic, str], ...] = ()
    tokens: tuple[str, ...] = ()
    #: Subscribe with wildcards (``cell topics``): still receives only ``subscribes``' keys.
    browses: bool = False


def _arm_role(arm: str) -> Role:
    return Role(publishes=((COMMAND, _OWN), (STATUS, _OWN), (PARAMS_ACK, _OWN), (TOOLTIP, _OWN)),
                subscribes=((STATE, _OWN), (PARAMS, _OWN), (LEADER, _OWN), (MOTION, _OWN),
                            (TOOLTIP, _OTHER)),
                tokens=(arm,))


#: The people's and tools' role: drive episodes, set parameters, lead an arm, move the arms
#: to an episode's start (a reset by motion), announce a demonstration; read everything but
#: the simulator's ground truth.
_OPERATOR = Role(publishes=((EPISODE_CONTROL, _ALL), (PARAMS, _ALL), (LEADER, _ALL),
                            (MOTION, _ALL), (DEMO_RECORDED, _ALL)),
                 subscribes=tuple((t, _ALL) for t in TOPICS if t is not TRUTH),
                 tokens=("leader",), browses=True)

ROLES: dict[str, Role] = {
    "sim": Role(publishes=((STATE, _ALL), (CLOCK, _ALL), (EVENTS, _ALL), (TRUTH, _ALL),
                           (TELEMETRY, _ALL)),
                subscribes=((COMMAND, _ALL), (EPISODE_CONTROL, _ALL)), tokens=("sim",)),
    **{arm: _arm_role(arm) for arm in ARMS},
    "learner": Role(publishes=((LEARNED, _ALL), (PARAMS, _ALL)),
                    subscribes=((DEMO_RECORDED, _ALL), (PARAMS_ACK, _ALL)), tokens=("learner",)),
    "dashboard": Role(subscribes=tuple((t, _ALL) for t in TOPICS), tokens=("dashboard",),
                      browses=True),
    OPERATOR: _OPERATOR,
    "teleop": _OPERATOR,
    # Routers of other machines (``cell router --connect``): they forward everything.
    ROUTER: Role(publishes=tuple((t, _ALL) for t in TOPICS),
                 subscribes=tuple((t, _ALL) for t in TOPICS), tokens=("*",), browses=True),
}


class KeysMissing(UserError):
    """No credentials where a session looked for them."""


def user_for(service: str) -> str:
    """The user a service's session authenticates as."""
    return service if service in ROLES else OPERATOR


def receives(user: str, cell_id: str) -> list[str]:
    """The keys of cell ``cell_id`` whose samples the cell's router delivers to ``user`` (a
    role of :data:`ROLES`): what :func:`router_acl` lets out to it. A subscriber of any other
    key hears nothing, and is not told."""
    return _keys(cell_id, ROLES[user].subscribes, user if user in ARMS else None)


def keys_dir_from(value: str | None) -> str | None:
    """``--keys``'s value: a directory, or ``off``/``none`` for an open cell (``None``)."""
    if value is None or value.strip().lower() in ("off", "none", ""):
        return None
    return value


def ensure_keys(directory: str | os.PathLike) -> Path:
    """Write a password for every role that has none yet, and the router's dictionary; return
    the directory. Existing passwords are kept (services already running keep working)."""
    d = Path(directory)
    d.mkdir(parents=True, exist_ok=True)
    os.chmod(d, 0o700)
    lines = []
    for user in ROLES:
        path = d / f"{user}.key"
        if not path.exists():
            _write_private(path, secrets.token_urlsafe(_PASSWORD_BYTES) + "\n", replace=False)
        lines.append(f"{user}:{path.read_text().strip()}\n")
    dictionary = d / "passwords"
    text = "".join(lines)
    if not dictionary.exists() or dictionary.read_text() != text:
        _write_private(dictionary, text)
    return d


def _write_private(path: Path, text: str, replace: bool = True) -> None:
    """Write ``text`` to ``path`` (``0600``), whole or not at all; without ``replace``, keep a
    file another process wrote meanwhile (two services starting at once agree on it)."""
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o600)
    with os.fdopen(fd, "w") as f:
        f.write(text)
    if replace:
        os.replace(tmp, path)
        return
    try:
        os.link(tmp, path)  # fails if it exists: the first writer's password stays
    except FileExistsError:
        pass
    finally:
        os.unlink(tmp)


def password(directory: str | os.PathLike, user: str) -> str:
    path = Path(directory) / f"{user}.key"
    try:
        return path.read_text().strip()
    except FileNotFoundError:
        raise KeysMissing(f"no credentials for {user!r} in {directory}/ (run `cell keys --keys "
                          f"{directory}` where the cell's router runs, or pass --keys DIR; "
                          f"--keys off for an open cell)") from None


def dictionary_file(directory: str | os.PathLike) -> str:
    path = Path(directory) / "passwords"
    if not path.is_file():
        raise KeysMissing(f"no password dictionary in {directory}/ (run `cell keys`)")
    return str(path.resolve())


def _keys(cell_id: str, pairs: tuple[tuple[Topic, str], ...], own: str | None) -> list[str]:
    out: list[str] = []
    for topic, arms in pairs:
        if not topic.per_arm:
            out.append(topic.key(cell_id))
            continue
        if arms == _ALL:
            chosen = ARMS
        elif own is None:
            raise ValueError(f"a role without an arm cannot name its {arms} {topic.name}")
        else:
            chosen = (own,) if arms == _OWN else tuple(a for a in ARMS if a != own)
        out += [topic.key(cell_id, a) for a in chosen]
    return sorted(set(out))


def _cell_prefix(cell_id: str) -> str:
    return f"cell/{cell_id}/v{SCHEMA_VERSION}"


def router_acl(cell_id: str, routers: tuple[str, ...] = ()) -> dict:
    """The ``access_control`` section of the cell's router: deny by default, allow each role
    its keys. ``routers``: the Zenoh ids of the routers this one connected to, which get the
    ``router`` role too.

    Zenoh's user/password authentication goes one way: the router that connects proves its
    user to the one it connects to, never the reverse. On the connecting router the other
    router's transport has no user, matches no subject, and the default denies everything it
    sends and would receive; its Zenoh id is the only thing that names it. An id is no
    credential (any session may claim one), so it is admitted only while this router is
    connected to it (:mod:`..services.router` learns it from the endpoint it connects to and
    drops it when that router goes away)."""
    rules, subjects, policies = [], [], []
    alive = alive_pattern(cell_id)
    for user, role in ROLES.items():
        own = user if user in ARMS else None
        pub, sub = _keys(cell_id, role.publishes, own), receives(user, cell_id)
        tokens = [alive_key(cell_id, t) if t != "*" else alive for t in role.tokens]
        mine = []

        def rule(name, messages, flows, key_exprs, mine=mine, user=user):
            if key_exprs:
                rules.append({"id": f"{user}-{name}", "messages": messages, "flows": flows,
                              "permission": "allow", "key_exprs": key_exprs})
                mine.append(f"{user}-{name}")

        # its puts go in; the router tells it of the cell's subscribers, wildcard ones too (a
        # session that hears of none on a key drops its puts there: ``cell topics``
        # subscribes to ``cell/<id>/v1/**``)
        rule("put", ["put"], ["ingress"], pub)
        if pub:
            rule("put-routes", ["declare_subscriber"], ["egress"], [f"{_cell_prefix(cell_id)}/**"])
        # what it subscribes to comes out to it
        rule("sub", ["declare_subscriber"], ["ingress"],
             [f"{_cell_prefix(cell_id)}/**"] if role.browses else sub)
        rule("sub-data", ["put"], ["egress"], sub)
        # liveliness: its own tokens; everybody may watch who is alive
        rule("token", ["liveliness_token"], ["ingress"], tokens)
        rule("alive-watch", ["declare_liveliness_subscriber", "liveliness_query"], ["ingress"],
             [alive])
        rule("alive-seen", ["liveliness_token", "reply"], ["egress"], [alive])
        subjects.append({"id": f"user-{user}", "usernames": [user]})
        who = [f"user-{user}"]
        if user == ROUTER and routers:
            subjects.append({"id": "routers-connected", "zids": list(routers)})
            who.append("routers-connected")
        policies.append({"id": f"policy-{user}", "rules": mine, "subjects": who})
    return {"enabled": True, "default_permission": "deny", "rules": rules, "subjects": subjects,
            "policies": policies}
