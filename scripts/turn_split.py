"""How the two arms share an episode's motion: each arm's turn (deg) and its tooltip's travel (mm)
from the start to the end of the episode, beside its joint distance (rad, Table II's), for the
configurations and seeds given, on the sweep path (no sensing noise). Table II's joint distances
are these motions' joint paths: where two configurations split the turn alike, their joint
distances are alike.

    python scripts/turn_split.py --gains libfranka_4n --configs D,E --seeds 0,1 --angle 8
"""

from __future__ import annotations

import argparse

import numpy as np

from compliant_cell.control.gains import GAINS
from compliant_cell.control.kinematics import ArmKinematics
from compliant_cell.control.presets import CONFIGS, arm_params
from compliant_cell.control.workpieces import TOOLTIP_OFFSETS
from compliant_cell.protocol.messages import ARMS
from compliant_cell.services.direct import DirectCell
from compliant_cell.sim_cell.config import SimConfig


def split(config: str, gains: str, angle: float, seed: int) -> str:
    """One episode's line: outcome, duration, and per arm its turn, tooltip travel and joint
    distance."""
    params = {arm: arm_params(CONFIGS[config], arm, gains=GAINS[gains]) for arm in ARMS}
    direct = DirectCell(SimConfig())
    summary = direct.run(params, angle, seed=seed)
    cell = direct.core.cell
    parts = []
    for arm in ARMS:
        kin = ArmKinematics(TOOLTIP_OFFSETS[arm])
        kin.update(np.asarray(summary.initial[arm].q))
        x0, r0 = kin.pose("tooltip")
        kin.update(cell.data.qpos[cell.arms[arm].qpos])
        x1, r1 = kin.pose("tooltip")
        turn = np.degrees(np.arccos(np.clip((np.trace(r0.T @ r1) - 1) / 2, -1.0, 1.0)))
        parts.append(f"{arm} turns {turn:.2f} deg, its tooltip moves "
                     f"{np.linalg.norm(x1 - x0) * 1e3:.1f} mm, joint distance "
                     f"{getattr(summary.metrics, arm).joint_distance:.3f} rad")
    return (f"{config} {angle:+g} deg seed {seed}: {summary.outcome.outcome} after "
            f"{summary.metrics.duration_s:.1f} s; " + "; ".join(parts))


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0],
                                formatter_class=argparse.RawDescriptionHelpFormatter,
                                epilog=__doc__.split("\n\n", 2)[-1])
    p.add_argument("--gains", default="cell", choices=sorted(GAINS),
                   help="the named gains (default: cell)")
    p.add_argument("--configs", default="D,E", help="configurations (default: D,E)")
    p.add_argument("--seeds", default="0", help="seeds (default: 0)")
    p.add_argument("--angle", type=float, default=8.0, help="initial error, deg (default: 8)")
    args = p.parse_args()
    configs = [c for c in args.configs.split(",") if c]
    unknown = [c for c in configs if c not in CONFIGS]
    if unknown:
        p.error(f"unknown configuration(s) {unknown}: from {', '.join(CONFIGS)}")
    try:
        seeds = [int(s) for s in args.seeds.split(",") if s]
    except ValueError:
        p.error(f"--seeds must be integers separated by commas, got {args.seeds!r}")
    for config in configs:
        for seed in seeds:
            print(split(config, args.gains, args.angle, seed), flush=True)


if __name__ == "__main__":
    main()
