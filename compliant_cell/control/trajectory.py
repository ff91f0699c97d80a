"""The master's feed-forward line (paper eq. 2): ``x*_t = x*_{t-1} + v_d nu dt``."""

from __future__ import annotations

import numpy as np

__all__ = ["advance_line"]


def advance_line(x_star: np.ndarray, x: np.ndarray, direction: np.ndarray, speed: float,
                 dt: float, max_lead: float) -> np.ndarray:
    """Advance the target ``x_star`` (m) by ``direction * speed * dt`` (unit direction, m/s, s),
    then pull it back so that it never leads the actual position ``x`` by more than ``max_lead``
    (m) along ``direction``: a jammed arm pushes with a bounded force (``K max_lead``) instead of
    winding up a spring that would snap it forward when it frees."""
    x_next = x_star + direction * (speed * dt)
    lead = float((x_next - x) @ direction)
    if lead > max_lead:
        x_next = x_next - direction * (lead - max_lead)
    return x_next
