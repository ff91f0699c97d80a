"""The master's feed-forward line (paper eq. 2): ``x*_t = x*_{t-1} + v_d nu dt``."""

from __future__ import annotations

import numpy as np

__all__ = ["advance_line", "move_target"]


def advance_line(x_star: np.ndarray, x: np.ndarray, direction: np.ndarray, speed: float,
                 dt: float, max_lead: float | None) -> np.ndarray:
    """Advance the target ``x_star`` (m) by ``direction * speed * dt`` (unit direction, m/s, s),
    then pull it back so that it never leads the actual position ``x`` by more than ``max_lead``
    (m) along ``direction``: a jammed arm pushes with a bounded force (``K max_lead``) instead of
    winding up a spring that would snap it forward when it frees. ``max_lead=None``: no pull
    back (the line of eq. 2 as it is)."""
    x_next = x_star + direction * (speed * dt)
    if max_lead is None:
        return x_next
    lead = float((x_next - x) @ direction)
    if lead > max_lead:
        x_next = x_next - direction * (lead - max_lead)
    return x_next


def _rotvec_to_matrix(v: np.ndarray) -> np.ndarray:
    angle = float(np.linalg.norm(v))
    if angle < 1e-12:
        return np.eye(3)
    k = v / angle
    kx = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
    return np.eye(3) + np.sin(angle) * kx + (1 - np.cos(angle)) * (kx @ kx)


def move_target(x_star: np.ndarray, r_star: np.ndarray, delta: np.ndarray, x: np.ndarray,
                max_lead: float | None) -> tuple[np.ndarray, np.ndarray]:
    """Move a target pose by a relative motion in its own tool frame (teleoperation):
    ``delta`` = ``dx, dy, dz`` (m) along the target's axes and a rotation vector (rad) about
    them. The new position is then pulled back to within ``max_lead`` (m) of the actual
    position ``x`` in any direction, so a leader pushing a blocked follower builds a force of at
    most ``K max_lead`` (``None``: no bound)."""
    x_next = x_star + r_star @ delta[:3]
    r_next = r_star @ _rotvec_to_matrix(delta[3:])
    if max_lead is None:
        return x_next, r_next
    lead = x_next - x
    dist = float(np.linalg.norm(lead))
    if dist > max_lead:
        x_next = x + lead * (max_lead / dist)
    return x_next, r_next
