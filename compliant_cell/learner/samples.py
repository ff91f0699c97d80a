"""The learner's input, :class:`Samples`, and its error: what a demonstration file gives the
method (``demo_file.Demo.samples``), kept apart from the method so that reading or writing a
recording does not load its numerical stack (scipy's filters, scikit-learn's PCA)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..protocol.errors import UserError

__all__ = ["LearnError", "Samples"]


class LearnError(UserError):
    """The demonstration cannot be learned from; the message says why."""



@dataclass(frozen=True)
class Samples:
    """The follower at the control rate. ``pos`` (N, 3) m and ``rot`` (N, 3, 3) are the CoC
    pose in the arm's base frame; ``wrench`` (N, 6) is the environment's wrench on the tool in
    the tool frame about the CoC (N, N m)."""

    t: np.ndarray
    pos: np.ndarray
    rot: np.ndarray
    wrench: np.ndarray
    #: How far ``wrench`` may be off where it is a model's (N, 6; ``None``: measured). A
    #: desired rotation needs the applied torque's work to exceed the work of this part (an
    #: estimate's friction model, :mod:`.wrench`).
    doubt: np.ndarray | None = None

    def __post_init__(self) -> None:
        n = len(self.t)
        shapes = {"pos": (n, 3), "rot": (n, 3, 3), "wrench": (n, 6)}
        if self.doubt is not None:
            shapes["doubt"] = (n, 6)
        for name, shape in shapes.items():
            value = getattr(self, name)
            if value.shape != shape:
                raise LearnError(f"{name} has shape {value.shape}, expected {shape}")
        if n < 10:
            raise LearnError(f"only {n} samples: a demonstration needs at least 10")
        for name in ("t", "pos", "rot", "wrench") + (("doubt",) if self.doubt is not None
                                                    else ()):
            if not np.all(np.isfinite(getattr(self, name))):
                raise LearnError(f"{name} holds non-finite values")
        if np.any(np.diff(self.t) <= 0):
            raise LearnError("time stamps are not strictly increasing")
