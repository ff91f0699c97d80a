"""The fused runner: sim and both controllers in one process on the in-memory bus.

Every message still goes through the codec and validation; only the transport differs from a
run over Zenoh, so a lockstep episode here equals, bit for bit, the same episode over processes.
"""

from __future__ import annotations

from ..protocol import MemoryHub, Node
from ..protocol.messages import ARMS
from ..sim_cell.service import SimConfig, SimService
from .hold import HoldController

__all__ = ["FusedCell", "run_fused"]


class FusedCell:
    """A sim and one hold controller per arm on one :class:`MemoryHub`."""

    def __init__(self, config: SimConfig | None = None, cell_id: str = "fused",
                 keep_log: bool = False):
        self.hub = MemoryHub()
        self.nodes: list[Node] = []
        self.controllers = {
            arm: HoldController(self._node(cell_id, arm), arm, keep_log=keep_log) for arm in ARMS
        }
        self.sim = SimService(self._node(cell_id, "sim"), config)

    def _node(self, cell_id: str, service: str) -> Node:
        node = Node(self.hub.transport(), cell_id, service)
        self.nodes.append(node)
        return node

    def run(self, ticks: int | None, angle_deg: float = 0.0, seed: int = 0,
            until_outcome: bool = False) -> dict:
        """Reset (with the seeded noise, as a ``reset`` over the wire does) and run."""
        self.sim.reset_noisy(angle_deg, seed)
        return self.sim.run_episode(ticks, until_outcome)

    def close(self) -> None:
        for node in reversed(self.nodes):
            node.close()


def run_fused(ticks: int, angle_deg: float = 0.0, seed: int = 0,
              config: SimConfig | None = None) -> dict:
    fused = FusedCell(config)
    try:
        return fused.run(ticks, angle_deg, seed)
    finally:
        fused.close()
