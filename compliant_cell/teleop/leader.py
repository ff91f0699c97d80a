"""The teleoperation leader service: turns a :class:`~.sources.LeaderSource` into relative target
motions on ``<arm>/leader``, paced by the follower's own status (so it runs at the same rate in
lockstep and in real time)."""

from __future__ import annotations

import logging
import threading

import numpy as np

from ..protocol import LEADER, STATE, STATUS, ArmState, ControllerStatus, Node
from .sources import LeaderSource

__all__ = ["LeaderService"]

log = logging.getLogger("compliant_cell")


class LeaderService:
    """Every ``every`` follower ticks of the running episode, asks the source for a step and
    publishes it; :attr:`done` is set (with :attr:`why`) when the source ends the
    demonstration."""

    PUBLISHES = (LEADER,)
    SUBSCRIBES = (STATUS, STATE)

    def __init__(self, node: Node, source: LeaderSource, arm: str = "master", every: int = 10,
                 dt: float = 0.001):
        if every < 1:
            raise ValueError(f"every must be >= 1 tick, got {every}")
        self.source, self.arm, self.every, self.dt = source, arm, every, dt
        self.done = threading.Event()
        self.why = ""
        self.episode: int | None = None
        self.steps = 0
        self._last_tick = -1
        self._lock = threading.Lock()
        self._ft = np.zeros(6)
        self._pub = node.publisher(LEADER, arm)
        node.subscribe(STATE, self._on_state, arm=arm)
        node.subscribe(STATUS, self._on_status, arm=arm)
        node.announce()

    def arm_for(self, episode: int) -> None:
        """Lead ``episode`` (statuses of other episodes are ignored)."""
        with self._lock:
            self.episode, self._last_tick = episode, -1
            self.done.clear()

    def _on_state(self, state: ArmState) -> None:
        self._ft = np.asarray(state.wrench_ext)  # what the device renders to the person

    def _on_status(self, status: ControllerStatus) -> None:
        with self._lock:
            if (status.episode != self.episode or self.done.is_set()
                    or status.tick < self._last_tick + self.every):
                return
            elapsed = (status.tick - self._last_tick) * self.dt if self._last_tick >= 0 else (
                self.every * self.dt)
            self._last_tick = status.tick
            step = self.source.step(status, self._ft, elapsed)
            delta = np.asarray(step.delta, dtype=float)
            if not np.all(np.isfinite(delta)):
                log.error("leader: the source returned non-finite motion; ending")
                self.why = "the source returned non-finite motion"
                self.done.set()
                return
            self._pub.put(arm=self.arm, episode=status.episode, tick=status.tick,
                          stamp_ns=status.stamp_ns, delta=delta.tolist(), done=step.done)
            self.steps += 1
            if step.done:
                self.why = step.why
                self.done.set()
