"""The Cartesian impedance controller service (master or slave), paper section III-A.

Per tick it reads its arm's state, computes eq. 1 at its CoC in the tool frame, moves the target
along eq. 2 (the master; the slave has speed 0), maps the wrench to joint torques with a
null-space posture term, limits torque and torque rate as the Panda requires, and publishes the
command and a status. It knows only its arm's state and kinematic model.

The direction ``v_d`` of eq. 2 is taken in the current TCS, as the paper's teleoperation
repeated relative motions in the tool frame: when a compliant peg turns into line, its push turns
with it. Measured: with ``v_d`` fixed in the initial frame instead, configuration E at 8 deg
jams (the coupled pieces drift round together), with it in the current frame it succeeds.

Parameters arrive on ``<arm>/params``; they are checked at once (refused with a reason, nothing
changes) and applied at the start of the tick they name, then acknowledged with their version.
"""

from __future__ import annotations

import json
import threading

import numpy as np

from ..control import (
    TORQUE_LIMIT,
    TORQUE_RATE_LIMIT,
    ArmKinematics,
    ControlParams,
    ParamError,
    advance_line,
    check_params,
    impedance_wrench,
    limit_torque,
    rotation_error,
    wrench_to_torque,
)
from ..protocol import (
    COMMAND,
    PARAMS,
    PARAMS_ACK,
    STATE,
    STATUS,
    ArmState,
    BadMessage,
    ImpedanceParams,
    Node,
)
from ..workpieces import TOOLTIP_OFFSETS

__all__ = ["ImpedanceController", "STIFF_K_F", "STIFF_K_THETA", "default_params"]

#: Stiffness of a stiff axis: within the 1000-2000 N/m and 50-150 N m/rad that LEARNING.md
#: proposes (the paper gives none); a 10 mm lead then pushes with 15 N.
STIFF_K_F = 1500.0  # N/m
STIFF_K_THETA = 100.0  # N m/rad
DT = 0.001  # s: control period when consecutive states do not tell it


def default_params() -> ControlParams:
    """Stiff on every axis at the tooltip, not moving: what an arm does before it is told."""
    return check_params("default", version=0, coc="tooltip", k_f=np.eye(3) * STIFF_K_F,
                        k_theta=np.eye(3) * STIFF_K_THETA, damping_ratio=1.0,
                        compliant_damping_f=20.0, compliant_damping_theta=1.0,
                        direction=[0.0, 0.0, 1.0], speed=0.0, max_lead=0.01)


class ImpedanceController:
    PUBLISHES = (COMMAND, STATUS, PARAMS_ACK)
    SUBSCRIBES = (STATE, PARAMS)

    def __init__(self, node: Node, arm: str, kinematics: ArmKinematics | None = None,
                 keep_log: bool = False, status_every: int = 10):
        if status_every < 1:
            raise ValueError(f"{arm}: status_every must be >= 1, got {status_every}")
        self.node = node
        self.status_every = status_every
        self.arm = arm
        self.kin = kinematics or ArmKinematics(TOOLTIP_OFFSETS[arm])
        self.params = default_params()
        self._lock = threading.Lock()
        self._pending: list[tuple[ImpedanceParams, ControlParams]] = []
        self.episode: int | None = None
        self.tick = -1
        self._stamp = 0
        self.x_star = np.zeros(3)
        self.r_star = np.eye(3)
        self.q_null = np.zeros(7)
        self.tau_prev = np.zeros(7)
        #: (tick, tau) of every command sent, when ``keep_log`` (for tests).
        self.sent: list[tuple[int, list[float]]] | None = [] if keep_log else None
        self._pub_cmd = node.publisher(COMMAND, arm)
        self._pub_status = node.publisher(STATUS, arm)
        self._pub_ack = node.publisher(PARAMS_ACK, arm)
        node.subscribe(PARAMS, self._on_params, arm=arm, on_reject=self._on_bad_params)
        node.subscribe(STATE, self._on_state, arm=arm)
        node.announce()

    # --- parameters --------------------------------------------------------------------------
    def _refuse(self, version: int | None, reason: str) -> None:
        self._pub_ack.put(arm=self.arm, version=version, accepted=False, reason=reason)

    def _on_bad_params(self, data: bytes, bad: BadMessage) -> None:
        try:
            version = json.loads(data).get("version")
        except (ValueError, AttributeError):
            version = None
        self._refuse(version if isinstance(version, int) else None,
                     f"{bad.reason}: {bad.detail}")

    def _on_params(self, msg: ImpedanceParams) -> None:
        try:
            checked = check_params(
                self.arm, version=msg.version, coc=msg.coc, k_f=msg.k_f, k_theta=msg.k_theta,
                damping_ratio=msg.damping_ratio, compliant_damping_f=msg.compliant_damping_f,
                compliant_damping_theta=msg.compliant_damping_theta, direction=msg.direction,
                speed=msg.speed, max_lead=msg.max_lead)
        except ParamError as err:
            self._refuse(msg.version, str(err))
            return
        with self._lock:
            if (msg.apply_tick is not None and msg.apply_episode == self.episode
                    and msg.apply_tick <= self.tick):
                reason = f"tick {msg.apply_tick} of episode {self.episode} is past (at {self.tick})"
            elif msg.apply_tick is not None and msg.apply_episode is None:
                reason = "apply_tick needs apply_episode"
            else:
                self._pending.append((msg, checked))
                reason = None
        if reason is None:  # tell the sender it is queued, so it can start the episode safely
            self._pub_ack.put(arm=self.arm, version=msg.version, accepted=True, scheduled=True)
        else:
            self._refuse(msg.version, reason)

    def _due(self, state: ArmState) -> list[tuple[ImpedanceParams, ControlParams]]:
        with self._lock:
            due = [p for p in self._pending
                   if p[0].apply_tick is None
                   or (p[0].apply_episode == state.episode and p[0].apply_tick <= state.tick)
                   or (p[0].apply_episode is not None and p[0].apply_episode < state.episode)]
            self._pending = [p for p in self._pending if p not in due]
        return due

    def _apply(self, checked: ControlParams) -> None:
        old = self.params
        if checked.coc != old.coc:  # keep the same target frame, expressed at the new CoC
            offset = np.array([0.0, 0.0, self.kin.tooltip_offset])
            sign = 1.0 if checked.coc == "tooltip" else -1.0
            self.x_star = self.x_star + sign * (self.r_star @ offset)
        self.params = checked

    # --- control loop --------------------------------------------------------------------------
    def _on_state(self, msg: ArmState) -> None:
        q, dq = np.asarray(msg.q), np.asarray(msg.dq)
        dt = (msg.stamp_ns - self._stamp) / 1e9 if msg.tick == self.tick + 1 else DT
        self._stamp = msg.stamp_ns
        self.kin.update(q)
        if msg.episode != self.episode:  # a new episode: anchor the targets where the arm is
            self.episode, self.tick = msg.episode, msg.tick - 1
            self.x_star, self.r_star = self.kin.pose(self.params.coc)
            self.q_null = q.copy()
            self.tau_prev = np.zeros(7)
        for request, checked in self._due(msg):
            self._apply(checked)
            self._pub_ack.put(arm=self.arm, version=request.version, accepted=True,
                              applied_episode=msg.episode, applied_tick=msg.tick, tick=msg.tick)
        self.tick = msg.tick
        p = self.params
        x, r = self.kin.pose(p.coc)
        jac = self.kin.jacobian(p.coc)
        twist = jac @ dq
        if p.speed > 0:  # eq. 2, v_d in the current TCS: the line turns with the tool
            self.x_star = advance_line(self.x_star, x, r @ p.direction, p.speed,
                                       dt if dt > 0 else DT, p.max_lead)
        pos_err = r.T @ (self.x_star - x)
        rot_err = rotation_error(self.r_star, r)
        wrench = impedance_wrench(pos_err, rot_err, r.T @ twist[:3], r.T @ twist[3:], p.gains)
        wrench_base = np.concatenate([r @ wrench[:3], r @ wrench[3:]])
        tau_req = wrench_to_torque(jac, wrench_base, q, dq, self.q_null)
        tau = limit_torque(tau_req, self.tau_prev, TORQUE_LIMIT, TORQUE_RATE_LIMIT, DT)
        self.tau_prev = tau
        self._pub_cmd.put(arm=self.arm, tick=msg.tick, stamp_ns=msg.stamp_ns, tau=tau.tolist())
        if self.sent is not None:
            self.sent.append((msg.tick, tau.tolist()))
        if msg.tick % self.status_every:
            return
        self._pub_status.put(arm=self.arm, tick=msg.tick, stamp_ns=msg.stamp_ns,
                             episode=msg.episode, params_version=p.version, coc=p.coc,
                             wrench_cmd=wrench.tolist(),
                             pose_error=np.concatenate([pos_err, rot_err]).tolist(),
                             tau_requested=tau_req.tolist())
