"""Checking impedance parameters before a controller applies them: the wire's
:class:`~compliant_cell.protocol.ImpedanceParams` in, :class:`ControlParams` for the law out. A
new parameter is a field of the message and a line here (and where the law uses it)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..protocol.errors import UserError
from ..protocol.messages import COCS, ImpedanceParams
from .gains import MAX_SPEED
from .impedance import ImpedanceGains

__all__ = ["ParamError", "ControlParams", "check_params", "MAX_K_F", "MAX_K_THETA"]

#: Largest stiffness eigenvalues accepted (N/m, N m/rad). Not Franka's figures: bounds chosen so
#: the 1 kHz loop stays well inside its stability margin with the Panda's effective end-effector
#: mass (~1-3 kg: omega dt < 0.1), and above the 1000-2000 N/m, 50-150 N m/rad used for stiff axes.
MAX_K_F = 5000.0
MAX_K_THETA = 500.0
#: Largest null-space stiffness accepted (N m/rad): franka_ros's dynamic-reconfigure maximum.
MAX_K_NULL = 100.0



class ParamError(UserError):
    """Parameters refused; the message names the arm, the field and why."""


@dataclass(frozen=True)
class ControlParams:
    """Validated parameters of one arm, ready for the control loop."""

    version: int
    coc: str
    gains: ImpedanceGains
    direction: np.ndarray
    speed: float
    max_lead: float | None  # m; None: no bound
    nullspace_stiffness: float = 0.0  # N m/rad
    publish_tooltip: bool = False
    smooth_start: bool = False  # reach ``speed`` by a jerk-limited ramp


def _check_stiffness(arm: str, name: str, k, limit: float, unit: str) -> np.ndarray:
    k = np.asarray(k, dtype=float)
    if k.shape != (3, 3) or not np.all(np.isfinite(k)):
        raise ParamError(f"{arm}: {name} must be a finite 3x3 matrix")
    asym = float(np.abs(k - k.T).max())
    if asym > 1e-9 * max(1.0, float(np.abs(k).max())):
        raise ParamError(f"{arm}: {name} is not symmetric (largest |K - K^T| entry {asym:g})")
    w = np.linalg.eigvalsh(k)
    if w.min() < -1e-9 * max(1.0, float(w.max())):
        raise ParamError(f"{arm}: {name} is not positive semi-definite "
                         f"(eigenvalue {w.min():g} {unit})")
    if w.max() > limit:
        raise ParamError(f"{arm}: {name} eigenvalue {w.max():g} {unit} exceeds {limit:g}")
    return k


def check_params(arm: str, p: ImpedanceParams) -> ControlParams:
    """Validate every field of ``p``; raise :class:`ParamError` naming ``arm``, the field and
    what is wrong."""
    if p.coc not in COCS:
        raise ParamError(f"{arm}: unknown CoC {p.coc!r}: one of {', '.join(COCS)}")
    k_f = _check_stiffness(arm, "k_f", p.k_f, MAX_K_F, "N/m")
    k_theta = _check_stiffness(arm, "k_theta", p.k_theta, MAX_K_THETA, "N m/rad")
    for name, value, hi in (("damping_ratio", p.damping_ratio, 5.0),
                            ("compliant_damping_f", p.compliant_damping_f, 500.0),
                            ("compliant_damping_theta", p.compliant_damping_theta, 50.0),
                            ("speed", p.speed, MAX_SPEED),
                            ("nullspace_stiffness", p.nullspace_stiffness, MAX_K_NULL),
                            ("max_lead", 0.0 if p.max_lead is None else p.max_lead, 0.05)):
        if not (np.isfinite(value) and 0 <= value <= hi):
            raise ParamError(f"{arm}: {name} must be in [0, {hi:g}], got {value}")
    d = np.asarray(p.direction, dtype=float)
    norm = float(np.linalg.norm(d))
    if d.shape != (3,) or not abs(norm - 1.0) < 1e-6:
        raise ParamError(f"{arm}: direction must be a unit 3-vector, |v_d| = {norm:.6g}")
    gains = ImpedanceGains.from_stiffness(k_f, k_theta, p.damping_ratio, p.compliant_damping_f,
                                          p.compliant_damping_theta)
    return ControlParams(version=p.version, coc=p.coc, gains=gains, direction=d / norm,
                         speed=float(p.speed),
                         max_lead=None if p.max_lead is None else float(p.max_lead),
                         nullspace_stiffness=float(p.nullspace_stiffness),
                         publish_tooltip=bool(p.publish_tooltip),
                         smooth_start=bool(p.smooth_start))
