"""Checking impedance parameters before a controller applies them: the wire's
:class:`~compliant_cell.protocol.ImpedanceParams` in, :class:`ControlParams` for the law out.

The message is the parameters' one definition: each field's type, bounds and default (the
cell's) are its, checked by decoding. Here is only what no field can say: the stiffness
matrices symmetric, positive semi-definite and no eigenvalue above their entries' bound, the
direction a unit vector. A new parameter is a field of the message and a line where the law
uses it: :class:`ControlParams` carries every field of the message it was checked from.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import make_dataclass
from typing import Any

import numpy as np
from pydantic import ValidationError

from ..protocol.errors import UserError
from ..protocol.messages import MAX_K_F, MAX_K_THETA, ImpedanceParams
from .impedance import ImpedanceGains

__all__ = ["ParamError", "ControlParams", "check_params", "check_fields"]


class ParamError(UserError):
    """Parameters refused: ``arm: detail``, the detail naming the field (``field``) and why."""

    def __init__(self, arm: str, field: str, detail: str):
        super().__init__(f"{arm}: {detail}")
        self.field, self.detail = field, detail


#: Checked parameters of one arm, ready for the control loop: a frozen dataclass of every field
#: of the message as it came (by the field's name; ``version`` 0: an arm's own before it was sent
#: any), ``direction`` as a unit array, and ``gains``, the stiffness and damping matrices of
#: eq. 1. Made from the message's fields, so that a new one is here without a line of its own
#: (and read in a tick as fast as a plain attribute: slots).
ControlParams = make_dataclass(
    "ControlParams", [*((name, Any) for name in ImpedanceParams.model_fields),
                      ("gains", ImpedanceGains)],
    frozen=True, slots=True)
ControlParams.__module__ = __name__


def _check_stiffness(arm: str, name: str, k: list, limit: float, unit: str) -> np.ndarray:
    k = np.asarray(k, dtype=float)
    asym = float(np.abs(k - k.T).max())
    if asym > 1e-9 * max(1.0, float(np.abs(k).max())):
        raise ParamError(arm, name, f"{name} is not symmetric (largest |K - K^T| entry "
                                    f"{asym:g})")
    w = np.linalg.eigvalsh(k)
    if w.min() < -1e-9 * max(1.0, float(w.max())):
        raise ParamError(arm, name, f"{name} is not positive semi-definite (eigenvalue "
                                    f"{w.min():g} {unit})")
    if w.max() > limit:
        raise ParamError(arm, name, f"{name} eigenvalue {w.max():g} {unit} exceeds {limit:g}")
    return k


def check_params(arm: str, p: ImpedanceParams) -> ControlParams:
    """Check what the fields of ``p`` (a decoded message: each field within its bounds) do not
    say; raise :class:`ParamError` naming ``arm``, the field and what is wrong."""
    k_f = _check_stiffness(arm, "k_f", p.k_f, MAX_K_F, "N/m")
    k_theta = _check_stiffness(arm, "k_theta", p.k_theta, MAX_K_THETA, "N m/rad")
    d = np.asarray(p.direction, dtype=float)
    norm = float(np.linalg.norm(d))
    if not abs(norm - 1.0) < 1e-6:
        raise ParamError(arm, "direction",
                         f"direction must be a unit 3-vector, |v_d| = {norm:.6g}")
    gains = ImpedanceGains.from_stiffness(k_f, k_theta, p.damping_ratio, p.compliant_damping_f,
                                          p.compliant_damping_theta)
    return ControlParams(**{**dict(p), "direction": d / norm, "gains": gains})


def check_fields(arm: str, fields: Mapping[str, Any]) -> ControlParams:
    """The fields of an :class:`ImpedanceParams` for ``arm`` checked as its controller would
    check them once decoded, without a bus: the message's own bounds, then
    :func:`check_params`; :class:`ParamError` naming the first field at fault."""
    try:
        message = ImpedanceParams(sender="check", arm=arm, version=1, **fields)
    except ValidationError as err:
        first = err.errors(include_input=False)[0]
        loc = first["loc"]
        raise ParamError(arm, str(loc[0]) if loc else "",
                         f"{'.'.join(map(str, loc)) or '<root>'}: {first['msg']}") from None
    return check_params(arm, message)
