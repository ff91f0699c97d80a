"""Pure control math: no I/O, no simulator access. Every function takes arrays, returns arrays."""

from .hold import HOLD_KD, HOLD_KP, joint_hold_torque
from .limits import limit_torque

__all__ = ["HOLD_KD", "HOLD_KP", "joint_hold_torque", "limit_torque"]
