"""Joint-space hold: the simplest controller, and the sim's safe stop."""

from __future__ import annotations

import numpy as np

__all__ = ["HOLD_KP", "HOLD_KD", "joint_hold_torque"]

#: Joint stiffness (N m / rad) and damping (N m s / rad) of the hold. The values of Franka's
#: ``joint_impedance_example_controller`` (franka_ros), known to be stable on the real Panda at
#: 1 kHz.
HOLD_KP = np.array([600.0, 600.0, 600.0, 600.0, 250.0, 150.0, 50.0])
HOLD_KD = np.array([50.0, 50.0, 50.0, 50.0, 30.0, 25.0, 15.0])


def joint_hold_torque(q: np.ndarray, dq: np.ndarray, q_ref: np.ndarray,
                      kp: np.ndarray = HOLD_KP, kd: np.ndarray = HOLD_KD) -> np.ndarray:
    """Torque (N m) pulling joints ``q`` (rad) to ``q_ref`` with velocity ``dq`` (rad/s) damped.

    Gravity is not included: the robot compensates it.
    """
    return kp * (q_ref - q) - kd * dq
