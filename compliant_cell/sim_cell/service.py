"""The sim service: owns the :class:`~.physics.Cell`, publishes arm states, applies commands.

Time modes (docs/time.md):

- ``lockstep``: publish the state of tick k, wait for the command of tick k from every registered
  controller, then step. A controller slower than ``deadline_s`` is reported (event
  ``deadline_missed``); one that stays silent for ``evict_after_s`` is evicted. The cell never
  deadlocks.
- ``realtime``: step on a monotonic clock against absolute deadlines and apply each arm's latest
  command (zero-order hold). A command's age is counted in ticks, from the tick whose state it
  answers to the tick it would be applied at; one older than ``max_command_age_s`` (in ticks of
  the sim's step) is never applied and the arm is held. Every held tick of a registered arm and
  every tick that applies a command of an earlier tick is a deadline miss: counted per arm
  (``held``, ``late``, ``deadline_misses``), reported in an event ``deadline_missed`` (the
  first of each episode and arm), in ``finished`` and at exit.

Episodes run one at a time, their controls (``reset``, ``start``) queued until the running
one ends; an episode with no end of its own (no tick count and not until its outcome: ``cell
up``'s without ``--ticks``) gives way to a ``reset`` asked for: it ends as at a ``stop``, and the
reset follows (so ``cell run --join`` drives a cell ``cell up`` keeps stepping). A stop while a
lockstep tick waits for commands ends the episode before that tick (its state superseded, no arm
held for it). A command names the episode of the state it answers (``episode``; none: the
current one): one of an episode that has ended, on its way as the episode ended, is dropped when
it comes and counted per arm as *superseded* (in ``finished`` and at exit), not as a rejection:
no one's fault. One naming an episode not begun is rejected (``future_episode``).

Faults: a registered controller whose liveliness token vanishes mid-episode (its process died or
its link broke), one evicted for silence, or a command beyond the Panda's torque or torque-rate
limits (the real robot stops with a reflex rather than clip it) is a *fault*: from the next tick
both arms are held where they are (the other arm's motion too: a safe stop of the cell), an
event ``fault`` names the arm and the reason, and the episode ends at once with the outcome
``fault``. A controller that comes back joins the next episode (mid-episode rejoin is not
allowed: the episode it left has ended). An episode the sim cannot complete itself (a tick log it
cannot write, a tick that raises, on whatever thread) ends too, with the outcome ``fault`` and
the reason (``finished`` goes out; no arm is named).

A controller is *registered* for an arm when the service named in ``controllers`` announces its
liveliness token before the episode starts. Commands from any other sender, for a tick other than
the current one of the current episode, or that fail validation are rejected, counted by reason
and reported (event ``rejected`` on the first of each kind, counts in ``finished`` and at exit).
"""

from __future__ import annotations

import logging
import threading
import time
from collections import Counter
from dataclasses import replace

from ..protocol import (
    CLOCK,
    COMMAND,
    EPISODE_CONTROL,
    EVENTS,
    STATE,
    TELEMETRY,
    TRUTH,
    Node,
)
from ..protocol.messages import ARMS, EventKind, JointTorqueCommand
from .config import SimConfig
from .controls import EpisodeControls
from .core import PendingFault, SimCore, SimEvent, check_phase
from .initial import InitialCondition
from .noise import SENSING_NOISE
from .physics import Cell
from .schedule import Lockstep, Realtime
from .summary import EpisodeSummary

__all__ = ["SimConfig", "SimService", "SENSING_NOISE"]

log = logging.getLogger("compliant_cell.sim")

_SCHEDULERS = {"lockstep": Lockstep, "realtime": Realtime}


class SimService:
    """The sim's I/O shell on any :class:`~..protocol.Node` (Zenoh or in-memory): the bus, the
    controllers' liveliness, the episode controls and the command intake around a
    :class:`~.core.SimCore`, whose ticks a scheduler of the mode runs (:mod:`.schedule`)."""

    PUBLISHES = (STATE, CLOCK, EVENTS, TRUTH, TELEMETRY)
    SUBSCRIBES = (COMMAND, EPISODE_CONTROL)

    def __init__(self, node: Node, config: SimConfig | None = None, cell: Cell | None = None):
        node.ensure_alone()  # one sim per cell: a second one touches nothing of the first
        self.node = node
        self.config = config or SimConfig()
        self.core = SimCore(self.config, cell)
        self.cell = self.core.cell
        self._cond = threading.Condition()
        #: The episode controls, their queue and the stop and shutdown flags (:meth:`serve`).
        self.controls = EpisodeControls(self)
        self._alive: set[str] = set()
        self._sched: Lockstep | Realtime = _SCHEDULERS[self.config.mode](self)
        self._stepping = False
        self._waiting = False  # a lockstep tick waits for commands; whoever completes it steps
        self._wait_t0 = 0.0
        self._reported: set[str] = set()
        self._fault: PendingFault | None = None  # the fault that ends the running episode
        #: The last episode that ended (0: none yet): commands naming it or an earlier one are
        #: superseded.
        self._ended = 0
        #: Per arm, the commands dropped as superseded (of an episode that had ended), all told.
        self._superseded: Counter[str] = Counter()
        self._counts0: tuple[dict[str, int], dict[str, int]] = ({}, {})  # at the episode's start
        self._stop = self.controls.stop

        node.rejections.on_first = self._first_rejection
        self._pub_state = {a: node.publisher(STATE, a) for a in ARMS}
        self._pub_telemetry = {a: node.publisher(TELEMETRY, a) for a in ARMS}
        self._pub_clock = node.publisher(CLOCK)
        self._pub_event = node.publisher(EVENTS)
        self._pub_truth = node.publisher(TRUTH)
        for arm in ARMS:
            node.subscribe(COMMAND, lambda m, arm=arm: self._on_command(arm, m), arm=arm)
        node.subscribe(EPISODE_CONTROL, self.controls.on_control)
        node.watch_services(self._on_liveliness)
        node.announce()

    @property
    def episode(self) -> int:
        return self.core.episode

    @property
    def ic(self) -> InitialCondition:
        return self.core.ic

    @property
    def deadline_misses(self) -> int:
        """Deadline misses of every episode so far (reported at exit)."""
        return self.core.deadline_misses

    # --- inputs (any thread) ----------------------------------------------------------------
    def _reject(self, reason: str, msg: JointTorqueCommand, why: str) -> None:
        self.node.rejections.reject(reason, COMMAND.key(self.node.cell_id, msg.arm), why)

    def _on_command(self, arm: str, msg: JointTorqueCommand) -> None:
        if msg.sender != self.config.controllers.get(arm):
            self._reject("unknown_sender", msg, f"{msg.sender!r} is not registered for {arm}")
            return
        take = False
        with self._cond:
            core, stepping = self.core, self._stepping
            tick, current = core.tick, core.episode
            episode = current if msg.episode is None else msg.episode
            if episode < current or episode <= self._ended:
                # on its way as its episode ended (a stop, a reset taking over): no one's fault
                self._superseded[arm] += 1
                return
            if episode > current:
                reason = "future_episode"
            else:
                reason = self._sched.admit(arm, msg, tick, stepping)
                if reason is None and self.config.mode == "lockstep":
                    take = self._waiting and not self._sched.missing()
                    if take:  # the tick's last command: this thread steps it (see Lockstep)
                        self._waiting = False
        if reason is None:
            if take:
                self._sched.drive()
            return
        self._reject(reason, msg, {
            "future_episode": f"episode {episode}, not begun (the sim is in episode "
                              f"{current})",
            "future_tick": f"tick {msg.tick}, whose state is not out yet (the sim is at tick "
                           f"{tick}{'' if stepping else ', its state not out either'})",
            "stale_tick": f"tick {msg.tick}, stepped or superseded already (the sim is at "
                          f"tick {tick})",
            "duplicate": f"a second command for tick {msg.tick}"}[reason])

    @property
    def superseded(self) -> dict[str, int]:
        """Per arm, the commands dropped as superseded so far (of an episode that had ended)."""
        with self._cond:
            return dict(sorted(self._superseded.items()))

    def _on_liveliness(self, service: str, alive: bool) -> None:
        with self._cond:
            (self._alive.add if alive else self._alive.discard)(service)
            run = self.core.run
            if not alive and run is not None and run.summary is None:
                for arm, rec in self.core.arms.items():
                    if rec.active and self.config.controllers.get(arm) == service:
                        self._raise_fault(arm, f"liveliness of {service!r} lost")
            self._cond.notify_all()

    def _raise_fault(self, arm: str, reason: str) -> None:
        """The running episode ends on a fault at the next tick (under the condition's lock)."""
        if self._fault is None:
            self._fault = PendingFault(arm, reason, self.core.tick)
            self._cond.notify_all()

    def _first_rejection(self, reason: str, key: str, detail: str) -> None:
        self.event(EventKind.REJECTED, reason=reason, key=key, detail=detail)

    # --- outputs ------------------------------------------------------------------------------
    def event(self, kind: EventKind, **detail) -> None:
        self._pub_event.put(kind=kind, episode=self.core.episode, tick=self.core.tick,
                            stamp_ns=self.cell.time_ns, detail=detail)

    def _flush(self) -> None:
        """Publish what the core put in its outbox (by the thread that drove it)."""
        for item in self.core.take_events():
            if isinstance(item, SimEvent):
                self._pub_event.put(kind=item.kind, episode=item.episode, tick=item.tick,
                                    stamp_ns=item.stamp_ns, detail=item.detail)
            else:
                self._pub_truth.put(tick=item.tick, stamp_ns=item.stamp_ns,
                                    episode=item.episode, depth=item.depth,
                                    misalignment_deg=item.misalignment_deg,
                                    contact_force=item.contact_force)

    def _publish_states(self) -> None:
        core = self.core
        tick = core.tick
        observed = tick % self.config.clock_every == 0
        for reading in core.sense():
            arm, fields = reading.arm, reading.fields()
            self._pub_state[arm].put(**fields)
            if observed:
                self._pub_telemetry[arm].put(**fields)
        if observed:
            self._pub_clock.put(tick=tick, stamp_ns=self.cell.time_ns, mode=self.config.mode,
                                episode=core.episode, dt_ns=round(self.cell.dt * 1e9))

    # --- episodes -----------------------------------------------------------------------------
    def reset(self, ic: InitialCondition, seed: int = 0, mode: str = "teleport") -> None:
        """:meth:`SimCore.reset <.core.SimCore.reset>` (``ValueError`` on a mode it refuses)."""
        with self._cond:
            self.core.reset(ic, seed, mode)
        self._flush()

    def reset_noisy(self, angle_deg: float, seed: int, standoff: float = 0.0,
                    mode: str = "teleport") -> None:
        """Reset to ``angle_deg`` with the configured seeded noise, the tip ``standoff`` (m)
        before the mouth (``mode``: :meth:`reset`)."""
        ic = InitialCondition.noisy(angle_deg, seed, self.config.angle_noise_deg,
                                    self.config.lateral_noise)
        self.reset(replace(ic, standoff=standoff), seed, mode)

    def _register(self) -> dict[str, bool]:
        """Which arms a controller drives: those alive, after waiting a while for the
        missing."""
        wait_until = time.monotonic() + self.config.wait_for_controllers_s
        with self._cond:
            want = set(self.config.controllers.values())
            while not want <= self._alive and time.monotonic() < wait_until:
                self._cond.wait(0.05)
            self._sched = _SCHEDULERS[self.config.mode](self)
            return {a: self.config.controllers.get(a) in self._alive for a in ARMS}

    # --- one tick: states out, commands in, a step ---------------------------------------------
    def _tick_begin(self) -> None:
        with self._cond:
            self._sched.new_tick()
            self._stepping = True
            self._reported = set()
            self._wait_t0 = time.monotonic()
        self._publish_states()

    def _tick_end(self) -> bool:
        """Apply this tick's commands (or holds), step, referee; False when the episode ends."""
        core = self.core
        with self._cond:
            cmds = {a: self._sched.command_for(a) if r.active else None
                    for a, r in core.arms.items()}
            for arm, cmd, why in core.violations(cmds):
                self._reject("limits", cmd, why)
                self._raise_fault(arm, why)
            fault = self._fault
            self._stepping = False
        if fault is None:
            self._sched.account(cmds)
        going_on = core.end_tick(cmds, fault)
        self._flush()
        return going_on and not self._stop.is_set()

    def _fail(self, err: Exception) -> None:
        """The running episode cannot go on (``err``): it ends with the outcome ``fault``, by
        the episode's own thread (the watchdog of a lockstep tick waits for it otherwise, deaf
        to stops), whichever thread failed."""
        log.error("sim: the episode failed at tick %d", self.core.tick, exc_info=err)
        with self._cond:
            self.core.run.error = (f"the sim failed at tick {self.core.tick}: "
                                   f"{type(err).__name__}: {err}")
            self._cond.notify_all()

    def _finish(self) -> None:
        """End the running episode: its summary out (``finished``, :meth:`SimCore.finish
        <.core.SimCore.finish>`), its own counts of rejections and superseded commands in it."""
        run = self.core.run
        with self._cond:  # what is still on its way for its states is no one's fault
            self._ended = self.core.episode
            self._stepping = False
        rejected0, superseded0 = self._counts0
        result = self.core.finish(_since(self.node.rejections.snapshot(), rejected0),
                                  _since(self.superseded, superseded0))
        self._flush()
        with self._cond:
            run.summary = result
            self._cond.notify_all()

    def run_episode(self, ticks: int | None, until_outcome: bool = False,
                    phase: str = "episode") -> EpisodeSummary:
        """Step until ``ticks`` ticks have run, a stop arrives, or (``until_outcome``) the
        outcome is decided; return the summary. ``phase``: ``episode``, or ``reset`` (the
        motion of a reset by motion: contacts refereed, no outcome). The mode's scheduler
        (:mod:`.schedule`) runs the ticks."""
        check_phase(phase)  # before the controllers are registered for it
        self._stop.clear()
        active = self._register()
        self._fault = None
        self._counts0 = self.node.rejections.snapshot(), self.superseded
        run = self.core.begin(active, ticks, until_outcome, phase)
        self._flush()
        with self._cond:  # a reset asked for before it started: it gives way at once
            if self.controls.free_running() and self.controls.reset_waiting():
                self._stop.set()
        if ticks is not None and ticks <= 0:
            self._finish()
            return run.summary
        self._sched.run()
        return run.summary

    def serve(self) -> None:
        """Handle episode control until ``shutdown`` (the sim process's main loop)."""
        self.controls.serve()

    def request_shutdown(self) -> None:
        """:meth:`EpisodeControls.request_shutdown <.controls.EpisodeControls.request_shutdown>`
        (safe in a signal handler)."""
        self.controls.request_shutdown()

    def shutdown_now(self) -> None:
        """:meth:`EpisodeControls.shutdown_now <.controls.EpisodeControls.shutdown_now>`."""
        self.controls.shutdown_now()

    def totals(self) -> dict:
        """What the sim counted over its life: samples rejected by reason, commands superseded
        per arm, deadline misses (the ``shutdown`` event's figures and the exit line's)."""
        return {"rejections": self.node.rejections.snapshot(), "superseded": self.superseded,
                "deadline_misses": self.core.deadline_misses}

def _since(now: dict[str, int], before: dict[str, int]) -> dict[str, int]:
    """The counts of ``now`` grown since ``before`` (snapshots of one counter): an episode's
    own (the sim's totals go out at its exit)."""
    return {k: n - before.get(k, 0) for k, n in now.items() if n > before.get(k, 0)}
