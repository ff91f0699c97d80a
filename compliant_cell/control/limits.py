"""Actuator limits of the Panda, applied the way libfranka's rate limiter does."""

from __future__ import annotations

from operator import sub

import numpy as np

__all__ = ["TORQUE_LIMIT", "TORQUE_RATE_LIMIT", "limit_torque", "torque_violation"]

#: Joint torque limits of the Panda (N m), Franka Control Interface documentation, "Limits for
#: Panda".
TORQUE_LIMIT = np.array([87.0, 87.0, 87.0, 87.0, 12.0, 12.0, 12.0])
#: Joint torque rate limit (N m / s), same source.
TORQUE_RATE_LIMIT = 1000.0
#: Tolerance on both (N m): rounding of a controller's own limiter, which clips to exactly the
#: limit.
TORQUE_TOLERANCE = 1e-6
_LIMITS = [float(v) for v in TORQUE_LIMIT]


def limit_torque(tau: np.ndarray, tau_prev: np.ndarray, limit: np.ndarray, rate: float,
                 dt: float) -> np.ndarray:
    """Clip ``tau`` (N m) to ``[-limit, limit]`` and its change from ``tau_prev`` to
    ``rate * dt`` per step (``rate`` in N m / s, ``dt`` in s)."""
    step = rate * dt
    return np.clip(tau_prev + np.clip(tau - tau_prev, -step, step), -limit, limit)


def torque_violation(tau, tau_prev, ticks: int, dt: float) -> str | None:
    """Why the command ``tau`` (N m) is beyond the Panda's torque limits, or its change from
    ``tau_prev`` over ``ticks`` steps of ``dt`` (s) beyond the torque-rate limit (``None``: it
    is not; no rate check without ``tau_prev``). The one check of a command against the
    actuators: the sim's (a fault) and a stand-in driver's (a refusal) alike. The joint named
    is the one furthest over. Plain floats, not arrays: the sim checks every command of every
    tick, and seven numbers are checked faster without numpy's per-call overhead."""
    if max(map(sub, map(abs, tau), _LIMITS)) > TORQUE_TOLERANCE:
        over = [abs(float(t)) - lim for t, lim in zip(tau, _LIMITS, strict=True)]
        j = over.index(max(over))
        return (f"torque limit: joint {j + 1} commanded {float(tau[j]):.6g} N m "
                f"(limit {_LIMITS[j]:g} N m)")
    if tau_prev is None:
        return None
    allowed = TORQUE_RATE_LIMIT * dt * ticks
    if max(map(abs, map(sub, tau, tau_prev))) - allowed > TORQUE_TOLERANCE:
        change = [abs(float(t) - float(p)) for t, p in zip(tau, tau_prev, strict=True)]
        j = change.index(max(change))
        return (f"torque-rate limit: joint {j + 1} torque rate {change[j] / (dt * ticks):.0f} "
                f"N m/s beyond the limit {TORQUE_RATE_LIMIT:g} N m/s ({float(tau_prev[j]):.2f} "
                f"-> {float(tau[j]):.2f} N m in {ticks} tick(s))")
    return None
