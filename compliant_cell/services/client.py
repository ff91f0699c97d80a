"""Drive a running cell from outside: wait for services, reset, start, wait for events.

Used by the launcher (``cell up``) and by tests; it speaks only ``protocol/``.
"""

from __future__ import annotations

import threading
import time

from ..protocol import EPISODE_CONTROL, EVENTS, Event, Node

__all__ = ["CellClient", "CellTimeout"]


class CellTimeout(TimeoutError):
    pass


class CellClient:
    PUBLISHES = (EPISODE_CONTROL,)
    SUBSCRIBES = (EVENTS,)

    def __init__(self, node: Node):
        self.node = node
        self._cond = threading.Condition()
        self.alive: set[str] = set()
        self.events: list[Event] = []
        self._pub = node.publisher(EPISODE_CONTROL)
        node.subscribe(EVENTS, self._on_event)
        node.watch_services(self._on_alive)

    def _on_event(self, msg: Event) -> None:
        with self._cond:
            self.events.append(msg)
            self._cond.notify_all()

    def _on_alive(self, service: str, alive: bool) -> None:
        with self._cond:
            (self.alive.add if alive else self.alive.discard)(service)
            self._cond.notify_all()

    def _wait(self, predicate, timeout: float, what: str):
        deadline = time.monotonic() + timeout
        with self._cond:
            while True:
                result = predicate()
                if result:
                    return result
                left = deadline - time.monotonic()
                if left <= 0:
                    raise CellTimeout(f"timed out after {timeout:.0f} s waiting for {what}")
                self._cond.wait(left)

    def wait_services(self, services, timeout: float = 30.0) -> None:
        want = set(services)
        self._wait(lambda: want <= self.alive, timeout,
                   f"services {sorted(want)} (alive: {sorted(self.alive)})")

    def wait_event(self, kind: str, timeout: float = 60.0, after: int = 0) -> Event:
        """The first event of ``kind`` among those received after the first ``after``."""
        def find():
            return next((e for e in self.events[after:] if e.kind == kind), None)
        return self._wait(find, timeout, f"event {kind!r}")

    def mark(self) -> int:
        """Position in :attr:`events`, for :meth:`wait_event`'s ``after``."""
        with self._cond:
            return len(self.events)

    def control(self, action: str, **fields) -> None:
        self._pub.put(action=action, **fields)

    def run_episode(self, ticks: int, angle_deg: float = 0.0, timeout: float = 600.0) -> dict:
        """Reset, run ``ticks`` ticks, and return the sim's summary (the ``finished`` event)."""
        mark = self.mark()
        self.control("reset", angle_deg=angle_deg)
        self.wait_event("reset", timeout=60.0, after=mark)
        self.control("start", ticks=ticks)
        return self.wait_event("finished", timeout=timeout, after=mark).detail
