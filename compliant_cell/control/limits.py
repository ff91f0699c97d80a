"""Actuator limits of the Panda, applied the way libfranka's rate limiter does."""

from __future__ import annotations

import numpy as np

__all__ = ["limit_torque"]


def limit_torque(tau: np.ndarray, tau_prev: np.ndarray, limit: np.ndarray, rate: float,
                 dt: float) -> np.ndarray:
    """Clip ``tau`` (N m) to ``[-limit, limit]`` and its change from ``tau_prev`` to
    ``rate * dt`` per step (``rate`` in N m / s, ``dt`` in s)."""
    step = rate * dt
    return np.clip(tau_prev + np.clip(tau - tau_prev, -step, step), -limit, limit)
