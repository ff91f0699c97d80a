"""The sim's per-tick arithmetic, compiled (numba): what a driver senses, what an actuator
applies, what the referee follows. One implementation for every path that runs the sim (its
process, a fused cell, the sweep path); :mod:`.physics` and :mod:`.outcome` call them."""

from __future__ import annotations

import math

import numba
import numpy as np

from ..control.core import quat_of

__all__ = ["sense_arms", "clip_torque", "referee_tick", "referee_decide", "net_force",
           "SUCCESS", "ROTATION_FAILURE", "JAM", "TIMEOUT", "DECIDE_CRITERIA"]


@numba.njit("void(f8[:, ::1], f8[:, ::1], f8[:, ::1], f8[:, ::1], f8[:], i8[:, ::1], f8[:, ::1], "
            "f8[:, ::1])",
            cache=True, nogil=True)
def sense_arms(xpos, xmat, site_xpos, site_xmat, sensordata, at, tool,
               sensed):  # pragma: no cover - compiled
    """Each arm's flange in its base frame and the external wrench on its tool, into its row
    of ``sensed`` (position m, quaternion w x y z, wrench N and N m in the flange frame). Row
    ``i`` of ``at``: the arm's base body, flange site, F/T force and torque addresses; of
    ``tool``: the tool's weight (N, world frame) and centre of mass (flange frame).

    The wrench is minus the F/T sensor's reading (the flange's wrench on the tool) minus the
    tool's weight and its moment about the flange: what a tared sensor with the load configured
    reports."""
    m = np.empty((3, 3))
    w = np.empty(3)
    for a in range(at.shape[0]):
        base, site, fa, ta = at[a, 0], at[a, 1], at[a, 2], at[a, 3]
        bx, br = xpos[base], xmat[base].reshape((3, 3))
        fx, fr = site_xpos[site], site_xmat[site].reshape((3, 3))
        out = sensed[a]
        for i in range(3):
            out[i] = (br[0, i] * (fx[0] - bx[0]) + br[1, i] * (fx[1] - bx[1])
                      + br[2, i] * (fx[2] - bx[2]))
            for j in range(3):
                m[i, j] = br[0, i] * fr[0, j] + br[1, i] * fr[1, j] + br[2, i] * fr[2, j]
        quat_of(m, out[3:7])
        weight, com = tool[a, 0:3], tool[a, 3:6]
        for i in range(3):  # the weight in the flange frame
            w[i] = fr[0, i] * weight[0] + fr[1, i] * weight[1] + fr[2, i] * weight[2]
        for i in range(3):
            out[7 + i] = -sensordata[fa + i] - w[i]
        out[10] = -sensordata[ta] - (com[1] * w[2] - com[2] * w[1])
        out[11] = -sensordata[ta + 1] - (com[2] * w[0] - com[0] * w[2])
        out[12] = -sensordata[ta + 2] - (com[0] * w[1] - com[1] * w[0])


@numba.njit("void(f8[:], f8[:], f8, f8[:], f8[:], i8)", cache=True, nogil=True)
def clip_torque(cmd, applied, rate_step, limit, ctrl, first):  # pragma: no cover - compiled
    """``applied`` moves toward ``cmd`` by at most ``rate_step`` per joint, within
    ``+-limit`` (N m), and goes to the actuators ``ctrl[first:first + 7]``."""
    for j in range(cmd.shape[0]):
        change = min(max(cmd[j] - applied[j], -rate_step), rate_step)
        applied[j] = min(max(applied[j] + change, -limit[j]), limit[j])
        ctrl[first + j] = applied[j]


@numba.njit("UniTuple(f8, 2)(f8[:], f8[:], f8[:], f8[:], f8[:], f8[:], f8[:], f8[:], f8[:], f8[:])",
            cache=True, nogil=True)
def referee_tick(q, q_prev, dist, w_master, w_slave, peak_ft, tip, mouth, hole_z,
                 peg_z):  # pragma: no cover - compiled
    """Account for a step: each joint's distance (``dist`` += |q - q_prev|), each arm's peak
    flange force (``peak_ft``: master, slave); return the insertion depth (m: the peg tip past
    the mouth along the hole's axis) and the axes' angle (deg)."""
    for j in range(q.shape[0]):
        dist[j] += abs(q[j] - q_prev[j])
        q_prev[j] = q[j]
    for a in range(2):
        f = w_master if a == 0 else w_slave
        ft = math.sqrt(f[0] * f[0] + f[1] * f[1] + f[2] * f[2])
        if ft > peak_ft[a]:
            peak_ft[a] = ft
    depth = -((tip[0] - mouth[0]) * hole_z[0] + (tip[1] - mouth[1]) * hole_z[1]
              + (tip[2] - mouth[2]) * hole_z[2])
    c = -(peg_z[0] * hole_z[0] + peg_z[1] * hole_z[1] + peg_z[2] * hole_z[2])
    return depth, math.degrees(math.acos(min(1.0, max(-1.0, c))))


#: The outcomes :func:`referee_decide` tells (0: none).
SUCCESS, ROTATION_FAILURE, JAM, TIMEOUT = 1, 2, 3, 4
#: The entries of :func:`referee_decide`'s ``crit``, in order.
DECIDE_CRITERIA = ("success_depth", "success_angle_deg", "rotation_failure_above_deg",
                   "jam_force", "jam_progress", "jam_alignment_deg", "timeout_s")


@numba.njit("i8(f8, f8, f8, f8, f8[:, ::1], i8[::1], f8[::1])", cache=True, nogil=True)
def referee_decide(depth, angle, elapsed, force, window, at, crit):  # pragma: no cover - compiled
    """Add the step's ``depth`` (m) and ``angle`` (deg) to the jam window, a ring of its last
    ``len(window)`` steps (``at``: where the next goes, how many it holds), and return the
    outcome the criteria ``crit`` (:data:`DECIDE_CRITERIA`) decide at ``elapsed`` s with the
    latest net contact force ``force`` (N): :data:`SUCCESS`, :data:`ROTATION_FAILURE`,
    :data:`JAM` (no progress over a full window while pushing), :data:`TIMEOUT`, or 0. The
    window's oldest step is ``window[at[0]]`` once it is full."""
    n = window.shape[0]
    window[at[0], 0], window[at[0], 1] = depth, angle
    at[0] = (at[0] + 1) % n
    if at[1] < n:
        at[1] += 1
    if depth >= crit[0] and angle <= crit[1]:
        return SUCCESS
    if angle > crit[2]:
        return ROTATION_FAILURE
    oldest = at[0] if at[1] == n else 0
    if (at[1] == n and force > crit[3] and depth - window[oldest, 0] < crit[4]
            and window[oldest, 1] - angle < crit[5]):
        return JAM
    if elapsed >= crit[6]:
        return TIMEOUT
    return 0


@numba.njit("f8(f8[:, ::1], f8[:, :], i8[:], b1[:])", cache=True, nogil=True)
def net_force(forces, frames, which, on_peg):  # pragma: no cover - compiled
    """The norm of the net force (N) of the contacts ``which``: contact ``which[k]`` pushes with
    ``forces[k]`` (its first three: normal and tangential, in its frame, row ``which[k]`` of
    ``frames``: normal then tangents) on geom 1 by geom 0, and counts with its sign
    (``on_peg[k]``: geom 0 is the hole's, so that force is on the peg)."""
    nx, ny, nz = 0.0, 0.0, 0.0
    for k in range(which.shape[0]):
        fr, f = frames[which[k]], forces[k]
        s = 1.0 if on_peg[k] else -1.0
        nx += s * (fr[0] * f[0] + fr[3] * f[1] + fr[6] * f[2])
        ny += s * (fr[1] * f[0] + fr[4] * f[1] + fr[7] * f[2])
        nz += s * (fr[2] * f[0] + fr[5] * f[1] + fr[8] * f[2])
    return math.sqrt(nx * nx + ny * ny + nz * nz)
