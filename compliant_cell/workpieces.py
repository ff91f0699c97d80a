"""Geometry of the workpieces and their mounting: shared knowledge of the cell, as a Panda user
configures a tool (its TCP offset) on the real robot. The sim builds them from it; controllers
take their tooltip offsets from it.

Paper, section IV: PVC peg of radius 16.5 mm, length 80 mm with a rounded tip; 0.25 mm clearance.
"""

from __future__ import annotations

__all__ = [
    "PEG_RADIUS", "PEG_LENGTH", "HOLE_RADIUS", "HOLE_DEPTH", "HOLE_WALL", "ADAPTER",
    "BACK_PLATE", "TOOLTIP_OFFSET", "HOLE_MOUTH_OFFSET", "TOOLTIP_OFFSETS",
]

PEG_RADIUS = 0.0165  # m, paper
PEG_LENGTH = 0.080  # m, paper; the rounded tip is modelled as a hemisphere of the peg's radius
#   (a capsule): the paper gives no fillet radius, and the capsule's analytic contacts are robust.
#   A hemisphere lets a tilted peg enter deeper before it wedges than a small fillet would.
HOLE_RADIUS = PEG_RADIUS + 0.00025  # m: 0.25 mm clearance, paper
HOLE_DEPTH = 0.055  # m: deeper than the 30 mm the success criterion needs; not in the paper
HOLE_WALL = 0.010  # m: radial wall thickness; not in the paper
ADAPTER = 0.010  # m: flange-to-workpiece adapter plate; not in the paper
BACK_PLATE = 0.005  # m: closed end of the hole block
TOOLTIP_OFFSET = ADAPTER + PEG_LENGTH  # m: peg tip along the master's flange z
HOLE_MOUTH_OFFSET = ADAPTER + BACK_PLATE + HOLE_DEPTH  # m: hole mouth along the slave's flange z
#: Tooltip of each arm along its flange z axis (m).
TOOLTIP_OFFSETS = {"master": TOOLTIP_OFFSET, "slave": HOLE_MOUTH_OFFSET}
