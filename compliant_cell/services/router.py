"""``cell router``: a Zenoh router for a cell spread over processes or machines.

Services connect to it by endpoint (``--connect tcp/HOST:7447``, or ``CELL_CONNECT``); routers
of several machines can connect to each other (``--connect`` on one of them). It announces
itself as the service ``router`` of its cell, so ``cell health router`` can tell it is up.

A router that connects to another authenticates to it as ``router``, but the other proves
nothing back (Zenoh's user/password authentication goes one way), so this router's access
control would deny everything the other forwards. It admits the other by its Zenoh id
instead (:func:`..protocol.acl.router_acl`), learned from a client session of its own at
each endpoint it connects to; when the ids answering there change (that router went away,
or came back as a new process with a new id), it reopens its own session with the ids of
now: an id is trusted only while a router that has it is connected there.
"""

from __future__ import annotations

import logging
import threading
from dataclasses import replace
from typing import cast

from ..protocol import (
    BusConfig,
    Node,
    Unreachable,
    ZenohTransport,
    endpoint_in_use,
    open_node,
    serve_until_signal,
)
from ..protocol.acl import ROUTER
from ..protocol.errors import UserError

__all__ = ["router_main"]

log = logging.getLogger("compliant_cell")

#: How often the router looks at who answers at the endpoints it connects to (s): the longest
#: a router that went away keeps its id's admission, and a new one waits for its own.
WATCH_S = 0.25


class _Upstream:
    """A client session at each endpoint a router connects to, opened in the background (the
    other router may start later) and kept (Zenoh reconnects it): which routers answer there."""

    def __init__(self, bus: BusConfig, stop: threading.Event):
        self._stop = stop
        self._lock = threading.Lock()
        self._nodes: list[Node] = []
        for endpoint in bus.connect:
            probe = BusConfig(cell_id=bus.cell_id, mode="client", connect=(endpoint,),
                              keys=bus.keys, user=ROUTER)
            threading.Thread(target=self._open, args=(probe,), name=f"upstream-{endpoint}",
                             daemon=True).start()

    def _open(self, probe: BusConfig) -> None:
        try:
            node = open_node(probe, "router-upstream", abandon=self._stop.is_set)
        except Unreachable:  # stopping
            return
        with self._lock:
            if self._stop.is_set():
                node.close()
                return
            self._nodes.append(node)

    def routers(self) -> tuple[str, ...]:
        """The Zenoh ids of the routers answering at the endpoints now."""
        with self._lock:
            return tuple(sorted({z for node in self._nodes
                                 for z in cast(ZenohTransport, node.transport).routers()}))

    def close(self) -> None:
        with self._lock:
            nodes, self._nodes = self._nodes, []
        for node in nodes:
            node.close()


def router_main(bus: BusConfig) -> int:
    if bus.mode != "router":
        raise UserError(f"cell router runs a Zenoh router: --mode must be router, not {bus.mode}")
    if not bus.listen:
        raise UserError("cell router needs an endpoint to listen on (--listen tcp/0.0.0.0:7447)")
    taken = endpoint_in_use(bus.listen)
    if taken:
        raise UserError(f"{taken} is in use (another cell's router?): nothing started")
    return serve_until_signal(lambda stop: _route(bus, stop))


def _route(bus: BusConfig, stop: threading.Event) -> int:
    """Route until ``stop``, reopening the session whenever the routers answering upstream
    change."""
    # an open cell has no access control: nothing to admit
    upstream = _Upstream(bus, stop) if bus.connect and bus.keys is not None else None
    try:
        routers = upstream.routers() if upstream else ()
        while not stop.is_set():
            node = open_node(replace(bus, routers=routers), "router")
            try:
                node.announce()  # routers of one cell on several machines: not exclusive
                log.info("router: cell %r, listening on %s%s", bus.cell_id, ",".join(bus.listen),
                         f", connecting to {','.join(bus.connect)}" if bus.connect else "")
                while not stop.wait(WATCH_S):
                    now = upstream.routers() if upstream else ()
                    if now != routers:
                        log.info("router: %s at %s: reopening", f"router {', '.join(now)} "
                                 "answers" if now else "no router answers any more",
                                 ",".join(bus.connect))
                        routers = now
                        break
            finally:
                node.close()
    finally:
        stop.set()
        if upstream:
            upstream.close()
    return 0
