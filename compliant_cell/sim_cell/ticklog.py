"""The per-tick log of an episode (``SimConfig.tick_log``): what each arm was commanded and
applied, its joints and its flange, written as one ``.npz`` when the episode ends."""

from __future__ import annotations

import os

import numpy as np

from ..protocol.messages import ARMS
from .physics import Cell

__all__ = ["TickLog"]


class TickLog:
    """Per-tick log of one episode: what each arm was commanded and applied."""

    def __init__(self) -> None:
        self.rows: dict[str, list] = {a: [] for a in ARMS}

    def add(self, arm, tick, cmd, tau, applied, cell: Cell) -> None:
        h = cell.arms[arm]
        self.rows[arm].append((tick, -1 if cmd is None else cmd.tick,
                               -1 if cmd is None else cmd.seq, np.array(tau, dtype=float),
                               applied.copy(), cell.data.qpos[h.qpos].copy(),
                               cell.data.site_xpos[h.flange_site].copy()))

    def save(self, path: str) -> None:
        arrays = {}
        for arm, rows in self.rows.items():
            if not rows:
                continue
            cols = list(zip(*rows, strict=True))
            for name, col in zip(("tick", "cmd_tick", "cmd_seq", "tau_cmd", "tau_applied", "q",
                                  "flange_xyz"), cols, strict=True):
                arrays[f"{arm}/{name}"] = np.array(col)
        tmp = f"{path}.tmp.npz"
        np.savez(tmp, **arrays)
        os.replace(tmp, path)
