"""The controller settings the paper does not give, each from a source, as one typed value.

The paper gives no gains. What its authors' Pandas most likely ran (2018, a Panda with
franka_ros) is franka_ros's Cartesian impedance example controller: its dynamic-reconfigure file
``franka_example_controllers/cfg/compliance_param.cfg`` sets translational stiffness 200 N/m
(range 0-400), rotational stiffness 10 N m/rad (range 0-30), null-space stiffness 0 (0.5 since
2021), and the controller derives damping as ``2 sqrt(k)`` (unit effective mass), so a
zero-stiffness (compliant) axis has zero damping; its target follows the commanded trajectory
every tick, with no bound on how far it leads the arm. :data:`FRANKA_ROS_2018` is that point.

:data:`CELL_GAINS` is the cell's default: a stiff setting (1500 N/m, 100 N m/rad: the stiff
range 1000-2000 N/m, 50-150 N m/rad of industrial Cartesian impedance, beyond franka_ros's
reconfigure range), compliant axes damped with 20 N s/m and 1 N m s/rad, a null-space posture
stiffness of 10 N m/rad (not franka_ros's: 0 in 2018, 0.5 later; it holds the redundant
joint's self-motion), and a 10 mm bound on the master's lead, so a jammed push stays at 15 N,
under the 20 N Cartesian collision threshold at which franka_ros (2018) stops a Panda. The
sensitivity study (``cell study``) measures how the regions move from there to the franka_ros
point and over the joint and contact friction (docs/fidelity.md gives its figures). It is the
default by cost, not because it reproduces the most of the paper's orderings (docs/fidelity.md):
at the paper's resolution no measured point holds more than one of Table I's orderings, and the
points that also order Table II push with 4 N instead of 15 (:data:`CELL_4N_PUSH`,
:data:`FRANKA_ROS_LARGEST`): their episodes take 4-7x longer (``make run`` at the 4 N push:
36 min, measured; 15 are allowed).

:data:`GAINS` names them for the command line (``--gains`` of ``cell run``, ``sweep``, ``paper``,
``study`` and ``robustness``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

from ..protocol.errors import UserError

__all__ = ["Gains", "FRANKA_ROS_2018", "FRANKA_ROS_LARGEST", "CELL_GAINS", "CELL_4N_PUSH",
           "GAINS", "MAX_SPEED"]

MAX_SPEED = 0.1  # m/s: a careful insertion; the paper's master moves at a few cm/s


@dataclass(frozen=True)
class Gains:
    """Stiffness of a stiff axis (``stiff_k_f`` N/m, ``stiff_k_theta`` N m/rad), the damping
    ratio of ``2 ratio sqrt(k)`` on stiff axes, the damping of compliant (zero-stiffness) axes
    (N s/m, N m s/rad), the null-space posture stiffness (N m/rad), the bound on the master's
    lead along its line (m; ``None``: none) and the master's speed along it (m/s)."""

    stiff_k_f: float = 200.0
    stiff_k_theta: float = 10.0
    damping_ratio: float = 1.0
    compliant_damping_f: float = 0.0
    compliant_damping_theta: float = 0.0
    nullspace_stiffness: float = 0.0
    max_lead: float | None = None
    #: The paper gives no speed; its fastest episode (E, Table II) takes 5 s for an insertion
    #: of a few cm: ~1 cm/s.
    speed: float = 0.01
    #: The master's line starts at rest and reaches ``speed`` with bounded acceleration and
    #: jerk (``control.motion.SpeedRamp``) instead of at full speed from its first tick. Off by
    #: default: the figures in docs/ are without it (and do not depend on it:
    #: ``bench/smooth_start.py``).
    smooth_start: bool = False

    @property
    def push(self) -> float | None:
        """The largest push of a jammed master along its line (N): the stiff axis's stiffness
        times the bound on its lead (``None``: no bound, the push grows)."""
        return None if self.max_lead is None else self.stiff_k_f * self.max_lead

    def describe(self) -> str:
        """The stiff axes and the push in a few words, e.g. ``1500 N/m, 100 N m/rad, push 15 N``
        (the command line's help, the tables' settings line)."""
        push = "no lead bound" if self.push is None else f"push {self.push:g} N"
        return f"{self.stiff_k_f:g} N/m, {self.stiff_k_theta:g} N m/rad, {push}"

    def __post_init__(self) -> None:
        for name in ("stiff_k_f", "stiff_k_theta", "damping_ratio", "compliant_damping_f",
                     "compliant_damping_theta", "nullspace_stiffness", "speed"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v >= 0):
                raise UserError(f"Gains.{name} must be finite and >= 0, got {v}")
        if self.max_lead is not None and not (0 < self.max_lead <= 0.05):
            raise UserError(f"Gains.max_lead must be in (0, 0.05] m or None, got "
                            f"{self.max_lead}")
        if self.speed > MAX_SPEED:
            raise UserError(f"Gains.speed must be at most {MAX_SPEED} m/s, got {self.speed}")


FRANKA_ROS_2018 = Gains()
CELL_GAINS = Gains(stiff_k_f=1500.0, stiff_k_theta=100.0, compliant_damping_f=20.0,
                   compliant_damping_theta=1.0, nullspace_stiffness=10.0, max_lead=0.01)
#: The cell's settings with the stiff axes at the largest stiffness franka_ros's dynamic
#: reconfigure accepts (``compliance_param.cfg``: 400 N/m, 30 N m/rad); the lead bound stays
#: 10 mm, so a jammed push is 4 N. Measured at the paper's resolution (docs/fidelity.md):
#: Table II's E < D < B holds on duration and on both arms' joint distances; its episodes take
#: 4-7x the cell's time, its largest F/T force is 3.3x its push.
FRANKA_ROS_LARGEST = replace(CELL_GAINS, stiff_k_f=400.0, stiff_k_theta=30.0)
#: The cell's settings with the push of :data:`FRANKA_ROS_LARGEST` (4 N: a lead bound of
#: 2.7 mm at 1500 N/m), to tell the push from the stiffness. Measured (docs/fidelity.md):
#: Table II orders as the paper's here too, with its largest F/T force under twice the push,
#: and its durations are of the paper's size (B 23.5 s, E 18.7 s; at 15 N 4.3 and 3.4 s).
CELL_4N_PUSH = replace(CELL_GAINS, max_lead=FRANKA_ROS_LARGEST.push / CELL_GAINS.stiff_k_f)
#: The named settings, for the command line.
GAINS = {"cell": CELL_GAINS, "cell_4n_push": CELL_4N_PUSH, "franka_ros_2018": FRANKA_ROS_2018,
         "franka_ros_largest": FRANKA_ROS_LARGEST}
