"""The controllers a cell can run for an arm, by name. An explicit table, no registration by
import side effect."""

from __future__ import annotations

from ..protocol import Node

__all__ = ["CONTROLLERS", "make_controller"]

#: name -> (module, class, one-line description)
CONTROLLERS = {
    "impedance": ("compliant_cell.services.impedance", "ImpedanceController",
                  "Cartesian impedance at a chosen CoC (paper eq. 1-2)"),
    "hold": ("compliant_cell.services.hold", "HoldController",
             "joint-space hold of the pose the episode started in"),
}


def make_controller(name: str, node: Node, arm: str, keep_log: bool = False, **options):
    """Build the controller ``name`` for ``arm`` on ``node`` (``options``: its own keywords,
    e.g. ``status_every`` for the impedance controller)."""
    import importlib

    try:
        module, cls, _ = CONTROLLERS[name]
    except KeyError:
        raise ValueError(f"unknown controller {name!r}: one of {', '.join(CONTROLLERS)}") from None
    factory = getattr(importlib.import_module(module), cls)
    return factory(node, arm, keep_log=keep_log, **options)
