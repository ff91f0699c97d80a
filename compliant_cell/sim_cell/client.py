"""Drive a running cell from outside: wait for services, reset, start, wait for events.

Used by the launcher (``cell up``), the experiments and tests; it speaks only ``protocol/``,
and plans a reset by motion with ``approach``.

A reset by motion (:func:`reset_by_motion`) is orchestrated from outside the cell: what a cell's
sequencer does with real robots.

:func:`reset_by_motion` asks the sim for a ``motion`` reset (a new episode, nothing written; the
sim reports the arms' joints and the initial condition it drew), plans the way there
(:func:`.approach.plan_reset`: ruckig segments within the Panda's limits), gives each
controller its waypoints (``JointMotion``), and runs that episode as the phase ``reset`` for the
plan's duration. The controllers track the trajectories with joint torques through the usual
command keys; the sim only steps. The episode that follows (a second ``motion`` reset, which
writes nothing either) starts where the arms came to rest.
"""

from __future__ import annotations

import math
import threading
import time

from ..protocol import (
    EPISODE_CONTROL,
    EVENTS,
    MOTION,
    PARAMS,
    PARAMS_ACK,
    Event,
    Node,
    ParamsAck,
)
from ..protocol.errors import UserError
from ..protocol.messages import ARMS, EventKind
from .approach import plan_reset
from .initial import InitialCondition
from .summary import EpisodeSummary, ParamsApplied

__all__ = ["CellClient", "CellTimeout", "reset_by_motion"]


#: How long (s) a wait goes on after a needed service vanished: the sim's answer to the loss (a
#: ``fault`` ending the episode) is on its way, and is what the client should report.
LOST_GRACE_S = 2.0


class CellTimeout(TimeoutError):
    pass


class CellLost(RuntimeError):
    """A service the client needs vanished (its process died or its machine went away)."""


def _vanished(missing: set[str]) -> str:
    """Who vanished, the sim first: with it goes the router of a ``cell up`` cell, through which
    this client heard of the others."""
    if "sim" in missing and len(missing) > 1:
        return (f"the sim vanished, and {', '.join(sorted(missing - {'sim'}))} with it (the "
                f"sim is their router in a cell up cell; elsewhere the link to the router broke)")
    return f"{', '.join(sorted(missing))} vanished"


class CellClient:
    PUBLISHES = (EPISODE_CONTROL, PARAMS, MOTION)
    SUBSCRIBES = (EVENTS, PARAMS_ACK)

    def __init__(self, node: Node):
        self.node = node
        self._cond = threading.Condition()
        self.alive: set[str] = set()
        #: Services whose disappearance ends every wait with :class:`CellLost` (a client
        #: would otherwise wait out its timeout for an answer that cannot come).
        self.needs: set[str] = set()
        self.events: list[Event] = []
        self.acks: list[ParamsAck] = []
        self._version = 0
        #: Per episode, the parameter versions this client gave each arm from its tick 0.
        self._given: dict[int, dict[str, int]] = {}
        self._pub = node.publisher(EPISODE_CONTROL)
        self._pub_params = {arm: node.publisher(PARAMS, arm) for arm in ARMS}
        self._pub_motion = {arm: node.publisher(MOTION, arm) for arm in ARMS}
        node.subscribe(EVENTS, self._on_event)
        for arm in ARMS:
            node.subscribe(PARAMS_ACK, self._on_ack, arm=arm)
        node.watch_services(self._on_alive)

    def _on_event(self, msg: Event) -> None:
        with self._cond:
            self.events.append(msg)
            self._cond.notify_all()

    def _on_ack(self, msg: ParamsAck) -> None:
        with self._cond:
            self.acks.append(msg)
            self._cond.notify_all()

    def send_params(self, arm: str, **fields) -> int:
        """Publish impedance parameters for ``arm``; return the version they carry."""
        with self._cond:
            self._version += 1
            version = self._version
        self._pub_params[arm].put(arm=arm, version=version, **fields)
        return version

    def send_motion(self, arm: str, **fields) -> int:
        """Publish joint waypoints (``JointMotion``) for ``arm``; return their version (answered
        on the same acknowledgements as parameters)."""
        with self._cond:
            self._version += 1
            version = self._version
        self._pub_motion[arm].put(arm=arm, version=version, **fields)
        return version

    def wait_ack(self, arm: str, version: int, timeout: float = 30.0,
                 scheduled: bool = False) -> ParamsAck:
        """The final answer (applied or refused) to ``version`` from ``arm``'s controller; with
        ``scheduled``, the first answer, which may be that it is queued for its tick."""
        def find():
            return next((a for a in self.acks if a.arm == arm and a.version == version
                         and (scheduled or not a.scheduled)), None)
        return self._wait(find, timeout, f"{arm}'s acknowledgement of params v{version}")

    def params_run(self, episode: int) -> dict:
        """What each arm's controller acknowledged applying in ``episode`` (every set, in
        order, from whomever), and whether that differs from what this client gave each arm
        from tick 0 (:meth:`start_with`): the summary's ``params`` and ``params_changed``. A
        controller acknowledges a set before it sends the command of the tick it applies it
        at, so every acknowledgement of an episode is here by its ``finished``."""
        with self._cond:
            applied = [a for a in self.acks if a.accepted and not a.scheduled
                       and a.applied_episode == episode]
            own = self._given.get(episode, {})
        params = {arm: [] for arm in ARMS}
        for a in applied:
            mine = own.get(a.arm) == a.version and a.requested_by == self.node.service
            params[a.arm].append(ParamsApplied(version=a.version, requested_by=a.requested_by,
                                               tick=a.applied_tick, own=mine))
        changed = any(not p.own or p.tick != 0 for runs in params.values() for p in runs)
        return {"params": params, "params_changed": changed}

    def _on_alive(self, service: str, alive: bool) -> None:
        with self._cond:
            (self.alive.add if alive else self.alive.discard)(service)
            self._cond.notify_all()

    def _wait(self, predicate, timeout: float, what: str):
        deadline = time.monotonic() + timeout
        lost_at = None
        with self._cond:
            while True:
                result = predicate()
                if result:
                    return result
                now = time.monotonic()
                if self.needs - self.alive:
                    lost_at = lost_at or now
                    if now - lost_at >= LOST_GRACE_S:
                        raise CellLost(f"{_vanished(self.needs - self.alive)} while waiting "
                                       f"for {what}")
                    left = min(deadline, lost_at + LOST_GRACE_S) - now
                else:
                    lost_at = None
                    left = deadline - now
                if left <= 0 and lost_at is None:
                    raise CellTimeout(f"timed out after {timeout:.0f} s waiting for {what}")
                self._cond.wait(max(left, 0.001))

    def wait_services(self, services, timeout: float = 30.0) -> None:
        want = set(services)
        self._wait(lambda: want <= self.alive, timeout,
                   f"services {sorted(want)} (alive: {sorted(self.alive)})")

    def wait_event(self, kind: EventKind, timeout: float = 60.0, after: int = 0,
                   episode: int | None = None) -> Event:
        """The first event of ``kind`` among those received after the first ``after`` (of
        ``episode`` only, if given: the ``finished`` of an episode that gave way to it may
        come first)."""
        def find():
            return next((e for e in self.events[after:] if e.kind == kind
                         and (episode is None or e.episode == episode)), None)
        return self._wait(find, timeout, f"event '{getattr(kind, 'value', kind)}'" + (
            f" of episode {episode}" if episode is not None else ""))

    def mark(self) -> int:
        """Position in :attr:`events`, for :meth:`wait_event`'s ``after``."""
        with self._cond:
            return len(self.events)

    def control(self, action: str, **fields) -> None:
        self._pub.put(action=action, **fields)

    def run_episode(self, ticks: int | None, angle_deg: float = 0.0, seed: int = 0,
                    params: dict[str, dict] | None = None, until_outcome: bool = False,
                    timeout: float = 600.0, standoff_m: float = 0.0,
                    reset: str = "teleport") -> EpisodeSummary:
        """Reset to ``angle_deg`` (noise from ``seed``), give each arm in ``params`` its
        impedance parameters from tick 0, run, and return the sim's summary (the ``finished``
        event) with the controllers' acknowledgements in ``acks``.

        ``reset``: ``teleport`` (the sim writes the initial joints) or ``motion`` (the arms are
        driven there first, :func:`reset_by_motion`; its summary in ``reset``). Raises
        ``ValueError`` if a controller refuses its parameters."""
        before = None
        if reset == "motion":
            before = reset_by_motion(self, angle_deg, seed, standoff_m, timeout=timeout)
        elif reset != "teleport":
            raise ValueError(f"reset must be 'teleport' or 'motion', got {reset!r}")
        mark = self.mark()
        episode = self.reset(angle_deg, seed, standoff_m, mark, mode=reset)
        try:
            acks = self.start_with(episode, params, ticks=ticks, until_outcome=until_outcome)
        except CellLost:  # a controller gone before it acknowledged: the sim says what then
            with self._cond:
                ended = next((e for e in self.events[mark:] if e.kind == EventKind.FINISHED
                              and e.episode == episode), None)
            if ended is None:
                raise
            return EpisodeSummary.model_validate({**ended.detail, "acks": {},
                                                  **self.params_run(episode)})
        summary = dict(self.wait_event(EventKind.FINISHED, timeout=timeout, after=mark,
                                       episode=episode).detail)
        summary["acks"] = acks
        summary.update(self.params_run(episode))
        if before is not None:
            summary["reset"] = before
        return EpisodeSummary.model_validate(summary)

    def reset(self, angle_deg: float, seed: int = 0, standoff_m: float = 0.0,
              mark: int | None = None, mode: str = "teleport") -> int:
        """Reset the sim (``mode``: ``teleport`` or ``motion``, see ``EpisodeControl``); return
        the new episode's number."""
        return self.reset_event(angle_deg, seed, standoff_m, mark, mode).episode

    def reset_event(self, angle_deg: float, seed: int = 0, standoff_m: float = 0.0,
                    mark: int | None = None, mode: str = "teleport") -> Event:
        """:meth:`reset`, returning the sim's ``reset`` event (the initial condition drawn, and
        with ``motion`` the arms' joints)."""
        mark = self.mark() if mark is None else mark
        self.control("reset", angle_deg=angle_deg, seed=seed, standoff_m=standoff_m,
                     reset_mode=mode)
        event = self._wait(lambda: next((e for e in self.events[mark:]
                                         if e.kind in (EventKind.RESET, EventKind.FAULT)), None),
                           60.0, "event 'reset'")
        if event.kind == EventKind.FAULT:
            raise UserError(f"the sim refused the reset: {event.detail.get('error')}")
        if event.detail.get("mode", "teleport") != mode:
            raise ValueError(f"the sim did a {event.detail.get('mode')} reset, not {mode}")
        return event

    def start_with(self, episode: int, params: dict[str, dict] | None,
                   **start) -> dict[str, ParamsAck]:
        """Give each arm in ``params`` its parameters from tick 0 of ``episode``, start it once
        every controller has queued them (``start``: the start control's fields), and wait
        until they are applied; return the acknowledgements per arm (raises ``UserError`` if
        one refuses)."""
        versions = {arm: self.send_params(arm, apply_episode=episode, apply_tick=0, **fields)
                    for arm, fields in (params or {}).items()}
        self._given[episode] = versions
        for arm, version in versions.items():  # queued everywhere before tick 0 is stepped
            ack = self.wait_ack(arm, version, timeout=60.0, scheduled=True)
            if not ack.accepted:
                raise UserError(f"{arm} refused its parameters: {ack.reason}")
        self.control("start", **start)
        acks = {}
        for arm, version in versions.items():
            ack = self.wait_ack(arm, version, timeout=60.0)
            if not ack.accepted:
                self.control("stop")
                raise UserError(f"{arm} refused its parameters: {ack.reason}")
            acks[arm] = ack
        return acks


def reset_by_motion(client: CellClient, angle_deg: float, seed: int = 0,
                    standoff_m: float = 0.0, timeout: float = 600.0) -> EpisodeSummary:
    """Drive both arms to the initial condition of ``angle_deg`` (noise from ``seed``); return
    the reset episode's summary (the sim's ``finished`` event) with the plan's ``phases``.
    Raises ``ValueError`` if a controller refuses its waypoints."""
    mark = client.mark()
    event = client.reset_event(angle_deg, seed, standoff_m, mark, mode="motion")
    d = event.detail
    ic = InitialCondition(angle_deg=d["angle_deg"], standoff=d["standoff"],
                          lateral=tuple(d["lateral"]))
    plan = plan_reset(d["q"], ic)
    versions = {arm: client.send_motion(arm, episode=event.episode, start_tick=0,
                                        **plan.message_fields(arm)) for arm in ARMS}
    for arm, version in versions.items():
        ack = client.wait_ack(arm, version, timeout=60.0, scheduled=True)
        if not ack.accepted:
            raise UserError(f"{arm} refused its reset motion: {ack.reason}")
    client.control("start", ticks=math.ceil(plan.duration / d["dt_s"]), phase="reset")
    summary = dict(client.wait_event(EventKind.FINISHED, timeout=timeout, after=mark,
                                     episode=event.episode).detail)
    summary["phases"] = [(name, round(t0, 4), round(t1, 4)) for name, t0, t1 in plan.phases]
    return EpisodeSummary.model_validate(summary)
