"""The impedance controller's core, without I/O: the whole per-tick law of one arm on buffers.

:class:`LawState` holds everything the law carries from one tick to the next (the target pose,
the posture, the last torque, where the CoC sits on the hand) and every array a tick writes
into, allocated once. A tick is::

    state.observe(q)                 # kinematics of the measured joints
    state.anchor() / state.move_coc(offset)   # at an episode start / when the CoC moves
    tau, status = step(state, dq, dt, params, leader)

It is the law of :mod:`.impedance`, :mod:`.trajectory` and :mod:`.limits` written out in one
straight line, compiled by numba: the flange's kinematics (:func:`.kinematics.flange_kinematics`,
in :func:`observe_kernel`), the law (:func:`law_kernel`), the CoC moved and the point at an
offset (:func:`move_coc_kernel`, :func:`point_kernel`). The one implementation every controller
runs (a process, a fused cell, the sweep path, whose compiled tick calls the same kernels: the
same bits everywhere). A leader's target, when one comes, goes
through :func:`.move_target`:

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

from collections.abc import Iterable
from dataclasses import dataclass

import numba
import numpy as np

from . import impedance
from .kinematics import ArmKinematics, flange_kinematics
from .limits import TORQUE_LIMIT, TORQUE_RATE_LIMIT
from .motion import SpeedRamp
from .params import ControlParams
from .trajectory import move_target

__all__ = ["LawState", "LawStatus", "step", "quat_of", "observe_kernel", "law_kernel",
           "point_kernel", "move_coc_kernel", "other_coc_kernel", "OFFSETS"]


@dataclass(frozen=True)
class LawStatus:
    """What a tick computed besides the torque, as views of the state's buffers (valid until the
    next :func:`step`): the wrench of eq. 1 in the TCS ``[F (N), T (N m)]``, the pose error
    ``[x* - x (m), beta* - beta (rad)]`` in the TCS, and the torque before the limits (N m)."""

    wrench: np.ndarray
    pose_error: np.ndarray
    tau_requested: np.ndarray


class LawBuffers:
    """Where one arm's law keeps its numbers: a single array, :attr:`buf`, and named views of
    it (what the compiled tick, :func:`law_kernel`, reads and writes, at the offsets of
    :data:`_FIELDS`). One array, so the compiled tick takes one argument for all of them."""

    def __init__(self) -> None:
        self.buf = np.zeros(_SIZE)
        for name, (start, shape) in _OFFSETS.items():
            n = int(np.prod(shape))
            setattr(self, name, self.buf[start:start + n].reshape(shape))


#: The fields of :class:`LawBuffers`, in order: name and shape. Carried from tick to tick: the
#: target position of the CoC (m, base frame) and orientation of the TCS, the posture (rad), the
#: last torque sent (N m), the CoC in the flange frame (m). Each tick's: the measured joints
#: (rad) and velocities (rad/s), the flange's position (m) and rotation (base frame), the CoC
#: (m), the flange's Jacobian (base frame, linear then angular rows), the CoC's in the TCS, the
#: pose error, the wrench of eq. 1 (TCS) and the torque before the limits. Constants: the
#: torque-rate step (N m per tick) and the torque limits.
_FIELDS = (("x_star", (3,)), ("r_star", (3, 3)), ("q_null", (7,)), ("tau", (7,)),
           ("offset", (3,)), ("q", (7,)), ("dq", (7,)), ("flange_x", (3,)),
           ("flange_r", (3, 3)), ("x", (3,)), ("jac", (6, 7)),
           ("jt", (6, 7)), ("err", (6,)), ("wrench", (6,)), ("tau_req", (7,)),
           ("rate_step", (1,)), ("limit", (7,)))
_OFFSETS: dict[str, tuple[int, tuple[int, ...]]] = {}
_SIZE = 0
for _name, _shape in _FIELDS:
    _OFFSETS[_name] = (_SIZE, _shape)
    _SIZE += int(np.prod(_shape))
#: Where each field starts in :attr:`LawBuffers.buf` (for the compiled sweep tick's readers).
OFFSETS = {name: start for name, (start, _) in _OFFSETS.items()}
# the offsets the compiled tick reads them at (numba takes a module's ints as constants)
(_X_STAR, _R_STAR, _Q_NULL, _TAU, _OFFSET, _Q, _DQ, _FX, _FR, _X, _JAC, _JT, _ERR, _WRENCH,
 _TAU_REQ, _RATE_STEP, _LIMIT) = (_OFFSETS[name][0] for name, _ in _FIELDS)
#: The parameters' vector (:func:`_params_vector`), in order: v_d, blockdiag(K_f, K_theta),
#: blockdiag(D_f, D_theta), the lead bound (m; < 0: none), the null-space stiffness, the
#: pseudo-inverse's damping.
_PARAMS = (("direction", 3), ("k6", 36), ("d6", 36), ("max_lead", 1), ("k_null", 1),
           ("damping", 1))
_P_SIZE = sum(n for _, n in _PARAMS)
(_DIRECTION, _K6, _D6, _MAX_LEAD, _K_NULL, _DAMPING) = np.cumsum(
    [0] + [n for _, n in _PARAMS[:-1]]).tolist()


def _params_vector(p: ControlParams) -> np.ndarray:
    g = p.gains
    k6, d6 = np.zeros((6, 6)), np.zeros((6, 6))
    k6[:3, :3], k6[3:, 3:] = g.k_f, g.k_theta
    d6[:3, :3], d6[3:, 3:] = g.d_f, g.d_theta
    return np.concatenate([np.asarray(p.direction, float), k6.ravel(), d6.ravel(),
                           [-1.0 if p.max_lead is None else p.max_lead,
                            p.nullspace_stiffness, impedance.PINV_DAMPING]])


class LawState(LawBuffers):
    """One arm's law state and its per-tick buffers (:class:`LawBuffers`), on that arm's
    :class:`ArmKinematics`.

    ``dt_limit`` is the control period (s) the torque-rate limit is applied over; ``limit`` and
    ``rate`` the Panda's torque (N m) and torque-rate (N m / s) limits.
    """

    def __init__(self, kin: ArmKinematics, dt_limit: float = 0.001,
                 limit: np.ndarray = TORQUE_LIMIT, rate: float = TORQUE_RATE_LIMIT):
        if kin.model.nv != 7:
            raise ValueError(f"the law's arm has 7 joints, its model {kin.model.nv}")
        super().__init__()
        self.kin = kin
        self.chain = kin.chain
        self.r_star[:] = np.eye(3)
        self.rate_step[0] = rate * dt_limit
        self.limit[:] = limit
        self.leader_total = np.zeros(6)  # leader motion applied this episode (m, rad)
        self.leader_targets = 0
        # smooth_start: the speed along eq. 2 now (m/s), its ramp and the time on it (s)
        self.speed_now = 0.0
        self._ramp: SpeedRamp | None = None
        self._ramp_of: ControlParams | None = None
        self._ramp_t = 0.0
        self._pvec = np.zeros(_P_SIZE)
        self._pvec_of: ControlParams | None = None
        self.status = LawStatus(self.wrench, self.err, self.tau_req)

    def params_vector(self, p: ControlParams) -> np.ndarray:
        """The parameters' vector the compiled law reads (made once per parameter set)."""
        if self._pvec_of is not p:
            self._pvec[:], self._pvec_of = _params_vector(p), p
        return self._pvec

    # --- kinematics and the CoC ---------------------------------------------------------------
    def observe(self, q) -> None:
        """Take the measured joints (rad) and compute the flange's pose and Jacobian at them
        (:attr:`flange_x`, :attr:`flange_r`, :attr:`jac`)."""
        self.q[:] = q
        observe_kernel(self.buf, self.chain)

    def pose_at(self, offset: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The point at ``offset`` (m, flange frame) and the TCS, after :meth:`observe` (new
        arrays, for the rare callers: anchoring, the published tooltip)."""
        out = np.empty(3)
        point_kernel(self.buf, np.asarray(offset, dtype=float), out)
        return out, self.flange_r.copy()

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
        move_coc_kernel(self.buf, np.asarray(offset, dtype=float))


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

    The kinematics (the flange's pose and Jacobian) are :meth:`LawState.observe`'s; the rest of
    the tick is :func:`law_kernel`, compiled.
    """
    for delta in leader:  # teleoperation: rare, allowed to allocate
        x, _ = s.pose_at(s.offset)
        s.x_star[:], s.r_star[:] = move_target(s.x_star, s.r_star, delta, x, p.max_lead)
        s.leader_total += delta
        s.leader_targets += 1
    s.dq[:] = dq
    law_kernel(s.buf, s.params_vector(p), dt, speed_of(s, p, dt))
    return s.tau, s.status


def speed_of(s: LawState, p: ControlParams, dt: float) -> float:
    """The speed along eq. 2 at this tick (m/s): ``p.speed``, or its jerk-limited ramp with
    ``smooth_start``."""
    return _ramped_speed(s, p, dt) if p.smooth_start else p.speed


@numba.njit("void(f8[:, :], f8[:])", cache=True, nogil=True)
def quat_of(m, quat):  # pragma: no cover - compiled
    """``quat``: the unit quaternion ``w, x, y, z`` of the rotation matrix ``m``, from the
    largest of its components (as ``mju_mat2Quat`` takes it)."""
    t = m[0, 0] + m[1, 1] + m[2, 2]
    if t > 0:
        w = 0.5 * np.sqrt(1.0 + t)
        x, y, z = (m[2, 1] - m[1, 2]) / (4 * w), (m[0, 2] - m[2, 0]) / (4 * w), \
            (m[1, 0] - m[0, 1]) / (4 * w)
    elif m[0, 0] > m[1, 1] and m[0, 0] > m[2, 2]:
        x = 0.5 * np.sqrt(1.0 + m[0, 0] - m[1, 1] - m[2, 2])
        w, y, z = (m[2, 1] - m[1, 2]) / (4 * x), (m[0, 1] + m[1, 0]) / (4 * x), \
            (m[0, 2] + m[2, 0]) / (4 * x)
    elif m[1, 1] > m[2, 2]:
        y = 0.5 * np.sqrt(1.0 - m[0, 0] + m[1, 1] - m[2, 2])
        w, x, z = (m[0, 2] - m[2, 0]) / (4 * y), (m[0, 1] + m[1, 0]) / (4 * y), \
            (m[1, 2] + m[2, 1]) / (4 * y)
    else:
        z = 0.5 * np.sqrt(1.0 - m[0, 0] - m[1, 1] + m[2, 2])
        w, x, y = (m[1, 0] - m[0, 1]) / (4 * z), (m[0, 2] + m[2, 0]) / (4 * z), \
            (m[1, 2] + m[2, 1]) / (4 * z)
    n = np.sqrt(w * w + x * x + y * y + z * z)
    quat[0], quat[1], quat[2], quat[3] = w / n, x / n, y / n, z / n


@numba.njit("void(f8[:, :], f8[:, :], f8[:])", cache=True, nogil=True)
def _rotation_vector(r, r_star, err):  # pragma: no cover - compiled
    """``err[3:]``: the rotation vector (rad) of ``R^T R*``, by its unit quaternion."""
    m = np.empty((3, 3))
    for i in range(3):
        for j in range(3):
            m[i, j] = r[0, i] * r_star[0, j] + r[1, i] * r_star[1, j] + r[2, i] * r_star[2, j]
    q = np.empty(4)
    quat_of(m, q)
    s = np.sqrt(q[1] * q[1] + q[2] * q[2] + q[3] * q[3])  # the sine of half the angle
    if s < 1e-15:
        err[3], err[4], err[5] = 0.0, 0.0, 0.0
        return
    angle = 2.0 * np.arctan2(s, q[0])
    if angle > np.pi:  # the shorter way round
        angle -= 2.0 * np.pi
    err[3], err[4], err[5] = q[1] / s * angle, q[2] / s * angle, q[3] / s * angle


@numba.njit("void(f8[:, :], f8[:], f8[:])", cache=True, nogil=True)
def _mat_vec(m, v, out):  # pragma: no cover - compiled
    """``out = m v``, each row summed in order."""
    for i in range(m.shape[0]):
        acc = 0.0
        for j in range(m.shape[1]):
            acc += m[i, j] * v[j]
        out[i] = acc


@numba.njit("void(f8[:, :], f8[:])", cache=True, nogil=True)
def _cholesky_solve(a, y):  # pragma: no cover - compiled
    """Solve ``A z = y`` in place of ``y`` for the symmetric positive-definite ``A`` of which
    the lower triangle is given (overwritten by its Cholesky factor)."""
    n = y.shape[0]
    for j in range(n):
        acc = a[j, j]
        for k in range(j):
            acc -= a[j, k] * a[j, k]
        a[j, j] = np.sqrt(acc)
        for i in range(j + 1, n):
            acc = a[i, j]
            for k in range(j):
                acc -= a[i, k] * a[j, k]
            a[i, j] = acc / a[j, j]
    for i in range(n):
        acc = y[i]
        for k in range(i):
            acc -= a[i, k] * y[k]
        y[i] = acc / a[i, i]
    for i in range(n - 1, -1, -1):
        acc = y[i]
        for k in range(i + 1, n):
            acc -= a[k, i] * y[k]
        y[i] = acc / a[i, i]


@numba.njit("void(f8[::1], f8[:, ::1])", cache=True, nogil=True)
def observe_kernel(buf, chain):  # pragma: no cover - compiled; tested against MuJoCo
    """The flange's pose and Jacobian (``flange_x``, ``flange_r``, ``jac`` of ``buf``) at the
    joints ``q`` of ``buf``, on the arm's ``chain`` (:func:`.kinematics.flange_kinematics`)."""
    flange_kinematics(chain, buf[_Q:_Q + 7], buf[_FX:_FX + 3],
                      buf[_FR:_FR + 9].reshape((3, 3)), buf[_JAC:_JAC + 42].reshape((6, 7)))


@numba.njit("void(f8[::1], f8[:], f8[:])", cache=True, nogil=True)
def point_kernel(buf, offset, out):  # pragma: no cover - compiled
    """``out``: the point at ``offset`` (m, flange frame) in the base frame, ``x_f + R o``."""
    fx, r = buf[_FX:_FX + 3], buf[_FR:_FR + 9].reshape((3, 3))
    for i in range(3):
        out[i] = fx[i] + (r[i, 0] * offset[0] + r[i, 1] * offset[1] + r[i, 2] * offset[2])


@numba.njit("void(f8[::1], f8[:])", cache=True, nogil=True)
def move_coc_kernel(buf, offset):  # pragma: no cover - compiled
    """The CoC to ``offset`` (m, flange frame), the hand's target pose kept: ``x* += R* (o' -
    o)``, ``o = o'``."""
    x_star, r_star = buf[_X_STAR:_X_STAR + 3], buf[_R_STAR:_R_STAR + 9].reshape((3, 3))
    old = buf[_OFFSET:_OFFSET + 3]
    d0, d1, d2 = offset[0] - old[0], offset[1] - old[1], offset[2] - old[2]
    for i in range(3):
        x_star[i] += r_star[i, 0] * d0 + r_star[i, 1] * d1 + r_star[i, 2] * d2
    old[0], old[1], old[2] = offset[0], offset[1], offset[2]


@numba.njit("void(f8[::1], f8[:, :], f8[:], f8[:], f8[:])", cache=True, nogil=True)
def other_coc_kernel(buf, rot, shift, tip, out):  # pragma: no cover - compiled
    """``out``: the other arm's tooltip ``tip`` (m, its base frame) in this arm's flange frame,
    ``R^T (rot tip + shift - x_f)`` (``rot``, ``shift``: the other base in this one)."""
    fx, r = buf[_FX:_FX + 3], buf[_FR:_FR + 9].reshape((3, 3))
    p = np.empty(3)
    for i in range(3):
        p[i] = rot[i, 0] * tip[0] + rot[i, 1] * tip[1] + rot[i, 2] * tip[2] + shift[i] - fx[i]
    for i in range(3):
        out[i] = r[0, i] * p[0] + r[1, i] * p[1] + r[2, i] * p[2]


@numba.njit("void(f8[::1], f8[::1], f8, f8)", cache=True, nogil=True)
def law_kernel(buf, pvec, dt, speed):  # pragma: no cover - compiled; tested via step()
    """The tick after the kinematics, on an arm's :class:`LawBuffers` (``buf``: ``x_star`` and
    ``tau`` carried on, ``x``, ``jt``, ``err``, ``wrench``, ``tau_req`` written, the flange's
    pose ``flange_x``, ``flange_r`` and Jacobian ``jac`` read) and parameters (``pvec``,
    :func:`_params_vector`), the period ``dt`` (s) and the speed along eq. 2 now (m/s).

    - the CoC ``x = x_f + R o`` and its Jacobian ``J_v = J_v,f - [R o]x J_w``, both turned
      into the TCS (``J_t = blockdiag(R^T, R^T) J``): the twist, the wrench and the task's
      null space are all in the frame eq. 1 is written in, and ``J^T W_base = J_t^T W``;
    - eq. 2: ``x* += v_d nu dt`` with ``v_d`` in the current TCS, ``x*`` never leading the CoC
      by more than ``max_lead`` along it;
    - eq. 1 in the TCS: ``F = K_f R^T (x* - x) - D_f R^T v``, ``T = K_theta (beta* - beta) -
      D_theta R^T omega``, the rotation error the rotation vector of ``R^T R*``;
    - ``tau = J_t^T (W - (J_t J_t^T + lambda I)^-1 J_t p) + p`` with the posture term
      ``p = k (q_null - q) - 2 sqrt(k) dq``: the task's null-space projection of ``p`` (one
      6x6 Cholesky solve instead of a 6x7 one and a 7x7 projector);
    - the Panda's torque-rate and torque limits, as libfranka's limiter applies them.
    """
    flange_x, r = buf[_FX:_FX + 3], buf[_FR:_FR + 9].reshape((3, 3))
    x_star, r_star = buf[_X_STAR:_X_STAR + 3], buf[_R_STAR:_R_STAR + 9].reshape((3, 3))
    q_null, tau, offset = buf[_Q_NULL:_Q_NULL + 7], buf[_TAU:_TAU + 7], buf[_OFFSET:_OFFSET + 3]
    q, dq, x = buf[_Q:_Q + 7], buf[_DQ:_DQ + 7], buf[_X:_X + 3]
    jac, jt = buf[_JAC:_JAC + 42].reshape((6, 7)), buf[_JT:_JT + 42].reshape((6, 7))
    err, wrench, tau_req = buf[_ERR:_ERR + 6], buf[_WRENCH:_WRENCH + 6], buf[_TAU_REQ:_TAU_REQ + 7]
    rate_step, limit = buf[_RATE_STEP], buf[_LIMIT:_LIMIT + 7]
    direction = pvec[_DIRECTION:_DIRECTION + 3]
    k6, d6 = pvec[_K6:_K6 + 36].reshape((6, 6)), pvec[_D6:_D6 + 36].reshape((6, 6))
    max_lead, k_null, damping = pvec[_MAX_LEAD], pvec[_K_NULL], pvec[_DAMPING]
    n = dq.shape[0]
    o = np.empty(3)
    for i in range(3):
        o[i] = r[i, 0] * offset[0] + r[i, 1] * offset[1] + r[i, 2] * offset[2]
        x[i] = flange_x[i] + o[i]
    for j in range(n):
        wx, wy, wz = jac[3, j], jac[4, j], jac[5, j]
        vx = jac[0, j] - (o[1] * wz - o[2] * wy)
        vy = jac[1, j] - (o[2] * wx - o[0] * wz)
        vz = jac[2, j] - (o[0] * wy - o[1] * wx)
        for i in range(3):
            jt[i, j] = r[0, i] * vx + r[1, i] * vy + r[2, i] * vz
            jt[3 + i, j] = r[0, i] * wx + r[1, i] * wy + r[2, i] * wz
    twist = np.empty(6)
    _mat_vec(jt, dq, twist)
    e = np.empty(3)
    if speed > 0:  # eq. 2, v_d in the current TCS: the line turns with the tool
        d = np.empty(3)
        for i in range(3):
            d[i] = r[i, 0] * direction[0] + r[i, 1] * direction[1] + r[i, 2] * direction[2]
            x_star[i] += d[i] * (speed * dt)
        lead = 0.0
        for i in range(3):
            lead += (x_star[i] - x[i]) * d[i]
        if max_lead >= 0 and lead > max_lead:
            for i in range(3):
                x_star[i] -= d[i] * (lead - max_lead)
    for i in range(3):
        e[i] = x_star[i] - x[i]
    for i in range(3):
        err[i] = r[0, i] * e[0] + r[1, i] * e[1] + r[2, i] * e[2]
    _rotation_vector(r, r_star, err)
    for i in range(6):
        acc = 0.0
        for j in range(6):
            acc += k6[i, j] * err[j] - d6[i, j] * twist[j]
        wrench[i] = acc
    post = np.empty(n)
    kd = 2.0 * np.sqrt(k_null)
    for j in range(n):
        post[j] = k_null * (q_null[j] - q[j]) - kd * dq[j]
    a = np.empty((6, 6))
    for i in range(6):
        for k in range(i + 1):
            acc = 0.0
            for j in range(n):
                acc += jt[i, j] * jt[k, j]
            a[i, k] = acc
        a[i, i] += damping
    y = np.empty(6)
    _mat_vec(jt, post, y)
    _cholesky_solve(a, y)
    for i in range(6):
        y[i] = wrench[i] - y[i]
    for j in range(n):
        acc = post[j]
        for i in range(6):
            acc += jt[i, j] * y[i]
        tau_req[j] = acc
        change = min(max(acc - tau[j], -rate_step), rate_step)
        tau[j] = min(max(tau[j] + change, -limit[j]), limit[j])
