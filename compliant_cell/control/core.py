"""The impedance controller's core, without I/O: the whole per-tick law of one arm on buffers.

:class:`LawState` holds everything the law carries from one tick to the next (the target pose,
the posture, the last torque, where the CoC sits on the hand) and every array a tick writes
into, allocated once. A tick is::

    state.observe(q)                 # kinematics of the measured joints
    state.anchor() / state.move_coc(offset)   # at an episode start / when the CoC moves
    tau, status = step(state, dq, dt, params, leader)

It is the law of :mod:`.impedance`, :mod:`.trajectory` and :mod:`.limits` written out in one
straight line with MuJoCo's own ``mj_jac``/``mju_*`` and numpy's ``out=`` arguments, so a tick
allocates nothing (a leader's target, when one comes, goes through :func:`.move_target`):

- eq. 2 (the master): ``x* += v_d nu dt`` with ``v_d`` in the current TCS, and ``x*`` never
  leading the CoC by more than ``max_lead`` along it; with ``smooth_start``, ``nu`` is reached
  from the current speed by a jerk-limited ramp (:class:`.motion.SpeedRamp`);
- eq. 1 at the CoC in the TCS: ``F = K_f R^T (x* - x) - D_f R^T v``,
  ``T = K_theta (beta* - beta) - D_theta R^T omega``;
- ``tau = J^T W + (I - J^T (J J^T + lambda I)^-1 J) p`` with the posture term
  ``p = k (q_null - q) - 2 sqrt(k) dq``, evaluated in the TCS as
  ``J_t^T (W - (J_t J_t^T + lambda I)^-1 J_t p) + p`` (one 6x6 Cholesky solve instead of a 6x7
  one and a 7x7 projector: the same value up to floating-point rounding);
- torque and torque-rate limits of the Panda, as libfranka's limiter applies them.

The service around it (``controllers.impedance``) only moves messages: parameters, leader targets,
the other arm's tooltip, states in and commands out.
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from dataclasses import dataclass

import mujoco
import numpy as np

from . import impedance
from .kinematics import ArmKinematics
from .limits import TORQUE_LIMIT, TORQUE_RATE_LIMIT
from .motion import SpeedRamp
from .params import ControlParams
from .trajectory import move_target

__all__ = ["LawState", "LawStatus", "step"]


@dataclass(frozen=True)
class LawStatus:
    """What a tick computed besides the torque, as views of the state's buffers (valid until the
    next :func:`step`): the wrench of eq. 1 in the TCS ``[F (N), T (N m)]``, the pose error
    ``[x* - x (m), beta* - beta (rad)]`` in the TCS, and the torque before the limits (N m)."""

    wrench: np.ndarray
    pose_error: np.ndarray
    tau_requested: np.ndarray


class LawState:
    """One arm's law state and its per-tick buffers, on that arm's :class:`ArmKinematics`.

    ``dt_limit`` is the control period (s) the torque-rate limit is applied over; ``limit`` and
    ``rate`` the Panda's torque (N m) and torque-rate (N m / s) limits.
    """

    def __init__(self, kin: ArmKinematics, dt_limit: float = 0.001,
                 limit: np.ndarray = TORQUE_LIMIT, rate: float = TORQUE_RATE_LIMIT):
        self.kin = kin
        self._m, self._d = kin.model, kin.data
        self._body = int(kin.model.site_bodyid[kin.wrist_site])
        #: The flange's position (m) and rotation in the base frame: views into the kinematics.
        self.flange_x = kin.data.site_xpos[kin.wrist_site]
        self.flange_r = kin.data.site_xmat[kin.wrist_site].reshape(3, 3)
        # carried from tick to tick
        self.x_star = np.zeros(3)  # target position of the CoC (m, base frame)
        self.r_star = np.eye(3)  # target orientation of the TCS
        self.q_null = np.zeros(7)  # posture (rad)
        self.tau = np.zeros(7)  # the last torque sent (N m)
        self.offset = np.zeros(3)  # the CoC in the flange frame (m)
        self.leader_total = np.zeros(6)  # leader motion applied this episode (m, rad)
        self.leader_targets = 0
        # smooth_start: the speed along eq. 2 now (m/s), its ramp and the time on it (s)
        self.speed_now = 0.0
        self._ramp: SpeedRamp | None = None
        self._ramp_of: ControlParams | None = None
        self._ramp_t = 0.0
        # the measured joints and per-tick buffers
        self.q = np.zeros(7)
        self.x = np.zeros(3)  # the CoC (m, base frame)
        self.jac = np.zeros((6, kin.model.nv))
        self._twist = np.zeros(6)
        self._dir = np.zeros(3)
        self._v3 = np.zeros(3)
        self._t3 = np.zeros(3)
        self._rr = np.zeros((3, 3))
        self._quat = np.zeros(4)
        self._err = np.zeros(6)  # pos_err, rot_err
        self._wrench = np.zeros(6)  # TCS
        self._t6 = np.zeros(6)
        self._jt = np.zeros((6, kin.model.nv))  # the Jacobian in the TCS
        # both Jacobians as (linear, angular) stacks of 3 rows, to turn them in one call
        self._jac_rows = self.jac.reshape(2, 3, kin.model.nv)
        self._jt_rows = self._jt.reshape(2, 3, kin.model.nv)
        self._k6, self._d6 = np.zeros((6, 6)), np.zeros((6, 6))
        self._gains_of: ControlParams | None = None
        self._posture = np.zeros(7)
        self._t7 = np.zeros(7)
        self._a = np.zeros((6, 6))
        self._jp = np.zeros(6)
        self._y = np.zeros(6)
        self._tau_req = np.zeros(7)
        self._rate_step = rate * dt_limit
        self._limit, self._neg_limit = np.asarray(limit, float), -np.asarray(limit, float)
        self._damp_eye = impedance.PINV_DAMPING * np.eye(6)
        self.status = LawStatus(self._wrench, self._err, self._tau_req)

    # --- kinematics and the CoC ---------------------------------------------------------------
    def observe(self, q) -> None:
        """Take the measured joints (rad) and compute the kinematics at them."""
        self.q[:] = q
        self.kin.update(self.q)

    def pose_at(self, offset: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The point at ``offset`` (m, flange frame) and the TCS, after :meth:`observe` (new
        arrays, for the rare callers: anchoring, the published tooltip)."""
        return self.flange_x + self.flange_r @ offset, self.flange_r.copy()

    def anchor(self, offset: np.ndarray) -> None:
        """A new episode: the CoC at ``offset``, the target where the CoC is, the posture where
        the arm is, no torque yet."""
        self.offset[:] = offset
        x, r = self.pose_at(self.offset)
        self.x_star[:], self.r_star[:] = x, r
        self.q_null[:] = self.q
        self.tau[:] = 0.0
        self.leader_total[:] = 0.0
        self.leader_targets = 0
        self.speed_now, self._ramp, self._ramp_of = 0.0, None, None

    def move_coc(self, offset: np.ndarray) -> None:
        """Put the CoC at ``offset`` (m, flange frame) keeping the same target pose of the
        hand."""
        self.x_star += self.r_star @ (offset - self.offset)
        self.offset[:] = offset


def _block_gains(s: LawState, p: ControlParams) -> None:
    """``blockdiag(K_f, K_theta)`` and ``blockdiag(D_f, D_theta)`` of ``p``, once per parameter
    set."""
    if s._gains_of is not p:
        g = p.gains
        s._k6[:3, :3], s._k6[3:, 3:] = g.k_f, g.k_theta
        s._d6[:3, :3], s._d6[3:, 3:] = g.d_f, g.d_theta
        s._gains_of = p


def _ramped_speed(s: LawState, p: ControlParams, dt: float) -> float:
    """The speed along eq. 2 this tick on a jerk-limited ramp from the speed before ``p`` came
    to ``p.speed`` (a new ramp for each new parameter set)."""
    if s._ramp_of is not p:
        s._ramp, s._ramp_of, s._ramp_t = SpeedRamp(p.speed, s.speed_now), p, 0.0
    s._ramp_t += dt
    s.speed_now = s._ramp.speed(s._ramp_t)
    return s.speed_now


def step(s: LawState, dq, dt: float, p: ControlParams,
         leader: Iterable[np.ndarray] = ()) -> tuple[np.ndarray, LawStatus]:
    """One tick of the law at the joints :meth:`LawState.observe` took, with joint velocities
    ``dq`` (rad/s), the period ``dt`` (s) since the last tick, the arm's parameters and the
    leader's relative target motions due now (each ``[dx, dy, dz, rx, ry, rz]`` in the target's
    frame, m and rad). Returns the torque (N m; the state's buffer) and the status.

    The Jacobian is taken in the TCS (``J_t = blockdiag(R^T, R^T) J``: ``R^T`` applied to its
    linear and its angular rows): then the twist, the wrench and the task's null space are all
    in the frame eq. 1 is written in, and ``J^T W_base = J_t^T W``; the projector is the same
    in either frame.
    """
    r, rt = s.flange_r, s.flange_r.T
    x = s.x
    np.dot(r, s.offset, out=x)
    x += s.flange_x
    for delta in leader:  # teleoperation: rare, allowed to allocate
        s.x_star[:], s.r_star[:] = move_target(s.x_star, s.r_star, delta, x, p.max_lead)
        s.leader_total += delta
        s.leader_targets += 1
    mujoco.mj_jac(s._m, s._d, s.jac[:3], s.jac[3:], x, s._body)
    jt = s._jt
    np.matmul(rt, s._jac_rows, out=s._jt_rows)  # R^T on the linear and the angular rows
    np.dot(jt, dq, out=s._twist)  # [v, omega] in the TCS
    speed = _ramped_speed(s, p, dt) if p.smooth_start else p.speed
    if speed > 0:  # eq. 2, v_d in the current TCS: the line turns with the tool
        d = s._dir
        np.dot(r, p.direction, out=d)
        np.multiply(d, speed * dt, out=s._v3)
        s.x_star += s._v3
        np.subtract(s.x_star, x, out=s._v3)
        lead = float(s._v3 @ d)
        if p.max_lead is not None and lead > p.max_lead:
            np.multiply(d, lead - p.max_lead, out=s._v3)
            s.x_star -= s._v3
    # eq. 1 in the TCS
    _block_gains(s, p)
    np.subtract(s.x_star, x, out=s._v3)
    np.dot(rt, s._v3, out=s._err[:3])
    mujoco.mju_mulMatTMat(s._rr, r, s.r_star)
    mujoco.mju_mat2Quat(s._quat, s._rr.reshape(9))
    mujoco.mju_quat2Vel(s._err[3:], s._quat, 1.0)
    np.dot(s._k6, s._err, out=s._wrench)
    np.dot(s._d6, s._twist, out=s._t6)
    s._wrench -= s._t6
    # to joints, with the posture term in the null space of the task
    k = p.nullspace_stiffness
    post = s._posture
    np.subtract(s.q_null, s.q, out=post)
    post *= k
    np.multiply(dq, 2.0 * math.sqrt(k), out=s._t7)
    post -= s._t7
    a = s._a
    np.dot(jt, jt.T, out=a)
    a += s._damp_eye
    mujoco.mju_cholFactor(a, 0.0)
    np.dot(jt, post, out=s._jp)
    mujoco.mju_cholSolve(s._y, a, s._jp)
    np.subtract(s._wrench, s._y, out=s._y)
    np.dot(jt.T, s._y, out=s._tau_req)
    s._tau_req += post
    # the Panda's torque-rate and torque limits
    change = s._t7
    np.subtract(s._tau_req, s.tau, out=change)
    np.maximum(change, -s._rate_step, out=change)
    np.minimum(change, s._rate_step, out=change)
    s.tau += change
    np.maximum(s.tau, s._neg_limit, out=s.tau)
    np.minimum(s.tau, s._limit, out=s.tau)
    return s.tau, s.status
