"""Geometry of the workpieces and their mounting: shared knowledge of the cell, as a Panda user
configures a tool (its TCP offset) on the real robot. The sim builds them from it; controllers
take their tooltip offsets from it.

Paper, section IV: PVC peg of radius 16.5 mm, length 80 mm with a rounded tip; 0.25 mm clearance.
"""

from __future__ import annotations

import numpy as np

__all__ = [
    "PEG_RADIUS", "PEG_LENGTH", "PEG_FILLET", "HOLE_RADIUS", "HOLE_DEPTH", "HOLE_WALL", "ADAPTER",
    "BACK_PLATE", "TOOLTIP_OFFSET", "HOLE_MOUTH_OFFSET", "TOOLTIP_OFFSETS", "BASE_DISTANCE",
    "PLACEMENTS", "base_to_base",
]

PEG_RADIUS = 0.0165  # m, paper
PEG_LENGTH = 0.080  # m, paper
#: Radius of the rounded edge of the peg's tip (m). The paper says "rounded tip" and no more; we
#: take a 3 mm fillet, as a turned PVC part would have. It matters: a tilted peg wedges when
#: l sin(t) + 2 r cos(t) = 2 R (l: cylinder inside the hole), so the lever of the contact at the
#: mouth, which turns a compliant peg into line, is about l + fillet. A full hemisphere (a
#: capsule, ``SceneOptions(tip_fillet=None)``) wedges with that lever nearly cancelled by the
#: tip's own contact: measured, it jams every configuration at 8 degrees.
PEG_FILLET = 0.003
HOLE_RADIUS = PEG_RADIUS + 0.00025  # m: 0.25 mm clearance, paper
HOLE_DEPTH = 0.055  # m: deeper than the 30 mm the success criterion needs; not in the paper
HOLE_WALL = 0.010  # m: radial wall thickness; not in the paper
ADAPTER = 0.010  # m: flange-to-workpiece adapter plate; not in the paper
BACK_PLATE = 0.005  # m: closed end of the hole block
TOOLTIP_OFFSET = ADAPTER + PEG_LENGTH  # m: peg tip along the master's flange z
HOLE_MOUTH_OFFSET = ADAPTER + BACK_PLATE + HOLE_DEPTH  # m: hole mouth along the slave's flange z
#: Tooltip of each arm along its flange z axis (m).
TOOLTIP_OFFSETS = {"master": TOOLTIP_OFFSET, "slave": HOLE_MOUTH_OFFSET}


# --- the cell's layout (a calibration both the sim and the controllers know) ------------------
#: Distance between the two bases (m). The paper's Fig. 4 shows two Pandas side by side on one
#: table, the master (peg) on the left, the slave (hole) on the right; franka_ros's
#: ``dual_panda`` description places two arms 1 m apart, both facing +x, as here.
BASE_DISTANCE = 1.0
#: Each arm's base in the world: position (m) and yaw about world z (rad). World x points
#: forward (both arms face it), y to the left, z up: the master is the left arm.
PLACEMENTS = {"master": ((0.0, BASE_DISTANCE / 2, 0.0), 0.0),
              "slave": ((0.0, -BASE_DISTANCE / 2, 0.0), 0.0)}


def base_to_base(src: str, dst: str) -> tuple[np.ndarray, np.ndarray]:
    """Rotation and translation taking a point in ``src``'s base frame to ``dst``'s."""
    def pose(arm):
        (x, y, z), yaw = PLACEMENTS[arm]
        c, s = np.cos(yaw), np.sin(yaw)
        return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]]), np.array([x, y, z])

    r_s, p_s = pose(src)
    r_d, p_d = pose(dst)
    return r_d.T @ r_s, r_d.T @ (p_s - p_d)
