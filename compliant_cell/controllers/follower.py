"""The impedance controller's decisions, without I/O: one object, :class:`Follower`, holds
everything the controller carries between messages (the parameters in force and those waiting
for their tick, the leader's targets and the tick a lockstep leader announced, the other arm's
tooltips, a reset by motion and its tracker, the episode and tick, the refusal counts) and
decides what each message leads to. It publishes nothing: every answer goes into its outbox as
``(topic, fields)`` (:meth:`Follower.take`; a command's torque and a tooltip's pose as arrays
of their own), in the order it must be sent, and the service
(``controllers.impedance``) only moves messages in and out, holds a tick with a timer and
guards the object with a lock. The per-tick law is ``control.core.step``.

Unit-tested without a bus (``tests/test_follower.py``); what it decides is documented in the
service's module (the CoC, parameters, teleoperation, a reset by motion).
"""

from __future__ import annotations

import logging
from collections import deque
from dataclasses import replace
from typing import Any

import mujoco
import numpy as np

from ..control import CELL_GAINS, ArmKinematics, ControlParams, Gains, ParamError, check_params
from ..control.core import LawState, other_coc_kernel, point_kernel, step
from ..control.motion import JointTracker, plan_path
from ..control.presets import PAPER_AXES, ArmSetup
from ..control.workpieces import TOOLTIP_OFFSETS, base_to_base
from ..protocol import ArmState, ImpedanceParams, JointMotion, LeaderTarget, ToolPose
from ..protocol.errors import UserError

__all__ = ["Follower", "as_message", "default_params", "DT", "MAX_JUMP", "MAX_JUMP_ROT",
           "MAX_QUEUED"]

DT = 0.001  # s: control period when consecutive states do not tell it
#: Largest leader step accepted (m, rad). A hand-guided leader at 100 Hz moves ~0.1 mm per step;
#: 5 mm (0.5 m/s) or 3 deg in one step is a glitch or a lost stream, not a motion.
MAX_JUMP = 0.005
MAX_JUMP_ROT = np.deg2rad(3.0)
#: Parameter sets, and leader targets, waiting for their tick at most; more are refused (a flood
#: must not grow a controller's memory). A lockstep leader has one target ahead.
MAX_QUEUED = 256

log = logging.getLogger("compliant_cell")

#: Where the outbox's answers go: the service's publishers by these names.
COMMAND, STATUS, ACK, TOOLTIP = "command", "status", "ack", "tooltip"
#: The answers' fields the outbox holds as arrays (a message's are lists: :func:`as_message`).
ARRAY_FIELDS = {COMMAND: ("tau",), TOOLTIP: ("pos", "quat")}


def as_message(topic: str, fields: dict[str, Any]) -> dict[str, Any]:
    """An outbox answer's ``fields`` as its message's (its arrays as lists, in place)."""
    for name in ARRAY_FIELDS.get(topic, ()):
        fields[name] = fields[name].tolist()
    return fields


def default_params(arm: str, gains: Gains = CELL_GAINS) -> ControlParams:
    """Stiff on every axis at the tooltip, not moving (``ArmSetup()`` with ``gains``; with the
    cell's, the message's defaults): what an arm does before it is told (version 0: no set
    received)."""
    told = ImpedanceParams(sender=arm, arm=arm, version=1,
                           **gains.params(ArmSetup(), PAPER_AXES))
    return replace(check_params(arm, told), version=0)


class Follower:
    """The state of one arm's impedance controller and its decisions (see the module)."""

    def __init__(self, arm: str, kinematics: ArmKinematics | None = None,
                 keep_log: bool = False, status_every: int | None = 10,
                 max_jump: float = MAX_JUMP,
                 max_jump_rot: float = MAX_JUMP_ROT, gains: Gains = CELL_GAINS):
        if status_every is not None and status_every < 1:
            raise UserError(f"{arm}: status_every must be >= 1 (or None: no status), got "
                            f"{status_every}")
        if not (0 < max_jump <= 0.05 and 0 < max_jump_rot <= 0.5):
            raise UserError(f"{arm}: max_jump must be in (0, 0.05] m and max_jump_rot in "
                            f"(0, 0.5] rad, got {max_jump}, {max_jump_rot}")
        self.max_jump, self.max_jump_rot = float(max_jump), float(max_jump_rot)
        self.status_every = status_every
        self.arm = arm
        self.out: list[tuple[str, dict[str, Any]]] = []
        #: Targets not applied yet, and whether each moves (False: refused, it only keeps time).
        self._leader: list[tuple[LeaderTarget, bool]] = []
        self.leader_refused = 0
        self.leader_late = 0
        self._await: int | None = None  # the tick a lockstep leader's next target applies at
        self.kin = kinematics or ArmKinematics(TOOLTIP_OFFSETS[arm])
        #: The law's state (target, posture, last torque, the CoC on the hand) and buffers.
        self.law = LawState(self.kin, dt_limit=DT)
        self._own_tip = np.array([0.0, 0.0, self.kin.tooltip_offset])
        self._tip_quat = np.zeros(4)
        self.params = default_params(arm, gains)
        self._pending: list[tuple[ImpedanceParams, ControlParams]] = []
        self.episode: int | None = None
        self.tick = -1
        self._stamp = 0
        #: (tick, tau) of every command sent, when ``keep_log`` (for tests).
        self.sent: list[tuple[int, list[float]]] | None = [] if keep_log else None
        self.other = next(a for a in TOOLTIP_OFFSETS if a != arm)
        #: The other arm's latest tooltip poses (a few ticks' worth, newest last).
        self._other_tips: deque[ToolPose] = deque(maxlen=8)
        self._tips_given_up: int | None = None  # the episode whose tooltips stopped coming
        self._to_own_base = base_to_base(self.other, arm)
        self.law.offset[:] = self._offset_for(self.params.coc)
        #: A reset by motion: the waypoints of an episode, then (from its start tick) their
        #: tracker and the stamp (ns) it started at.
        self._motion: JointMotion | None = None
        self._tracker: JointTracker | None = None
        self._motion_t0 = 0

    def take(self) -> list[tuple[str, dict[str, Any]]]:
        """The answers decided since the last call, in order (the outbox is emptied)."""
        out, self.out = self.out, []
        return out

    def _emit(self, topic: str, **fields) -> None:
        self.out.append((topic, {"arm": self.arm, **fields}))

    def sim_gone(self) -> None:
        """The sim went away: a sim that comes back numbers its episodes and ticks afresh, so
        this one's timeline is forgotten (the next state anchors a new episode, parameters
        for any tick of it are taken), and what waited for one of its ticks is refused."""
        for request, _ in self._pending:
            self.refuse(request, "the sim went away before the tick it names")
        if self._motion is not None and self._tracker is None:  # not started yet
            self.refuse(self._motion, "the sim went away before the motion's tick")
        self._pending, self._motion, self._tracker, self._leader = [], None, None, []
        self._await = None
        self.episode, self.tick = None, -1

    def _ack(self, request: ImpedanceParams | JointMotion | None, **fields) -> None:
        """Answer ``request`` (parameters or waypoints; ``None``: unreadable) with its version
        and the sender it named."""
        self._emit(ACK, version=None if request is None else request.version,
                   requested_by="" if request is None else request.sender, **fields)

    def refuse(self, request: ImpedanceParams | JointMotion | None, reason: str,
               version: int | None = None) -> None:
        """Refuse ``request`` with ``reason``; an unreadable one (``None``) by the ``version``
        read from its bytes, if any."""
        if request is None:
            self._emit(ACK, version=version, accepted=False, reason=reason, requested_by="")
        else:
            self._ack(request, accepted=False, reason=reason)

    # --- teleoperation -----------------------------------------------------------------------
    def refuse_leader(self, why: str) -> None:
        self.leader_refused += 1
        log.warning("%s: leader target refused, holding: %s", self.arm, why)

    def on_leader(self, msg: LeaderTarget) -> None:
        step_, turn = np.linalg.norm(msg.delta[:3]), np.linalg.norm(msg.delta[3:])
        current = self.episode or 0
        if msg.episode not in (current, current + 1):  # the next episode's wait for it
            self.refuse_leader(f"target {msg.seq} is for episode {msg.episode}, "
                               f"not {current} (or the next)")
            return
        moves = step_ <= self.max_jump and turn <= self.max_jump_rot
        if not moves:  # refused, but it still keeps a lockstep leader's time (a hold)
            self.refuse_leader(f"target {msg.seq} jumps {step_ * 1000:.1f} mm / "
                               f"{np.rad2deg(turn):.1f} deg (limits {self.max_jump * 1000:g} "
                               f"mm / {np.rad2deg(self.max_jump_rot):g} deg)")
        if len(self._leader) >= MAX_QUEUED:  # a flood: refused unqueued
            self.leader_refused += 1
            return
        if (msg.episode == self.episode and msg.apply_tick is not None
                and msg.apply_tick <= self.tick):
            self.leader_late += 1
            log.warning("%s: leader target %d for tick %d came after it (at %d)",
                        self.arm, msg.seq, msg.apply_tick, self.tick)
        self._leader.append((msg, moves))

    # --- the other arm's tooltip (CoC other_tooltip) ---------------------------------------------
    def on_other_tip(self, msg: ToolPose) -> None:
        self._other_tips.append(msg)

    def _offset_for(self, coc: str, tick: int | None = None) -> np.ndarray:
        """Where the CoC is in the flange frame at ``tick`` (m). ``other_tooltip``: the other
        arm's tooltip of the tick before (the latest of this episode before ``tick``), brought
        into this arm's base by the cell's layout; until there is one, this arm's own tooltip.

        The tick before, not the newest: over a network the other arm's tooltip of tick k
        comes after this arm's state of tick k (it answers the same tick), in one process it may
        come before; taking the tick before makes both the same."""
        own = self._own_tip
        if coc == "wrist":
            return np.zeros(3)
        if coc == "tooltip" or tick is None:
            return own
        tip = self.latest_tip(tick)
        if tip is None:
            return own
        rot, shift = self._to_own_base
        out = np.empty(3)
        other_coc_kernel(self.law.buf, rot, shift, tip, out)
        return out

    def latest_tip(self, tick: int) -> np.ndarray | None:
        """The other arm's tooltip (its base frame, m) that this arm's CoC takes at ``tick``: the
        latest of this episode before it (``None``: none came)."""
        tip = next((t for t in reversed(self._other_tips)
                    if t.episode == self.episode and t.tick < tick), None)
        return None if tip is None else np.asarray(tip.pos, dtype=float)

    @property
    def stamp_ns(self) -> int:
        """The stamp (ns) of the last state it took."""
        return self._stamp

    def passed(self, tick: int, stamp_ns: int) -> None:
        """The states up to ``tick`` (the last stamped ``stamp_ns``) went through the sweep path's
        compiled tick (``services.steady``) instead of :meth:`control`: take them as seen."""
        self.tick, self._stamp = tick, stamp_ns

    def steady(self, episode: int, tick: int) -> bool:
        """Whether the state of ``tick`` of ``episode`` leads to nothing but the law's tick
        (for the sweep path's compiled tick, ``services.steady``): the tick after the last one,
        no parameters waiting, no motion, no leader, no status or log to make, no smooth start
        (its ramp is Python's)."""
        return (self.episode == episode and self.tick == tick - 1 and not self._pending
                and self._motion is None and not self._leader and self._await is None
                and self.status_every is None and self.sent is None
                and not self.params.smooth_start)

    # --- a reset by motion ------------------------------------------------------------------------
    def on_motion(self, msg: JointMotion) -> None:
        """Check the waypoints (within the joint limits, plannable between each other) and queue
        them for their episode; the first segment is planned at the start tick, from the joints
        measured then."""
        try:  # every waypoint within the limits, each segment plannable
            plan_path(msg.waypoints[0], msg.waypoints)
        except ValueError as err:
            self.refuse(msg, f"{self.arm}: motion refused: {err}")
            return
        if self.episode is not None and msg.episode < self.episode:
            self.refuse(msg, f"episode {msg.episode} is past (at {self.episode})")
            return
        self._motion = msg
        self._ack(msg, accepted=True, scheduled=True)

    def _track(self, msg: ArmState) -> bool:
        """Send the tracker's torque if a motion runs at this tick (True), else nothing."""
        motion = self._motion
        if motion is None or msg.episode != motion.episode or msg.tick < motion.start_tick:
            return False
        if self._tracker is None:
            try:
                path = plan_path(msg.q, motion.waypoints, motion.starts_s)
            except ValueError as err:  # a start outside the limits: stay in the Cartesian law
                self._motion = None
                self.refuse(motion, f"{self.arm}: motion refused: {err}")
                return False
            self._tracker = JointTracker(path, DT, tau0=self.law.tau)
            self._motion_t0 = msg.stamp_ns
            self._ack(motion, accepted=True, applied_episode=msg.episode, applied_tick=msg.tick,
                      tick=msg.tick)
        tau = self._tracker.torque((msg.stamp_ns - self._motion_t0) / 1e9, msg.q, msg.dq)
        self._command(msg, tau.copy())
        return True

    # --- parameters --------------------------------------------------------------------------
    def on_params(self, msg: ImpedanceParams) -> None:
        """Check ``msg`` and queue it for the tick it names (acknowledged as scheduled), or
        refuse it with the reason."""
        try:
            checked = check_params(self.arm, msg)
        except ParamError as err:
            self.refuse(msg, str(err))
            return
        if (msg.apply_tick is not None and msg.apply_episode == self.episode
                and msg.apply_tick <= self.tick):
            reason = f"tick {msg.apply_tick} of episode {self.episode} is past (at {self.tick})"
        elif msg.apply_tick is not None and msg.apply_episode is None:
            reason = "apply_tick needs apply_episode"
        elif len(self._pending) >= MAX_QUEUED:
            reason = f"flood: {MAX_QUEUED} parameter sets wait already"
        else:
            self._pending.append((msg, checked))
            reason = None
        if reason is None:  # tell the sender it is queued, so it can start the episode safely
            self._ack(msg, accepted=True, scheduled=True)
        else:
            self.refuse(msg, reason)

    def _due(self, state: ArmState) -> list[tuple[ImpedanceParams, ControlParams]]:
        if not self._pending:
            return []
        due = [p for p in self._pending
               if p[0].apply_tick is None
               or (p[0].apply_episode == state.episode and p[0].apply_tick <= state.tick)
               or (p[0].apply_episode is not None and p[0].apply_episode < state.episode)]
        self._pending = [p for p in self._pending if p not in due]
        return due

    @property
    def offset(self) -> np.ndarray:
        """Where the CoC is in the flange frame (m)."""
        return self.law.offset

    def _apply(self, checked: ControlParams, tick: int) -> None:
        self.params = checked
        self.law.move_coc(self._offset_for(checked.coc, tick))

    # --- holding a tick ----------------------------------------------------------------------
    def _waiting_for_leader(self, msg: ArmState) -> bool:
        """A lockstep leader announced a target for this tick, and it is not here yet."""
        return (self._await is not None and msg.episode == self.episode
                and msg.tick >= self._await
                and not any(m.episode == msg.episode and m.apply_tick is not None
                            and m.apply_tick <= msg.tick for m, _ in self._leader))

    def _waiting_for_tip(self, msg: ArmState) -> bool:
        """The CoC is at the other arm's tooltip, and its pose of the tick before is not here
        yet (it comes from the other controller, not the sim: over a network it may come after
        this state). Not once a wait for it timed out this episode (the other arm does not
        publish it)."""
        return (self.params.coc == "other_tooltip" and msg.tick >= 1
                and msg.episode == self.episode and self._tips_given_up != msg.episode
                and not any(t.episode == msg.episode and t.tick == msg.tick - 1
                            for t in self._other_tips))

    def must_wait(self, msg: ArmState) -> bool:
        """Whether the tick of ``msg`` waits for a leader's target or the other arm's tooltip."""
        return self._waiting_for_leader(msg) or self._waiting_for_tip(msg)

    def give_up_waiting(self, msg: ArmState) -> str:
        """Stop waiting for what ``msg``'s tick waited for; return what that was."""
        if self._waiting_for_tip(msg):
            self._tips_given_up = msg.episode
            return f"the other arm's tooltip of tick {msg.tick - 1}"
        self._await = None
        self.leader_late += 1
        return f"the leader's target for tick {msg.tick}"

    # --- a tick ------------------------------------------------------------------------------
    def _command(self, msg: ArmState, sent: np.ndarray) -> None:
        self.out.append((COMMAND, {"arm": self.arm, "episode": msg.episode, "tick": msg.tick,
                                   "stamp_ns": msg.stamp_ns, "tau": sent}))
        if self.sent is not None:
            self.sent.append((msg.tick, sent.tolist()))

    def control(self, msg: ArmState) -> None:
        """The tick of ``msg``: a new episode's anchoring, the parameters due, then the motion's
        tracker or the law (with the leader's motions due, the moving CoC), the tooltip for the
        other arm, the command and, every ``status_every`` ticks, the status."""
        law = self.law
        dt = (msg.stamp_ns - self._stamp) / 1e9 if msg.tick == self.tick + 1 else DT
        self._stamp = msg.stamp_ns
        law.observe(msg.q)
        if msg.episode != self.episode:  # a new episode: anchor the targets where the arm is
            self.episode, self.tick = msg.episode, msg.tick - 1
            law.anchor(self._offset_for(self.params.coc, msg.tick))
            # the torque goes on from what the arm applied last (zero after a teleport; the
            # last command after a reset by motion: no step for the torque-rate limit)
            law.tau[:] = msg.tau_applied
            self._tracker = None
            if self._motion is not None and self._motion.episode < msg.episode:
                self._motion = None
            self.leader_refused = self.leader_late = 0
            self._await = None
        if self._pending:
            for request, checked in self._due(msg):
                self._apply(checked, msg.tick)
                self._ack(request, accepted=True, applied_episode=msg.episode,
                          applied_tick=msg.tick, tick=msg.tick)
        self.tick = msg.tick
        if self._motion is not None and self._track(msg):
            return
        p = self.params
        if p.coc == "other_tooltip":  # the CoC moves with the other arm's tooltip
            law.move_coc(self._offset_for(p.coc, msg.tick))
        leader = self._leader_due(msg) if self._leader else ()
        tau, st = step(law, np.asarray(msg.dq), dt if dt > 0 else DT, p, leader)
        if p.publish_tooltip:  # before the command: the other arm has it by its next state
            tip = np.empty(3)
            point_kernel(law.buf, self._own_tip, tip)
            mujoco.mju_mat2Quat(self._tip_quat, law.flange_r.reshape(9))
            self._emit(TOOLTIP, tick=msg.tick, stamp_ns=msg.stamp_ns, episode=msg.episode,
                       pos=tip, quat=self._tip_quat.copy())
        self._command(msg, tau.copy())
        if self.status_every is None or msg.tick % self.status_every:
            return
        self._emit(STATUS, tick=msg.tick, stamp_ns=msg.stamp_ns,
                   episode=msg.episode, params_version=p.version, coc=p.coc,
                   wrench_cmd=st.wrench.tolist(), pose_error=st.pose_error.tolist(),
                   tau_requested=st.tau_requested.tolist(), wrench_ext=msg.wrench_ext,
                   leader_total=law.leader_total.tolist(),
                   leader_targets=law.leader_targets,
                   leader_refused=self.leader_refused,
                   leader_late=self.leader_late)

    def _leader_due(self, msg: ArmState) -> list[np.ndarray]:
        """The leader's motions due at this tick (named for it or before, or for none), in the
        order sent; the later ones stay queued."""
        due, waiting = [], []
        for m, moves in self._leader:
            now = m.episode == msg.episode and (m.apply_tick is None
                                                or m.apply_tick <= msg.tick)
            (due if now else waiting).append((m, moves))
        self._leader = [(m, moves) for m, moves in waiting if m.episode >= msg.episode]
        due.sort(key=lambda d: d[0].seq)
        for m, _ in due:  # the next target a lockstep leader announced
            self._await = None if m.done else m.next_tick
        return [np.asarray(m.delta) for m, moves in due if moves]
