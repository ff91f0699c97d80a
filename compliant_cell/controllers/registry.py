"""The controllers a cell can run for an arm, by name. An explicit table, no registration by
import side effect."""

from __future__ import annotations

from dataclasses import dataclass

from ..protocol import Node
from ..protocol.errors import UserError
from .hold import HoldController
from .impedance import ImpedanceController

__all__ = ["ControllerKind", "CONTROLLERS", "make_controller"]


@dataclass(frozen=True)
class ControllerKind:
    """A controller by name: its class (built as ``factory(node, arm, keep_log=..., **options)``)
    and a one-line description (``cell controller --help``)."""

    factory: type
    description: str


CONTROLLERS: dict[str, ControllerKind] = {
    "impedance": ControllerKind(ImpedanceController,
                                "Cartesian impedance at a chosen CoC (paper eq. 1-2)"),
    "hold": ControllerKind(HoldController, "joint-space hold of the pose the episode started in"),
}


def make_controller(name: str, node: Node, arm: str, keep_log: bool = False, **options):
    """Build the controller ``name`` for ``arm`` on ``node`` (``options``: its own keywords,
    e.g. ``status_every`` for the impedance controller)."""
    try:
        kind = CONTROLLERS[name]
    except KeyError:
        raise UserError(f"unknown controller {name!r}: one of {', '.join(CONTROLLERS)}") from None
    return kind.factory(node, arm, keep_log=keep_log, **options)
