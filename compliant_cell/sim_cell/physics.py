"""The simulated cell's physics, without any I/O: reset, sense, actuate, step.

:class:`Cell` is what the sim service drives. What it *senses* for an arm is only what a Panda
driver reports (joints, flange pose in the arm's base frame, the external wrench from the flange
F/T sensor); what it *knows* beyond that (contacts, penetration, insertion depth) is ground truth
for tests and outcome classification, never sent to controllers.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import mujoco
import numpy as np

from ..control.hold import joint_hold_torque
from .initial import InitialCondition, solve_ik
from .kernels import clip_torque, sense_arms
from .scene import TORQUE_LIMIT, TORQUE_RATE_LIMIT, ArmHandles, Scene, SceneOptions, build_scene

__all__ = ["Sensed", "Cell", "contiguous_index"]


@dataclass(frozen=True)
class Sensed:
    """One arm's driver-level state at the current tick (arrays are copies)."""

    q: np.ndarray
    dq: np.ndarray
    tau_applied: np.ndarray
    tau_commanded: np.ndarray
    wrench_ext: np.ndarray  # environment on tool, flange frame, about the flange origin
    flange_pos: np.ndarray  # in the arm's base frame
    flange_quat: np.ndarray  # w, x, y, z, in the arm's base frame


def contiguous_index(addresses: np.ndarray):
    """A slice for contiguous addresses (a view, no copy when read), else the addresses."""
    a = np.asarray(addresses)
    first = int(a[0])
    return slice(first, first + len(a)) if np.array_equal(a, np.arange(first, first + len(a))) \
        else a


class _ArmView:
    """Views into ``MjData`` of one arm and into the cell's buffers of what it senses (row
    ``i`` of :class:`Cell`'s sensing arrays), made once."""

    def __init__(self, d: mujoco.MjData, h: ArmHandles, sensed: np.ndarray):
        self.qpos, self.dof = contiguous_index(h.qpos), contiguous_index(h.dof)
        self.act = contiguous_index(h.actuators)
        if not isinstance(self.act, slice):
            raise ValueError("the arm's actuators must be contiguous")
        self.act0 = self.act.start
        self.q = d.qpos[self.qpos]  # views when the addresses are contiguous
        self.dq = d.qvel[self.dof]
        # what the arm's driver reports beside its joints, updated once a step (Cell._sense)
        self.pos, self.quat, self.wrench = sensed[0:3], sensed[3:7], sensed[7:13]


class _Stribeck:
    """A joint's static friction falling from its value at rest to its value moving with the
    joint's speed (``JointFriction.breakaway``): MuJoCo's ``frictionloss`` of the arms' joints,
    set from their velocities before each step's constraints are made."""

    def __init__(self, dofs: np.ndarray, at_rest: np.ndarray, moving: np.ndarray, vs: float):
        self.dofs, self.moving, self.vs = dofs, moving, vs
        self.drop = at_rest - moving
        self._v = np.zeros(len(dofs))

    @classmethod
    def of(cls, cell: Cell) -> _Stribeck | None:
        friction = cell.scene.options.friction
        values = friction.stribeck()
        if values is None:
            return None
        dofs = np.concatenate([h.dof for h in cell.arms.values()])
        n = len(cell.arms)
        return cls(dofs, np.tile(values[0], n), np.tile(values[1], n),
                   friction.stribeck_velocity)

    def update(self, model: mujoco.MjModel, data: mujoco.MjData) -> None:
        v = self._v
        np.divide(data.qvel[self.dofs], self.vs, out=v)
        np.square(v, out=v)
        np.negative(v, out=v)
        np.exp(v, out=v)
        v *= self.drop
        v += self.moving
        model.dof_frictionloss[self.dofs] = v


class Cell:
    """Two Pandas and their workpieces in MuJoCo, stepped by :meth:`step`."""

    def __init__(self, options: SceneOptions | None = None, scene: Scene | None = None):
        self.scene = scene or build_scene(options)
        self.model = self.scene.model
        self.data = mujoco.MjData(self.model)
        self.arms: dict[str, ArmHandles] = self.scene.arms
        self.dt = float(self.model.opt.timestep)
        self._rate_step = TORQUE_RATE_LIMIT * self.dt  # N m per step
        self._ik_cache: dict[InitialCondition, np.ndarray] = {}
        #: Per arm, the torque applied last step (after limits) and commanded for it (N m):
        #: buffers, overwritten in place, rows of :attr:`applied` and :attr:`commanded` (one
        #: row per arm, in the order of ``arms``).
        self.applied = np.zeros((len(self.arms), 7))
        self.commanded = np.zeros((len(self.arms), 7))
        self.tau_applied = {a: self.applied[i] for i, a in enumerate(self.arms)}
        self.tau_commanded = {a: self.commanded[i] for i, a in enumerate(self.arms)}
        self.hold_q = {a: np.zeros(7) for a in self.arms}
        # per arm (rows in the order of ``arms``): what sensing reads (the base body, the
        # flange site, the F/T's force and torque addresses), the tool's weight (N, world
        # frame) and centre of mass (flange frame), and what it writes (flange position,
        # quaternion, external wrench)
        arms = list(self.arms.values())
        self._sense_at = np.array([[h.base_body, h.flange_site, h.ft_force_adr, h.ft_torque_adr]
                                   for h in arms], dtype=np.int64)
        self._tool = np.array([np.concatenate([h.tool_mass * self.model.opt.gravity,
                                               h.tool_com]) for h in arms], dtype=float)
        self._sensed = np.zeros((len(arms), 13))
        self._view = {a: _ArmView(self.data, h, self._sensed[i])
                      for i, (a, h) in enumerate(self.arms.items())}
        # the data's arrays the sensing reads and the actuators' inputs, as views made once (an
        # attribute of MjData makes a new array object each time it is read)
        d = self.data
        self._sense_from = (d.xpos, d.xmat, d.site_xpos, d.site_xmat, d.sensordata)
        self._ctrl = d.ctrl
        # per pair of geoms (peg_hole_contacts): 1 peg then hole, 2 hole then peg, else 0
        peg, hole = list(self.arms["master"].tool_geoms), list(self.arms["slave"].tool_geoms)
        self._pair = np.zeros((self.model.ngeom, self.model.ngeom), dtype=np.int8)
        self._pair[np.ix_(peg, hole)] = 1
        self._pair[np.ix_(hole, peg)] = 2
        self._stribeck = _Stribeck.of(self)
        self._solved = False  # data.efc_force solved for data.contact (see step)
        self._scratch: mujoco.MjData | None = None  # a copy to solve contacts on
        #: How often the joint positions were written (a reset or :meth:`place`), start-up
        #: included: a robot driver cannot do it, so the sim in driver mode does it once.
        self.joint_writes = 0
        self.reset(InitialCondition())

    # --- episode --------------------------------------------------------------------------
    def reset(self, ic: InitialCondition) -> None:
        """Put both arms at rest at the initial condition ``ic``."""
        if ic not in self._ik_cache:
            self._ik_cache[ic] = solve_ik(self.scene, ic)
        self._write(self._ik_cache[ic])

    def place(self, q: dict[str, np.ndarray]) -> None:
        """Put each arm at rest at the joints ``q[arm]`` (rad): the start-up pose of a cell
        driven like robots (``SimConfig.driver``)."""
        qpos = self.data.qpos.copy()
        for a, h in self.arms.items():
            qpos[h.qpos] = q[a]
        self._write(qpos)

    def _write(self, qpos: np.ndarray) -> None:
        self.joint_writes += 1
        mujoco.mj_resetData(self.model, self.data)
        self.data.qpos[:] = qpos
        for a, h in self.arms.items():
            self.tau_applied[a][:] = 0.0
            self.tau_commanded[a][:] = 0.0
            self.hold_q[a] = self.data.qpos[h.qpos].copy()
        if self._stribeck is not None:  # at rest
            self._stribeck.update(self.model, self.data)
        mujoco.mj_forward(self.model, self.data)
        self._solved = True  # the contact forces belong to the contacts (see step)
        self._sense()
        self.report_initial()

    def report_initial(self) -> None:
        """Take the arms' current poses as the episode's initial ones (:attr:`initial`)."""
        self.initial = {a: self._pose_report(a) for a in self.arms}

    def _pose_report(self, arm: str) -> dict:
        """Joint positions (rad) of ``arm`` and the conditioning of its Jacobian at the tooltip
        in the tool frame (rotating both rows blocks leaves the singular values as they are)."""
        h = self.arms[arm]
        jac = np.zeros((6, self.model.nv))
        mujoco.mj_jacSite(self.model, self.data, jac[:3], jac[3:], h.tooltip_site)
        sv = np.linalg.svd(jac[:, h.dof], compute_uv=False)
        return {"q": [round(float(v), 5) for v in self.data.qpos[h.qpos]],
                "tcs_jacobian_condition": round(float(sv[0] / sv[-1]), 3),
                "smallest_singular_value": round(float(sv[-1]), 4)}

    # --- sensing (what a driver reports) ----------------------------------------------------
    def sense(self, arm: str) -> Sensed:
        """Driver-level state of ``arm``; valid after :meth:`forward` or :meth:`step`."""
        f = self.sense_lists(arm)
        return Sensed(**{k: np.array(v) for k, v in f.items()})

    def view(self, arm: str) -> _ArmView:
        """The arm's views: joints ``q``, ``dq``; flange ``pos``, ``quat``; ``wrench``."""
        return self._view[arm]

    def sense_lists(self, arm: str) -> dict[str, list[float]]:
        """What :meth:`sense` reports, as lists of floats (the fields of an ``ArmState``)."""
        v = self._view[arm]
        return {"q": v.q.tolist(), "dq": v.dq.tolist(),
                "tau_applied": self.tau_applied[arm].tolist(),
                "tau_commanded": self.tau_commanded[arm].tolist(),
                "wrench_ext": v.wrench.tolist(), "flange_pos": v.pos.tolist(),
                "flange_quat": v.quat.tolist()}

    def wrench_ext_list(self, arm: str) -> list[float]:
        """External wrench on the tool from the flange F/T sensor, tool weight removed, as
        ``[fx, fy, fz, tx, ty, tz]`` (N, N m, flange frame)."""
        return self._view[arm].wrench.tolist()

    def wrench_ext(self, arm: str) -> np.ndarray:
        """:meth:`wrench_ext_list` as the view's array (valid until the next step).

        MuJoCo's force/torque sensor reports the flange's wrench on the tool (site frame). In
        equilibrium that is minus (weight + external wrench), so the external wrench is minus the
        reading minus the weight's wrench about the flange: what a tared sensor with the load
        configured reports. The tool's inertial forces are left in, as on a real sensor.
        """
        return self._view[arm].wrench

    def _sense(self) -> None:
        """Each arm's flange pose in its base frame and external wrench, from the state as it
        is now (after every change of it: a step, a reset, :meth:`forward`)."""
        sense_arms(*self._sense_from, self._sense_at, self._tool, self._sensed)

    # --- actuation ------------------------------------------------------------------------
    def actuate(self, arm: str, tau) -> np.ndarray:
        """Apply joint torques to ``arm`` for the next step, within the Panda's torque and
        torque-rate limits (as :func:`~..control.limits.limit_torque`); return what was applied
        (the arm's buffer, valid until the next call)."""
        v = self._view[arm]
        cmd, applied = self.tau_commanded[arm], self.tau_applied[arm]
        cmd[:] = tau
        clip_torque(cmd, applied, self._rate_step, TORQUE_LIMIT, self._ctrl, v.act0)
        return applied

    def begin_hold(self, arm: str) -> None:
        """Capture the pose the safe hold of ``arm`` keeps from now on."""
        self.hold_q[arm] = self.data.qpos[self.arms[arm].qpos].copy()

    def hold_torque(self, arm: str) -> np.ndarray:
        """The sim's safe stop for an arm without a valid command: a stiff joint hold of the pose
        captured by :meth:`begin_hold` (the real Panda engages its brakes instead)."""
        h = self.arms[arm]
        return joint_hold_torque(self.data.qpos[h.qpos], self.data.qvel[h.dof], self.hold_q[arm])

    # --- stepping -------------------------------------------------------------------------
    def forward(self) -> None:
        mujoco.mj_forward(self.model, self.data)
        self._solved = True
        self._sense()

    def step(self, after_solve: Callable[[], None] | None = None) -> None:
        """Advance one physics step: the cost of one ``mj_step``, its stages in the order that
        leaves the new state's positions and velocities computed for the next tick's sensing.

        The position and velocity stages of the state are already there (from the last call,
        or :meth:`forward`): ``mj_step2`` adds the forces of the new command, solves the
        constraints, computes the acceleration-stage sensors (the flange F/T) and integrates;
        ``mj_step1`` computes the new state's position and velocity stages. So joints, flange
        poses and contacts read after a step are the new state's; the F/T reading is that of
        the step's start, with the command just applied: one step (1 ms) old, as a sensor's
        reading is (a real one is filtered over several). ``after_solve`` runs between the two,
        when the contact forces of the solve (``efc_force``) still belong to the contacts of
        ``data.contact``; after ``mj_step1`` they do not (:meth:`workpiece_contacts`).
        """
        mujoco.mj_step2(self.model, self.data)
        self._solved = True
        if after_solve is not None:
            after_solve()
        if self._stribeck is not None:  # the new velocities' static friction, for mj_step1
            self._stribeck.update(self.model, self.data)
        mujoco.mj_step1(self.model, self.data)
        self._solved = False
        self._sense()

    @property
    def time_ns(self) -> int:
        return round(self.data.time * 1e9)

    # --- ground truth (tests, outcome; never published to controllers) -----------------------
    def workpiece_contacts(self) -> list[tuple[float, np.ndarray]]:
        """(signed distance m, normal force N) of every peg-hole contact at the current state.
        After a :meth:`step` the contacts' forces are not solved yet: they are solved here, on
        a copy of the state (the simulation itself is left as it is)."""
        m, d = self.model, self.data
        if not self._solved:
            if self._scratch is None:
                self._scratch = mujoco.MjData(m)
            mujoco.mj_copyData(self._scratch, m, d)
            mujoco.mj_forward(m, self._scratch)
            d = self._scratch
        out = []
        f6 = np.zeros(6)
        for i in self.peg_hole_contacts(d)[0].tolist():
            mujoco.mj_contactForce(m, d, i, f6)
            out.append((float(d.contact.dist[i]), f6[:3].copy()))
        return out

    def peg_hole_contacts(self, d: mujoco.MjData | None = None) -> tuple[np.ndarray, np.ndarray]:
        """The peg-hole contacts of ``d.contact`` (the cell's data by default), told from the
        others by their geoms: their indices, in order, and for each whether its geom 0 is the
        hole's (MuJoCo's force of a contact is geom 0's on geom 1: then the hole's on the
        peg)."""
        d = self.data if d is None else d
        geom = d.contact.geom
        kind = self._pair[geom[:, 0], geom[:, 1]]
        which = np.flatnonzero(kind)
        return which, kind[which] == 2

    def insertion_depth(self) -> float:
        """Depth (m) of the peg tip past the hole mouth along the hole axis (negative: outside)."""
        d = self.data
        tip = d.site_xpos[self.arms["master"].tooltip_site]
        mouth_site = self.arms["slave"].tooltip_site
        axis = d.site_xmat[mouth_site].reshape(3, 3)[:, 2]  # out of the hole
        return float(-(tip - d.site_xpos[mouth_site]) @ axis)

    def warnings(self) -> dict[str, int]:
        """MuJoCo warnings raised so far, by name (empty when there were none)."""
        out = {}
        for i, w in enumerate(self.data.warning):
            if w.number:
                out[mujoco.mjtWarning(i).name] = int(w.number)
        return out
