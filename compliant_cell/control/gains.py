"""The controller settings the paper does not give, each from a source, as one typed value.

The paper gives no gains. What its authors' Pandas most likely ran (2018, a Panda with
franka_ros) is franka_ros's Cartesian impedance example controller: its dynamic-reconfigure file
``franka_example_controllers/cfg/compliance_param.cfg`` sets translational stiffness 200 N/m
(range 0-400), rotational stiffness 10 N m/rad (range 0-30), null-space stiffness 0 (0.5 since
2021), and the controller derives damping as ``2 sqrt(k)`` (unit effective mass), so a
zero-stiffness (compliant) axis has zero damping; its target follows the commanded trajectory
every tick, with no bound on how far it leads the arm. :data:`FRANKA_ROS_2018` is that point.

:data:`CELL_GAINS` is the cell's default, ``Gains()``: the defaults of the wire's
:class:`~compliant_cell.protocol.ImpedanceParams` (the cell's one default table), and the
master's speed along its line. A stiff setting (1500 N/m, 100 N m/rad: the stiff range
1000-2000 N/m, 50-150 N m/rad of industrial Cartesian impedance, beyond franka_ros's
reconfigure range), compliant axes damped with 20 N s/m and 1 N m s/rad, a null-space posture
stiffness of 10 N m/rad (not franka_ros's: 0 in 2018, 0.5 later; it holds the redundant
joint's self-motion), and a 10 mm bound on the master's lead, so a jammed push stays at 15 N,
under the 20 N Cartesian collision threshold at which franka_ros (2018) stops a Panda. The
sensitivity study (``cell study``) measures how the regions move from there to the franka_ros
point and over the joint and contact friction (docs/fidelity.md gives its figures). It is the
commands' default by cost, not because it reproduces the most of the paper's orderings: the
points that order Table II push with 4 N instead of 15 and their episodes take 4-7x longer.
``cell paper`` (``make run``) runs at :data:`LIBFRANKA_4N` instead, the operating point of the
stated rule (docs/fidelity.md).

A :class:`Gains` makes the parameters of an arm set up in a configuration (:meth:`Gains.params`);
its figures are checked against the message's bounds as it is made (``UserError``), not first by
a controller over the bus.

:data:`GAINS` names them for the command line (``--gains`` of ``cell run``, ``sweep``, ``paper``,
``study``, ``robustness`` and ``learner``).
"""

from __future__ import annotations

from dataclasses import dataclass, fields, replace
from typing import TYPE_CHECKING, Any

import numpy as np

from ..protocol.errors import UserError
from ..protocol.messages import ImpedanceParams
from .params import ParamError, check_fields

if TYPE_CHECKING:
    from .presets import ArmSetup, Axes

__all__ = ["Gains", "FRANKA_ROS_2018", "FRANKA_ROS_LARGEST", "CELL_GAINS", "CELL_4N_PUSH",
           "GAINS"]

#: The cell's one default table: the wire's defaults.
_DEFAULT = ImpedanceParams.model_construct()


@dataclass(frozen=True)
class Gains:
    """Stiffness of a stiff axis (``stiff_k_f`` N/m, ``stiff_k_theta`` N m/rad), the master's
    speed along its line (m/s) and, under their names, fields of
    :class:`~compliant_cell.protocol.ImpedanceParams` that every arm gets as they are: the
    damping ratio of ``2 ratio sqrt(k)`` on stiff axes, the damping of compliant
    (zero-stiffness) axes (N s/m, N m s/rad), the null-space posture stiffness (N m/rad), the
    bound on the master's lead along its line (m; ``None``: none), the smooth start. Every
    default is the message's (the stiff axes: its stiffness, the same on every axis), but the
    speed, which the message has for an arm at rest."""

    stiff_k_f: float = _DEFAULT.k_f[0][0]
    stiff_k_theta: float = _DEFAULT.k_theta[0][0]
    damping_ratio: float = _DEFAULT.damping_ratio
    compliant_damping_f: float = _DEFAULT.compliant_damping_f
    compliant_damping_theta: float = _DEFAULT.compliant_damping_theta
    nullspace_stiffness: float = _DEFAULT.nullspace_stiffness
    max_lead: float | None = _DEFAULT.max_lead
    #: The paper gives no speed; its fastest episode (E, Table II) takes 5 s for an insertion
    #: of a few cm: ~1 cm/s.
    speed: float = 0.01
    #: The master's line starts at rest and reaches ``speed`` with bounded acceleration and
    #: jerk (``control.motion.SpeedRamp``) instead of at full speed from its first tick. Off by
    #: default: the figures in docs/ are without it (and do not depend on it:
    #: ``bench/smooth_start.py``).
    smooth_start: bool = _DEFAULT.smooth_start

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
        # checked as the parameters of an arm stiff on every axis and moving
        try:
            check_fields("master", self._fields("tooltip", (), (), (0.0, 0.0, 1.0), self.speed,
                                                False))
        except ParamError as err:
            name = {"k_f": "stiff_k_f", "k_theta": "stiff_k_theta"}.get(err.field, err.field)
            given = f" = {getattr(self, name)!r}" if hasattr(self, name) else ""
            raise UserError(f"Gains.{name}{given} refused: {err.detail}") from None

    def params(self, setup: ArmSetup, axes: Axes) -> dict[str, Any]:
        """The :class:`~compliant_cell.protocol.ImpedanceParams` fields of an arm set up as
        ``setup`` (``ArmSetup()``: stiff on every axis at the tooltip, not moving) on the task's
        ``axes``, checked as its controller will check them (``UserError`` naming the field);
        fields it does not set keep the message's defaults."""
        speed = (self.speed if axes.speed is None else axes.speed) if setup.moves else 0.0
        params = self._fields(setup.coc, _axes(setup.compliant_translation, axes.translation),
                              _axes(setup.compliant_rotation, axes.rotation), axes.direction,
                              speed, setup.publish_tooltip)
        try:
            check_fields("master", params)
        except ParamError as err:
            raise UserError(f"the parameters of an arm with {setup.describe()}: "
                            f"{err.detail}") from None
        return params

    def _fields(self, coc: str, translation: tuple, rotation: tuple, direction, speed: float,
                publish_tooltip: bool) -> dict[str, Any]:
        return {"coc": coc,
                "k_f": _stiffness(self.stiff_k_f, translation).tolist(),
                "k_theta": _stiffness(self.stiff_k_theta, rotation).tolist(),
                **{name: getattr(self, name) for name in _AS_THEY_ARE},
                "direction": list(direction), "speed": speed,
                "publish_tooltip": publish_tooltip}


#: The fields of :class:`Gains` that are the message's own, given to every arm as they are.
_AS_THEY_ARE = tuple(f.name for f in fields(Gains)
                     if f.name in ImpedanceParams.model_fields and f.name != "speed")


def _stiffness(stiff: float, compliant_axes) -> np.ndarray:
    """``stiff * I`` with the given (orthogonal) axes made compliant (stiffness 0 along them)."""
    k = np.eye(3) * stiff
    for axis in compliant_axes:
        a = np.asarray(axis, dtype=float)
        a = a / np.linalg.norm(a)
        k = k - stiff * np.outer(a, a)
    return (k + k.T) / 2


def _axes(compliance, task: tuple) -> tuple:
    """The axes a compliance (``presets.Compliance``) makes compliant, ``task`` being the
    task's."""
    return task if compliance is True else () if compliance is False else compliance


FRANKA_ROS_2018 = Gains(stiff_k_f=200.0, stiff_k_theta=10.0, compliant_damping_f=0.0,
                        compliant_damping_theta=0.0, nullspace_stiffness=0.0, max_lead=None)
CELL_GAINS = Gains()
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
#: The operating point of the stated rule (docs/fidelity.md, "The operating point by a stated
#: rule"): the stiff axes at what libfranka's examples set for the robot's internal Cartesian
#: impedance (``setDefaultBehavior``: 3000 N/m, 300 N m/rad) and a 4 N push (a lead bound of
#: 1.33 mm). Measured (``scripts/operating_point.py``): the stiff axes give at most 0.12 of the
#: travel the analysis forbids at 6-10 deg on both signs, and every analysis case agrees with
#: the paper there; at 4 deg the wrist cases creep in (MuJoCo's soft contact friction); Table
#: II orders E < D < B on duration and both arms' joint distances. ``cell paper``'s default
#: (``make run``); the other commands' is :data:`CELL_GAINS`, since its 8 deg episodes take
#: 19-25 s against 3-5 s.
LIBFRANKA_4N = replace(CELL_GAINS, stiff_k_f=3000.0, stiff_k_theta=300.0, max_lead=4.0 / 3000.0)
#: The named settings, for the command line.
GAINS = {"cell": CELL_GAINS, "cell_4n_push": CELL_4N_PUSH, "franka_ros_2018": FRANKA_ROS_2018,
         "franka_ros_largest": FRANKA_ROS_LARGEST, "libfranka_4n": LIBFRANKA_4N}
