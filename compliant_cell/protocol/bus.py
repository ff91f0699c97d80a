"""The typed node every service talks through, over any :class:`Transport`.

A transport moves bytes between keys (Zenoh in processes, :mod:`.memory` in one process); a
:class:`Node` adds the cell's conventions on top: keys from :mod:`.keys`, the codec, per-publisher
sequence numbers, the liveliness token of its service, and the rule that bad input never raises
into a service: it is counted in :attr:`Node.rejections`, logged once per key and reason, and
dropped. A payload over its topic's size limit is refused before it is decoded, and a service's
callback cannot raise into the transport: what it raises is logged and counted
(``callback_error``).
"""

from __future__ import annotations

import logging
import threading
from collections import Counter
from collections.abc import Callable
from typing import Protocol

from .codec import BadMessage, decode, encode
from .errors import UserError
from .keys import Topic, alive_key, alive_pattern, validate_cell_id
from .messages import (
    ArmState,
    CellTruth,
    Clock,
    ControllerStatus,
    JointTorqueCommand,
    Message,
    ToolPose,
)

__all__ = ["Transport", "Node", "Rejections", "TypedPublisher", "PER_TICK", "CellIdTaken"]

#: The messages of every tick. A transport that carries message objects (``carries_messages``:
#: the in-memory bus of one process) gets these as the validated objects themselves, sparing
#: the JSON encoding and decoding a wire needs; the values are the same (the codec round trip is
#: lossless), so an episode is the same bit for bit. Every other message, rare, still goes
#: through the codec there.
PER_TICK = frozenset({ArmState, JointTorqueCommand, ControllerStatus, ToolPose, CellTruth, Clock})

log = logging.getLogger("compliant_cell.protocol")

RawCallback = Callable[[str, bytes], None]
LivelinessCallback = Callable[[str, bool], None]


class Transport(Protocol):
    """Moves bytes between key expressions. Callbacks may run on any thread."""

    def declare_publisher(self, key: str, lossless: bool = True) -> Callable[[bytes], None]:
        """Return a function that publishes one payload on ``key``. ``lossless``: wait for
        room rather than drop a sample when the link is congested."""

    def subscribe(self, key_expr: str, callback: RawCallback) -> None:
        """Call ``callback(key, payload)`` for every sample matching ``key_expr``."""

    def declare_token(self, key: str) -> None:
        """Announce a liveliness token on ``key`` until :meth:`close`."""

    def watch_liveliness(self, key_expr: str, callback: LivelinessCallback) -> None:
        """Call ``callback(key, alive)`` for tokens matching ``key_expr``, current ones included."""

    def alive_now(self, key_expr: str, timeout: float = 2.0) -> list[str]:
        """The liveliness tokens matching ``key_expr`` now."""

    def close(self) -> None:
        """Undeclare everything (in reverse order) and release the session."""


class CellIdTaken(UserError):
    """A service that must be alone in its cell (the sim, a router) found another."""


class Rejections:
    """Counts rejected samples by reason; logs the first of each (key, reason) and tells
    ``on_first(reason, key, detail)`` about it, if set (the sim turns it into an event)."""

    def __init__(self, service: str):
        self.service = service
        self.counts: Counter[str] = Counter()
        self._seen: set[tuple[str, str]] = set()
        self._lock = threading.Lock()
        self.on_first: Callable[[str, str, str], None] | None = None

    def reject(self, reason: str, key: str, detail: str) -> None:
        with self._lock:
            self.counts[reason] += 1
            first = (key, reason) not in self._seen
            self._seen.add((key, reason))
        if first:
            log.warning("%s: rejected a sample on %s (%s): %s", self.service, key, reason, detail)
            if self.on_first is not None:
                self.on_first(reason, key, detail)

    def snapshot(self) -> dict[str, int]:
        with self._lock:
            return dict(sorted(self.counts.items()))


class TypedPublisher:
    """Publishes messages of one topic, stamping ``seq`` and ``sender``."""

    def __init__(self, put: Callable[[bytes], None], topic: Topic, sender: str,
                 objects: bool = False):
        self._put = put
        self.topic = topic
        self.sender = sender
        self.seq = 0
        self._lock = threading.Lock()
        self._objects = objects  # hand the message itself to the transport

    def put(self, **fields) -> Message:
        with self._lock:
            msg = self.topic.message(seq=self.seq, sender=self.sender, **fields)
            self.seq += 1
        self._put(msg if self._objects else encode(msg))
        return msg


class Node:
    """One service's view of the bus: typed publishers and subscribers in one cell."""

    def __init__(self, transport: Transport, cell_id: str, service: str):
        self.transport = transport
        self.cell_id = validate_cell_id(cell_id)
        self.service = service
        self.rejections = Rejections(service)
        #: Topics this node declared, as (topic name, message type): its part of the dataflow.
        self.publishes: set[tuple[str, type[Message]]] = set()
        self.subscribes: set[tuple[str, type[Message]]] = set()

    def publisher(self, topic: Topic, arm: str | None = None) -> TypedPublisher:
        key = topic.key(self.cell_id, arm)
        self.publishes.add((topic.name, topic.message))
        objects = getattr(self.transport, "carries_messages", False) and topic.message in PER_TICK
        return TypedPublisher(self.transport.declare_publisher(key, topic.lossless), topic,
                              self.service, objects)

    def subscribe(
        self, topic: Topic, callback: Callable[[Message], None], arm: str | None = None,
        on_reject: Callable[[bytes, BadMessage], None] | None = None,
    ) -> None:
        """Deliver decoded messages of ``topic`` to ``callback``; count and drop bad ones
        (after telling ``on_reject``, for services that answer bad requests).

        A message whose ``arm`` field disagrees with the key it came on is rejected too.
        """
        key = topic.key(self.cell_id, arm)
        cls = topic.message
        limit = topic.max_bytes
        self.subscribes.add((topic.name, cls))

        def on_sample(sample_key: str, data: bytes | Message) -> None:
            if type(data) is cls:  # validated when it was made (in-memory bus)
                msg = data
            else:
                raw = data if isinstance(data, bytes) else encode(data)
                try:
                    if len(raw) > limit:
                        raise BadMessage("too_large", f"{len(raw)} bytes (limit {limit})")
                    msg = decode(raw, cls)
                except BadMessage as bad:
                    self.rejections.reject(bad.reason, sample_key, bad.detail)
                    if on_reject is not None:
                        self.guarded(on_reject, sample_key, raw, bad)
                    return
            if arm is not None and getattr(msg, "arm", arm) != arm:
                self.rejections.reject("wrong_arm", sample_key, f"arm={msg.arm!r} on {arm}'s key")
                return
            self.guarded(callback, sample_key, msg)

        on_sample.accepts_messages = True
        self.transport.subscribe(key, on_sample)

    def guarded(self, fn: Callable, key: str, *args) -> None:
        """Call ``fn(*args)`` for a sample of ``key``; what it raises is logged and counted."""
        try:
            fn(*args)
        except Exception as err:
            log.exception("%s: failed on a sample of %s", self.service, key)
            self.rejections.reject("callback_error", key, f"{type(err).__name__}: {err}")

    def ensure_alone(self) -> None:
        """Raise :class:`CellIdTaken` if another process announces this service in this cell
        (for services of which a cell has one: the sim, its router)."""
        if self.transport.alive_now(alive_key(self.cell_id, self.service)):
            raise CellIdTaken(f"a {self.service} of cell {self.cell_id!r} is already live on this "
                              f"bus: refused before touching it (give this one another --cell-id,"
                              f" or stop the other first)")

    def announce(self, exclusive: bool = False) -> None:
        """Declare this service's liveliness token (``exclusive``: :meth:`ensure_alone` first)."""
        if exclusive:
            self.ensure_alone()
        self.transport.declare_token(alive_key(self.cell_id, self.service))

    def watch_services(self, callback: Callable[[str, bool], None]) -> None:
        """Call ``callback(service, alive)`` as services of this cell appear and vanish."""
        self.transport.watch_liveliness(
            alive_pattern(self.cell_id), lambda key, alive: callback(key.rsplit("/", 1)[-1], alive)
        )

    def close(self) -> None:
        self.transport.close()
