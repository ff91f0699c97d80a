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

import contextlib
import logging
import os
import queue
import threading
import time
from collections import Counter
from dataclasses import dataclass, field, replace
from typing import Literal

import numpy as np
from pydantic import ValidationError

from ..control.limits import torque_violation
from ..protocol import (
    CLOCK,
    COMMAND,
    EPISODE_CONTROL,
    EVENTS,
    STATE,
    TELEMETRY,
    TRUTH,
    EpisodeControl,
    Node,
)
from ..protocol.errors import UserError
from ..protocol.messages import ARMS, EventKind, JointTorqueCommand
from .approach import HOME
from .driver import DriverCheck
from .initial import InitialCondition
from .outcome import OutcomeCriteria, Referee
from .physics import Cell
from .scene import SceneOptions
from .summary import EpisodeSummary

__all__ = ["SimConfig", "SimService", "SENSING_NOISE"]

log = logging.getLogger("compliant_cell.sim")


#: The sensing noise a sweep's repetitions differ by (rad, N): about a Panda's joint encoder
#: resolution and an ATI Mini45's F/T noise. Not measured here.
SENSING_NOISE = (2e-5, 0.05)
#: The F/T noise per component, per newton of ``ft_noise_n``: torques a hundredth (N m).
_FT_NOISE_SCALE = np.array([1, 1, 1, 0.01, 0.01, 0.01])


class _SensingNoise:
    """The seeded sensing noise of an episode: for each state published, per arm in
    :data:`ARMS` order, 7 joint values (rad) then 6 F/T values (N, N m), from one generator.

    Drawn :attr:`BLOCK` states at a time: the same numbers, in the same order, as drawing each
    state's when it goes out (a generator's variates do not depend on how many are asked for at
    once), for a fraction of the calls."""

    BLOCK = 1024
    _JOINTS, _FT = 7, len(_FT_NOISE_SCALE)
    _PER_ARM = _JOINTS + _FT

    def __init__(self, seed: int, joint_rad: float, ft_n: float):
        self._rng = np.random.default_rng([seed, 0x5E45])
        self._scale = np.tile(np.concatenate([np.full(self._JOINTS, joint_rad),
                                              ft_n * _FT_NOISE_SCALE]), len(ARMS))
        self._rows: list[list[float]] = []
        self._next = 0

    def add(self, fields: list[dict[str, list[float]]]) -> None:
        """Add the next state's noise to each arm's ``q`` and ``wrench_ext`` (lists)."""
        if self._next == len(self._rows):
            block = self._rng.standard_normal((self.BLOCK, len(self._scale)))
            self._rows, self._next = (block * self._scale).tolist(), 0
        row = self._rows[self._next]
        self._next += 1
        k, j = self._PER_ARM, self._JOINTS
        for i, f in enumerate(fields):
            n = row[k * i:k * (i + 1)]
            f["q"] = [a + b for a, b in zip(f["q"], n[:j], strict=True)]
            f["wrench_ext"] = [a + b for a, b in zip(f["wrench_ext"], n[j:], strict=True)]


#: How often the lockstep watchdog (the thread of ``run_episode``) looks at a waiting tick (s).
#: It polls rather than being woken by every tick that waits: a wake-up per tick cost the sim
#: ~170 us of CPU per tick over Zenoh (bench/speed.py: 720 -> 550 us of the sim's Python threads
#: per tick, 735 -> 887 ticks/s). Deadline misses and evictions are seen at most this late.
_WATCH_PERIOD_S = 0.05
#: Episode controls waiting at most (a reset and a start are two); more are refused (``flood``).
_MAX_CONTROLS = 64


@dataclass(frozen=True)
class SimConfig:
    mode: Literal["lockstep", "realtime"] = "lockstep"
    #: Service expected to command each arm.
    controllers: dict[str, str] = field(default_factory=lambda: {a: a for a in ARMS})
    deadline_s: float = 0.25
    evict_after_s: float = 10.0
    max_command_age_s: float = 0.005
    #: Seconds to wait at ``start`` for registered controllers to announce themselves.
    wait_for_controllers_s: float = 10.0
    clock_every: int = 10  # ticks between clock, truth and telemetry samples
    scene: SceneOptions = field(default_factory=SceneOptions)
    criteria: OutcomeCriteria = field(default_factory=OutcomeCriteria)
    #: Seeded noise of a reset: tilt (deg) and lateral tip position (m), standard deviations.
    angle_noise_deg: float = 0.1
    lateral_noise: float = 0.0001
    #: Seeded sensing noise (standard deviations) on the published joint positions (rad) and
    #: flange F/T (N; torques a hundredth of it in N m), drawn per tick from the reset's seed.
    #: Off by default (the single episodes in docs/ are without it); a sweep's repetitions use
    #: :data:`SENSING_NOISE`.
    joint_noise_rad: float = 0.0
    ft_noise_n: float = 0.0
    #: Where to write each episode's per-tick log (``.npz``; ``{episode}`` is substituted).
    tick_log: str | None = None
    #: Behave as a robot driver in the sim's place (``sim_cell.driver``): start at the home
    #: pose, never write joint positions after start-up (only resets by motion), refuse
    #: commands beyond the Panda's torque and torque-rate limits, count motion beyond its
    #: position, velocity, acceleration and jerk limits.
    driver: bool = False

    def __post_init__(self) -> None:
        if self.mode not in ("lockstep", "realtime"):
            raise UserError(f"sim mode must be 'lockstep' or 'realtime', got {self.mode!r}")
        unknown = set(self.controllers) - set(ARMS)
        if unknown:
            raise UserError(f"controllers for unknown arms {sorted(unknown)}; arms are {ARMS}")
        for name in ("deadline_s", "evict_after_s", "max_command_age_s"):
            if not getattr(self, name) > 0:
                raise UserError(f"{name} must be > 0, got {getattr(self, name)}")
        if self.clock_every < 1:
            raise UserError(f"clock_every must be >= 1, got {self.clock_every}")


class _ArmSlot:
    """Per-arm bookkeeping of one episode."""

    def __init__(self) -> None:
        self.active = False  # a registered controller drives it
        self.pending: JointTorqueCommand | None = None  # lockstep: command of the current tick
        self.latest: JointTorqueCommand | None = None  # realtime: the newest command
        self.late = 0  # realtime: ticks that applied a command of an earlier tick
        self.max_age = 0  # realtime: the oldest command applied (ticks)
        self.applied = 0
        self.held = 0
        self.checked = -1  # driver mode: the tick of the last command checked
        self.deadline_misses = 0
        self.evicted: str | None = None
        self.last_tau: list[float] | None = None  # the command applied the tick before
        self.last_tick = -1  # tick of the last command applied


@dataclass
class _Episode:
    """What one running episode carries from tick to tick."""

    ticks: int | None
    until_outcome: bool
    phase: str
    referee: Referee
    rec: _Recorder | None
    was_held: dict[str, bool]
    n: int = 0
    wall0: int = 0
    last: int = 0  # perf_counter_ns at the end of the last tick
    tick_ns: list[int] = field(default_factory=list)  # wall time of each tick
    summary: EpisodeSummary | None = None
    violated: set = field(default_factory=set)  # (arm, kind) reported this episode
    #: The fault that ended it, completed at the tick that held the arms (a fault raised after
    #: its last tick, a controller gone as it stops, ends nothing)
    fault: dict | None = None
    rejected0: dict[str, int] = field(default_factory=dict)  # the counts when it started
    superseded0: dict[str, int] = field(default_factory=dict)  # the same, superseded commands
    #: Why the sim could not go on with it (a tick raised), for the thread that ends it
    error: str | None = None


class SimService:
    """Sim logic on any :class:`~..protocol.Node` (Zenoh or in-memory)."""

    PUBLISHES = (STATE, CLOCK, EVENTS, TRUTH, TELEMETRY)
    SUBSCRIBES = (COMMAND, EPISODE_CONTROL)

    def __init__(self, node: Node, config: SimConfig | None = None, cell: Cell | None = None):
        node.ensure_alone()  # one sim per cell: a second one touches nothing of the first
        self.node = node
        self.config = config or SimConfig()
        self.cell = cell or Cell(self.config.scene)
        self._cond = threading.Condition()
        #: Episode controls for :meth:`serve`; ``None`` only wakes it (:meth:`shutdown_now`).
        self._controls: queue.Queue[EpisodeControl | None] = queue.Queue(_MAX_CONTROLS)
        self._alive: set[str] = set()
        self._slots = {a: _ArmSlot() for a in ARMS}
        self._tick = 0
        self._stepping = False
        self._waiting = False  # a lockstep tick waits for commands; whoever completes it steps
        self._wait_t0 = 0.0
        self._reported: set[str] = set()
        self._ep: _Episode | None = None
        self._fault: dict | None = None  # the fault that ends the running episode
        #: The last episode that ended (0: none yet): commands naming it or an earlier one are
        #: superseded.
        self._ended = 0
        #: Per arm, the commands dropped as superseded (of an episode that had ended), all told.
        self._superseded: Counter[str] = Counter()
        self._stop = threading.Event()
        self._shutdown = threading.Event()
        self.episode = 0
        #: Deadline misses of every episode so far (reported at exit).
        self.deadline_misses = 0
        self._noise = _SensingNoise(0, self.config.joint_noise_rad, self.config.ft_noise_n)
        self.ic = InitialCondition()
        self._driver: dict[str, DriverCheck] | None = None
        if self.config.driver:
            self.cell.place({a: HOME for a in ARMS})
            self._driver = {a: DriverCheck(a, self.cell.dt) for a in ARMS}
        self._writes_at_start = self.cell.joint_writes  # the joints written at start-up
        #: Realtime: the oldest command applied, in ticks of the sim's step.
        self._max_age = int(self.config.max_command_age_s / self.cell.dt + 1e-9)

        node.rejections.on_first = self._first_rejection
        self._pub_state = {a: node.publisher(STATE, a) for a in ARMS}
        self._pub_telemetry = {a: node.publisher(TELEMETRY, a) for a in ARMS}
        self._pub_clock = node.publisher(CLOCK)
        self._pub_event = node.publisher(EVENTS)
        self._pub_truth = node.publisher(TRUTH)
        for arm in ARMS:
            node.subscribe(COMMAND, lambda m, arm=arm: self._on_command(arm, m), arm=arm)
        node.subscribe(EPISODE_CONTROL, self._on_control)
        node.watch_services(self._on_liveliness)
        node.announce()

    # --- inputs (any thread) ----------------------------------------------------------------
    def _reject(self, reason: str, msg: JointTorqueCommand, why: str) -> None:
        self.node.rejections.reject(reason, COMMAND.key(self.node.cell_id, msg.arm), why)

    def _on_command(self, arm: str, msg: JointTorqueCommand) -> None:
        if msg.sender != self.config.controllers.get(arm):
            self._reject("unknown_sender", msg, f"{msg.sender!r} is not registered for {arm}")
            return
        with self._cond:
            slot, tick, stepping = self._slots[arm], self._tick, self._stepping
            episode = self.episode if msg.episode is None else msg.episode
            if episode < self.episode or episode <= self._ended:
                # on its way as its episode ended (a stop, a reset taking over): no one's fault
                self._superseded[arm] += 1
                return
            if episode > self.episode:
                reason = "future_episode"
            elif self.config.mode == "lockstep":
                # Only the command of the tick being waited for is accepted.
                if msg.tick > tick or (msg.tick == tick and not stepping):
                    reason = "future_tick"
                elif msg.tick < tick:
                    reason = "stale_tick"
                elif slot.pending is not None:
                    reason = "duplicate"
                else:
                    slot.pending = msg
                    take = self._waiting and not self._missing()
                    if take:  # the tick's last command: this thread steps it (see run_episode)
                        self._waiting = False
                    reason = None
            else:
                # Realtime: the newest command of a published tick is kept; age decides later.
                if msg.tick > tick:
                    reason = "future_tick"
                elif slot.latest is not None and slot.latest.tick >= msg.tick:
                    reason = "stale_tick" if slot.latest.tick > msg.tick else "duplicate"
                else:
                    slot.latest = msg
                    return
        if reason is None:
            if take:
                self._drive()
            return
        self._reject(reason, msg, {
            "future_episode": f"episode {episode}, not begun (the sim is in episode "
                              f"{self.episode})",
            "future_tick": f"tick {msg.tick}, whose state is not out yet (the sim is at tick "
                           f"{tick}{'' if stepping else ', its state not out either'})",
            "stale_tick": f"tick {msg.tick}, stepped or superseded already (the sim is at "
                          f"tick {tick})",
            "duplicate": f"a second command for tick {msg.tick}"}[reason])

    def _on_control(self, msg: EpisodeControl) -> None:
        if msg.action in ("stop", "shutdown"):
            self._stop.set()
        if msg.action == "shutdown":
            self._shutdown.set()
        if msg.action == "reset":
            with self._cond:
                if self._free_running():  # it gives way to the episode asked for
                    self._stop.set()
        if self._stop.is_set():
            with self._cond:  # a waiting tick's watchdog ends the episode
                self._cond.notify_all()
        try:
            self._controls.put_nowait(msg)
        except queue.Full:
            self.node.rejections.reject("flood", EPISODE_CONTROL.key(self.node.cell_id),
                                        f"{_MAX_CONTROLS} episode controls wait already")

    @property
    def superseded(self) -> dict[str, int]:
        """Per arm, the commands dropped as superseded so far (of an episode that had ended)."""
        with self._cond:
            return dict(sorted(self._superseded.items()))

    def _free_running(self) -> bool:
        """The running episode has no end of its own (no tick count, not until its outcome:
        ``cell up``'s without ``--ticks``); a reset asked for ends it (under the lock)."""
        ep = self._ep
        return (ep is not None and ep.summary is None and ep.ticks is None
                and not ep.until_outcome and ep.phase == "episode")

    def _reset_waiting(self) -> bool:
        with self._controls.mutex:
            return any(m is not None and m.action == "reset" for m in self._controls.queue)

    def _on_liveliness(self, service: str, alive: bool) -> None:
        with self._cond:
            (self._alive.add if alive else self._alive.discard)(service)
            if not alive and self._ep is not None and self._ep.summary is None:
                for arm, slot in self._slots.items():
                    if slot.active and self.config.controllers.get(arm) == service:
                        self._raise_fault(arm, f"liveliness of {service!r} lost")
            self._cond.notify_all()

    def _raise_fault(self, arm: str, reason: str) -> None:
        """The running episode ends on a fault at the next tick (under the condition's lock)."""
        if self._fault is None:
            self._fault = {"arm": arm, "reason": reason, "detected_tick": self._tick}
            self._cond.notify_all()

    def _first_rejection(self, reason: str, key: str, detail: str) -> None:
        self.event(EventKind.REJECTED, reason=reason, key=key, detail=detail)

    # --- outputs ------------------------------------------------------------------------------
    def event(self, kind: EventKind, **detail) -> None:
        self._pub_event.put(kind=kind, episode=self.episode, tick=self._tick,
                            stamp_ns=self.cell.time_ns, detail=detail)

    def _publish_states(self) -> None:
        stamp = self.cell.time_ns
        observed = self._tick % self.config.clock_every == 0
        cfg = self.config
        sensed = [self.cell.sense_lists(arm) for arm in ARMS]
        if cfg.joint_noise_rad > 0 or cfg.ft_noise_n > 0:
            self._noise.add(sensed)
        for arm, fields in zip(ARMS, sensed, strict=True):
            fields.update(arm=arm, episode=self.episode, tick=self._tick, stamp_ns=stamp)
            self._pub_state[arm].put(**fields)
            if observed:
                self._pub_telemetry[arm].put(**fields)
        if observed:
            self._pub_clock.put(tick=self._tick, stamp_ns=stamp, mode=self.config.mode,
                                episode=self.episode, dt_ns=round(self.cell.dt * 1e9))

    # --- episodes -----------------------------------------------------------------------------
    def reset(self, ic: InitialCondition, seed: int = 0, mode: str = "teleport") -> None:
        """A new episode toward ``ic``: ``teleport`` writes its joints into the simulation;
        ``motion`` writes nothing (the arms stay where they are, their joints go out in the
        reset event for an orchestrator to plan the way to ``ic``). A sim in driver mode
        refuses ``teleport`` (``ValueError``)."""
        if mode not in ("teleport", "motion"):
            raise ValueError(f"reset mode must be 'teleport' or 'motion', got {mode!r}")
        if mode == "teleport" and self.config.driver:
            raise ValueError("this sim stands in for robot drivers (--driver): it cannot write "
                             "joint positions; reset by motion (--reset motion)")
        with self._cond:
            self.episode += 1
            self._tick = 0
            self.ic = ic
            self._noise = _SensingNoise(seed, self.config.joint_noise_rad,
                                        self.config.ft_noise_n)  # sensing, per episode
        extra = {}
        if mode == "teleport":
            self.cell.reset(ic)
            for check in (self._driver or {}).values():
                check.restart_motion()
        else:
            self.cell.report_initial()
            for arm in ARMS:
                self.cell.begin_hold(arm)
            extra["q"] = {a: self.cell.sense_lists(a)["q"] for a in ARMS}  # as a driver reports
        self.event(EventKind.RESET, angle_deg=ic.angle_deg, standoff=ic.standoff,
                   lateral=list(ic.lateral), mode=mode, dt_s=self.cell.dt,
                   joint_writes=self.cell.joint_writes - self._writes_at_start, **extra)

    def reset_noisy(self, angle_deg: float, seed: int, standoff: float = 0.0,
                    mode: str = "teleport") -> None:
        """Reset to ``angle_deg`` with the configured seeded noise, the tip ``standoff`` (m)
        before the mouth (``mode``: :meth:`reset`)."""
        ic = InitialCondition.noisy(angle_deg, seed, self.config.angle_noise_deg,
                                    self.config.lateral_noise)
        self.reset(replace(ic, standoff=standoff), seed, mode)

    def _register(self) -> None:
        """Mark arms whose controller is alive as active, waiting a while for the missing."""
        wait_until = time.monotonic() + self.config.wait_for_controllers_s
        with self._cond:
            want = set(self.config.controllers.values())
            while not want <= self._alive and time.monotonic() < wait_until:
                self._cond.wait(0.05)
            self._slots = {a: _ArmSlot() for a in ARMS}
            for arm, slot in self._slots.items():
                slot.active = self.config.controllers.get(arm) in self._alive
                if not slot.active:
                    slot.evicted = "no controller at start"
        for arm, slot in self._slots.items():
            if not slot.active:
                self.cell.begin_hold(arm)
                self.event(EventKind.HELD, arm=arm, reason=slot.evicted)

    def _evict(self, arm: str, reason: str) -> None:
        slot = self._slots[arm]
        slot.active, slot.evicted = False, reason
        log.warning("sim: evicted the %s controller (%s): a fault, the cell is held", arm, reason)
        self.event(EventKind.EVICTED, arm=arm, reason=reason)
        self._raise_fault(arm, reason)

    def _missing(self) -> list[str]:
        return [a for a, s in self._slots.items() if s.active and s.pending is None]

    def _check_waiting(self, waited: float) -> None:
        """The tick has waited ``waited`` s for commands: report the late, evict the hopeless
        (under the condition's lock)."""
        for arm in self._missing():
            name = self.config.controllers[arm]
            if name not in self._alive:
                self._evict(arm, f"liveliness of {name!r} lost")
            elif waited > self.config.evict_after_s:
                self._evict(arm, f"no command for {waited:.1f} s")
            elif waited > self.config.deadline_s and arm not in self._reported:
                self._reported.add(arm)
                self._slots[arm].deadline_misses += 1
                self.event(EventKind.DEADLINE_MISSED, arm=arm, waited_s=round(waited, 4))

    def _command_for(self, arm: str, slot: _ArmSlot) -> JointTorqueCommand | None:
        if not slot.active:
            return None
        if self.config.mode == "lockstep":
            return slot.pending
        cmd = slot.latest
        if cmd is None or self._tick - cmd.tick > self._max_age:
            return None
        return cmd

    # --- one tick: states out, commands in, a step ---------------------------------------------
    def _tick_begin(self) -> None:
        with self._cond:
            for slot in self._slots.values():
                slot.pending = None
            self._stepping = True
            self._reported = set()
            self._wait_t0 = time.monotonic()
        self._publish_states()

    def _limits_violation(self, arm: str, slot: _ArmSlot,
                          cmd: JointTorqueCommand) -> str | None:
        """Why ``cmd`` is beyond the Panda's torque or torque-rate limits (``None``: it is not).
        As a stand-in driver (``driver``) the driver's own check decides, once per command
        (a realtime command held over several ticks is checked when it arrives), and counts."""
        if self._driver is not None:
            if cmd.tick == slot.checked:
                return None
            slot.checked = cmd.tick
            return self._driver[arm].check_command(cmd.tau, cmd.tick)
        consecutive = slot.last_tau is not None and slot.last_tick == cmd.tick - 1
        return torque_violation(cmd.tau, slot.last_tau if consecutive else None, 1, self.cell.dt)

    def _account_realtime(self, arm: str, slot: _ArmSlot, cmd: JointTorqueCommand | None) -> None:
        """A realtime tick of a registered arm missed its deadline if it holds the arm or
        applies a command of an earlier tick."""
        age = None if cmd is None else self._tick - cmd.tick
        if age == 0:
            return
        if age is not None:
            slot.late += 1
            slot.max_age = max(slot.max_age, age)
        slot.deadline_misses += 1
        if slot.deadline_misses == 1:
            self.event(EventKind.DEADLINE_MISSED, arm=arm, age_ticks=age,
                       limit_ticks=self._max_age, held=cmd is None)

    def _tick_end(self) -> bool:
        """Apply this tick's commands (or holds), step, referee; False when the episode ends."""
        ep = self._ep
        with self._cond:
            cmds = {a: self._command_for(a, s) for a, s in self._slots.items()}
            for arm, cmd in cmds.items():
                why = None if cmd is None else self._limits_violation(arm, self._slots[arm], cmd)
                if why is not None:
                    self._reject("limits", cmd, why)
                    self._raise_fault(arm, why)
            fault = self._fault
            self._stepping = False
        if fault is not None:  # a safe stop of the cell: both arms held from this tick
            cmds = dict.fromkeys(cmds)
        driver = self._driver
        for arm, cmd in cmds.items():
            slot = self._slots[arm]
            if cmd is None:
                if not ep.was_held[arm]:
                    self.cell.begin_hold(arm)
                    ep.was_held[arm] = True
                tau = self.cell.hold_torque(arm)
                slot.held += 1
                slot.last_tau = None
            else:
                ep.was_held[arm] = False
                tau = cmd.tau
                slot.applied += 1
                slot.last_tau, slot.last_tick = tau, cmd.tick
            if self.config.mode == "realtime" and slot.active and fault is None:
                self._account_realtime(arm, slot, cmd)
            applied = self.cell.actuate(arm, tau)
            if ep.rec is not None:
                ep.rec.add(arm, self._tick, cmd, tau, applied, self.cell)
        self.cell.step(ep.referee.after_solve)
        if driver is not None:
            d = self.cell.data
            for arm, check in driver.items():  # the step's joints, its start's acceleration
                h = self.cell.arms[arm]
                for kind in check.observe(d.qpos[h.qpos], d.qvel[h.dof], d.qacc_smooth[h.dof]):
                    if (arm, kind) not in ep.violated:
                        ep.violated.add((arm, kind))
                        self.event(EventKind.LIMIT_VIOLATION, arm=arm, limit=kind)
        with self._cond:
            self._tick += 1
        ep.n += 1
        now = time.perf_counter_ns()
        ep.tick_ns.append(now - ep.last)
        ep.last = now
        referee = ep.referee
        # true once: when the outcome is decided (never in the motion of a reset)
        decided = referee.update() is not None and ep.phase == "episode"
        if self._tick % self.config.clock_every == 0 or decided:
            self._pub_truth.put(tick=self._tick, stamp_ns=self.cell.time_ns,
                                episode=self.episode, depth=referee.depth,
                                misalignment_deg=referee.angle, contact_force=referee.force)
        if fault is not None:
            fault.update(held_tick=self._tick - 1,
                         last_commands={a: s.last_tick for a, s in self._slots.items()})
            ep.fault = fault
            log.warning("sim: fault of the %s arm (%s): both arms held, the episode ends",
                        fault["arm"], fault["reason"])
            self.event(EventKind.FAULT, **fault)
            self.event(EventKind.OUTCOME, **referee.fault(f"{fault['arm']}: {fault['reason']}"))
            return False
        if decided:
            self.event(EventKind.OUTCOME, **referee.outcome)
            if ep.until_outcome:
                return False
        return (ep.ticks is None or ep.n < ep.ticks) and not self._stop.is_set()

    def _drive(self) -> None:
        """Run ticks while their commands are here; when one must wait, leave it to the thread
        that brings its last command (:meth:`_on_command`) or to the watchdog. A tick that
        raises ends the episode (:meth:`_fail`)."""
        try:
            while True:
                if not self._tick_end():
                    self._finish()
                    return
                self._tick_begin()
                with self._cond:
                    if not self._missing():  # here already (an in-memory bus delivers at once)
                        continue
                    self._waiting = True
                    return
        except Exception as err:  # on a transport's callback thread: it would only be logged
            self._fail(err)

    def _fail(self, err: Exception) -> None:
        """The running episode cannot go on (``err``): it ends with the outcome ``fault``, by
        the episode's own thread (the watchdog of a lockstep tick waits for it otherwise, deaf
        to stops), whichever thread failed."""
        log.error("sim: the episode failed at tick %d", self._tick, exc_info=err)
        with self._cond:
            self._ep.error = f"the sim failed at tick {self._tick}: {type(err).__name__}: {err}"
            self._cond.notify_all()

    def _finish(self) -> None:
        """End the running episode: its tick log written, its summary out (``finished``). A tick
        log it cannot write (its directory gone) makes the outcome a ``fault`` saying so."""
        ep = self._ep
        with self._cond:  # what is still on its way for its states is no one's fault
            self._ended = self.episode
            self._stepping = False
        wall = (time.monotonic_ns() - ep.wall0) / 1e9
        error = ep.error
        if ep.rec is not None:
            path = self.config.tick_log.format(episode=self.episode)
            try:
                ep.rec.save(path)
            except OSError as err:
                log.error("sim: cannot write the tick log %s: %s", path, err)
                error = error or (f"the tick log {path} could not be written: "
                                  f"{err.strerror or err}")
        if error is not None:
            self.event(EventKind.OUTCOME, **ep.referee.fault(error))
        summary = self._summary(ep.n, wall)
        summary["tick_us"] = _percentiles(ep.tick_ns)
        summary["outcome"] = (ep.referee.outcome if ep.phase == "episode" or error is not None
                              else None)
        summary["metrics"] = ep.referee.metrics()
        summary["phase"] = ep.phase
        summary["joint_writes"] = self.cell.joint_writes - self._writes_at_start
        if self._driver is not None:
            summary["driver"] = {a: c.report() for a, c in self._driver.items()}
        summary["fault"] = ep.fault
        result = EpisodeSummary.model_validate(summary)
        self.deadline_misses += sum(s.deadline_misses for s in self._slots.values())
        self.event(EventKind.FINISHED, **result.to_json())
        with self._cond:
            ep.summary = result
            self._cond.notify_all()

    def run_episode(self, ticks: int | None, until_outcome: bool = False,
                    phase: str = "episode") -> EpisodeSummary:
        """Step until ``ticks`` ticks have run, a stop arrives, or (``until_outcome``) the
        outcome is decided; return the summary. ``phase``: ``episode``, or ``reset`` (the
        motion of a reset by motion: contacts refereed, no outcome).

        Lockstep: a tick's states go out, and the thread that brings the last command of the
        tick (a transport's callback thread) applies the commands, steps, and publishes the
        next states itself: no hand-off to another thread per tick. This thread only watches
        the clock (deadlines, evictions, a stop) while a tick waits, and takes the tick over
        when an eviction or a stop completes it.
        """
        if phase not in ("episode", "reset"):
            raise ValueError(f"phase must be 'episode' or 'reset', got {phase!r}")
        self._stop.clear()
        self._register()
        self._fault = None
        if self._driver is not None:  # the driver's counts are per episode
            for check in self._driver.values():
                check.new_episode()
        ep = self._ep = _Episode(ticks, until_outcome, phase,
                                 Referee(self.cell, self.config.criteria),
                                 _Recorder() if self.config.tick_log else None,
                                 {a: not s.active for a, s in self._slots.items()})
        ep.rejected0, ep.superseded0 = self.node.rejections.snapshot(), self.superseded
        self.event(EventKind.STARTED, ticks=ticks, mode=self.config.mode, phase=phase)
        with self._cond:  # a reset asked for before it started: it gives way at once
            if self._free_running() and self._reset_waiting():
                self._stop.set()
        ep.wall0, ep.last = time.monotonic_ns(), time.perf_counter_ns()
        if ticks is not None and ticks <= 0:
            self._finish()
            return ep.summary
        if self.config.mode == "lockstep":
            self._run_lockstep()
        else:
            self._run_realtime()
        return ep.summary

    def _run_lockstep(self) -> None:
        ep = self._ep
        self._tick_begin()
        with self._cond:
            take = not self._missing()
            self._waiting = not take
        if take:
            self._drive()
        while True:
            with self._cond:
                if ep.summary is not None:
                    return
                take = end = False
                if ep.error is not None:  # a tick failed: the episode ends here
                    end = True
                elif self._waiting and self._stop.is_set() and self._fault is None:
                    # it ends before the tick that waits: that state is superseded, not stepped
                    # with the arms whose commands are still on their way held
                    self._waiting, end = False, True
                elif self._waiting:
                    self._check_waiting(time.monotonic() - self._wait_t0)
                    if not self._missing() or self._stop.is_set():
                        self._waiting, take = False, True
                if not (take or end):
                    self._cond.wait(0.01 if self._reported
                                    else min(_WATCH_PERIOD_S, self.config.deadline_s))
                    continue
            if end:
                self._finish()
                return
            self._drive()

    def _run_realtime(self) -> None:
        ep = self._ep
        dt_ns = round(self.cell.dt * 1e9)
        try:
            while True:
                self._tick_begin()
                _sleep_until(ep.wall0 + (ep.n + 1) * dt_ns)
                if not self._tick_end():
                    break
        except Exception as err:
            self._fail(err)
        self._finish()

    def _summary(self, n: int, wall: float) -> dict:
        qpos = self.cell.data.qpos
        qvel = self.cell.data.qvel
        return {
            "ticks": n,
            "final_tick": self._tick,
            "wall_s": round(wall, 4),
            "ticks_per_s": round(n / wall, 1) if wall > 0 else None,
            "arms": {a: {"applied": s.applied, "held": s.held,
                         "deadline_misses": s.deadline_misses, "evicted": s.evicted,
                         **({"late": s.late, "max_age_ticks": s.max_age}
                            if self.config.mode == "realtime" else {})}
                     for a, s in self._slots.items()},
            "rejections": _since(self.node.rejections.snapshot(), self._ep.rejected0),
            "superseded": _since(self.superseded, self._ep.superseded0),
            "warnings": self.cell.warnings(),
            "qpos": qpos.tolist(),
            "qvel": qvel.tolist(),
            "initial": self.cell.initial,
        }

    def serve(self) -> None:
        """Handle episode control until ``shutdown`` (the sim process's main loop)."""
        while not self._shutdown.is_set():
            try:
                msg = self._controls.get(timeout=0.1)
            except queue.Empty:
                continue
            if msg is None:  # shutdown_now's wake-up
                continue
            try:
                if msg.action == "reset":
                    self.reset_noisy(msg.angle_deg, msg.seed, msg.standoff_m, msg.reset_mode)
                elif msg.action == "start":
                    self.run_episode(msg.ticks, msg.until_outcome, msg.phase)
            except Exception as err:  # an episode that fails must not kill the cell
                if isinstance(err, ValueError) and not isinstance(err, ValidationError):
                    log.warning("sim: %s refused: %s", msg.action, err)  # an input it cannot take
                else:  # a bug: its traceback
                    log.exception("sim: %s failed", msg.action)
                self.event(EventKind.FAULT, action=msg.action, error=f"{type(err).__name__}: {err}")
        self.event(EventKind.SHUTDOWN, **self.totals())

    def totals(self) -> dict:
        """What the sim counted over its life: samples rejected by reason, commands superseded
        per arm, deadline misses (the ``shutdown`` event's figures and the exit line's)."""
        return {"rejections": self.node.rejections.snapshot(), "superseded": self.superseded,
                "deadline_misses": self.deadline_misses}

    def request_shutdown(self) -> None:
        """End the running episode, and :meth:`serve` at its next look at the episode controls
        (within 0.1 s). Safe in a signal handler: it sets flags and notifies a reentrant
        condition, nothing more."""
        self._stop.set()
        self._shutdown.set()
        with self._cond:
            self._cond.notify_all()

    def shutdown_now(self) -> None:
        """:meth:`request_shutdown`, and :meth:`serve` woken at once rather than at its next
        look (a fused cell's close: every sweep episode's end). Not from a signal handler: the
        queue's lock is not reentrant, and the handler may run while :meth:`serve` holds it."""
        self.request_shutdown()
        with contextlib.suppress(queue.Full):  # full: serve's next look sees the flag
            self._controls.put_nowait(None)


def _since(now: dict[str, int], before: dict[str, int]) -> dict[str, int]:
    """The counts of ``now`` grown since ``before`` (snapshots of one counter): an episode's
    own (the sim's totals go out at its exit)."""
    return {k: n - before.get(k, 0) for k, n in now.items() if n > before.get(k, 0)}


def _percentiles(tick_ns: list[int]) -> dict[str, float] | None:
    """p50, p99 and the largest of the ticks' wall times (us)."""
    if not tick_ns:
        return None
    us = np.asarray(tick_ns) / 1e3
    p50, p99 = np.percentile(us, [50, 99])
    return {"p50": round(float(p50), 1), "p99": round(float(p99), 1),
            "max": round(float(us.max()), 1)}


def _sleep_until(deadline_ns: int) -> None:
    """Sleep to an absolute monotonic deadline (the last 200 us spinning)."""
    while True:
        left = deadline_ns - time.monotonic_ns()
        if left <= 0:
            return
        if left > 300_000:
            time.sleep((left - 200_000) / 1e9)


class _Recorder:
    """Per-tick log of one episode: what each arm was commanded and applied."""

    def __init__(self) -> None:
        self.rows: dict[str, list] = {a: [] for a in ARMS}

    def add(self, arm, tick, cmd, tau, applied, cell: Cell) -> None:
        h = cell.arms[arm]
        self.rows[arm].append((tick, -1 if cmd is None else cmd.tick,
                               -1 if cmd is None else cmd.seq, np.array(tau, dtype=float),
                               applied.copy(), cell.data.qpos[h.qpos].copy(),
                               cell.data.site_xpos[h.flange_site].copy()))

    def save(self, path: str) -> None:
        arrays = {}
        for arm, rows in self.rows.items():
            if not rows:
                continue
            cols = list(zip(*rows, strict=True))
            for name, col in zip(("tick", "cmd_tick", "cmd_seq", "tau_cmd", "tau_applied", "q",
                                  "flange_xyz"), cols, strict=True):
                arrays[f"{arm}/{name}"] = np.array(col)
        tmp = f"{path}.tmp.npz"
        np.savez(tmp, **arrays)
        os.replace(tmp, path)
