"""An in-memory bus with the :class:`~.bus.Transport` interface, for unit tests and the fused
runner.

Delivery is synchronous: ``put`` calls every matching subscriber before it returns, on the
caller's thread. Payloads are bytes, exactly as on Zenoh, so everything on this bus goes through
the same codec and validation; except on a hub made with ``messages=True`` (the fused runner),
where a :class:`~.bus.Node` hands the messages of every tick (:data:`~.bus.PER_TICK`) over as
the validated objects themselves, and a subscriber that reads raw bytes gets them encoded.
"""

from __future__ import annotations

import threading
from collections.abc import Callable

from .bus import LivelinessCallback, RawCallback
from .codec import encode

__all__ = ["MemoryHub", "MemoryTransport", "key_matches"]


def key_matches(expr: str, key: str) -> bool:
    """Zenoh-style match of a concrete ``key`` against ``expr`` (``*`` one chunk, ``**`` any)."""
    return _match(expr.split("/"), key.split("/"))


def _match(pat: list[str], chunks: list[str]) -> bool:
    if not pat:
        return not chunks
    head, rest = pat[0], pat[1:]
    if head == "**":
        return any(_match(rest, chunks[i:]) for i in range(len(chunks) + 1))
    if not chunks:
        return False
    return (head == "*" or head == chunks[0]) and _match(rest, chunks[1:])


class MemoryHub:
    """The shared medium of several :class:`MemoryTransport` instances."""

    def __init__(self, messages: bool = False) -> None:
        self.messages = messages
        self._lock = threading.RLock()
        self._subs: list[tuple[str, RawCallback]] = []
        self._tokens: dict[str, int] = {}
        self._watchers: list[tuple[str, LivelinessCallback]] = []
        self._routes: dict[str, list[RawCallback]] = {}  # key -> matching callbacks (cache)

    def transport(self) -> MemoryTransport:
        return MemoryTransport(self)

    def put(self, key: str, data) -> None:
        """Deliver ``data`` (bytes, or a message on a ``messages`` hub) to every subscriber of
        ``key``."""
        with self._lock:
            subs = self._routes.get(key)
            if subs is None:
                subs = self._routes[key] = [cb for expr, cb in self._subs
                                            if key_matches(expr, key)]
        raw = data if isinstance(data, bytes) else None
        for cb in subs:
            if raw is None and not getattr(cb, "accepts_messages", False):
                raw = encode(data)
            cb(key, data if getattr(cb, "accepts_messages", False) else raw)

    def _token(self, key: str, delta: int) -> None:
        with self._lock:
            before = self._tokens.get(key, 0)
            self._tokens[key] = before + delta
            changed = (before == 0) != (self._tokens[key] == 0)
            watchers = [cb for expr, cb in self._watchers if key_matches(expr, key)]
        if changed:
            for cb in watchers:
                cb(key, delta > 0)


class MemoryTransport:
    def __init__(self, hub: MemoryHub):
        self.hub = hub
        #: Publishers may hand over message objects (see :class:`MemoryHub`).
        self.carries_messages = hub.messages
        self._subs: list[tuple[str, RawCallback]] = []
        self._watchers: list[tuple[str, LivelinessCallback]] = []
        self._tokens: list[str] = []

    def declare_publisher(self, key: str, lossless: bool = True) -> Callable[[bytes], None]:
        return lambda data: self.hub.put(key, data)

    def subscribe(self, key_expr: str, callback: RawCallback) -> None:
        entry = (key_expr, callback)
        with self.hub._lock:
            self.hub._subs.append(entry)
            self.hub._routes.clear()
        self._subs.append(entry)

    def declare_token(self, key: str) -> None:
        self._tokens.append(key)
        self.hub._token(key, +1)

    def watch_liveliness(self, key_expr: str, callback: LivelinessCallback) -> None:
        entry = (key_expr, callback)
        with self.hub._lock:
            self.hub._watchers.append(entry)
            present = [k for k, n in self.hub._tokens.items() if n > 0 and key_matches(key_expr, k)]
        self._watchers.append(entry)
        for key in present:
            callback(key, True)

    def alive_now(self, key_expr: str, timeout: float = 0.0) -> list[str]:
        return [k for k, n in self.hub._tokens.items() if n > 0 and key_matches(key_expr, k)]

    def close(self) -> None:
        with self.hub._lock:
            for entry in reversed(self._watchers):
                self.hub._watchers.remove(entry)
            for entry in reversed(self._subs):
                self.hub._subs.remove(entry)
            self.hub._routes.clear()
        for key in reversed(self._tokens):
            self.hub._token(key, -1)
        self._subs, self._watchers, self._tokens = [], [], []
