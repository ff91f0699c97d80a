"""Configurations A-E of the paper (section IV), and F, its future work, as data, and the
parameters they give each arm.

The axes are the ones the paper learned from its demonstration: motion along tool z, compliance
in translation along tool x and in rotation about tool y (:data:`PAPER_AXES`), until the learner
provides its own (``Axes``).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from pydantic import ValidationError

from ..protocol.messages import LearnedSummary
from .gains import CELL_GAINS, Gains

__all__ = ["Axes", "PAPER_AXES", "ArmSetup", "Configuration", "CONFIGS", "arm_params",
           "setup_params"]


@dataclass(frozen=True)
class Axes:
    """Learned (or given) task axes in the tool frame: unit direction of motion, the
    compliant translation and rotation axes, and the speed along the direction (m/s; ``None``:
    the gains' speed)."""

    direction: tuple[float, float, float] = (0.0, 0.0, 1.0)
    translation: tuple[tuple[float, float, float], ...] = ((1.0, 0.0, 0.0),)
    rotation: tuple[tuple[float, float, float], ...] = ((0.0, 1.0, 0.0),)
    speed: float | None = None

    @classmethod
    def from_learned(cls, learned: object) -> Axes:
        """The axes of a learner result (``cell learn --json``, read from JSON): its shape is
        the learner's own (:class:`~compliant_cell.protocol.messages.LearnedSummary`, the
        fields ``cell learn`` adds beside), its axes unit vectors and its speed positive;
        ``ValueError`` saying what is not. The controllers have no rotation feed-forward: a
        learned desired rotation is refused, not silently dropped."""
        if not isinstance(learned, dict):
            raise ValueError(f"not a learner result: a JSON object, not {_json_kind(learned)}")
        try:
            summary = LearnedSummary.model_validate(
                {k: v for k, v in learned.items() if k in LearnedSummary.model_fields},
                strict=True)
        except ValidationError as err:
            first = err.errors(include_input=False)[0]
            where = ".".join(str(p) for p in first["loc"])
            more = f" (and {err.error_count() - 1} more)" if err.error_count() > 1 else ""
            raise ValueError(f"not a learner result: {where}: {first['msg']}{more}") from None
        if summary.rotation_direction is not None:
            raise ValueError("the demonstration taught a desired rotation, which these "
                             "controllers cannot follow (no rotation feed-forward)")
        for name, vectors in (("direction", [summary.direction]),
                              ("compliant_translation", summary.compliant_translation),
                              ("compliant_rotation", summary.compliant_rotation)):
            if any(abs(np.linalg.norm(v) - 1.0) > 1e-3 for v in vectors):
                raise ValueError(f"not a learner result: {name} is not a unit vector")
        if summary.speed_mps <= 0:
            raise ValueError(f"not a learner result: speed_mps must be > 0, got "
                             f"{summary.speed_mps}")
        return cls(direction=tuple(summary.direction),
                   translation=tuple(tuple(a) for a in summary.compliant_translation),
                   rotation=tuple(tuple(a) for a in summary.compliant_rotation),
                   speed=summary.speed_mps)


def _json_kind(value: object) -> str:
    """What a JSON value is, in JSON's words (``an array``, ``null``...)."""
    if value is None:
        return "null"
    if isinstance(value, bool):
        return "true" if value else "false"
    kinds = ((str, "a string"), ((int, float), "a number"), (list, "an array"))
    return next((word for types, word in kinds if isinstance(value, types)),
                type(value).__name__)


PAPER_AXES = Axes()


@dataclass(frozen=True)
class ArmSetup:
    coc: str = "tooltip"
    compliant_translation: bool = False
    compliant_rotation: bool = False
    moves: bool = False
    publish_tooltip: bool = False


@dataclass(frozen=True)
class Configuration:
    name: str
    description: str
    master: ArmSetup
    slave: ArmSetup = field(default_factory=ArmSetup)

    def arm(self, arm: str) -> ArmSetup:
        return self.master if arm == "master" else self.slave


CONFIGS: dict[str, Configuration] = {c.name: c for c in (
    Configuration("A", "master compliant in translation and rotation at the wrist",
                  ArmSetup("wrist", True, True, moves=True)),
    Configuration("B", "master compliant in translation and rotation at the tooltip",
                  ArmSetup("tooltip", True, True, moves=True)),
    Configuration("C", "slave compliant in translation and rotation at the tooltip",
                  ArmSetup("tooltip", moves=True), ArmSetup("tooltip", True, True)),
    Configuration("D", "both compliant in rotation only, at the tooltip",
                  ArmSetup("tooltip", False, True, moves=True), ArmSetup("tooltip", False, True)),
    Configuration("E", "both compliant in translation and rotation at the tooltip",
                  ArmSetup("tooltip", True, True, moves=True), ArmSetup("tooltip", True, True)),
    # the paper's future work: the slave's CoC follows the master's tooltip during the motion
    Configuration("F", "as E, the slave's CoC following the master's tooltip",
                  ArmSetup("tooltip", True, True, moves=True, publish_tooltip=True),
                  ArmSetup("other_tooltip", True, True)),
)}


def _stiffness(stiff: float, compliant_axes) -> np.ndarray:
    """``stiff * I`` with the given axes made compliant (stiffness 0 along them)."""
    k = np.eye(3) * stiff
    for axis in compliant_axes:
        a = np.asarray(axis, dtype=float)
        a = a / np.linalg.norm(a)
        k = k - stiff * np.outer(a, a)
    return (k + k.T) / 2


def arm_params(config: Configuration, arm: str, axes: Axes = PAPER_AXES,
               gains: Gains = CELL_GAINS) -> dict:
    """The :class:`~compliant_cell.protocol.ImpedanceParams` fields of ``arm`` in ``config``.

    Both arms use the same matrices, each in its own tool frame (paper section III-B).
    """
    return setup_params(config.arm(arm), axes, gains)


def setup_params(setup: ArmSetup, axes: Axes = PAPER_AXES, gains: Gains = CELL_GAINS) -> dict:
    """The :class:`~compliant_cell.protocol.ImpedanceParams` fields of an arm set up as
    ``setup`` (``ArmSetup()``: stiff on every axis at the tooltip, not moving); fields it does
    not set keep the message's defaults."""
    g = gains  # a short name for the table below
    return {
        "coc": setup.coc,
        "k_f": _stiffness(g.stiff_k_f, axes.translation if setup.compliant_translation else ())
        .tolist(),
        "k_theta": _stiffness(g.stiff_k_theta, axes.rotation if setup.compliant_rotation else ())
        .tolist(),
        "damping_ratio": g.damping_ratio,
        "compliant_damping_f": g.compliant_damping_f,
        "compliant_damping_theta": g.compliant_damping_theta,
        "nullspace_stiffness": g.nullspace_stiffness,
        "direction": list(axes.direction),
        "speed": (g.speed if axes.speed is None else axes.speed) if setup.moves else 0.0,
        "max_lead": g.max_lead,
        "publish_tooltip": setup.publish_tooltip,
        **({"smooth_start": True} if g.smooth_start else {}),
    }
