"""Pure control math: no I/O, no simulator access. Every function takes arrays, returns arrays."""

from .gains import CELL_GAINS, FRANKA_ROS_2018, Gains
from .hold import HOLD_KD, HOLD_KP, joint_hold_torque
from .impedance import (
    ImpedanceGains,
    damping_matrix,
    impedance_wrench,
    rotation_error,
    wrench_to_torque,
)
from .kinematics import ArmKinematics, panda_xml_path
from .limits import TORQUE_LIMIT, TORQUE_RATE_LIMIT, limit_torque
from .params import ControlParams, ParamError, check_fields, check_params
from .trajectory import advance_line, move_target

__all__ = [
    "CELL_GAINS", "FRANKA_ROS_2018", "Gains", "HOLD_KD", "HOLD_KP",
    "TORQUE_LIMIT", "TORQUE_RATE_LIMIT", "ArmKinematics", "ControlParams",
    "ImpedanceGains", "ParamError", "advance_line", "check_fields", "check_params",
    "damping_matrix",
    "impedance_wrench", "joint_hold_torque", "limit_torque", "move_target", "panda_xml_path",
    "rotation_error",
    "wrench_to_torque",
]
