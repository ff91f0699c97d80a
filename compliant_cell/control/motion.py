"""Joint motions a Panda accepts: the arm's limits, ruckig's time-optimal jerk-limited
trajectories between joint waypoints, a joint-space tracker, and a jerk-limited speed ramp.

A reset by motion (``--reset motion``) drives each arm through waypoints (``JointMotion``
messages): each segment is a rest-to-rest ruckig trajectory, phase-synchronised (every joint
starts and ends together on a straight line in joint space), within the Panda's published
limits scaled by :data:`SAFETY`. The controller tracks it with a joint impedance law and sends
joint torques through the same command key as any other motion, so a robot driver in the sim's
place runs the same reset.

Every function here is pure (no I/O); durations and samples depend only on their inputs, so the
same plan computed by the orchestrator and by a controller agrees tick for tick.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import ruckig

from ..protocol.errors import UserError
from .hold import HOLD_KD, HOLD_KP
from .limits import TORQUE_LIMIT, TORQUE_RATE_LIMIT

__all__ = ["Q_MIN", "Q_MAX", "DQ_MAX", "DDQ_MAX", "DDDQ_MAX", "SAFETY", "MotionLimits",
           "MOTION_LIMITS", "JointPath", "plan_segment", "plan_path", "JointTracker",
           "SpeedRamp", "RAMP_ACCEL", "RAMP_JERK"]

# --- the Panda's joint limits: Franka Control Interface documentation, "Robot and interface
# specifications", "Limits for Panda" (the same figures as libfranka's examples and
# franka_description's joint_limits.yaml). Joints 1..7.
#: Joint position limits (rad).
Q_MIN = np.array([-2.8973, -1.7628, -2.8973, -3.0718, -2.8973, -0.0175, -2.8973])
Q_MAX = np.array([2.8973, 1.7628, 2.8973, -0.0698, 2.8973, 3.7525, 2.8973])
#: Joint velocity limits (rad/s).
DQ_MAX = np.array([2.1750, 2.1750, 2.1750, 2.1750, 2.6100, 2.6100, 2.6100])
#: Joint acceleration limits (rad/s^2).
DDQ_MAX = np.array([15.0, 7.5, 10.0, 12.5, 15.0, 20.0, 20.0])
#: Joint jerk limits (rad/s^3).
DDDQ_MAX = np.array([7500.0, 3750.0, 5000.0, 6250.0, 7500.0, 10000.0, 10000.0])

#: Fractions of the limits above a reset's trajectories use: velocity, acceleration, jerk. Our
#: choice, not Franka's. Velocity and acceleration at a third and a fifth keep the tracking
#: error of the joint impedance small (a few mrad) and the torques far below their limits;
#: jerk at 1 % because the torque rate follows it (inertia x jerk: about 2 kg m^2 on joint 1
#: stretched out) and the Panda allows 1000 N m/s (measured in this cell: peak commanded torque
#: rate under 300 N m/s over a reset, see tests/test_motion.py).
SAFETY = (1 / 3, 1 / 5, 1 / 100)


@dataclass(frozen=True)
class MotionLimits:
    """Per-joint velocity (rad/s), acceleration (rad/s^2) and jerk (rad/s^3) bounds of a
    trajectory, and the position range (rad) its waypoints must lie in."""

    velocity: np.ndarray
    acceleration: np.ndarray
    jerk: np.ndarray
    q_min: np.ndarray = field(default_factory=Q_MIN.copy)
    q_max: np.ndarray = field(default_factory=Q_MAX.copy)

    @classmethod
    def scaled(cls, velocity: float, acceleration: float, jerk: float) -> MotionLimits:
        """The Panda's limits times the given fractions (each in (0, 1])."""
        for name, f in (("velocity", velocity), ("acceleration", acceleration), ("jerk", jerk)):
            if not (np.isfinite(f) and 0 < f <= 1):
                raise UserError(f"{name} fraction must be in (0, 1], got {f}")
        return cls(DQ_MAX * velocity, DDQ_MAX * acceleration, DDDQ_MAX * jerk)


MOTION_LIMITS = MotionLimits.scaled(*SAFETY)


def plan_segment(q0, q1, limits: MotionLimits = MOTION_LIMITS) -> ruckig.Trajectory:
    """ruckig's time-optimal rest-to-rest trajectory from ``q0`` to ``q1`` (rad), phase
    synchronised: all joints move together along the straight line in joint space. Raises
    ``ValueError`` for a waypoint outside the joint limits or a failed calculation."""
    q0, q1 = np.asarray(q0, float), np.asarray(q1, float)
    for name, q in (("start", q0), ("goal", q1)):
        if q.shape != (7,) or not np.all(np.isfinite(q)):
            raise ValueError(f"{name} must be 7 finite joint positions, got {q.tolist()}")
        bad = np.flatnonzero((q < limits.q_min) | (q > limits.q_max))
        if bad.size:
            j = int(bad[0])
            raise ValueError(f"{name} joint {j + 1} at {q[j]:.4f} rad is outside "
                             f"[{limits.q_min[j]:.4f}, {limits.q_max[j]:.4f}]")
    inp = ruckig.InputParameter(7)
    inp.current_position, inp.target_position = q0.tolist(), q1.tolist()
    inp.current_velocity = inp.current_acceleration = [0.0] * 7
    inp.target_velocity = inp.target_acceleration = [0.0] * 7
    inp.max_velocity = limits.velocity.tolist()
    inp.max_acceleration = limits.acceleration.tolist()
    inp.max_jerk = limits.jerk.tolist()
    inp.synchronization = ruckig.Synchronization.Phase
    traj = ruckig.Trajectory(7)
    result = ruckig.Ruckig(7).calculate(inp, traj)
    if result not in (ruckig.Result.Working, ruckig.Result.Finished):
        raise ValueError(f"ruckig could not plan {q0.tolist()} -> {q1.tolist()}: {result}")
    return traj


@dataclass(frozen=True)
class JointPath:
    """Rest-to-rest segments through waypoints: segment ``i`` starts at ``starts[i]`` (s from
    the path's start) from waypoint ``i - 1`` (the start for ``i = 0``) and ends at rest at
    waypoint ``i``, held until the next segment starts and after the last."""

    start: np.ndarray
    waypoints: tuple[np.ndarray, ...]
    starts: tuple[float, ...]
    segments: tuple[ruckig.Trajectory, ...]

    @property
    def end_time(self) -> float:
        """When the last segment ends (s)."""
        return self.starts[-1] + self.segments[-1].duration if self.segments else 0.0

    def sample(self, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Position (rad), velocity (rad/s) and acceleration (rad/s^2) at ``t`` (s)."""
        i = next((k for k in range(len(self.starts) - 1, -1, -1) if t >= self.starts[k]), None)
        zero = np.zeros(7)
        if i is None:
            return self.start.copy(), zero, zero.copy()
        seg = self.segments[i]
        tau = t - self.starts[i]
        if tau >= seg.duration:
            return self.waypoints[i].copy(), zero, zero.copy()
        p, v, a = seg.at_time(tau)
        return np.array(p), np.array(v), np.array(a)


def plan_path(start, waypoints, starts=None, limits: MotionLimits = MOTION_LIMITS) -> JointPath:
    """Plan rest-to-rest segments from ``start`` through ``waypoints`` (rad). ``starts``: when
    each segment begins (s), at the earliest when the one before ends (a segment that takes
    longer than its plan said, from a start measured a little elsewhere, delays the next);
    ``None``: each as soon as the one before ends."""
    q = np.asarray(start, float)
    segs, begins, wps = [], [], []
    t_free = 0.0
    for i, w in enumerate(waypoints):
        w = np.asarray(w, float)
        seg = plan_segment(q, w, limits)
        t0 = t_free if starts is None else max(float(starts[i]), t_free)
        segs.append(seg)
        begins.append(t0)
        wps.append(w)
        t_free = t0 + seg.duration
        q = w
    return JointPath(np.asarray(start, float).copy(), tuple(wps), tuple(begins), tuple(segs))


class JointTracker:
    """Joint impedance along a :class:`JointPath`: ``tau = K (q_d - q) + D (dq_d - dq)`` with
    the gains of the sim's joint hold (franka_ros's joint impedance example), then the Panda's
    torque-rate and torque limits as libfranka's limiter applies them (gravity excluded: the
    robot compensates it)."""

    def __init__(self, path: JointPath, dt: float = 0.001, tau0=None):
        self.path = path
        self.tau = np.zeros(7) if tau0 is None else np.array(tau0, float)
        self._rate_step = TORQUE_RATE_LIMIT * dt

    def torque(self, t: float, q, dq) -> np.ndarray:
        """The torque (N m) at time ``t`` (s on the path) for joints ``q``, ``dq``."""
        qd, dqd, _ = self.path.sample(t)
        want = HOLD_KP * (qd - np.asarray(q)) + HOLD_KD * (dqd - np.asarray(dq))
        change = np.clip(want - self.tau, -self._rate_step, self._rate_step)
        self.tau = np.clip(self.tau + change, -TORQUE_LIMIT, TORQUE_LIMIT)
        return self.tau


#: The master's line (eq. 2) and a leader's speeds reach their speed with at most this
#: acceleration (m/s^2) and jerk (m/s^3). Our choice: far below the Panda's Cartesian limits
#: (13 m/s^2, 6500 m/s^3, FCI documentation) so the impedance target never asks for a step the
#: arm's reflexes would stop; 10 mm/s is reached in about 0.1 s.
RAMP_ACCEL = 0.2
RAMP_JERK = 4.0


class SpeedRamp:
    """A speed that reaches ``target`` (from ``start``) with bounded acceleration and jerk:
    ruckig's velocity interface on one degree of freedom, planned once, sampled by time."""

    def __init__(self, target: float, start: float = 0.0, accel: float = RAMP_ACCEL,
                 jerk: float = RAMP_JERK):
        if not (accel > 0 and jerk > 0):
            raise ValueError(f"ramp acceleration and jerk must be > 0, got {accel}, {jerk}")
        inp = ruckig.InputParameter(1)
        inp.control_interface = ruckig.ControlInterface.Velocity
        inp.current_position, inp.current_velocity = [0.0], [float(start)]
        inp.current_acceleration = [0.0]
        inp.target_velocity, inp.target_acceleration = [float(target)], [0.0]
        inp.max_velocity = [max(abs(target), abs(start)) + 1.0]
        inp.max_acceleration, inp.max_jerk = [float(accel)], [float(jerk)]
        self._traj = ruckig.Trajectory(1)
        result = ruckig.Ruckig(1).calculate(inp, self._traj)
        if result not in (ruckig.Result.Working, ruckig.Result.Finished):
            raise ValueError(f"ruckig could not ramp {start} -> {target} m/s: {result}")
        self.target = float(target)
        self.duration = float(self._traj.duration)

    def speed(self, t: float) -> float:
        """The speed (m/s) ``t`` s after the ramp began."""
        if t >= self.duration:
            return self.target
        return float(self._traj.at_time(max(t, 0.0))[1][0])
