"""Test helpers that need ground truth (the sim's own model), never used by services."""

from __future__ import annotations

import mujoco
import numpy as np

from compliant_cell.control.hold import joint_hold_torque
from compliant_cell.sim_cell.physics import Cell


def push_along_peg(cell: Cell, seconds: float, speed: float = 0.02, k_lin: float = 3000.0,
                   k_rot: float = 150.0, lead: float = 0.01) -> dict:
    """Push the master's peg along its own axis with a stiff Cartesian spring at the tooltip
    (target moving at ``speed`` m/s, never more than ``lead`` m ahead of the tip); the slave is
    held in joint space. Returns the largest penetration and final depth."""
    m, d = cell.model, cell.data
    h = cell.arms["master"]
    jac = np.zeros((6, m.nv))
    x0 = d.site_xpos[h.tooltip_site].copy()
    r0 = d.site_xmat[h.tooltip_site].reshape(3, 3).copy()
    axis = r0[:, 2]
    slave_q = d.qpos[cell.arms["slave"].qpos].copy()
    s = 0.0
    worst_pen = 0.0
    for _ in range(int(seconds / cell.dt)):
        x = d.site_xpos[h.tooltip_site]
        r = d.site_xmat[h.tooltip_site].reshape(3, 3)
        progress = float((x - x0) @ axis)
        s = min(s + speed * cell.dt, progress + lead)
        target = x0 + axis * s
        mujoco.mj_jacSite(m, d, jac[:3], jac[3:], h.tooltip_site)
        j = jac[:, h.dof]
        v = j @ d.qvel[h.dof]
        q_err = np.empty(4)
        mujoco.mju_mat2Quat(q_err, (r0 @ r.T).ravel())
        w_err = np.empty(3)
        mujoco.mju_quat2Vel(w_err, q_err, 1.0)
        f = k_lin * (target - x) - 2 * np.sqrt(k_lin * 2.0) * v[:3]
        t = k_rot * w_err - 2 * np.sqrt(k_rot * 0.02) * v[3:]
        tau = j.T @ np.concatenate([f, t]) - 2.0 * d.qvel[h.dof]
        cell.actuate("master", tau)
        sh = cell.arms["slave"]
        cell.actuate("slave", joint_hold_torque(d.qpos[sh.qpos], d.qvel[sh.dof], slave_q))
        cell.step()
        for dist, _ in cell.workpiece_contacts():
            worst_pen = max(worst_pen, -dist)
    return {"depth": cell.insertion_depth(), "penetration": worst_pen}
