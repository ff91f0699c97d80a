"""Actuator limits of the Panda, applied the way libfranka's rate limiter does."""

from __future__ import annotations

import numpy as np

__all__ = ["TORQUE_LIMIT", "TORQUE_RATE_LIMIT", "limit_torque"]

#: Joint torque limits of the Panda (N m), Franka Control Interface documentation, "Limits for
#: Panda".
TORQUE_LIMIT = np.array([87.0, 87.0, 87.0, 87.0, 12.0, 12.0, 12.0])
#: Joint torque rate limit (N m / s), same source.
TORQUE_RATE_LIMIT = 1000.0


def limit_torque(tau: np.ndarray, tau_prev: np.ndarray, limit: np.ndarray, rate: float,
                 dt: float) -> np.ndarray:
    """Clip ``tau`` (N m) to ``[-limit, limit]`` and its change from ``tau_prev`` to
    ``rate * dt`` per step (``rate`` in N m / s, ``dt`` in s)."""
    step = rate * dt
    return np.clip(tau_prev + np.clip(tau - tau_prev, -step, step), -limit, limit)
