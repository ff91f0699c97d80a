"""``cell dashboard``: the dashboard as a process.

Its sinks are flags of its own, not Rerun's ``rr.script_add_args``/``rr.script_setup``: Rerun's
``--connect`` is the bus's, and ``script_setup`` has neither the recording's batching nor the
web viewer's ports (docs/experiments.md says what each of them lacks)."""

from __future__ import annotations

import json
import logging
import sys
import threading
from dataclasses import dataclass, field

from ..protocol import BusConfig, open_node, serve_until_signal
from .bridge import DashboardConfig
from .service import GRPC_PORT, MEMORY_LIMIT, WEB_PORT, DashboardService, open_recording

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
    memory_limit: str = MEMORY_LIMIT
    config: DashboardConfig = field(default_factory=DashboardConfig)
    web_ports: tuple[int, int] = (WEB_PORT, GRPC_PORT)


def dashboard_main(bus: BusConfig, run: DashboardRun) -> int:
    web_port, grpc_port = run.web_ports
    rec = open_recording(bus.cell_id, save=run.save, spawn=run.spawn, serve_web=run.serve_web,
                         memory_limit=run.memory_limit, web_port=web_port, grpc_port=grpc_port)
    node = open_node(bus, "dashboard")

    def serve(stop: threading.Event) -> DashboardService:
        dash = DashboardService(node, rec, run.config)
        log.info("dashboard: recording cell %r%s", bus.cell_id,
                 f" to {run.save}" if run.save else "")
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
