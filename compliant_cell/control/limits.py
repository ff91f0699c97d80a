"""Actuator limits of the Panda, applied the way libfranka's rate limiter does."""

from __future__ import annotations

import numba
import numpy as np

__all__ = ["TORQUE_LIMIT", "TORQUE_RATE_LIMIT", "limit_torque", "rate_allowance",
           "torque_violation"]

#: Joint torque limits of the Panda (N m), Franka Control Interface documentation, "Limits for
#: Panda".
TORQUE_LIMIT = np.array([87.0, 87.0, 87.0, 87.0, 12.0, 12.0, 12.0])
#: Joint torque rate limit (N m / s), same source.
TORQUE_RATE_LIMIT = 1000.0
#: Tolerance on both (N m): rounding of a controller's own limiter, which clips to exactly the
#: limit.
TORQUE_TOLERANCE = 1e-6


def limit_torque(tau: np.ndarray, tau_prev: np.ndarray, limit: np.ndarray, rate: float,
                 dt: float) -> np.ndarray:
    """Clip ``tau`` (N m) to ``[-limit, limit]`` and its change from ``tau_prev`` to
    ``rate * dt`` per step (``rate`` in N m / s, ``dt`` in s)."""
    step = rate * dt
    return np.clip(tau_prev + np.clip(tau - tau_prev, -step, step), -limit, limit)


def rate_allowance(dt: float, ticks: int = 1) -> float:
    """The torque change (N m) the torque-rate limit allows over ``ticks`` steps of ``dt`` (s):
    what :func:`torque_violation` checks a command's change against."""
    return TORQUE_RATE_LIMIT * dt * ticks


def torque_violation(tau, tau_prev, ticks: int, dt: float) -> str | None:
    """Why the command ``tau`` (N m) is beyond the Panda's torque limits, or its change from
    ``tau_prev`` over ``ticks`` steps of ``dt`` (s) beyond the torque-rate limit (``None``: it
    is not; no rate check without ``tau_prev``). The one check of a command against the
    actuators: the sim's (a fault) and a stand-in driver's (a refusal) alike. The joint named
    is the one furthest over."""
    tau = np.asarray(tau, dtype=float)
    has_prev = tau_prev is not None
    prev = np.asarray(tau_prev, dtype=float) if has_prev else tau
    allowed = rate_allowance(dt, ticks)
    code = _over(tau, prev, has_prev, allowed, TORQUE_LIMIT, TORQUE_TOLERANCE)
    if code == 0:
        return None
    j = abs(code) - 1
    if code > 0:
        return (f"torque limit: joint {j + 1} commanded {float(tau[j]):.6g} N m "
                f"(limit {TORQUE_LIMIT[j]:g} N m)")
    change = abs(float(tau[j]) - float(prev[j]))
    return (f"torque-rate limit: joint {j + 1} torque rate {change / (dt * ticks):.0f} "
            f"N m/s beyond the limit {TORQUE_RATE_LIMIT:g} N m/s ({float(prev[j]):.2f} "
            f"-> {float(tau[j]):.2f} N m in {ticks} tick(s))")


@numba.njit("i8(f8[:], f8[:], b1, f8, f8[:], f8)", cache=True, nogil=True)
def _over(tau, prev, has_prev, allowed, limit, tol):  # pragma: no cover - compiled
    """0 if ``tau`` is within the limits; ``j + 1`` if joint ``j`` is furthest over its torque
    limit (or the first not finite); ``-(j + 1)`` if none is but joint ``j``'s change from
    ``prev`` is furthest over ``allowed`` (only ``has_prev``)."""
    worst, j_worst = -np.inf, -1
    for j in range(tau.shape[0]):
        if not np.isfinite(tau[j]):
            return j + 1
        over = abs(tau[j]) - limit[j]
        if over > worst:
            worst, j_worst = over, j
    if worst > tol:
        return j_worst + 1
    if not has_prev:
        return 0
    worst, j_worst = -np.inf, -1
    for j in range(tau.shape[0]):
        change = abs(tau[j] - prev[j])
        if change > worst:
            worst, j_worst = change, j
    return -(j_worst + 1) if worst - allowed > tol else 0
