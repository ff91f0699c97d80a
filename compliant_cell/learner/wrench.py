"""The paper's environment-wrench estimate, with the follower's joint friction taken out.

The paper estimates the environment wrench from its teleoperated arm's controller: at rest the
arm's commanded wrench balances the environment's, ``F_env = -W_cmd``. The cell records that
estimate (``wrench_est``), but the follower's joints also carry friction (``JointFriction``:
Coulomb/stiction ``s`` and viscous ``b`` per joint), which the controller overcomes too:
quasi-statically ``J^T (W_cmd + F_env) + tau_f = 0`` with ``tau_f = -(s sign(dq) + b dq)``
(the null-space posture torque has no task-space part), so

    F_env = -W_cmd + (J^+)^T (s sign(dq) + b dq)

with ``(J^+)^T = (J J^T)^-1 J`` (the same damped pseudo-inverse the controller uses). The
joint friction is the follower's known model (the sim's, read from ``sim_cell.scene``: a real
arm would use its identified one); ``sign`` is smoothed over ``SIGN_WIDTH`` since stiction
holds a joint still anywhere within ``+-s``. What this cannot remove: the arm's inertia and the
controller's own lag behind contact transients (the F/T sees the impacts at the wall, the
controller wrench a low-passed version of them).
"""

from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation

from ..control.kinematics import ArmKinematics
from ..sim_cell.scene import JointFriction

__all__ = ["friction_compensated", "SIGN_WIDTH"]

#: Joint speed (rad/s) over which the Coulomb term's sign goes from -1 to +1 (tanh): a Panda
#: joint moving at 1 mrad/s is sliding, the demonstrations' wrist joints turn at ~5-50 mrad/s.
SIGN_WIDTH = 1e-3
#: The controller's pseudo-inverse damping (control.impedance).
PINV_DAMPING = 1e-6


#: How well the follower's joint friction is known (relative): its scale is an assumption, not
#: an identification (``JointFriction``; 0.05-0.2 all plausible), so a decision from the
#: estimate must hold for any friction within a factor of 1.5 of the model's.
FRICTION_DOUBT = 0.5


def friction_compensated(columns: dict[str, np.ndarray], tooltip_offset: float,
                         friction=None) -> tuple[np.ndarray, np.ndarray]:
    """``(wrench, doubt)``, both ``(N, 6)`` in the tool frame about the flange (N, N m): the
    estimate ``-W_cmd`` plus the follower's modelled joint friction mapped to the flange, and
    ``FRICTION_DOUBT`` times that friction part (the learner's :attr:`Samples.doubt`), from a
    demonstration's columns (``q``, ``dq``, ``quat``, ``wrench_est``). ``friction``: a
    ``JointFriction`` (default: the cell's)."""
    static, viscous = (friction or JointFriction()).values()
    kin = ArmKinematics(tooltip_offset)
    q, dq, est = columns["q"], columns["dq"], columns["wrench_est"]
    rot = Rotation.from_quat(columns["quat"][:, [1, 2, 3, 0]]).as_matrix()
    tau = static * np.tanh(dq / SIGN_WIDTH) + viscous * dq  # (N, 7) the controller overcomes
    part = np.empty_like(est)
    for i in range(len(q)):
        kin.update(q[i])
        j = kin.jacobian("wrist")
        w = np.linalg.solve(j @ j.T + PINV_DAMPING * np.eye(6), j @ tau[i])  # base frame
        part[i, :3] = rot[i].T @ w[:3]
        part[i, 3:] = rot[i].T @ w[3:]
    return est + part, FRICTION_DOUBT * part
