"""Synthetic demonstrations with known answers (the method's self-check), for self-checks.

A peg pushed into a chamfered hole, in a tool frame whose ground truth is: desired direction
``-z``, one compliant translation axis ``x``, no desired rotation (and, with ``tilt_deg``, one
compliant rotation axis ``y``). Kinematic, not physical: the wrench is built to obey Coulomb
friction with coefficient ``mu`` on every contact, which is all the learner assumes.

Phases: free-space approach along ``-z``; sliding down a 45 deg chamfer toward the axis (from
the ``side`` +1 or -1 of x); sliding down the hole against one wall. With ``tilt_deg`` the peg
starts tilted about y and turns into line on the chamfer, its CoC (the wrist, ``lever`` behind
the tip) swinging along x. ``noise="teleop"`` adds what a teleoperated demonstration has: 8.7 Hz
hand tremor (as a stiff follower passes it on), uneven speed, sensor noise and slow force
drift.
"""

from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation

from .method import Samples

__all__ = ["chamfered_hole_demo", "free_space_demo"]

RATE = 1000.0  # Hz


def _noise(rng, n: int, kind: str):
    if kind == "none":
        return np.zeros((n, 3)), np.zeros((n, 3)), np.zeros((n, 6)), np.ones(n)
    if kind != "teleop":
        raise ValueError(f"unknown noise {kind!r}: 'none' or 'teleop'")
    t = np.arange(n) / RATE
    phase = rng.uniform(0, 2 * np.pi, (2, 3))
    # The hand's tremor as the follower shows it: ~0.1 mm at the hand, attenuated about
    # five-fold by a stiff follower whose own bandwidth is ~3-4 Hz.
    tremor = 3e-5 * np.sin(2 * np.pi * 8.7 * t[:, None] + phase[0])
    pos = tremor + rng.normal(0, 5e-6, (n, 3))  # encoder-level pose noise
    rot = np.deg2rad(0.03) * np.sin(2 * np.pi * 8.7 * t[:, None] + phase[1])
    drift = np.cumsum(rng.normal(0, 0.02, (n, 6)), axis=0)
    drift -= np.linspace(0, 1, n)[:, None] * drift[-1]  # a bounded slow wander
    wrench = rng.normal(0, 0.3, (n, 6)) + 0.1 * drift
    wrench[:, 3:] *= 0.02
    slow = np.cumsum(rng.normal(0, 1.0, n)) / np.sqrt(RATE)
    uneven = np.clip(1.0 + 0.3 * (slow - slow.mean()) / max(slow.std(), 1e-9), 0.3, 1.7)
    return pos, rot, wrench, uneven


def _assemble(vel: np.ndarray, wrench: np.ndarray, tilt: np.ndarray, rng, noise: str,
              start: np.ndarray) -> Samples:
    n = len(vel)
    dpos, drot, dwrench, uneven = _noise(rng, n, noise)
    pos = start + np.cumsum(vel * uneven[:, None], axis=0) / RATE + dpos
    rotvec = np.zeros((n, 3))
    rotvec[:, 1] = tilt
    rot = Rotation.from_rotvec(rotvec + drot).as_matrix()
    # the wrench is built in the nominal frame; express it in the (slightly turned) tool frame
    f = np.einsum("nji,nj->ni", rot, wrench[:, :3])
    tq = np.einsum("nji,nj->ni", rot, wrench[:, 3:])
    return Samples(t=np.arange(n) / RATE, pos=pos, rot=rot,
                   wrench=np.concatenate([f, tq], axis=1) + dwrench)


def chamfered_hole_demo(side: int = 1, seed: int = 0, mu: float = 0.25, noise: str = "none",
                        tilt_deg: float = 0.0, speed: float = 0.01, offset: float = 0.002,
                        depth: float = 0.02, lever: float = 0.1) -> Samples:
    """A demonstration into a chamfered hole from ``side`` (+1: the tip starts at +x)."""
    if side not in (1, -1):
        raise ValueError(f"side must be +1 or -1, got {side}")
    rng = np.random.default_rng(seed)
    approach, chamfer, inside = 0.02, offset * np.sqrt(2), depth
    n_a, n_c, n_i = (int(round(d / speed * RATE)) for d in (approach, chamfer, inside))
    n = n_a + n_c + n_i
    vel = np.zeros((n, 3))
    wrench = np.zeros((n, 6))
    tilt = np.zeros(n)
    vel[:n_a] = [0, 0, -speed]
    v_c = np.array([-side, 0.0, -1.0]) / np.sqrt(2)
    n_c_hat = np.array([-side, 0.0, 1.0]) / np.sqrt(2)
    normal = rng.uniform(4.0, 6.0, n_c)
    vel[n_a:n_a + n_c] = speed * v_c
    wrench[n_a:n_a + n_c, :3] = normal[:, None] * (n_c_hat - mu * v_c)
    vel[n_a + n_c:] = [0, 0, -speed]
    wall = rng.uniform(3.0, 5.0, n_i)
    wrench[n_a + n_c:, 0] = -side * wall
    wrench[n_a + n_c:, 2] = mu * wall
    if tilt_deg:
        a = np.deg2rad(tilt_deg)
        turn = np.clip((np.arange(n) - n_a) / n_c, 0.0, 1.0)
        tilt = a * (1 - turn)
        swing = np.gradient(lever * np.sin(tilt)) * RATE  # the wrist swings as the tip pivots
        vel[:, 0] += swing
        # the environment turns the peg into line: its torque does positive work on the tool
        wrench[n_a:n_a + n_c, 4] = -np.sign(a) * 0.3
    start = np.array([side * offset, 0.0, approach])
    return _assemble(vel, wrench, tilt, rng, noise, start)


def free_space_demo(seed: int = 0, noise: str = "teleop", speed: float = 0.01,
                    travel: float = 0.03) -> Samples:
    """A motion along ``-z`` that never touches anything."""
    rng = np.random.default_rng(seed)
    n = int(round(travel / speed * RATE))
    vel = np.tile([0.0, 0.0, -speed], (n, 1))
    wrench = np.zeros((n, 6))
    wrench[:, 2] = 0.6  # the follower's damping lag, well below contact
    return _assemble(vel, wrench, np.zeros(n), rng, noise, np.zeros(3))
