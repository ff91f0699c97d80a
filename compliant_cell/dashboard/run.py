"""``cell dashboard``: the dashboard as a process."""

from __future__ import annotations

import json
import logging
import sys
import threading
from dataclasses import dataclass, field

from ..protocol import BusConfig, open_node, serve_until_signal
from .bridge import DashboardConfig
from .service import GRPC_PORT, WEB_PORT, DashboardService, open_recording

__all__ = ["DashboardRun", "dashboard_main"]

log = logging.getLogger("compliant_cell.dashboard")


@dataclass(frozen=True)
class DashboardRun:
    """The dashboard process: where the recording goes (a file ``save``, a spawned viewer, a
    web viewer on localhost at ``web_ports``: page, data), the viewer's memory limit, and what
    the bridge logs how often (``config``)."""

    save: str | None = None
    spawn: bool = False
    serve_web: bool = False
    memory_limit: str = "1GB"
    config: DashboardConfig = field(default_factory=DashboardConfig)
    web_ports: tuple[int, int] = (WEB_PORT, GRPC_PORT)


def dashboard_main(bus: BusConfig, run: DashboardRun) -> int:
    save, spawn, serve_web, memory_limit = run.save, run.spawn, run.serve_web, run.memory_limit
    config, web_ports = run.config, run.web_ports
    rec = open_recording(bus.cell_id, save=save, spawn=spawn, serve_web=serve_web,
                         memory_limit=memory_limit, web_port=web_ports[0],
                         grpc_port=web_ports[1])
    node = open_node(bus, "dashboard")

    def serve(stop: threading.Event) -> DashboardService:
        dash = DashboardService(node, rec, config)
        log.info("dashboard: recording cell %r%s", bus.cell_id, f" to {save}" if save else "")
        stop.wait()
        return dash

    try:
        dash = serve_until_signal(serve)
    finally:
        node.close()  # no more samples; then log what is queued and close the file properly
    dash.close()
    rec.disconnect()
    print(json.dumps({"dashboard": "exit", "states_logged": dash.bridge.logged_states,
                      "dropped": dash.dropped}), file=sys.stderr, flush=True)
    return 0
