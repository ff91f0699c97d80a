"""The sim's two ways of running an episode's ticks (docs/time.md), each a small scheduler of
the sim's :class:`~.core.SimCore` inside the service (:class:`~.service.SimService`): which
commands it admits, which one a tick runs, and what paces the ticks.

- :class:`Lockstep`: publish the state of tick k, wait for the command of tick k from every
  registered controller, then step. The thread that brings a tick's last command steps it;
  the episode's own thread only watches the clock while a tick waits (deadline misses,
  evictions, a stop) and takes the tick over when an eviction or a stop completes it.
- :class:`Realtime`: step on a monotonic clock against absolute deadlines and apply each
  arm's newest command (zero-order hold) unless it is older than the sim's
  ``max_command_age_s``; a held tick or a late command is a deadline miss.

Both are called with the service's condition held where their docstrings say so.
"""

from __future__ import annotations

import time
from typing import TYPE_CHECKING

from ..protocol.messages import ARMS, EventKind, JointTorqueCommand

if TYPE_CHECKING:  # the service owns its scheduler
    from .service import SimService

__all__ = ["Lockstep", "Realtime", "WATCH_PERIOD_S"]

#: How often the lockstep watchdog (the thread of ``run_episode``) looks at a waiting tick (s).
#: It polls rather than being woken by every tick that waits: a wake-up per tick cost the sim
#: ~170 us of CPU per tick over Zenoh (bench/speed.py: 720 -> 550 us of the sim's Python threads
#: per tick, 735 -> 887 ticks/s). Deadline misses and evictions are seen at most this late.
WATCH_PERIOD_S = 0.05


class Lockstep:
    """Only the command of the tick being waited for is accepted; a tick steps when every
    active arm's is here."""

    def __init__(self, sim: SimService):
        self.sim = sim
        self.pending: dict[str, JointTorqueCommand | None] = dict.fromkeys(ARMS)

    def new_tick(self) -> None:
        """A tick's states go out (under the lock)."""
        self.pending = dict.fromkeys(ARMS)

    def admit(self, arm: str, msg: JointTorqueCommand, tick: int, stepping: bool) -> str | None:
        """Take ``msg`` for ``arm`` or say why not (under the lock)."""
        if msg.tick > tick or (msg.tick == tick and not stepping):
            return "future_tick"
        if msg.tick < tick:
            return "stale_tick"
        if self.pending[arm] is not None:
            return "duplicate"
        self.pending[arm] = msg
        return None

    def command_for(self, arm: str) -> JointTorqueCommand | None:
        return self.pending[arm]

    def account(self, cmds: dict) -> None:
        """Nothing: a lockstep tick waits for its commands."""

    def missing(self) -> list[str]:
        """The active arms whose command of this tick is not here (under the lock)."""
        return [a for a, r in self.sim.core.arms.items() if r.active and self.pending[a] is None]

    def drive(self) -> None:
        """Run ticks while their commands are here; when one must wait, leave it to the thread
        that brings its last command (``SimService._on_command``) or to the watchdog. A tick
        that raises ends the episode (``SimService._fail``)."""
        sim = self.sim
        try:
            while True:
                if not sim._tick_end():
                    sim._finish()
                    return
                sim._tick_begin()
                with sim._cond:
                    if not self.missing():  # here already (an in-memory bus delivers at once)
                        continue
                    sim._waiting = True
                    return
        except Exception as err:  # on a transport's callback thread: it would only be logged
            sim._fail(err)

    def _check_waiting(self, waited: float) -> None:
        """The tick has waited ``waited`` s for commands: report the late, evict the hopeless
        (a fault: the arm's controller is out of the episode; under the lock)."""
        sim = self.sim
        for arm in self.missing():
            name = sim.config.controllers[arm]
            evict = (f"liveliness of {name!r} lost" if name not in sim._alive
                     else f"no command for {waited:.1f} s" if waited > sim.config.evict_after_s
                     else None)
            if evict is not None:
                sim.core.evict(arm, evict)
                sim._flush()
                sim._raise_fault(arm, evict)
            elif waited > sim.config.deadline_s and arm not in sim._reported:
                sim._reported.add(arm)
                sim.core.arms[arm].deadline_misses += 1
                sim.event(EventKind.DEADLINE_MISSED, arm=arm, waited_s=round(waited, 4))

    def run(self) -> None:
        """The episode's thread: the first tick, then the watchdog until the episode ends."""
        sim = self.sim
        run = sim.core.run
        sim._tick_begin()
        with sim._cond:
            take = not self.missing()
            sim._waiting = not take
        if take:
            self.drive()
        while True:
            with sim._cond:
                if run.summary is not None:
                    return
                take = end = False
                if run.error is not None:  # a tick failed: the episode ends here
                    end = True
                elif sim._waiting and sim._stop.is_set() and sim._fault is None:
                    # it ends before the tick that waits: that state is superseded, not stepped
                    # with the arms whose commands are still on their way held
                    sim._waiting, end = False, True
                elif sim._waiting:
                    self._check_waiting(time.monotonic() - sim._wait_t0)
                    if not self.missing() or sim._stop.is_set():
                        sim._waiting, take = False, True
                if not (take or end):
                    sim._cond.wait(0.01 if sim._reported
                                   else min(WATCH_PERIOD_S, sim.config.deadline_s))
                    continue
            if end:
                sim._finish()
                return
            self.drive()


class Realtime:
    """The newest command of a published tick is kept; its age decides at the tick."""

    def __init__(self, sim: SimService):
        self.sim = sim
        self.latest: dict[str, JointTorqueCommand | None] = dict.fromkeys(ARMS)

    def new_tick(self) -> None:
        """Nothing: a command holds until a newer one comes or it is too old."""

    def admit(self, arm: str, msg: JointTorqueCommand, tick: int, stepping: bool) -> str | None:
        if msg.tick > tick:
            return "future_tick"
        latest = self.latest[arm]
        if latest is not None and latest.tick >= msg.tick:
            return "stale_tick" if latest.tick > msg.tick else "duplicate"
        self.latest[arm] = msg
        return None

    def command_for(self, arm: str) -> JointTorqueCommand | None:
        cmd, core = self.latest[arm], self.sim.core
        if cmd is None or core.tick - cmd.tick > core.max_age:
            return None
        return cmd

    def account(self, cmds: dict) -> None:
        """Every held tick of an active arm and every command of an earlier tick applied is a
        deadline miss."""
        core = self.sim.core
        for arm, cmd in cmds.items():
            if core.arms[arm].active:
                core.account_late(arm, cmd)

    def run(self) -> None:
        sim = self.sim
        run = sim.core.run
        dt_ns = round(sim.cell.dt * 1e9)
        try:
            while True:
                sim._tick_begin()
                _sleep_until(run.wall0 + (run.n + 1) * dt_ns)
                if not sim._tick_end():
                    break
        except Exception as err:
            sim._fail(err)
        sim._finish()


def _sleep_until(deadline_ns: int) -> None:
    """Sleep to an absolute monotonic deadline (the last 200 us spinning)."""
    while True:
        left = deadline_ns - time.monotonic_ns()
        if left <= 0:
            return
        if left > 300_000:
            time.sleep((left - 200_000) / 1e9)
