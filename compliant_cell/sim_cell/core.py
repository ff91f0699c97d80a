"""The sim's tick without a bus or threads: :class:`SimCore`.

Its inputs are an episode's controls (:meth:`SimCore.reset`, :meth:`SimCore.begin`) and, for each
tick, the command each arm is to run (``None``: the arm is held) with the fault, if any, that
ends the episode at that tick; its outputs are the states each tick publishes
(:meth:`SimCore.sense`), the events in its outbox (:meth:`SimCore.take_events`, in the order
they happened) and the episode's summary (:meth:`SimCore.finish`). A tick is::

    readings = core.sense()               # what the arms' drivers report at tick k
    going_on = core.end_tick(commands, fault)   # apply (or hold), step, referee: tick k + 1

What decides *which* command a tick runs (the commands of the tick in lockstep, the newest in
realtime), the watchdog and the bus are the service's (:mod:`.service`, :mod:`.schedule`). The
sweep path (``services.direct``) drives this core with no bus at all.
"""

from __future__ import annotations

import logging
import time
from dataclasses import dataclass, field
from typing import Any, NamedTuple, Protocol

import numpy as np

from ..control.limits import torque_violation
from ..protocol.messages import ARMS, EventKind
from .approach import HOME
from .config import SimConfig
from .driver import DriverCheck
from .initial import InitialCondition
from .noise import SensingNoise
from .outcome import Referee
from .physics import Cell
from .summary import EpisodeSummary, Fault
from .ticklog import TickLog

__all__ = ["ArmReading", "Command", "SimEvent", "Truth", "PendingFault", "ArmRecord", "EpisodeRun",
           "SimCore", "check_phase"]

log = logging.getLogger("compliant_cell.sim")


class ArmReading(NamedTuple):
    """One arm's state at a tick as its driver reports it: the fields of an ``ArmState``
    (:meth:`fields`), as arrays of the cell's (valid until its next step)."""

    arm: str
    episode: int
    tick: int
    stamp_ns: int
    q: np.ndarray
    dq: np.ndarray
    tau_applied: np.ndarray
    tau_commanded: np.ndarray
    wrench_ext: np.ndarray
    flange_pos: np.ndarray
    flange_quat: np.ndarray

    def fields(self) -> dict:
        """The fields of the ``ArmState`` it is (lists of floats)."""
        return {"arm": self.arm, "episode": self.episode, "tick": self.tick,
                "stamp_ns": self.stamp_ns, "q": self.q.tolist(), "dq": self.dq.tolist(),
                "tau_applied": self.tau_applied.tolist(),
                "tau_commanded": self.tau_commanded.tolist(),
                "wrench_ext": self.wrench_ext.tolist(), "flange_pos": self.flange_pos.tolist(),
                "flange_quat": self.flange_quat.tolist()}


class Command(Protocol):
    """What the core reads of a command (a ``JointTorqueCommand`` has it): the torque (N m),
    the tick whose state it answers, its sequence number."""

    tau: Any
    tick: int
    seq: int


class Truth(NamedTuple):
    """A sample of the ground truth for the outbox (the fields of a ``CellTruth``): after the
    step of ``tick``, the insertion depth (m), the axes' angle (deg), the net contact force
    (N)."""

    tick: int
    stamp_ns: int
    episode: int
    depth: float
    misalignment_deg: float
    contact_force: float


class SimEvent(NamedTuple):
    """An event of the outbox: its kind, the episode and tick it happened at, the sim's time
    then (ns) and its figures."""

    kind: EventKind
    episode: int
    tick: int
    stamp_ns: int
    detail: dict


@dataclass(frozen=True)
class PendingFault:
    """A fault raised (a controller gone or evicted, a command beyond the limits) that ends the
    episode at the next tick: the arm, why, the tick it was detected at."""

    arm: str
    reason: str
    detected_tick: int


class ArmRecord:
    """An arm's bookkeeping in one episode."""

    def __init__(self, active: bool = False, evicted: str | None = None) -> None:
        self.active = active  # a registered controller drives it
        self.evicted = evicted
        self.late = 0  # realtime: ticks that applied a command of an earlier tick
        self.max_age = 0  # realtime: the oldest command applied (ticks)
        self.applied = 0
        self.held = 0
        self.checked = -1  # driver mode: the tick of the last command checked
        self.deadline_misses = 0
        self.last_tau: Any = None  # the command applied the tick before
        self.last_tick = -1  # tick of the last command applied
        self.was_held = not active  # the arm's hold pose is captured


@dataclass
class EpisodeRun:
    """What one running episode carries from tick to tick."""

    ticks: int | None
    until_outcome: bool
    phase: str
    referee: Referee
    log: TickLog | None
    n: int = 0
    wall0: int = 0
    last: int = 0  # perf_counter_ns at the end of the last tick
    tick_ns: list[int] = field(default_factory=list)  # wall time of each tick
    summary: EpisodeSummary | None = None
    violated: set = field(default_factory=set)  # (arm, kind) reported this episode
    #: The fault that ended it, completed at the tick that held the arms (a fault raised after
    #: its last tick, a controller gone as it stops, ends nothing)
    fault: Fault | None = None
    #: Why the sim could not go on with it (a tick raised)
    error: str | None = None


def check_phase(phase: str) -> None:
    """Refuse an episode's phase other than ``episode`` or ``reset`` (``ValueError``)."""
    if phase not in ("episode", "reset"):
        raise ValueError(f"phase must be 'episode' or 'reset', got {phase!r}")


class SimCore:
    """The sim's episodes and ticks on a :class:`~.physics.Cell` (see the module)."""

    def __init__(self, config: SimConfig | None = None, cell: Cell | None = None):
        self.config = config or SimConfig()
        self.cell = cell or Cell(self.config.scene)
        self.episode = 0
        self.tick = 0
        self.ic = InitialCondition()
        self.arms = {a: ArmRecord() for a in ARMS}
        self.run: EpisodeRun | None = None
        #: The outbox: events and ground-truth samples, in the order they happened.
        self.events: list[SimEvent | Truth] = []
        #: Deadline misses of every episode so far (reported at exit).
        self.deadline_misses = 0
        self._noise = SensingNoise(0, self.config.joint_noise_rad, self.config.ft_noise_n)
        self._noisy = self.config.joint_noise_rad > 0 or self.config.ft_noise_n > 0
        #: Per arm, what its state reads after the tick's header: views of the cell's arrays,
        #: made once (in the order of ``ArmReading``'s fields from ``q``)
        self._reads = [self._views_of(arm) for arm in ARMS]
        self.driver: dict[str, DriverCheck] | None = None
        if self.config.driver:
            self.cell.place({a: HOME for a in ARMS})
            self.driver = {a: DriverCheck(a, self.cell.dt) for a in ARMS}
        self.writes_at_start = self.cell.joint_writes  # the joints written at start-up
        #: Realtime: the oldest command applied, in ticks of the sim's step.
        self.max_age = int(self.config.max_command_age_s / self.cell.dt + 1e-9)

    def _views_of(self, arm: str) -> tuple[np.ndarray, ...]:
        v, cell = self.cell.view(arm), self.cell
        return (v.q, v.dq, cell.tau_applied[arm], cell.tau_commanded[arm], v.wrench, v.pos,
                v.quat)

    # --- the outbox ---------------------------------------------------------------------------
    def event(self, kind: EventKind, **detail) -> None:
        self.events.append(SimEvent(kind, self.episode, self.tick, self.cell.time_ns, detail))

    def keep_truth(self, truth: list[Truth] | None) -> None:
        """Empty the outbox, keeping its ground-truth samples in ``truth`` (``None``: none): for
        a caller that sends no events (the sweep path)."""
        if truth is not None:
            truth.extend(e for e in self.events if isinstance(e, Truth))
        self.events.clear()

    def take_events(self) -> list[SimEvent | Truth]:
        """The events and truth samples since the last call, in order (the outbox is
        emptied)."""
        out, self.events = self.events, []
        return out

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
        self.episode += 1
        self.tick = 0
        self.ic = ic
        self._noise = SensingNoise(seed, self.config.joint_noise_rad, self.config.ft_noise_n)
        extra = {}
        if mode == "teleport":
            self.cell.reset(ic)
            for check in (self.driver or {}).values():
                check.restart_motion()
        else:
            self.cell.report_initial()
            for arm in ARMS:
                self.cell.begin_hold(arm)
            extra["q"] = {a: self.cell.sense_lists(a)["q"] for a in ARMS}  # as a driver reports
        self.event(EventKind.RESET, angle_deg=ic.angle_deg, standoff=ic.standoff,
                   lateral=list(ic.lateral), mode=mode, dt_s=self.cell.dt,
                   joint_writes=self.cell.joint_writes - self.writes_at_start, **extra)

    def begin(self, active: dict[str, bool], ticks: int | None, until_outcome: bool = False,
              phase: str = "episode") -> EpisodeRun:
        """Start stepping the episode: the arms ``active`` (a registered controller drives
        them; the others are held from the start), for ``ticks`` ticks, or until its outcome,
        or (``None``, not ``until_outcome``) until stopped; ``phase`` ``episode`` or
        ``reset`` (the motion of a reset by motion: contacts refereed, no outcome)."""
        check_phase(phase)
        self.arms = {a: ArmRecord(active.get(a, False),
                                  None if active.get(a, False) else "no controller at start")
                     for a in ARMS}
        for arm, rec in self.arms.items():
            if not rec.active:
                self.cell.begin_hold(arm)
                self.event(EventKind.HELD, arm=arm, reason=rec.evicted)
        if self.driver is not None:  # the driver's counts are per episode
            for check in self.driver.values():
                check.new_episode()
        self.run = EpisodeRun(ticks, until_outcome, phase,
                              Referee(self.cell, self.config.criteria),
                              TickLog() if self.config.tick_log else None)
        self.event(EventKind.STARTED, ticks=ticks, mode=self.config.mode, phase=phase)
        self.run.wall0, self.run.last = time.monotonic_ns(), time.perf_counter_ns()
        return self.run

    def evict(self, arm: str, reason: str) -> None:
        """The arm's controller is out of this episode (the fault that follows is the
        caller's to raise)."""
        rec = self.arms[arm]
        rec.active, rec.evicted = False, reason
        log.warning("sim: evicted the %s controller (%s): a fault, the cell is held", arm, reason)
        self.event(EventKind.EVICTED, arm=arm, reason=reason)

    # --- one tick: states out, commands in, a step ---------------------------------------------
    def sense(self) -> list[ArmReading]:
        """The states of this tick, per arm in :data:`ARMS` order (with the episode's sensing
        noise on the joints and the F/T)."""
        stamp, episode, tick = self.cell.time_ns, self.episode, self.tick
        if not self._noisy:
            return [ArmReading(arm, episode, tick, stamp, *reads)
                    for arm, reads in zip(ARMS, self._reads, strict=True)]
        out = []
        for arm, (q, dq, applied, commanded, wrench, pos, quat), (q_noise, ft_noise) in zip(
                ARMS, self._reads, self._noise.draw(), strict=True):
            out.append(ArmReading(arm, episode, tick, stamp, q + q_noise, dq, applied,
                                  commanded, wrench + ft_noise, pos, quat))
        return out

    def violations(self, cmds: dict[str, Command | None]) -> list[tuple[str, Command, str]]:
        """The commands of ``cmds`` beyond the Panda's limits, as ``(arm, command, why)``
        (:meth:`limits_violation`), in the order of ``cmds``: what the caller rejects and
        raises its fault for."""
        return [(arm, cmd, why) for arm, cmd in cmds.items()
                if cmd is not None and (why := self.limits_violation(arm, cmd)) is not None]

    def limits_violation(self, arm: str, cmd: Command) -> str | None:
        """Why ``cmd`` is beyond the Panda's torque or torque-rate limits (``None``: it is not).
        As a stand-in driver (``driver``) the driver's own check decides, once per command
        (a realtime command held over several ticks is checked when it arrives), and counts."""
        rec = self.arms[arm]
        if self.driver is not None:
            if cmd.tick == rec.checked:
                return None
            rec.checked = cmd.tick
            return self.driver[arm].check_command(cmd.tau, cmd.tick)
        consecutive = rec.last_tau is not None and rec.last_tick == cmd.tick - 1
        return torque_violation(cmd.tau, rec.last_tau if consecutive else None, 1, self.cell.dt)

    def account_late(self, arm: str, cmd: Command | None) -> None:
        """Realtime: a tick of a registered arm missed its deadline if it holds the arm or
        applies a command of an earlier tick."""
        rec = self.arms[arm]
        age = None if cmd is None else self.tick - cmd.tick
        if age == 0:
            return
        if age is not None:
            rec.late += 1
            rec.max_age = max(rec.max_age, age)
        rec.deadline_misses += 1
        if rec.deadline_misses == 1:
            self.event(EventKind.DEADLINE_MISSED, arm=arm, age_ticks=age,
                       limit_ticks=self.max_age, held=cmd is None)

    def end_tick(self, cmds: dict[str, Command | None],
                 fault: PendingFault | None = None) -> bool:
        """Apply this tick's commands (``None``: hold the arm), step, referee; with a ``fault``
        both arms are held (a safe stop of the cell) and the episode ends. False when the
        episode ends (its ticks run, its outcome decided when it runs until it, a fault)."""
        run, cell = self.run, self.cell
        if fault is not None:
            cmds = dict.fromkeys(cmds)
        for arm, cmd in cmds.items():
            rec = self.arms[arm]
            if cmd is None:
                if not rec.was_held:
                    cell.begin_hold(arm)
                    rec.was_held = True
                tau = cell.hold_torque(arm)
                rec.held += 1
                rec.last_tau = None
            else:
                rec.was_held = False
                tau = cmd.tau
                rec.applied += 1
                rec.last_tau, rec.last_tick = tau, cmd.tick
            applied = cell.actuate(arm, tau)
            if run.log is not None:
                run.log.add(arm, self.tick, cmd, tau, applied, cell)
        return self.advance(fault)

    def advance(self, fault: PendingFault | None = None) -> bool:
        """The rest of :meth:`end_tick` once both arms' torques are applied: step, referee, the
        tick's events. The sweep path's compiled tick (``services.steady``), which applies the
        commands itself, goes on from here."""
        run, cell = self.run, self.cell
        cell.step(run.referee.after_solve)
        if self.driver is not None:
            self._watch_motion()
        return self.stepped(1, run.referee.update(), fault)

    def stepped(self, ticks: int, outcome: dict | None, fault: PendingFault | None = None) -> bool:
        """The tick's events once its step is taken and the referee has followed it
        (``outcome``: what it decided on it): :meth:`advance`'s, or of the last of ``ticks``
        steps taken at once by the sweep path's compiled ticks (``services.steady``: none of
        the steps before it was due an event, and their wall time is shared out evenly)."""
        run, referee, cell = self.run, self.run.referee, self.cell
        self.tick += ticks
        run.n += ticks
        now = time.perf_counter_ns()
        if ticks == 1:
            run.tick_ns.append(now - run.last)
        else:
            run.tick_ns.extend([(now - run.last) // ticks] * ticks)
        run.last = now
        # true once: when the outcome is decided (never in the motion of a reset)
        decided = outcome is not None and run.phase == "episode"
        if self.tick % self.config.clock_every == 0 or decided:
            self.events.append(Truth(self.tick, cell.time_ns, self.episode, referee.depth,
                                     referee.angle, referee.force))
        if fault is not None:
            run.fault = Fault(arm=fault.arm, reason=fault.reason,
                              detected_tick=fault.detected_tick, held_tick=self.tick - 1,
                              last_commands={a: r.last_tick for a, r in self.arms.items()})
            log.warning("sim: fault of the %s arm (%s): both arms held, the episode ends",
                        fault.arm, fault.reason)
            self.event(EventKind.FAULT, **run.fault.model_dump())
            self.event(EventKind.OUTCOME, **referee.fault(f"{fault.arm}: {fault.reason}"))
            return False
        if decided:
            self.event(EventKind.OUTCOME, **referee.outcome)
            if run.until_outcome:
                return False
        return run.ticks is None or run.n < run.ticks

    def _watch_motion(self) -> None:
        """The stand-in driver's look at the step's joints (its start's acceleration)."""
        d, run = self.cell.data, self.run
        for arm, check in self.driver.items():
            h = self.cell.arms[arm]
            for kind in check.observe(d.qpos[h.qpos], d.qvel[h.dof], d.qacc_smooth[h.dof]):
                if (arm, kind) not in run.violated:
                    run.violated.add((arm, kind))
                    self.event(EventKind.LIMIT_VIOLATION, arm=arm, limit=kind)

    def finish(self, rejections: dict[str, int], superseded: dict[str, int]) -> EpisodeSummary:
        """End the running episode: its tick log written, its summary made (``rejections``
        and ``superseded``: the episode's own counts, from the service) and announced
        (``finished``). A tick log it cannot write (its directory gone) makes the outcome a
        ``fault`` saying so, as does the run's ``error``."""
        run, cell = self.run, self.cell
        wall = (time.monotonic_ns() - run.wall0) / 1e9
        error = run.error
        if run.log is not None:
            path = self.config.tick_log.format(episode=self.episode)
            try:
                run.log.save(path)
            except OSError as err:
                log.error("sim: cannot write the tick log %s: %s", path, err)
                error = error or (f"the tick log {path} could not be written: "
                                  f"{err.strerror or err}")
        if error is not None:
            self.event(EventKind.OUTCOME, **run.referee.fault(error))
        realtime = self.config.mode == "realtime"
        summary = {
            "ticks": run.n, "final_tick": self.tick, "wall_s": round(wall, 4),
            "ticks_per_s": round(run.n / wall, 1) if wall > 0 else None,
            "arms": {a: {"applied": r.applied, "held": r.held,
                         "deadline_misses": r.deadline_misses, "evicted": r.evicted,
                         **({"late": r.late, "max_age_ticks": r.max_age} if realtime else {})}
                     for a, r in self.arms.items()},
            "rejections": rejections, "superseded": superseded,
            "warnings": cell.warnings(),
            "qpos": cell.data.qpos.tolist(), "qvel": cell.data.qvel.tolist(),
            "initial": cell.initial,
            "tick_us": _percentiles(run.tick_ns),
            "outcome": (run.referee.outcome if run.phase == "episode" or error is not None
                        else None),
            "metrics": run.referee.metrics(), "phase": run.phase,
            "joint_writes": cell.joint_writes - self.writes_at_start,
            "fault": run.fault,
        }
        if self.driver is not None:
            summary["driver"] = {a: c.report() for a, c in self.driver.items()}
        result = EpisodeSummary.model_validate(summary)
        self.deadline_misses += sum(r.deadline_misses for r in self.arms.values())
        self.event(EventKind.FINISHED, **result.to_json())
        return result


def _percentiles(tick_ns: list[int]) -> dict[str, float] | None:
    """p50, p99 and the largest of the ticks' wall times (us)."""
    if not tick_ns:
        return None
    us = np.asarray(tick_ns) / 1e3
    p50, p99 = np.percentile(us, [50, 99])
    return {"p50": round(float(p50), 1), "p99": round(float(p99), 1),
            "max": round(float(us.max()), 1)}
