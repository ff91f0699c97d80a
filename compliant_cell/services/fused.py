"""The fused runner: the sim and both controllers in one process on the in-memory bus.

Every message is validated as it is made, as over Zenoh; the messages of every tick are handed
over as those objects rather than encoded and decoded again (the JSON round trip is lossless, so
nothing changes but the time), so a lockstep episode here equals, bit for bit, the same episode
over processes.
"""

from __future__ import annotations

import threading

from ..controllers.registry import make_controller
from ..protocol import MemoryHub, Node
from ..protocol.messages import ARMS
from ..sim_cell.client import CellClient
from ..sim_cell.service import SimConfig, SimService
from ..sim_cell.summary import EpisodeSummary

__all__ = ["FusedCell", "run_fused"]


class FusedCell:
    """A sim and one controller per arm (``controller``: a name from the registry) on one
    :class:`MemoryHub`. Drive it directly with :meth:`run`, or like a live cell with
    :meth:`client` after :meth:`serve_in_thread`."""

    def __init__(self, config: SimConfig | None = None, cell_id: str = "fused",
                 controller: str = "hold", keep_log: bool = False,
                 options: dict[str, dict] | None = None):
        """``options``: per arm, further keywords of its controller (``status_every``)."""
        self.hub = MemoryHub(messages=True)
        self.cell_id = cell_id
        self.nodes: list[Node] = []
        self.controllers = {
            arm: make_controller(controller, self.add_node(arm), arm, keep_log=keep_log,
                                 **(options or {}).get(arm, {}))
            for arm in ARMS
        }
        self.sim = SimService(self.add_node("sim"), config)
        self._thread: threading.Thread | None = None

    def add_node(self, service: str) -> Node:
        """A node of another service on this cell's hub (a dashboard, a test client)."""
        node = Node(self.hub.transport(), self.cell_id, service)
        self.nodes.append(node)
        return node

    def run(self, ticks: int | None, angle_deg: float = 0.0, seed: int = 0,
            until_outcome: bool = False) -> EpisodeSummary:
        """Reset (with the seeded noise, as a ``reset`` over the wire does) and run."""
        self.sim.reset_noisy(angle_deg, seed)
        return self.sim.run_episode(ticks, until_outcome)

    def serve_in_thread(self) -> None:
        self._thread = threading.Thread(target=self.sim.serve, name="fused-sim", daemon=True)
        self._thread.start()

    def client(self, name: str = "client") -> CellClient:
        return CellClient(self.add_node(name))

    def close(self) -> None:
        if self._thread is not None:
            self.sim.shutdown_now()
            self._thread.join(30)
        for node in reversed(self.nodes):
            node.close()


def run_fused(ticks: int, angle_deg: float = 0.0, seed: int = 0,
              config: SimConfig | None = None) -> EpisodeSummary:
    fused = FusedCell(config)
    try:
        return fused.run(ticks, angle_deg, seed)
    finally:
        fused.close()
