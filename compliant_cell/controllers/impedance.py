"""The Cartesian impedance controller service (master or slave), paper section III-A.

Per tick it reads its arm's state, computes eq. 1 at its CoC in the tool frame, moves the target
along eq. 2 (the master; the slave has speed 0), maps the wrench to joint torques with a
null-space posture term, limits torque and torque rate as the Panda requires, and publishes the
command and a status. It knows only its arm's state and kinematic model.

The direction ``v_d`` of eq. 2 is taken in the current TCS, as the paper's teleoperation
repeated relative motions in the tool frame: when a compliant peg turns into line, its push turns
with it. Measured: with ``v_d`` fixed in the initial frame instead, configuration E at 8 deg
jams (the coupled pieces drift round together), with it in the current frame it succeeds.

The CoC is a point of the hand in the flange frame: the flange (``wrist``), the arm's own
tooltip (``tooltip``), or the other arm's tooltip (``other_tooltip``, configuration F): that arm
publishes its tooltip pose every tick (parameters ``publish_tooltip``), this one takes the pose
of the tick before its own (holding its tick until that pose is there, as for a lockstep
leader: it comes from the other controller, which may answer after this arm's state came),
brings it into its base by the cell's layout and moves its CoC there, keeping the same target
pose of the hand.

Parameters arrive on ``<arm>/params``; they are checked at once (refused with a reason, nothing
changes) and applied at the start of the tick they name, then acknowledged with their version.

Teleoperation: a leader's relative target motions (``<arm>/leader``) move the impedance target
in its own tool frame at the tick they name (``apply_tick``; late ones at once, counted in the
status as ``leader_late``), or at the next tick if they name none. A lockstep leader also
announces the tick of its next target (``next_tick``): the follower holds that tick's state
until the target is there (the simulator waits for the command), so a demonstration repeats
tick for tick. A target that cannot be read (malformed, NaN), that belongs to an episode other
than this one or the next, or whose step exceeds ``max_jump`` / ``max_jump_rot`` is refused:
the follower keeps its target (it holds), counts the refusal in its status and logs it (a
refused jump still keeps the leader's time). The target never leads the arm by more than the
parameters' ``max_lead``.

A reset by motion: joint waypoints (``<arm>/motion``, ``JointMotion``) are checked at once
(within the joint limits, plannable; refused with a reason otherwise) and acknowledged like
parameters; from their start tick the controller leaves its Cartesian law for the rest of that
episode and tracks ruckig's rest-to-rest segments through them with a joint impedance
(``control.motion``), the first segment planned from the joints measured then. At every new
episode the law's torque continues from the one the arm applied last.

The decisions are :class:`~.follower.Follower`'s (no I/O); this service moves the messages: it
hands each one to the follower under a lock, publishes the follower's answers in order, and holds
a tick (a timer of ``LEADER_WAIT``) while the follower waits for a target or a tooltip.
"""

from __future__ import annotations

import json
import logging
import threading

import numpy as np

from ..control import CELL_GAINS, ArmKinematics, ControlParams, Gains
from ..control.core import LawState
from ..protocol import (
    COMMAND,
    LEADER,
    MOTION,
    PARAMS,
    PARAMS_ACK,
    STATE,
    STATUS,
    TOOLTIP,
    ArmState,
    BadMessage,
    ImpedanceParams,
    JointMotion,
    LeaderTarget,
    Node,
    ToolPose,
)
from . import follower
from .follower import DT, MAX_JUMP, MAX_JUMP_ROT, MAX_QUEUED, Follower, default_params

__all__ = ["ImpedanceController", "default_params", "DT", "MAX_JUMP", "MAX_JUMP_ROT",
           "MAX_QUEUED", "LEADER_WAIT"]

#: How long (s) a follower holds a tick for the target a lockstep leader announced for it.
LEADER_WAIT = 2.0

log = logging.getLogger("compliant_cell")


class ImpedanceController:
    PUBLISHES = (COMMAND, STATUS, PARAMS_ACK, TOOLTIP)
    SUBSCRIBES = (STATE, PARAMS, LEADER, TOOLTIP, MOTION)

    def __init__(self, node: Node, arm: str, kinematics: ArmKinematics | None = None,
                 keep_log: bool = False, status_every: int = 10, max_jump: float = MAX_JUMP,
                 max_jump_rot: float = MAX_JUMP_ROT, gains: Gains = CELL_GAINS):
        self.core = Follower(arm, kinematics, keep_log, status_every, max_jump, max_jump_rot,
                             gains)
        self.node = node
        self.arm = arm
        self._lock = threading.Lock()
        self._held: ArmState | None = None  # the state held until what it waits for comes
        pub = {follower.COMMAND: node.publisher(COMMAND, arm),
               follower.STATUS: node.publisher(STATUS, arm),
               follower.ACK: node.publisher(PARAMS_ACK, arm),
               follower.TOOLTIP: node.publisher(TOOLTIP, arm)}
        self._pub = pub
        node.subscribe(TOOLTIP, self._on_other_tip, arm=self.core.other)
        node.subscribe(PARAMS, self._on_params, arm=arm, on_reject=self._on_bad_params)
        node.subscribe(LEADER, self._on_leader, arm=arm, on_reject=self._on_bad_leader)
        node.subscribe(STATE, self._on_state, arm=arm)
        node.subscribe(MOTION, self._on_motion, arm=arm)
        node.watch_services(self._on_service)
        node.announce()

    # --- what the follower holds, for those who look (tests, controller_main) -------------------
    @property
    def kin(self) -> ArmKinematics:
        return self.core.kin

    @property
    def law(self) -> LawState:
        return self.core.law

    @property
    def params(self) -> ControlParams:
        return self.core.params

    @property
    def sent(self) -> list[tuple[int, list[float]]] | None:
        return self.core.sent

    @property
    def _offset(self) -> np.ndarray:
        """Where the CoC is in the flange frame (m)."""
        return self.core.offset

    @property
    def leader_total(self) -> np.ndarray:
        """The leader motion applied this episode (m, rad, in the target's frames)."""
        return self.core.law.leader_total

    @property
    def leader_targets(self) -> int:
        return self.core.law.leader_targets

    # --- messages in, the follower's answers out -------------------------------------------------
    def _send(self, out: list) -> None:
        for topic, fields in out:
            self._pub[topic].put(**follower.as_message(topic, fields))

    def _on_service(self, service: str, alive: bool) -> None:
        if service != "sim" or alive:
            return
        with self._lock:  # a restarted sim starts its episodes and ticks afresh
            self._held = None
            self.core.sim_gone()
            out = self.core.take()
        self._send(out)

    def _on_params(self, msg: ImpedanceParams) -> None:
        with self._lock:
            self.core.on_params(msg)
            out = self.core.take()
        self._send(out)

    def _on_bad_params(self, data: bytes, bad: BadMessage) -> None:
        try:
            version = json.loads(data).get("version") if bad.reason != "too_large" else None
        except (ValueError, AttributeError, RecursionError):
            version = None
        with self._lock:
            self.core.refuse(None, f"{bad.reason}: {bad.detail}",
                             version if type(version) is int and 0 <= version < 2**63 else None)
            out = self.core.take()
        self._send(out)

    def _on_motion(self, msg: JointMotion) -> None:
        with self._lock:
            self.core.on_motion(msg)
            out = self.core.take()
        self._send(out)

    def _on_bad_leader(self, data: bytes, bad: BadMessage) -> None:
        with self._lock:
            self.core.refuse_leader(f"{bad.reason}: {bad.detail}")

    def _on_leader(self, msg: LeaderTarget) -> None:
        with self._lock:
            self.core.on_leader(msg)
        self._release_held()

    def _on_other_tip(self, msg: ToolPose) -> None:
        with self._lock:
            self.core.on_other_tip(msg)
        self._release_held()

    # --- the control loop ----------------------------------------------------------------------
    def _on_state(self, msg: ArmState) -> None:
        with self._lock:
            if self.core.must_wait(msg):  # hold the tick until its target or tooltip is here
                self._held = msg
                timer = threading.Timer(LEADER_WAIT, self._give_up_waiting, args=(msg,))
                timer.daemon = True
                timer.start()
                return
        self._control(msg)

    def _release_held(self) -> None:
        with self._lock:
            held = self._held
            if held is None or self.core.must_wait(held):
                return
            self._held = None
        self._control(held)

    def _give_up_waiting(self, msg: ArmState) -> None:
        with self._lock:
            if self._held is not msg:
                return
            self._held = None
            what = self.core.give_up_waiting(msg)
        log.warning("%s: %s did not come within %g s; going on", self.arm, what, LEADER_WAIT)
        self._control(msg)

    def _control(self, msg: ArmState) -> None:
        """One tick: decided under the lock, sent outside it (a command sent in one process
        may bring the next state back into this thread at once)."""
        with self._lock:
            self.core.control(msg)
            out = self.core.take()
        self._send(out)
