"""Initial conditions of the paper (Fig. 3a), reached by inverse kinematics on the arms.

The hole's mouth sits at :data:`MOUTH` in the world with its axis along world +y (pointing at
the master, the left arm); the peg's tip is on the hole axis at the mouth, ``standoff`` before
it, and the peg axis is tilted by ``angle_deg`` about the master's tool y axis, around the tip.
Both arms get there by damped least-squares IK on their joints; the workpieces never move
relative to their flanges.
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np

from ..protocol.errors import UserError
from .scene import HOLE_MOUTH_OFFSET, TOOLTIP_OFFSET, Scene

__all__ = ["MOUTH", "MAX_ANGLE_DEG", "POSTURES", "InitialCondition", "tool_targets", "solve_ik",
           "solve_flange_ik", "IKError"]

#: Hole mouth centre in the world (m): 0.42 m in front of the bases, 0.28 m above them, midway
#: between the arms. Chosen by a search over the meeting point (x 0.38-0.60, z 0.22-0.55) and IK
#: postures, for the best-conditioned Jacobians at the tooltips with every joint well inside its
#: limits (measured with this ``panda.xml``: TCS Jacobian condition number 8.8 master, 8.9
#: slave, smallest singular value 0.21-0.22; joint 6 1.18 / 1.23 rad from 0 and pi; every joint
#: 0.68 rad or more inside its limits, 0.38 or more at a 16 deg tilt). Higher or farther meeting
#: points make the conditioning worse (x 0.6 m: condition 12-14; z 0.55 m: no slave posture
#: keeps 0.3 rad from every limit).
MOUTH = np.array([0.42, 0.0, 0.28])
#: Nominal tool orientations (columns x, y, z of the TCS in the world), tools horizontal and
#: pointing at each other: master z along -y (toward the slave), slave z along +y (out of the
#: hole, toward the master), both y up, x = y × z.
R_MASTER = np.array([[1, 0, 0], [0, 0, -1], [0, 1, 0]], dtype=float)
R_SLAVE = np.array([[-1, 0, 0], [0, 0, 1], [0, 1, 0]], dtype=float)
#: The largest orientation error an episode may ask for (deg; the wire's and the CLI's bound).
#: The arms reach less on one side: from -45 to about +31 deg here, beyond which the IK
#: refuses the initial condition (``IKError``).
MAX_ANGLE_DEG = 45.0
#: IK seeds and null-space postures (rad), one per arm: the nominal (0 deg) solutions that
#: search found, forearm folded and wrist turned sideways (joint 5 near -+2.2, joint 6 near
#: 1.95) so that no two wrist axes line up. Every episode's IK starts here, so all initial poses
#: lie on the same branch.
POSTURES = {
    "master": np.array([-0.7137, 0.3256, 0.0349, -2.1507, -2.1429, 1.9624, 1.0180]),
    "slave": np.array([1.0259, 0.3726, -0.3345, -2.1129, 2.2175, 1.9156, 2.1739]),
}


class IKError(UserError):
    """No joint configuration of the arms reaches the poses asked for: an initial condition
    outside their workspace (a bad input, refused as such)."""


@dataclass(frozen=True)
class InitialCondition:
    """``angle_deg``: tilt of the peg about the master's tool y axis (deg); ``standoff``: gap
    between the peg tip and the mouth plane along the hole axis (m); ``lateral``: offset of the
    tip from the hole axis in the mouth plane, along the slave's tool x and y (m)."""

    angle_deg: float = 0.0
    standoff: float = 0.0
    lateral: tuple[float, float] = (0.0, 0.0)

    @classmethod
    def noisy(cls, angle_deg: float, seed: int, angle_sd_deg: float = 0.1,
              lateral_sd: float = 0.0001) -> InitialCondition:
        """``angle_deg`` perturbed by seeded Gaussian noise in the tilt (deg) and in the tip's
        lateral position (m): how far a repeated real set-up lands from its nominal pose."""
        _check_angle(angle_deg, MAX_ANGLE_DEG)  # the angle asked for; the noise may add a bit
        rng = np.random.default_rng(seed)
        da, lx, ly = rng.normal(0.0, 1.0, 3)
        return cls(angle_deg=float(angle_deg + angle_sd_deg * da),
                   lateral=(float(lateral_sd * lx), float(lateral_sd * ly)))

    def __post_init__(self) -> None:
        _check_angle(self.angle_deg, MAX_ANGLE_DEG + 1.0)  # +1: a noisy 45 deg is 45 deg
        if not (-0.01 <= self.standoff <= 0.05):
            raise UserError(f"standoff must be in [-0.01, 0.05] m (negative: tip inside the "
                            f"hole), got {self.standoff}")
        if len(self.lateral) != 2 or max(abs(v) for v in self.lateral) > 0.005:
            raise UserError(f"lateral offset must be two values within 5 mm, got {self.lateral}")


def _check_angle(angle_deg: float, limit: float) -> None:
    if not (np.isfinite(angle_deg) and abs(angle_deg) <= limit):
        raise UserError(f"angle_deg must be within +-{limit:g} deg, got {angle_deg}")


def _rot_y(angle: float) -> np.ndarray:
    c, s = np.cos(angle), np.sin(angle)
    return np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]])


def tool_targets(ic: InitialCondition) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """World flange pose (position, rotation matrix) of each arm for ``ic``."""
    r_m = R_MASTER @ _rot_y(np.deg2rad(ic.angle_deg))
    tip = (MOUTH + R_SLAVE[:, 2] * ic.standoff  # slave tool z points out of the hole
           + R_SLAVE[:, 0] * ic.lateral[0] + R_SLAVE[:, 1] * ic.lateral[1])
    return {
        "master": (tip - r_m[:, 2] * TOOLTIP_OFFSET, r_m),
        "slave": (MOUTH - R_SLAVE[:, 2] * HOLE_MOUTH_OFFSET, R_SLAVE),
    }


def _orientation_error(r_target: np.ndarray, r: np.ndarray) -> np.ndarray:
    """Rotation vector (world frame) taking ``r`` to ``r_target``."""
    q = np.empty(4)
    mujoco.mju_mat2Quat(q, (r_target @ r.T).ravel())
    v = np.empty(3)
    mujoco.mju_quat2Vel(v, q, 1.0)
    return v


def solve_ik(scene: Scene, ic: InitialCondition, *, tol: float = 1e-6,
             max_iter: int = 1000) -> np.ndarray:
    """Return a qpos placing both flanges at :func:`tool_targets` (raises :class:`IKError`)."""
    return solve_flange_ik(scene, tool_targets(ic), POSTURES, tol=tol, max_iter=max_iter,
                           what=f"the initial condition at {ic.angle_deg:.2f} deg, standoff "
                                f"{ic.standoff * 1e3:g} mm")


def solve_flange_ik(scene: Scene, targets: dict[str, tuple[np.ndarray, np.ndarray]],
                    seeds: dict[str, np.ndarray], *, tol: float = 1e-6, max_iter: int = 1000,
                    what: str = "") -> np.ndarray:
    """A qpos placing the flange of each arm in ``targets`` at its world pose (position,
    rotation matrix), starting at ``seeds`` (rad) and pulled toward them in the null space;
    arms not in ``targets`` stay at their ``seeds`` (raises :class:`IKError`)."""
    model = scene.model
    data = mujoco.MjData(model)
    jac = np.zeros((6, model.nv))
    lo, hi = np.full(model.nq, -np.inf), np.full(model.nq, np.inf)
    lo[model.jnt_qposadr], hi[model.jnt_qposadr] = model.jnt_range[:, 0], model.jnt_range[:, 1]
    for arm, h in scene.arms.items():
        data.qpos[h.qpos] = seeds[arm]
    moving = {a: h for a, h in scene.arms.items() if a in targets}
    worst = np.inf
    for _ in range(max_iter):
        mujoco.mj_kinematics(model, data)
        mujoco.mj_comPos(model, data)
        worst = 0.0
        for arm, h in moving.items():
            pos, rot = targets[arm]
            err = np.concatenate([
                pos - data.site_xpos[h.flange_site],
                _orientation_error(rot, data.site_xmat[h.flange_site].reshape(3, 3)),
            ])
            worst = max(worst, float(np.abs(err).max()))
            mujoco.mj_jacSite(model, data, jac[:3], jac[3:], h.flange_site)
            j = jac[:, h.dof]
            lam = 1e-6
            jjt = j @ j.T + lam * np.eye(6)
            step = j.T @ np.linalg.solve(jjt, err)
            null = np.eye(7) - j.T @ np.linalg.solve(jjt, j)
            q = data.qpos[h.qpos]
            step += null @ (0.05 * (seeds[arm] - q))
            data.qpos[h.qpos] = q + np.clip(step, -0.1, 0.1)
        jnt = np.concatenate([h.qpos for h in moving.values()])
        data.qpos[jnt] = np.clip(data.qpos[jnt], lo[jnt] + 1e-3, hi[jnt] - 1e-3)
        if worst < tol:
            return data.qpos.copy()
    raise IKError(f"no joint configuration of the arms reaches {what or sorted(targets)}: "
                  f"outside their workspace (IK did not converge, worst error {worst:.2e})")
