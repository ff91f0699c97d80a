"""Cartesian impedance at a centre of compliance, in the tool coordinate system (paper eq. 1).

    F = K_f (x* - x) - D_f v,    T = K_theta (beta* - beta) - D_theta omega

All vectors are in the tool coordinate system (TCS) at the CoC: the current tool frame, so a
compliant axis (stiffness 0) is compliant along the tool's own axis wherever the tool turns.
The wrench maps to joint torques through the Jacobian at the CoC, with a null-space posture term.
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np

__all__ = [
    "ImpedanceGains",
    "damping_matrix",
    "rotation_error",
    "impedance_wrench",
    "wrench_to_torque",
]

#: Damping (squared singular value) of the pseudo-inverse in the null-space projector: keeps the
#: projector bounded near the wrist singularity (joint 6 near pi, where this cell's horizontal
#: tool poses sit) at the cost of a slight leak of the posture term into the task.
PINV_DAMPING = 1e-4


def damping_matrix(k: np.ndarray, ratio: float, compliant_damping: float) -> np.ndarray:
    """Damping for stiffness ``k`` (3x3, symmetric PSD): ``2 ratio sqrt(k_i)`` on each principal
    axis of ``k`` (unit effective mass, as Franka's example controllers assume), and
    ``compliant_damping`` on axes of zero stiffness, where a compliant arm still needs damping."""
    w, v = np.linalg.eigh(k)
    w = np.clip(w, 0.0, None)
    d = np.where(w > 1e-9, 2.0 * ratio * np.sqrt(w), compliant_damping)
    return (v * d) @ v.T


@dataclass(frozen=True)
class ImpedanceGains:
    """Stiffness and damping of eq. 1, in the TCS: ``k_f``, ``d_f`` (N/m, N s/m), ``k_theta``,
    ``d_theta`` (N m/rad, N m s/rad)."""

    k_f: np.ndarray
    k_theta: np.ndarray
    d_f: np.ndarray
    d_theta: np.ndarray

    @classmethod
    def from_stiffness(cls, k_f, k_theta, ratio: float, compliant_damping_f: float,
                       compliant_damping_theta: float) -> ImpedanceGains:
        """The gains of stiffness ``k_f``, ``k_theta`` with damping :func:`damping_matrix` of
        ``ratio`` and the compliant axes' damping (the figures of
        :class:`~compliant_cell.protocol.ImpedanceParams`, which has their defaults)."""
        k_f, k_theta = np.asarray(k_f, dtype=float), np.asarray(k_theta, dtype=float)
        return cls(k_f, k_theta, damping_matrix(k_f, ratio, compliant_damping_f),
                   damping_matrix(k_theta, ratio, compliant_damping_theta))


def rotation_error(r_star: np.ndarray, r: np.ndarray) -> np.ndarray:
    """``beta* - beta``: the rotation vector (rad) taking ``r`` to ``r_star``, in the frame
    ``r`` (the current TCS)."""
    q = np.empty(4)
    mujoco.mju_mat2Quat(q, (r.T @ r_star).ravel())
    v = np.empty(3)
    mujoco.mju_quat2Vel(v, q, 1.0)
    return v


def impedance_wrench(pos_err: np.ndarray, rot_err: np.ndarray, v: np.ndarray, w: np.ndarray,
                     gains: ImpedanceGains) -> np.ndarray:
    """Eq. 1 in the TCS: ``[F (N), T (N m)]`` from the position error ``x* - x`` (m), rotation
    error (rad), linear velocity ``v`` (m/s) and angular velocity ``w`` (rad/s)."""
    f = gains.k_f @ pos_err - gains.d_f @ v
    t = gains.k_theta @ rot_err - gains.d_theta @ w
    return np.concatenate([f, t])


def wrench_to_torque(jac: np.ndarray, wrench: np.ndarray, q: np.ndarray, dq: np.ndarray,
                     q_null: np.ndarray, k_null: float) -> np.ndarray:
    """Joint torques (N m) realising ``wrench`` (base frame, at the Jacobian's point) plus a
    posture term toward ``q_null`` (rad) projected into the null space of the task.

    ``tau = J^T W + (I - J^T J^{+T}) (k (q_null - q) - 2 sqrt(k) dq)``, with a damped
    pseudo-inverse so the projection stays bounded near singularities.
    """
    jjt = jac @ jac.T + PINV_DAMPING * np.eye(6)
    jac_pinv_t = np.linalg.solve(jjt, jac)  # (J^+)^T = (J J^T)^-1 J
    null = np.eye(7) - jac.T @ jac_pinv_t
    posture = k_null * (q_null - q) - 2.0 * np.sqrt(k_null) * dq
    return jac.T @ wrench + null @ posture
