"""``cell router``: a Zenoh router for a cell spread over processes or machines.

Services connect to it by endpoint (``--connect tcp/HOST:7447``, or ``CELL_CONNECT``); routers
of several machines can connect to each other (``--connect`` on one of them). It announces
itself as the service ``router`` of its cell, so ``cell health router`` can tell it is up.
"""

from __future__ import annotations

import logging
import signal
import threading

from ..protocol import BusConfig, endpoint_in_use, open_node

__all__ = ["router_main"]

log = logging.getLogger("compliant_cell")


def router_main(bus: BusConfig) -> int:
    if bus.mode != "router":
        raise ValueError(f"cell router runs a Zenoh router: --mode must be router, not {bus.mode}")
    if not bus.listen:
        raise ValueError("cell router needs an endpoint to listen on (--listen tcp/0.0.0.0:7447)")
    taken = endpoint_in_use(bus.listen)
    if taken:
        raise ValueError(f"{taken} is in use (another cell's router?): nothing started")
    stop = threading.Event()
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda *_: stop.set())
    node = open_node(bus, "router")
    try:
        node.announce()  # routers of one cell on several machines are one cell: not exclusive
        log.info("router: cell %r, listening on %s%s", bus.cell_id, ",".join(bus.listen),
                 f", connected to {','.join(bus.connect)}" if bus.connect else "")
        stop.wait()
    finally:
        node.close()
    return 0
