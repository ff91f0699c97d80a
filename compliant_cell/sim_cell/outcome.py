"""Episode outcome and motion metrics, decided from the physics (ground truth, sim side only).

Outcomes (criteria in :class:`OutcomeCriteria`, written once here):

- ``success``: the peg tip is past the mouth by ``success_depth`` with the axes aligned within
  ``success_angle_deg``;
- ``jam``: the push goes on (workpiece contact force above ``jam_force``) and over the last
  ``jam_window_s`` neither has the depth grown by ``jam_progress`` nor the misalignment shrunk
  by ``jam_alignment_deg`` (a wedged peg that still turns into line is not jammed: measured, it
  can take seconds at a fraction of a degree per second, and the paper's B took 26.5 s);
- ``jam`` also when the robot stops itself: a Panda under franka_ros stops with a Cartesian
  reflex once the external force it estimates exceeds its collision threshold
  (``franka_control_node`` of 2018 sets 20 N on each translational axis); here when a component
  of the force at either flange F/T, in that arm's base frame, stays above ``reflex_force`` for
  ``reflex_ticks`` consecutive ticks (libfranka does not document how its estimate is filtered;
  10 ms is an assumption, so that a one-tick contact impulse does not stop the arm). Off by
  default (``reflex_force=None``): the contact chatter at a wedge's release still stays above
  20 N for 10 ms and would stop arms that are inserting (docs/physics.md);
- ``rotation_failure``: the pieces turn the wrong way (paper Fig. 2c): the misalignment between
  the axes exceeds the initial one by ``rotation_failure_deg``;
- ``timeout``: none of these within ``timeout_s``.

Metrics per arm (paper Table II), from the start of the episode to its outcome:

- ``joint_distance`` (rad): sum over joints of the integral of |dq_j|;
- ``weighted_joint_distance`` (m): the same, each joint weighted by its lever arm, the distance
  from its axis to the arm's tooltip at the start. The paper weights "by link lengths" without
  saying more; the lever arm makes the sum the tooltip path each joint's motion would cause;
- ``max_joint_distance`` (rad): the largest single joint's distance;
- ``peak_contact_force`` (N): the largest force the arm's flange F/T sensor measured (tool
  weight removed), i.e. what the contact put on that arm, inertial forces of the tool included.

Per episode also ``peak_net_contact_force`` (N), the largest net force between the workpieces
from the contact solver, sampled every ``force_every_s`` (it takes a loop over the contacts; the
jam criterion needs only to tell a push from none, with the latest sample).

Everything else is followed every tick: the joint distances and the F/T peaks are integrals and
maxima of every step, and depth and misalignment decide success and failure on the tick they
happen.

``duration_s`` ("movement duration"): simulated time from the start of the episode, when the
master starts moving, to the outcome.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import mujoco
import numpy as np

from ..protocol.errors import UserError
from .kernels import (
    JAM,
    ROTATION_FAILURE,
    SUCCESS,
    TIMEOUT,
    net_force,
    referee_decide,
    referee_tick,
)
from .physics import Cell, contiguous_index

__all__ = ["OUTCOMES", "OutcomeCriteria", "Referee"]

OUTCOMES = ("success", "jam", "rotation_failure", "timeout")


@dataclass(frozen=True)
class OutcomeCriteria:
    success_depth: float = 0.030  # m
    success_angle_deg: float = 1.0
    jam_window_s: float = 5.0
    jam_progress: float = 0.0005  # m
    jam_alignment_deg: float = 0.2
    jam_force: float = 2.0  # N
    rotation_failure_deg: float = 5.0
    timeout_s: float = 60.0
    reflex_force: float | None = None  # N; 20 is franka_ros's threshold
    reflex_ticks: int = 10
    #: Period of the net contact force's samples (s): 10 ms, the rate of the cell's ground
    #: truth stream (the sim's ``clock_every`` at 1 kHz), 500 samples per jam window.
    force_every_s: float = 0.010

    def __post_init__(self) -> None:
        for name in ("success_depth", "success_angle_deg", "jam_window_s", "jam_progress",
                     "jam_alignment_deg", "jam_force", "rotation_failure_deg", "timeout_s",
                     "reflex_ticks", "force_every_s"):
            if not getattr(self, name) > 0:
                raise UserError(f"OutcomeCriteria.{name} must be > 0")
        if self.reflex_force is not None and not self.reflex_force > 0:
            raise UserError("OutcomeCriteria.reflex_force must be > 0 or None")


class Referee:
    """Follows one episode tick by tick and decides its outcome."""

    def __init__(self, cell: Cell, criteria: OutcomeCriteria | None = None):
        self.cell = cell
        self.c = criteria or OutcomeCriteria()
        d, arms = cell.data, cell.arms
        self.t0 = d.time
        # views of what each tick reads
        self._peg_z = d.site_xmat[arms["master"].tooltip_site][2::3]  # column 2: the tool axis
        self._hole_z = d.site_xmat[arms["slave"].tooltip_site][2::3]
        self._tip = d.site_xpos[arms["master"].tooltip_site]
        self._mouth = d.site_xpos[arms["slave"].tooltip_site]
        self.initial_angle = self.misalignment_deg()
        self._arm_names = tuple(arms)
        # both arms' joints (a slice, read as a view, when they are contiguous)
        self._qidx = contiguous_index(np.concatenate([h.qpos for h in arms.values()]))
        # the joints as a view when they are contiguous (else read through the index each tick)
        self._q = d.qpos[self._qidx] if isinstance(self._qidx, slice) else None
        self._q_prev = d.qpos[self._qidx].copy()
        self._dist_all = np.zeros(len(self._q_prev))
        self._lever = {a: self._lever_arms(a) for a in arms}
        # the jam window: the last steps' (depth, angle), a ring (referee_decide)
        self._window = np.zeros((max(1, round(self.c.jam_window_s / cell.dt)), 2))
        self._window_at = np.zeros(2, dtype=np.int64)
        c = self.c
        self._criteria = np.array([c.success_depth, c.success_angle_deg,
                                   self.initial_angle + c.rotation_failure_deg, c.jam_force,
                                   c.jam_progress, c.jam_alignment_deg, c.timeout_s])
        self._force_every = max(1, round(self.c.force_every_s / cell.dt))
        self._n = 0
        self.peak_force = 0.0
        self._peak_ft = np.zeros(len(arms))  # per arm, in the order of ``arms``
        self._wrench = [cell.wrench_ext(a) for a in arms]  # views, updated every step
        self.max_depth = -np.inf
        self.outcome: dict | None = None
        self.depth = self.angle = self.force = 0.0  # of the last update
        self._over = {a: 0 for a in cell.arms}  # consecutive ticks over the reflex threshold

    @property
    def _dist(self) -> dict[str, np.ndarray]:
        """Per arm, the distance each joint travelled (rad)."""
        return {a: self._dist_all[7 * i:7 * i + 7] for i, a in enumerate(self._arm_names)}

    def _reflex(self, forces: dict[str, Sequence[float]]) -> tuple[str, float] | None:
        """The arm whose flange force (``forces``: per arm, in the flange frame; its largest
        component in the arm's base frame) has stayed over the reflex threshold for
        ``reflex_ticks`` ticks, and that force; else ``None``. On plain floats: it runs every
        tick for both arms."""
        d, out = self.cell.data, None
        for arm, h in self.cell.arms.items():
            fx, fy, fz = forces[arm]
            f00, f01, f02, f10, f11, f12, f20, f21, f22 = d.site_xmat[h.flange_site].tolist()
            wx = f00 * fx + f01 * fy + f02 * fz  # in the world frame
            wy = f10 * fx + f11 * fy + f12 * fz
            wz = f20 * fx + f21 * fy + f22 * fz
            b00, b01, b02, b10, b11, b12, b20, b21, b22 = d.xmat[h.base_body].tolist()
            biggest = max(abs(b00 * wx + b10 * wy + b20 * wz),  # in the base frame
                          abs(b01 * wx + b11 * wy + b21 * wz),
                          abs(b02 * wx + b12 * wy + b22 * wz))
            self._over[arm] = self._over[arm] + 1 if biggest > self.c.reflex_force else 0
            if self._over[arm] >= self.c.reflex_ticks and out is None:
                out = (arm, biggest)
        return out

    def _lever_arms(self, arm: str) -> np.ndarray:
        d, h = self.cell.data, self.cell.arms[arm]
        tip = d.site_xpos[h.tooltip_site]
        out = np.zeros(7)
        for i in range(7):
            jid = self.cell.model.dof_jntid[h.dof[i]]
            r = tip - d.xanchor[jid]
            axis = d.xaxis[jid]
            out[i] = np.linalg.norm(r - (r @ axis) * axis)
        return out

    def misalignment_deg(self) -> float:
        """The angle between the peg's axis and the hole's (deg)."""
        px, py, pz = self._peg_z.tolist()
        hx, hy, hz = self._hole_z.tolist()
        c = -(px * hx + py * hy + pz * hz)  # the hole's axis points out of it
        return math.degrees(math.acos(min(1.0, max(-1.0, c))))

    def _insertion_depth(self) -> float:
        """:meth:`Cell.insertion_depth` from this referee's views."""
        tx, ty, tz = self._tip.tolist()
        mx, my, mz = self._mouth.tolist()
        hx, hy, hz = self._hole_z.tolist()
        return -((tx - mx) * hx + (ty - my) * hy + (tz - mz) * hz)

    def _net_force(self) -> float:
        """The norm of the net force on the peg by the hole (N), over the peg-hole contacts of
        ``data.contact`` (:meth:`Cell.peg_hole_contacts`)."""
        m, d = self.cell.model, self.cell.data
        which, hole_first = self.cell.peg_hole_contacts()
        forces = np.empty((len(which), 6))  # each in its contact's frame
        for k, i in enumerate(which.tolist()):
            mujoco.mj_contactForce(m, d, i, forces[k])
        return net_force(forces, d.contact.frame, which, hole_first)

    def after_solve(self) -> None:
        """Sample the net contact force when due: for :meth:`Cell.step`'s ``after_solve``,
        when the step's contact forces are solved (at its start state, 1 ms before the state
        :meth:`update` then reads)."""
        if self._n % self._force_every == 0:
            self.force = self._net_force()
            self.peak_force = max(self.peak_force, self.force)

    def update(self) -> dict | None:
        """Account for the step just taken; return the outcome on the step it is decided (and
        ``None`` before and after)."""
        cell = self.cell
        w_master, w_slave = self._wrench
        q = self._q if self._q is not None else cell.data.qpos[self._qidx]
        depth, angle = referee_tick(q, self._q_prev, self._dist_all,
                                    w_master, w_slave, self._peak_ft, self._tip, self._mouth,
                                    self._hole_z, self._peg_z)
        self._n += 1
        reflex = None if self.c.reflex_force is None else self._reflex(
            {a: w[:3].tolist() for a, w in zip(self._arm_names, self._wrench, strict=True)})
        self.depth, self.angle = depth, angle
        self.max_depth = max(self.max_depth, depth)
        elapsed = cell.data.time - self.t0
        kind = referee_decide(depth, angle, elapsed, self.force, self._window, self._window_at,
                              self._criteria)
        if self.outcome is not None:
            return None
        if reflex is not None and kind not in (SUCCESS, ROTATION_FAILURE):
            reason = (f"the {reflex[0]} stopped with a reflex: {reflex[1]:.1f} N at its flange "
                      f"for {self.c.reflex_ticks} ms (threshold {self.c.reflex_force:g} N), at "
                      f"depth {depth * 1e3:.1f} mm, axes {angle:.1f} deg apart")
            self.outcome = self._outcome("jam", reason, elapsed, depth, angle)
        elif kind:
            self.decided(kind, elapsed)
        return self.outcome

    def decided(self, kind: int, elapsed: float) -> dict:
        """Set the outcome :func:`referee_decide` told (``kind``) on the step just accounted
        for, ``elapsed`` s into the episode (the sweep path's compiled ticks call it after the
        step they decided on)."""
        depth, angle, force = self.depth, self.angle, self.force
        if kind == SUCCESS:
            name = "success"
            reason = f"inserted {depth * 1e3:.1f} mm with axes {angle:.2f} deg apart"
        elif kind == ROTATION_FAILURE:
            name = "rotation_failure"
            reason = (f"misalignment grew from {self.initial_angle:.1f} to {angle:.1f} deg: "
                      "the pieces turned the wrong way")
        elif kind == JAM:
            d0, a0 = self._window[self._window_at[0]]  # the window's oldest step
            name = "jam"
            reason = (f"{(depth - d0) * 1e3:.2f} mm and {a0 - angle:.2f} deg of progress in "
                      f"{self.c.jam_window_s:.1f} s while pushing with {force:.1f} N, "
                      f"at depth {depth * 1e3:.1f} mm, axes {angle:.1f} deg apart")
        elif kind == TIMEOUT:
            name = "timeout"
            reason = f"no outcome in {self.c.timeout_s:.0f} s (depth {depth * 1e3:.1f} mm)"
        else:
            raise ValueError(f"no outcome of code {kind}")
        self.outcome = self._outcome(name, reason, elapsed, depth, angle)
        return self.outcome

    @staticmethod
    def _outcome(kind: str, reason: str, elapsed: float, depth: float, angle: float) -> dict:
        return {"outcome": kind, "reason": reason, "time_s": round(elapsed, 4),
                "depth_mm": round(depth * 1e3, 3), "angle_deg": round(angle, 3)}

    def fault(self, reason: str) -> dict:
        """End the episode on a fault of the cell (a controller gone, a command beyond the
        robot's limits): the outcome is ``fault``, whatever was decided before (kept under
        ``before``)."""
        elapsed = self.cell.data.time - self.t0
        self.outcome = {"outcome": "fault", "reason": reason, "time_s": round(elapsed, 4),
                        "depth_mm": round(self.depth * 1e3, 3), "angle_deg": round(self.angle, 3),
                        **({"before": self.outcome} if self.outcome else {})}
        return self.outcome

    def metrics(self) -> dict:
        """The figures so far (an episode that ended before its first step: the depth at its
        start as the deepest)."""
        end = self.outcome["time_s"] if self.outcome else self.cell.data.time - self.t0
        deepest = self.max_depth if self._n else self._insertion_depth()
        out: dict = {"duration_s": round(end, 4), "initial_angle_deg": round(self.initial_angle, 3),
                     "max_depth_mm": round(deepest * 1e3, 3),
                     "peak_net_contact_force": round(self.peak_force, 3)}
        for arm, dist in self._dist.items():
            out[arm] = {
                "joint_distance": round(float(dist.sum()), 5),
                "weighted_joint_distance": round(float(dist @ self._lever[arm]), 5),
                "max_joint_distance": round(float(dist.max()), 5),
                "peak_contact_force": round(float(self._peak_ft[self._arm_names.index(arm)]),
                                            3),
            }
        return out
