"""The teleoperation leader service: turns a :class:`~.sources.LeaderSource` into relative target
motions on ``<arm>/leader``, paced by the follower's own status (so it runs at the same rate in
lockstep and in real time).

Each target names the follower tick it applies at: ``latency`` ticks after the status it reacts
to (a teleoperation link's delay). The source sees the status and the F/T of that same tick (the
status carries it), so a lockstep demonstration is reproducible tick for tick whatever the
processes' timing, as long as no target arrives late (the follower counts those in
``leader_late``). With ``lockstep`` each target also announces the next one's tick, and the
follower holds that tick until it comes, so none is late however loaded the machine.

With ``watch_state`` it also follows the arm's own state (``<arm>/state``, what the follower
answers) and hands the latest one to the source with the status, for a source that shows what
the arm did (the keyboard's status line): at 1 kHz, so only when asked."""

from __future__ import annotations

import logging
import threading

import numpy as np

from ..protocol import LEADER, STATE, STATUS, ArmState, ControllerStatus, Node
from .sources import LATENCY, LeaderSource

__all__ = ["LeaderService"]

log = logging.getLogger("compliant_cell")


class LeaderService:
    """Every ``every`` follower ticks of the running episode, asks the source for a step and
    publishes it; :attr:`done` is set (with :attr:`why`) when the source ends the
    demonstration."""

    PUBLISHES = (LEADER,)
    SUBSCRIBES = (STATUS, STATE)

    def __init__(self, node: Node, source: LeaderSource, arm: str = "master", every: int = 10,
                 dt: float = 0.001, latency: int = LATENCY, lockstep: bool = False,
                 watch_state: bool = False):
        if every < 1:
            raise ValueError(f"every must be >= 1 tick, got {every}")
        if latency < 1:
            raise ValueError(f"latency must be >= 1 tick, got {latency}")
        self.source, self.arm, self.every, self.dt = source, arm, every, dt
        self.latency, self.lockstep = latency, lockstep
        self.done = threading.Event()
        self.why = ""
        self.episode: int | None = None
        self.steps = 0
        self.last_apply_tick = -1  # the tick the last published target applies at
        #: The tick the final target (``done``) applies at, set before that target is sent:
        #: a follower in lockstep cannot pass it earlier (``None``: not sent yet).
        self.final_tick: int | None = None
        self.off_schedule = 0  # steps answered from a later status than their tick's
        self._last_tick = -1
        self._state: ArmState | None = None  # the latest of the episode (``watch_state``)
        self._lock = threading.Lock()
        self._pub = node.publisher(LEADER, arm)
        node.subscribe(STATUS, self._on_status, arm=arm)
        if watch_state:
            node.subscribe(STATE, self._on_state, arm=arm)
        node.announce()

    def arm_for(self, episode: int) -> None:
        """Lead ``episode`` (statuses of other episodes are ignored); call it after the reset
        and before the start. In lockstep an opening target (no motion, at tick 0) tells the
        follower when the first real one applies, so that one cannot come late either."""
        with self._lock:
            self.episode, self._last_tick = episode, -self.every  # first step at tick 0
            self.final_tick = None
            self._state = None
            self.done.clear()
            if self.lockstep:
                self._pub.put(arm=self.arm, episode=episode, delta=[0.0] * 6, apply_tick=0,
                              next_tick=self.latency)

    def _on_state(self, state: ArmState) -> None:
        if state.episode == self.episode:  # a reference swap: no lock needed
            self._state = state

    def _on_status(self, status: ControllerStatus) -> None:
        with self._lock:
            due = self._last_tick + self.every  # the leader keeps its own schedule
            if status.episode != self.episode or self.done.is_set() or status.tick < due:
                return
            if status.tick != due:  # that status never came: answer this one, on schedule
                self.off_schedule += 1
                log.warning("leader: no status of tick %d; stepping from tick %d's", due,
                            status.tick)
            elapsed = self.every * self.dt
            self._last_tick = due
            step = self.source.step(status, np.asarray(status.wrench_ext), elapsed, self._state)
            delta = np.asarray(step.delta, dtype=float)
            if not np.all(np.isfinite(delta)):
                log.error("leader: the source returned non-finite motion; ending")
                self.why = "the source returned non-finite motion"
                self.done.set()
                return
            apply = max(due + self.latency, status.tick + 1)
            if step.done:
                self.final_tick = apply
            self._pub.put(arm=self.arm, episode=status.episode, tick=status.tick,
                          stamp_ns=status.stamp_ns, delta=delta.tolist(), apply_tick=apply,
                          next_tick=apply + self.every if self.lockstep else None,
                          done=step.done)
            self.steps += 1
            self.last_apply_tick = apply
            if step.done:
                self.why = step.why
                self.done.set()
