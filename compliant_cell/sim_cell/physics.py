"""The simulated cell's physics, without any I/O: reset, sense, actuate, step.

:class:`Cell` is what the sim service drives. What it *senses* for an arm is only what a Panda
driver reports (joints, flange pose in the arm's base frame, the external wrench from the flange
F/T sensor); what it *knows* beyond that (contacts, penetration, insertion depth) is ground truth
for tests and outcome classification, never sent to controllers.
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np

from ..control.hold import joint_hold_torque
from ..control.limits import limit_torque
from .initial import InitialCondition, solve_ik
from .scene import TORQUE_LIMIT, TORQUE_RATE_LIMIT, ArmHandles, Scene, SceneOptions, build_scene

__all__ = ["Sensed", "Cell"]

_VEL = mujoco.mjtStage.mjSTAGE_VEL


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


class Cell:
    """Two Pandas and their workpieces in MuJoCo, stepped by :meth:`step`."""

    def __init__(self, options: SceneOptions | None = None, scene: Scene | None = None):
        self.scene = scene or build_scene(options)
        self.model = self.scene.model
        self.data = mujoco.MjData(self.model)
        self.arms: dict[str, ArmHandles] = self.scene.arms
        self.dt = float(self.model.opt.timestep)
        self._ik_cache: dict[InitialCondition, np.ndarray] = {}
        self.tau_applied = {a: np.zeros(7) for a in self.arms}
        self.tau_commanded = {a: np.zeros(7) for a in self.arms}
        self.hold_q = {a: np.zeros(7) for a in self.arms}
        self._wrench_cache: tuple = (None, None)
        self.reset(InitialCondition())

    # --- episode --------------------------------------------------------------------------
    def reset(self, ic: InitialCondition) -> None:
        """Put both arms at rest at the initial condition ``ic``."""
        if ic not in self._ik_cache:
            self._ik_cache[ic] = solve_ik(self.scene, ic)
        mujoco.mj_resetData(self.model, self.data)
        self._wrench_cache = (None, None)
        self.data.qpos[:] = self._ik_cache[ic]
        for a, h in self.arms.items():
            self.tau_applied[a] = np.zeros(7)
            self.tau_commanded[a] = np.zeros(7)
            self.hold_q[a] = self.data.qpos[h.qpos].copy()
        mujoco.mj_forward(self.model, self.data)

    # --- sensing (what a driver reports) ----------------------------------------------------
    def sense(self, arm: str) -> Sensed:
        """Driver-level state of ``arm``; valid after :meth:`forward` or :meth:`step`."""
        d, h = self.data, self.arms[arm]
        r_base = d.xmat[h.base_body].reshape(3, 3)
        r_fl = d.site_xmat[h.flange_site].reshape(3, 3)
        pos = r_base.T @ (d.site_xpos[h.flange_site] - d.xpos[h.base_body])
        quat = np.empty(4)
        mujoco.mju_mat2Quat(quat, (r_base.T @ r_fl).ravel())
        return Sensed(
            q=d.qpos[h.qpos].copy(),
            dq=d.qvel[h.dof].copy(),
            tau_applied=self.tau_applied[arm].copy(),
            tau_commanded=self.tau_commanded[arm].copy(),
            wrench_ext=self.wrench_ext(arm),
            flange_pos=pos,
            flange_quat=quat,
        )

    def wrench_ext(self, arm: str) -> np.ndarray:
        """External wrench on the tool from the flange F/T sensor, tool weight removed.

        MuJoCo's force/torque sensor reports the flange's wrench on the tool (site frame). In
        equilibrium that is minus (weight + external wrench), so the external wrench is minus the
        reading minus the weight's wrench about the flange: what a tared sensor with the load
        configured reports. The tool's inertial forces are left in, as on a real sensor.
        """
        key = (arm, self.data.time)
        if self._wrench_cache[0] == key:  # sensed once per step, asked for more than once
            return self._wrench_cache[1].copy()
        d, h = self.data, self.arms[arm]
        r = d.site_xmat[h.flange_site].reshape(3, 3)
        w = r.T @ (h.tool_mass * self.model.opt.gravity)
        c = h.tool_com
        lever = np.array([c[1] * w[2] - c[2] * w[1], c[2] * w[0] - c[0] * w[2],
                          c[0] * w[1] - c[1] * w[0]])  # c x w, without np.cross's overhead
        f = d.sensordata[h.ft_force_adr:h.ft_force_adr + 3]
        t = d.sensordata[h.ft_torque_adr:h.ft_torque_adr + 3]
        out = np.concatenate([-f - w, -t - lever])
        self._wrench_cache = (key, out)
        return out.copy()

    # --- actuation ------------------------------------------------------------------------
    def actuate(self, arm: str, tau: np.ndarray) -> np.ndarray:
        """Apply joint torques to ``arm`` for the next step, within the Panda's torque and
        torque-rate limits; return what was applied."""
        h = self.arms[arm]
        self.tau_commanded[arm] = np.array(tau, dtype=float)
        applied = limit_torque(self.tau_commanded[arm], self.tau_applied[arm], TORQUE_LIMIT,
                               TORQUE_RATE_LIMIT, self.dt)
        self.tau_applied[arm] = applied
        self.data.ctrl[h.actuators] = applied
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

    def step(self) -> None:
        """Advance one physics step, then recompute sensors at the new state.

        The same as ``mj_step`` then ``mj_forward``, bit for bit, without computing the position
        and velocity stages twice: the state's position and velocity stages are already there
        (from the last call, or :meth:`forward`), so ``mj_step2`` adds the forces of the new
        command and integrates; ``mj_step1`` computes the new state's position and velocity
        stages, and ``mj_forwardSkip`` its acceleration stage and the F/T sensor with the
        command still in ``ctrl``, as ``mj_forward`` does.
        """
        mujoco.mj_step2(self.model, self.data)
        mujoco.mj_step1(self.model, self.data)
        mujoco.mj_forwardSkip(self.model, self.data, _VEL, 0)

    @property
    def time_ns(self) -> int:
        return round(self.data.time * 1e9)

    # --- ground truth (tests, outcome; never published to controllers) -----------------------
    def workpiece_contacts(self) -> list[tuple[float, np.ndarray]]:
        """(signed distance m, normal force N) of every peg-hole contact."""
        peg = set(self.arms["master"].tool_geoms)
        hole = set(self.arms["slave"].tool_geoms)
        out = []
        f6 = np.zeros(6)
        for i in range(self.data.ncon):
            c = self.data.contact[i]
            g = {int(c.geom[0]), int(c.geom[1])}
            if g & peg and g & hole:
                mujoco.mj_contactForce(self.model, self.data, i, f6)
                out.append((float(c.dist), f6[:3].copy()))
        return out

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
