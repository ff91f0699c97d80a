"""The plan of a reset by motion: joint waypoints that bring both arms from where they are to an
initial condition, the workpieces apart until the master's final approach along the hole axis.

Phases (each segment a rest-to-rest ruckig trajectory, :mod:`..control.motion`):

1. ``retract`` (only when the peg tip is within :data:`NEAR` of the hole's mouth, e.g. after an
   insertion): both tools back along their own axes by :data:`RETRACT`, the peg out of the hole;
2. ``transfer``: the slave to its initial pose, the master to the pre-approach pose, its tip
   :data:`APPROACH` before the mouth on the hole axis;
3. ``approach``: the master along the hole axis to the initial condition, in
   :data:`APPROACH_STEPS` segments through IK poses on the axis (a phase-synchronised segment is
   a straight line in joint space, not in space: over the whole 4 cm at once the tip strays
   0.9 mm from the axis, over 1 cm under 0.1 mm, tests/test_motion.py);
4. ``settle``: both hold for :data:`SETTLE`.

The plan needs the scene's kinematics (IK) and the arms' measured joints, as a cell's
orchestrator would have them from the robots' drivers; it never touches a simulation.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from functools import lru_cache

import mujoco
import numpy as np

from ..control.motion import MOTION_LIMITS, MotionLimits, plan_segment
from ..protocol.messages import ARMS
from .initial import InitialCondition, solve_flange_ik, solve_ik
from .scene import Scene, build_scene

__all__ = ["HOME", "RETRACT", "NEAR", "APPROACH", "APPROACH_STEPS", "SETTLE", "ResetPlan",
           "plan_reset"]

#: The home pose of both arms (rad): libfranka's examples' start pose ("ready": 0, -pi/4, 0,
#: -3pi/4, 0, pi/2, pi/4), tools pointing down, 1 m apart in this cell.
HOME = np.array([0.0, -np.pi / 4, 0.0, -3 * np.pi / 4, 0.0, np.pi / 2, np.pi / 4])
#: How far each tool backs off along its own axis before the transfer (m): the two together
#: (0.10 m) clear the hole's 55 mm depth.
RETRACT = 0.05
#: The retract runs when the peg tip is closer than this to the hole's mouth (m).
NEAR = 0.15
#: Standoff of the pre-approach pose along the hole axis (m), and the approach's segments.
APPROACH = 0.04
APPROACH_STEPS = 4
#: Rest at the end of a reset before the episode starts (s).
SETTLE = 0.3


@dataclass(frozen=True)
class ResetPlan:
    """Per arm the waypoints (rad) and when each segment starts (s from the reset's start);
    ``phases``: ``(name, start s, end s)``; ``duration``: the whole reset with its settle."""

    waypoints: dict[str, list[np.ndarray]]
    starts: dict[str, list[float]]
    phases: list[tuple[str, float, float]]
    duration: float

    def message_fields(self, arm: str) -> dict:
        """The fields of the arm's ``JointMotion`` (without arm, version, episode)."""
        return {"waypoints": [w.tolist() for w in self.waypoints[arm]],
                "starts_s": [round(t, 6) for t in self.starts[arm]]}


@lru_cache(maxsize=1)
def _scene() -> Scene:
    return build_scene()


def _tip_distance(scene: Scene, data: mujoco.MjData) -> float:
    tip = data.site_xpos[scene.arms["master"].tooltip_site]
    mouth = data.site_xpos[scene.arms["slave"].tooltip_site]
    return float(np.linalg.norm(tip - mouth))


def plan_reset(q_now: dict[str, np.ndarray], ic: InitialCondition,
               limits: MotionLimits = MOTION_LIMITS, scene: Scene | None = None) -> ResetPlan:
    """The reset from the joints ``q_now`` (rad, per arm) to ``ic``."""
    scene = scene or _scene()
    q_now = {a: np.asarray(q_now[a], float) for a in ARMS}
    data = mujoco.MjData(scene.model)
    for a, h in scene.arms.items():
        data.qpos[h.qpos] = q_now[a]
    mujoco.mj_kinematics(scene.model, data)
    way: dict[str, list[np.ndarray]] = {a: [] for a in ARMS}
    starts: dict[str, list[float]] = {a: [] for a in ARMS}
    at = dict(q_now)
    phases = []
    t = 0.0

    def phase(name: str, goals: dict[str, np.ndarray]) -> None:
        nonlocal t
        ends = []
        for a, goal in goals.items():
            seg = plan_segment(at[a], goal, limits)
            way[a].append(goal)
            starts[a].append(t)
            ends.append(seg.duration)
            at[a] = goal
        end = t + max(ends)
        phases.append((name, t, end))
        t = end

    if _tip_distance(scene, data) < NEAR:
        targets = {}
        for a, h in scene.arms.items():
            r = data.site_xmat[h.flange_site].reshape(3, 3).copy()
            targets[a] = (data.site_xpos[h.flange_site] - r[:, 2] * RETRACT, r)
        qpos = solve_flange_ik(scene, targets, q_now, what="the retract")
        phase("retract", {a: qpos[h.qpos] for a, h in scene.arms.items()})
    final = solve_ik(scene, ic)
    m = scene.arms["master"].qpos
    line = [solve_ik(scene, replace(ic, standoff=ic.standoff + APPROACH * k / APPROACH_STEPS))[m]
            for k in range(APPROACH_STEPS - 1, 0, -1)] + [final[m]]
    pre = solve_ik(scene, replace(ic, standoff=ic.standoff + APPROACH))
    phase("transfer", {"master": pre[m], "slave": final[scene.arms["slave"].qpos]})
    for k, q in enumerate(line):
        phase("approach" if k == 0 else "", {"master": q})
    phases = _merge(phases)
    phases.append(("settle", t, t + SETTLE))
    return ResetPlan(way, starts, phases, t + SETTLE)


def _merge(phases: list[tuple[str, float, float]]) -> list[tuple[str, float, float]]:
    """Unnamed phases continue the one before."""
    out: list[tuple[str, float, float]] = []
    for name, t0, t1 in phases:
        if not name and out:
            out[-1] = (out[-1][0], out[-1][1], t1)
        else:
            out.append((name, t0, t1))
    return out
