"""Networked, fused and sweep-path episodes are the same bit for bit, for every named
configuration (A-F and the analysis cases): a sim and two impedance-controller processes over
real Zenoh sessions, the same services in one process on the in-memory bus (which hands per-tick
messages over as objects, sparing the codec), and the sweep path (the sim's and both
controllers' cores in one thread, no bus), in contact, with the seeded sensing noise off (it
reaches only a sim in the sweep's own process)."""

from __future__ import annotations

import pytest

from compliant_cell.control.presets import CONFIGS, arm_params
from compliant_cell.services.direct import DirectCell
from compliant_cell.services.fused import FusedCell
from compliant_cell.sim_cell.service import SENSING_NOISE, SimConfig
from compliant_cell.sim_cell.summary import EpisodeSummary

from procs import process_cell

pytestmark = pytest.mark.integration

TICKS = 2500  # 2.5 s: the peg is in the hole's mouth, in contact, from the first ticks
ANGLE = 8.0


def _key(summary: EpisodeSummary) -> tuple:
    """What the physics and the controllers made of the episode: not its deadline misses (a
    lockstep tick waits for its commands however late they are; on a loaded machine a
    networked one may be late)."""
    return (summary.qpos, summary.qvel, summary.metrics, summary.outcome,
            {arm: (c.applied, c.held, c.evicted) for arm, c in summary.arms.items()})


def test_every_configuration_runs_the_same_over_processes_fused_and_on_the_sweep_path():
    over = {}
    with process_cell("bits", kind="impedance") as c, c.client() as (cell, _):
        cell.wait_services({"sim", "master", "slave"}, timeout=60)
        for name, config in CONFIGS.items():
            params = {arm: arm_params(config, arm) for arm in ("master", "slave")}
            over[name] = cell.run_episode(TICKS, ANGLE, seed=1, params=params, timeout=600)
    fused = FusedCell(SimConfig(wait_for_controllers_s=5.0), controller="impedance")
    fused.serve_in_thread()
    try:
        local = fused.client("run")  # the name the sweep path's parameters go under
        direct = DirectCell(SimConfig())
        for name, config in CONFIGS.items():
            params = {arm: arm_params(config, arm) for arm in ("master", "slave")}
            ref = local.run_episode(TICKS, ANGLE, seed=1, params=params, timeout=600)
            assert ref.metrics.peak_net_contact_force > 1.0, name  # it was in contact
            assert _key(over[name]) == _key(ref), f"configuration {name} differs fused"
            swept = direct.run(params, ANGLE, seed=1, ticks=TICKS, until_outcome=False)
            assert _key(swept) == _key(ref), f"configuration {name} differs on the sweep path"
            assert swept.params_changed is False and swept.params == ref.params
    finally:
        fused.close()
    assert set("ABCDEF") < set(over) and len(over) == len(CONFIGS) >= 12


def test_a_sweeps_episodes_with_sensing_noise_are_the_same_fused_and_on_the_sweep_path():
    """What sweeps run: until the outcome, with the seeded sensing noise (drawn per tick from
    the reset's seed), as ``cell run --fused`` and the pool's workers run them."""
    noisy = SimConfig(wait_for_controllers_s=5.0, joint_noise_rad=SENSING_NOISE[0],
                      ft_noise_n=SENSING_NOISE[1])
    fused = FusedCell(noisy, controller="impedance")
    fused.serve_in_thread()
    try:
        local = fused.client("run")
        direct = DirectCell(noisy)
        for name in ("B", "E", "F", "M-rot-wrist"):
            params = {arm: arm_params(CONFIGS[name], arm) for arm in ("master", "slave")}
            for angle, seed in ((6.0, 2), (-10.0, 5)):
                ref = local.run_episode(None, angle, seed=seed, params=params,
                                        until_outcome=True, timeout=600)
                swept = direct.run(params, angle, seed=seed)
                assert ref.outcome is not None and ref.ticks > 500, name
                assert _key(swept) == _key(ref), f"{name} at {angle} deg differs"
                assert swept.ticks == ref.ticks and swept.params == ref.params
    finally:
        fused.close()
