"""Introspection of a live cell, as robot middleware offers it: ``cell health SERVICE`` (is its
liveliness token there: compose health checks), ``cell topics`` (live keys with their types and
rates) and ``cell echo KEY`` (decoded samples as they arrive). None of them announces itself."""

from __future__ import annotations

import json
import signal
import sys
import threading
import time
from collections import Counter
from dataclasses import dataclass, replace

from ..protocol import TOPICS, BadMessage, BusConfig, Node, Topic, decode, open_node
from ..protocol.acl import ROLES, receives, user_for
from ..protocol.errors import UserError
from ..protocol.keys import SCHEMA_VERSION
from ..protocol.session import zenoh_reason

__all__ = ["HealthCheck", "TopicsRun", "EchoRun", "health_main", "topics_main", "echo_main",
           "topic_of", "resolve_key"]


@dataclass(frozen=True)
class HealthCheck:
    """``cell health``: the service whose liveliness token to look for, and for how long (s)."""

    service: str
    timeout: float = 5.0


@dataclass(frozen=True)
class TopicsRun:
    """``cell topics``: how long to listen (s), and JSON instead of a table."""

    duration: float = 2.0
    as_json: bool = False


@dataclass(frozen=True)
class EchoRun:
    """``cell echo``: the key (relative to ``cell/<id>/v1/`` or full), and when to stop: after
    ``count`` samples or ``duration`` s (``None``: at Ctrl-C)."""

    key: str
    count: int | None = None
    duration: float | None = None


def _open(bus: BusConfig, service: str, timeout: float) -> Node:
    """A client session that gives up on its endpoints after ``timeout`` (a check must not
    hang). Always a client that listens nowhere: a health check runs with the environment of
    the service it checks, which may be a router's."""
    bus = replace(bus, mode="client", listen=(),
                  extra={**bus.extra, "connect/timeout_ms": int(timeout * 1000),
                         "connect/exit_on_failure": True})
    try:
        return open_node(bus, service)
    except Exception as err:  # zenoh raises its own error type when no endpoint answers
        raise ConnectionError(f"cannot reach {','.join(bus.connect) or 'any endpoint'}: "
                              f"{zenoh_reason(err)}") from None


def health_main(bus: BusConfig, check: HealthCheck) -> int:
    """Exit 0 if the service's liveliness token is seen within the check's timeout, else 1."""
    service, timeout = check.service, check.timeout
    try:
        node = _open(bus, f"health-{service}", timeout)
    except ConnectionError as err:
        print(f"{service}: unhealthy: {err}", file=sys.stderr)
        return 1
    seen = threading.Event()
    try:
        node.watch_services(lambda name, alive: alive and name == service and seen.set())
        ok = seen.wait(timeout)
    finally:
        node.close()
    print(f"{service}: {'alive' if ok else 'not seen'} in cell {bus.cell_id!r}"
          + ("" if ok else f" within {timeout:g} s"), file=sys.stdout if ok else sys.stderr)
    return 0 if ok else 1


def _prefix(cell_id: str) -> str:
    return f"cell/{cell_id}/v{SCHEMA_VERSION}/"


def topic_of(key: str, cell_id: str) -> Topic | None:
    """The topic a concrete key belongs to (``None``: not one of the cell's)."""
    for topic in TOPICS:
        if key in topic.keys(cell_id):
            return topic
    return None


def resolve_key(key: str, cell_id: str) -> tuple[str, Topic]:
    """A key as given on the command line (``master/state`` or the full key) -> full key and
    topic; ``ValueError`` naming the known keys if it is none of them."""
    full = key if key.startswith("cell/") else _prefix(cell_id) + key.strip("/")
    topic = topic_of(full, cell_id)
    if topic is None:
        known = sorted(k[len(_prefix(cell_id)):] for t in TOPICS for k in t.keys(cell_id))
        raise UserError(f"{key!r} is not a key of cell {cell_id!r}; known: {', '.join(known)}")
    return full, topic


def topics_main(bus: BusConfig, run: TopicsRun) -> int:
    """Listen to every key of the cell for the run's duration; print each live key with its
    type, samples and rate, and the services alive."""
    duration, as_json = run.duration, run.as_json
    node = _open(bus, "topics", 10.0)
    counts: Counter[str] = Counter()
    sizes: Counter[str] = Counter()
    alive: set[str] = set()
    lock = threading.Lock()

    def on_sample(key: str, data: bytes) -> None:
        with lock:
            counts[key] += 1
            sizes[key] += len(data)

    try:
        node.watch_services(lambda s, up: (alive.add if up else alive.discard)(s))
        node.transport.subscribe(_prefix(bus.cell_id) + "**", on_sample)
        time.sleep(duration)
    finally:
        node.close()
    with lock:
        rows = []
        for key in sorted(counts):
            topic = topic_of(key, bus.cell_id)
            rows.append({"key": key[len(_prefix(bus.cell_id)):],
                         "type": topic.message.__name__ if topic else "?",
                         "samples": counts[key], "rate_hz": counts[key] / duration,
                         "bytes_per_sample": sizes[key] / counts[key]})
    if as_json:
        print(json.dumps({"cell_id": bus.cell_id, "duration_s": duration,
                          "services": sorted(alive), "topics": rows}))
        return 0
    print(f"cell {bus.cell_id!r}: services alive: {', '.join(sorted(alive)) or 'none'}")
    if not rows:
        print(f"no samples in {duration:g} s (is an episode running?)")
        return 0
    width = max(len(r["key"]) for r in rows)
    print(f"{'key':{width}s}  {'type':20s} {'rate (Hz)':>10s} {'bytes':>7s}")
    for r in rows:
        print(f"{r['key']:{width}s}  {r['type']:20s} {r['rate_hz']:10.1f} "
              f"{r['bytes_per_sample']:7.0f}")
    return 0


def _check_receives(bus: BusConfig, service: str, full: str) -> None:
    """``UserError`` if the cell's access control keeps ``full`` from the user ``service``'s
    session authenticates as: its router would deliver nothing, and say nothing either."""
    user = bus.user or user_for(service)
    if bus.keys is None or user not in ROLES or full in receives(user, bus.cell_id):
        return  # an open cell; a user without credentials fails to connect, and says so
    may = [u for u in ROLES if full in receives(u, bus.cell_id)]
    raise UserError(f"the {user} role may not receive {full} (the cell's access control "
                    f"gives it to {', '.join(may)} only): nothing would arrive; run as one "
                    f"of them (--user ROLE, with its credentials)")


def echo_main(bus: BusConfig, run: EchoRun) -> int:
    """Print the decoded samples of the run's key as JSON lines until its ``count`` samples,
    its ``duration`` or Ctrl-C; undecodable ones as ``{"bad": reason}`` lines."""
    key, count, duration = run.key, run.count, run.duration
    full, topic = resolve_key(key, bus.cell_id)
    _check_receives(bus, "echo", full)
    node = _open(bus, "echo", 10.0)
    done = threading.Event()
    seen = 0
    lock = threading.Lock()

    def on_sample(_key: str, data: bytes) -> None:
        nonlocal seen
        try:
            line = decode(data, topic.message).model_dump_json(by_alias=True)  # as on the wire
        except BadMessage as bad:
            line = json.dumps({"bad": bad.reason, "detail": bad.detail})
        with lock:
            if done.is_set():
                return
            print(line, flush=True)
            seen += 1
            if count is not None and seen >= count:
                done.set()

    previous = signal.signal(signal.SIGINT, lambda *_: done.set())
    try:
        print(f"# {full} ({topic.message.__name__})", file=sys.stderr, flush=True)
        node.transport.subscribe(full, on_sample)
        done.wait(duration)
    finally:
        signal.signal(signal.SIGINT, previous)
        node.close()
    return 0
