"""The sim as a stand-in robot driver: the checks a Panda's driver and reflexes apply.

With ``SimConfig.driver`` the sim behaves as a driver in its place would: it starts at the home
pose and never writes joint positions after start-up (a teleport reset is refused), and every
arm's commands and motion are checked against the Panda's limits (FCI documentation, "Limits for
Panda"; figures in :mod:`..control.motion` and :mod:`..control.limits`):

- a **command** is refused (reason ``limits``; both arms held and the episode ended with the
  outcome ``fault``, as libfranka aborts on a ``controller_torque_discontinuity`` or
  ``tau_J_range_violation``) when a joint torque
  exceeds its limit or its change from the last accepted command exceeds the torque-rate limit
  over the ticks between the two (the ticks they answer: in realtime mode, commands that arrive
  bunched are a delay of the network, not a faster change);
- the **motion** each step produces is watched as the robot's reflexes watch it: joint positions
  outside their range, velocities, accelerations and jerks (finite differences of the measured
  velocity over one step) above their limits each count a violation, by kind.

The counts and the largest fraction of each limit reached go into every episode's summary
(``driver``): the driver's-eye test asks for zero violations.
"""

from __future__ import annotations

import numpy as np

from ..control.limits import TORQUE_LIMIT, TORQUE_RATE_LIMIT, torque_violation
from ..control.motion import DDDQ_MAX, DDQ_MAX, DQ_MAX, Q_MAX, Q_MIN

__all__ = ["DriverCheck", "KINDS"]

#: What is checked: the command (torque, torque rate) and the motion (the rest).
KINDS = ("torque", "torque_rate", "position", "velocity", "acceleration", "jerk")


class DriverCheck:
    """One arm's limit checks; ``dt`` is the control period (s)."""

    def __init__(self, arm: str, dt: float):
        self.arm, self.dt = arm, float(dt)
        self.last_tau: np.ndarray = np.zeros(7)  # the last accepted command (N m)
        self.last_tick: int | None = None
        self.refused = 0
        self.violations = dict.fromkeys(KINDS, 0)
        #: The largest |value| / limit seen, per kind.
        self.peak = dict.fromkeys(KINDS, 0.0)
        self._ddq: np.ndarray | None = None

    def _mark(self, kind: str, ratio: np.ndarray) -> bool:
        worst = float(np.max(ratio))
        self.peak[kind] = max(self.peak[kind], worst)
        return worst > 1.0

    def check_command(self, tau, tick: int) -> str | None:
        """Why the command ``tau`` (N m) answering ``tick`` must be refused, or ``None`` (then
        it is the last accepted command)."""
        tau = np.asarray(tau, float)
        ticks = 1 if self.last_tick is None else max(1, tick - self.last_tick)
        self._mark("torque", np.abs(tau) / TORQUE_LIMIT)
        self._mark("torque_rate", np.abs(tau - self.last_tau) / (self.dt * ticks)
                   / TORQUE_RATE_LIMIT)
        why = torque_violation(tau, self.last_tau, ticks, self.dt)
        if why is not None:
            self.refused += 1
            self.violations["torque" if why.startswith("torque limit") else "torque_rate"] += 1
            return f"{self.arm} {why}"
        self.last_tau, self.last_tick = tau, tick
        return None

    def observe(self, q, dq, ddq) -> list[str]:
        """Watch the joints ``q`` (rad), ``dq`` (rad/s) after a step, and the acceleration
        ``ddq`` (rad/s^2) the arm's commands give it without contact (its jerk is the change
        over a step); return the kinds of limits violated."""
        q, dq, ddq = np.asarray(q, float), np.asarray(dq, float), np.asarray(ddq, float)
        out = []
        outside = np.maximum(Q_MIN - q, q - Q_MAX)
        span = (Q_MAX - Q_MIN) / 2
        if self._mark("position", 1.0 + outside / span) and outside.max() > 0:
            out.append("position")
        if self._mark("velocity", np.abs(dq) / DQ_MAX):
            out.append("velocity")
        if self._mark("acceleration", np.abs(ddq) / DDQ_MAX):
            out.append("acceleration")
        if self._ddq is not None and self._mark("jerk",
                                                np.abs(ddq - self._ddq) / self.dt / DDDQ_MAX):
            out.append("jerk")
        self._ddq = ddq
        for kind in out:
            self.violations[kind] += 1
        return out

    def new_episode(self) -> None:
        """Count from zero (the history of the motion and commands goes on)."""
        self.refused = 0
        self.violations = dict.fromkeys(KINDS, 0)
        self.peak = dict.fromkeys(KINDS, 0.0)

    def restart_motion(self) -> None:
        """Forget the motion history (after the sim wrote the joints: not a motion)."""
        self._ddq = None
        self.last_tau, self.last_tick = np.zeros(7), None

    def report(self) -> dict:
        return {"refused": self.refused, "violations": dict(self.violations),
                "peak_fraction": {k: round(v, 4) for k, v in self.peak.items()}}
