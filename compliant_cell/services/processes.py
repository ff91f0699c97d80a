"""Entry points of the services as processes: each opens one Zenoh session, runs until told to
stop (SIGINT/SIGTERM, or a ``shutdown`` episode control for the sim) and closes cleanly."""

from __future__ import annotations

import json
import logging
import sys
import threading
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ..controllers.registry import make_controller
from ..protocol import BusConfig, endpoint_in_use, open_node, serve_until_signal
from ..protocol.errors import UserError
from ..sim_cell.service import SimConfig, SimService

__all__ = ["sim_main", "ControllerConfig", "controller_main"]

log = logging.getLogger("compliant_cell")


def sim_main(bus: BusConfig, config: SimConfig) -> int:
    taken = endpoint_in_use(bus.listen)
    if taken:
        raise UserError(f"{taken} is in use (another cell's sim or router?): nothing started")
    node = open_node(bus, "sim")
    try:
        sim = SimService(node, config)

        def serve(_stop: threading.Event) -> None:  # a signal ends the sim's own loop
            log.info("sim: cell %r, %s mode, listening on %s", bus.cell_id, config.mode,
                     ",".join(bus.listen) or "-")
            sim.serve()

        serve_until_signal(serve, on_signal=sim.request_shutdown)
        print(json.dumps({"sim": "exit", "episodes": sim.episode, **sim.totals()}),
              file=sys.stderr, flush=True)
    finally:
        node.close()
    return 0


@dataclass(frozen=True)
class ControllerConfig:
    """A controller process: the controller ``kind`` (a name of ``controllers.registry``) for
    ``arm``, announced as ``service`` (default: the arm), writing the commands it sent to
    ``log_path`` (``.npz``) at exit, with the controller's own keywords ``options``
    (``status_every``, ``max_jump``, ``max_jump_rot`` for the impedance controller)."""

    kind: str
    arm: str
    service: str | None = None
    log_path: str | None = None
    options: dict[str, Any] = field(default_factory=dict)


def controller_main(bus: BusConfig, cfg: ControllerConfig) -> int:
    """Run the controller ``cfg`` describes until a signal."""
    kind, arm, service, log_path = cfg.kind, cfg.arm, cfg.service or cfg.arm, cfg.log_path
    node = open_node(bus, service)

    def serve(stop: threading.Event):
        ctl = make_controller(kind, node, arm, keep_log=log_path is not None, **cfg.options)
        log.info("%s: %s controller of the %s arm", service, kind, arm)
        stop.wait()
        return ctl

    try:
        ctl = serve_until_signal(serve)
    finally:
        node.close()
    if log_path:
        ticks = np.array([t for t, _ in ctl.sent], dtype=np.int64)
        taus = np.array([tau for _, tau in ctl.sent], dtype=float).reshape(-1, 7)
        np.savez(log_path, tick=ticks, tau=taus)
    return 0
