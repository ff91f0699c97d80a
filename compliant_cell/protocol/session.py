"""Zenoh sessions with the same flags for every service.

Every service takes ``--connect``, ``--listen``, ``--mode``, ``--config FILE`` and ``--cell-id``
(each also from the environment: ``CELL_CONNECT``, ``CELL_LISTEN``, ``CELL_MODE``,
``CELL_ZENOH_CONFIG``, ``CELL_ID``). By default endpoints are explicit loopback TCP and multicast
scouting is off, so tests are deterministic and several cells can share a network without
cross-talk: the sim listens on ``tcp/127.0.0.1:7447`` in ``router`` mode and every other service
connects to it as a ``client``. The sim is the hub of the cell's traffic anyway (states and
commands), and a router is what forwards the rest (liveliness, events) between the other
services: Zenoh peers do not forward for each other.

Every session authenticates (``--keys DIR``, env ``CELL_KEYS``; ``--user``, env ``CELL_USER``)
and a router enforces the cell's access control: see :mod:`.acl`.
"""

from __future__ import annotations

import argparse
import json
import logging
import os
import re
import socket
import threading
import time
from collections.abc import Callable
from contextlib import ExitStack
from dataclasses import dataclass, field, replace
from pathlib import Path

from . import acl
from .bus import LivelinessCallback, Node, RawCallback
from .codec import ENCODING
from .errors import UserError
from .keys import validate_cell_id

__all__ = ["DEFAULT_ENDPOINT", "BusConfig", "add_bus_args", "bus_config_from_args",
           "ZenohTransport", "free_loopback_endpoint", "endpoint_in_use", "open_node",
           "Unreachable", "zenoh_reason"]

log = logging.getLogger("compliant_cell.protocol")

DEFAULT_ENDPOINT = "tcp/127.0.0.1:7447"
#: The largest message a session reassembles (bytes); Zenoh drops a larger one unread. Above
#: every key's own limit (:attr:`.keys.Topic.max_bytes`, at most 256 KiB); Zenoh's default is
#: 1 GiB, and a flood of 10 MB payloads then grew the sim's memory by 150 MB (measured here).
MAX_MESSAGE_BYTES = 1 << 20
#: Zenoh's shared-memory transport is off. Zenoh 1.10 turns it on by default: a session's first
#: sample of 3 KiB or more (``message_size_threshold``) maps a 16 MiB pool and starts a watchdog
#: thread, so every process of the cell grew by 16-32 MB the first time anyone sent it a large
#: sample, hostile or not (measured here). The cell's samples on the control path are under
#: 1 KiB, never sent through that pool, and its services need not share the host anyway
#: (compose runs each in its own container).
SHARED_MEMORY = False
MODES = ("peer", "client", "router")


def _split(value: str | None) -> list[str]:
    return [v.strip() for v in (value or "").split(",") if v.strip()]


@dataclass(frozen=True)
class BusConfig:
    """Where a service's Zenoh session connects and listens."""

    cell_id: str = "default"
    mode: str = "peer"
    connect: tuple[str, ...] = ()
    listen: tuple[str, ...] = ()
    config_file: str | None = None
    extra: dict = field(default_factory=dict)  # further Zenoh settings, key path -> JSON value
    #: Credentials directory (:mod:`.acl`); ``None``: an open cell, no authentication.
    keys: str | None = field(default_factory=lambda: acl.keys_dir_from(
        os.environ.get("CELL_KEYS", acl.DEFAULT_KEYS)))
    #: The user this session authenticates as (``None``: from its service, :func:`.acl.user_for`).
    user: str | None = None
    #: A router's: the Zenoh ids of the routers it connected to, admitted as the ``router`` role
    #: (:func:`.acl.router_acl`: a router connected to proves no user to the one connecting).
    routers: tuple[str, ...] = ()

    def __post_init__(self) -> None:
        validate_cell_id(self.cell_id)
        if self.mode not in MODES:
            raise UserError(f"invalid Zenoh mode {self.mode!r}: one of {', '.join(MODES)}")
        for ep in (*self.connect, *self.listen):
            if "/" not in ep:
                raise UserError(f"invalid Zenoh endpoint {ep!r}: expected like {DEFAULT_ENDPOINT}")
        if self.config_file is not None and not Path(self.config_file).is_file():
            raise UserError(f"Zenoh config file not found: {self.config_file}")

    def zenoh_config(self):
        import zenoh

        conf = zenoh.Config.from_file(self.config_file) if self.config_file else zenoh.Config()
        conf.insert_json5("mode", json.dumps(self.mode))
        conf.insert_json5("scouting/multicast/enabled", "false")
        conf.insert_json5("connect/endpoints", json.dumps(list(self.connect)))
        conf.insert_json5("listen/endpoints", json.dumps(list(self.listen)))
        # Services start in any order: a session waits for an endpoint that is not up yet (a
        # client's default is to fail at open), retrying at most 1 s apart.
        conf.insert_json5("connect/timeout_ms", "-1")
        conf.insert_json5("connect/exit_on_failure", "false")
        conf.insert_json5("connect/retry", '{"period_init_ms": 100, "period_max_ms": 1000}')
        conf.insert_json5("transport/link/rx/max_message_size", str(MAX_MESSAGE_BYTES))
        conf.insert_json5("transport/shared_memory/enabled", json.dumps(SHARED_MEMORY))
        if self.keys is not None:
            user = self.user or acl.OPERATOR
            if self.mode == "router":  # the cell's router: it checks every session that connects
                acl.ensure_keys(self.keys)
            auth = {"user": user, "password": acl.password(self.keys, user)}
            if self.mode == "router":
                auth["dictionary_file"] = acl.dictionary_file(self.keys)
                conf.insert_json5("access_control",
                                  json.dumps(acl.router_acl(self.cell_id, self.routers)))
            conf.insert_json5("transport/auth/usrpwd", json.dumps(auth))
        for path, value in self.extra.items():
            conf.insert_json5(path, json.dumps(value))
        return conf


def add_bus_args(parser: argparse.ArgumentParser, *, listens: bool = False) -> None:
    """Add the common Zenoh flags, the same for every command. ``listens``: this service
    listens on the default endpoint (the sim); otherwise it connects to it."""
    env = os.environ.get
    g = parser.add_argument_group("bus (Zenoh)")
    g.add_argument("--cell-id", default=env("CELL_ID", "default"),
                   help="cell id: keys live under cell/<id>/ (env CELL_ID; default: %(default)s)")
    g.add_argument("--mode", choices=MODES,
                   default=env("CELL_MODE", "router" if listens else "client"),
                   help="Zenoh session mode (env CELL_MODE; default: %(default)s)")
    g.add_argument("--connect", default=env("CELL_CONNECT", "" if listens else DEFAULT_ENDPOINT),
                   help="comma-separated endpoints to connect to (env CELL_CONNECT; "
                        "default: %(default)r)")
    g.add_argument("--listen", default=env("CELL_LISTEN", DEFAULT_ENDPOINT if listens else ""),
                   help="comma-separated endpoints to listen on (env CELL_LISTEN; "
                        "default: %(default)r)")
    g.add_argument("--zenoh-config", default=env("CELL_ZENOH_CONFIG"), metavar="FILE",
                   help="a Zenoh JSON5 config file; the flags above override it")
    g.add_argument("--keys", default=env("CELL_KEYS", acl.DEFAULT_KEYS), metavar="DIR",
                   help="credentials directory written by `cell keys` (env CELL_KEYS; default: "
                        "%(default)s); 'off': an open cell without authentication")
    g.add_argument("--user", default=env("CELL_USER"),
                   help="authenticate as this user (env CELL_USER; default: the service's own "
                        "role, else operator), e.g. --user master for a controller of your own")


def bus_config_from_args(args: argparse.Namespace) -> BusConfig:
    return BusConfig(cell_id=args.cell_id, mode=args.mode, connect=tuple(_split(args.connect)),
                     listen=tuple(_split(args.listen)), config_file=args.zenoh_config,
                     keys=acl.keys_dir_from(args.keys), user=args.user or None)


class ZenohTransport:
    """A :class:`~.bus.Transport` on one Zenoh session; every entity it declares is undeclared
    in reverse order on :meth:`close` (a session can hang on close otherwise)."""

    def __init__(self, config: BusConfig):
        import zenoh

        self._zenoh = zenoh
        self._stack = ExitStack()
        self.session = zenoh.open(config.zenoh_config())
        self._stack.callback(self.session.close)
        self._encoding = zenoh.Encoding(ENCODING)
        # Callbacks running now (Zenoh calls them on threads of its own): close waits for them,
        # so no callback puts on a publisher being undeclared (a traceback at every Ctrl-C)
        self._idle = threading.Condition()
        self._busy = 0
        self._closing = False
        self._inside = threading.local()

    def _own(self, entity):
        self._stack.callback(entity.undeclare)
        return entity

    def declare_publisher(self, key: str, lossless: bool = True) -> Callable[[bytes], None]:
        # Zenoh drops a put when the link's queue is full unless told to block: on the control
        # path a lost state, command or status would change what the cell does (measured: a
        # dropped status shifted a lockstep demonstration's leader by a tick on a loaded
        # machine); observers' streams may lose samples instead of slowing the loop. Not
        # ``express``: an express sample can overtake one the router forwards in a batch
        # (measured: with the control path express, configuration F's slave had the master's
        # tooltip of the tick before late on 79 of 2500 ticks), and the rate did not change.
        cc = self._zenoh.CongestionControl
        pub = self._own(self.session.declare_publisher(
            key, encoding=self._encoding, congestion_control=cc.BLOCK if lossless else cc.DROP))
        return pub.put

    def _enter(self) -> bool:
        with self._idle:
            if self._closing:  # the session is closing: no callback starts any more
                return False
            self._busy += 1
        self._inside.active = True
        return True

    def _leave(self) -> None:
        self._inside.active = False
        with self._idle:
            self._busy -= 1
            if not self._busy:
                self._idle.notify_all()

    def subscribe(self, key_expr: str, callback: RawCallback) -> None:
        def on_sample(sample) -> None:
            if not self._enter():
                return
            try:
                callback(str(sample.key_expr), sample.payload.to_bytes())
            finally:
                self._leave()

        self._own(self.session.declare_subscriber(key_expr, on_sample))

    def declare_token(self, key: str) -> None:
        self._own(self.session.liveliness().declare_token(key))

    def watch_liveliness(self, key_expr: str, callback: LivelinessCallback) -> None:
        put = self._zenoh.SampleKind.PUT

        def on_sample(sample) -> None:
            if not self._enter():
                return
            try:
                callback(str(sample.key_expr), sample.kind == put)
            finally:
                self._leave()

        self._own(self.session.liveliness().declare_subscriber(key_expr, on_sample, history=True))

    def routers(self) -> tuple[str, ...]:
        """The Zenoh ids of the routers this session is connected to right now."""
        return tuple(sorted(str(z) for z in self.session.info.routers_zid()))

    def alive_now(self, key_expr: str, timeout: float = 2.0) -> list[str]:
        """The liveliness tokens matching ``key_expr`` right now (as the router knows them)."""
        replies = self.session.liveliness().get(key_expr, timeout=timeout)
        return [str(r.ok.key_expr) for r in replies if r.ok is not None]

    def close(self, wait_s: float = 2.0) -> None:
        """Let the callbacks running finish (at most ``wait_s``; not the one this is called
        from), start no other, and undeclare everything."""
        own = 1 if getattr(self._inside, "active", False) else 0
        with self._idle:
            self._closing = True
            self._idle.wait_for(lambda: self._busy <= own, timeout=wait_s)
        self._stack.close()


def free_loopback_endpoint() -> str:
    """A TCP endpoint on 127.0.0.1 with a port free right now (for a cell of one's own)."""
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return f"tcp/127.0.0.1:{s.getsockname()[1]}"


def endpoint_in_use(endpoints: tuple[str, ...]) -> str | None:
    """The first ``tcp/HOST:PORT`` of ``endpoints`` something already listens on."""
    for ep in endpoints:
        proto, _, addr = ep.partition("/")
        host, _, port = addr.rpartition(":")
        if proto != "tcp" or not port.isdigit():
            continue
        with socket.socket() as s:
            s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)  # TIME_WAIT is free
            try:
                s.bind((host.strip("[]") or "127.0.0.1", int(port)))
            except OSError:
                return ep
    return None


#: Where in Zenoh's sources an error was raised, which its messages end with (" at
#: /root/.cargo/git/checkouts/zenoh-.../orchestrator.rs:388."): its build's paths, nothing a
#: user can act on.
_ZENOH_SOURCE = re.compile(r"\s+at \S+\.rs:\d+\.?\s*$")


def zenoh_reason(err: BaseException) -> str:
    """A Zenoh error's message, to show a user: without the place in Zenoh's sources."""
    return _ZENOH_SOURCE.sub("", str(err))


class Unreachable(ConnectionError):
    """No session could be opened: the endpoints did not answer in time, or the caller gave up
    waiting (``open_node``'s ``abandon``)."""


def open_node(config: BusConfig, service: str, timeout: float | None = None,
              abandon: Callable[[], bool] | None = None) -> Node:
    """Open a Zenoh session for ``service`` and wrap it in a :class:`~.bus.Node`. Blocks until
    the ``connect`` endpoints answer: for ever (a service: the others start in any order), at
    most ``timeout`` s (a client joining a cell: :class:`Unreachable` then), or until
    ``abandon()`` is true (a launcher whose sim died, a signal). Zenoh opens the session on a
    thread of its own, so the caller's thread stays free for signals: Ctrl-C interrupts the
    wait (``KeyboardInterrupt``), which Zenoh's own blocking open does not."""
    if config.user is None:
        config = replace(config, user=acl.user_for(service))
    if config.connect:  # a wrong password waits here as an unreachable router does
        log.info("%s: connecting to %s as %s", service, ",".join(config.connect),
                 f"user {config.user!r} ({config.keys}/)" if config.keys else "an open cell's "
                 "client (--keys off)")
    lock, opened = threading.Lock(), threading.Event()
    box: dict = {}

    def open_session() -> None:
        try:
            transport = ZenohTransport(config)
        except BaseException as err:  # noqa: BLE001 - handed to the waiting thread
            box["error"] = err
        else:
            with lock:
                if box.get("abandoned"):  # nobody waits for it any more
                    transport.close()
                    return
                box["transport"] = transport
        opened.set()

    threading.Thread(target=open_session, name=f"open-{service}", daemon=True).start()
    deadline = None if timeout is None else time.monotonic() + timeout
    try:
        while not opened.wait(0.05):
            if abandon is not None and abandon():
                raise Unreachable(f"{service}: gave up connecting to {','.join(config.connect)}")
            if deadline is not None and time.monotonic() > deadline:
                raise Unreachable(
                    f"nothing answers at {','.join(config.connect) or 'any endpoint'} within "
                    f"{timeout:g} s: is the cell up there (cell up, docker compose up), with "
                    f"cell id {config.cell_id!r} and credentials it knows (--keys)?")
    except BaseException:
        with lock:
            box["abandoned"] = True
            transport = box.pop("transport", None)
        if transport is not None:
            transport.close()
        raise
    if "error" in box:
        raise box["error"]
    return Node(box["transport"], config.cell_id, service)
