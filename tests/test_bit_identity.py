"""Networked, fused and sweep-path episodes are the same bit for bit, for every named
configuration (A-F and the analysis cases): a sim and two impedance-controller processes over
real Zenoh sessions, the same services in one process on the in-memory bus (which hands per-tick
messages over as objects, sparing the codec), and the sweep path (the sim's and both
controllers' cores in one thread, no bus), in contact, with the seeded sensing noise off (it
reaches only a sim in the sweep's own process); and the sweep path's two ways of stepping (its
compiled steady tick, the followers' own) against the fused cell, a limit fault included."""

from __future__ import annotations

import numpy as np
import pytest

from compliant_cell.control.presets import CONFIGS, arm_params
from compliant_cell.protocol.messages import ARMS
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


def test_the_sweep_path_refuses_a_command_beyond_the_limits_as_the_sim_does(monkeypatch):
    """A command over the Panda's torque limit is counted as a rejection and ends the episode on
    a fault at that tick, both arms held, on the sweep path's compiled tick as in the sim
    service: the limit the sim checks against lowered to 0.5 N m (the controllers' own limiter
    keeps the Panda's 87/12 N m, so their commands cross it once the contact loads the arm)."""
    from compliant_cell.control import limits

    direct = DirectCell(SimConfig())
    fused = FusedCell(SimConfig(wait_for_controllers_s=5.0), controller="impedance")
    monkeypatch.setattr(limits, "TORQUE_LIMIT", np.full(7, 0.5))
    params = {arm: arm_params(CONFIGS["E"], arm) for arm in ARMS}
    summary = direct.run(params, 8.0, ticks=3000, until_outcome=False)
    assert summary.rejections == {"limits": 1}
    assert summary.outcome.outcome == "fault"
    reason = summary.fault.reason
    assert "torque limit: joint" in reason and "(limit 0.5 N m)" in reason
    assert 1 < summary.fault.detected_tick < 3000  # a steady tick, not the first
    assert summary.ticks == summary.fault.detected_tick + 1
    assert all(summary.arms[a].held == 1 for a in ARMS)
    fused.serve_in_thread()
    try:
        ref = fused.client("run").run_episode(3000, 8.0, params=params, timeout=600)
    finally:
        fused.close()
    assert ref.fault == summary.fault and ref.rejections == summary.rejections
    assert ref.qpos == summary.qpos and ref.arms == summary.arms


def test_the_sweep_path_steps_through_the_followers_where_the_compiled_tick_does_not_apply(
        monkeypatch):
    """A smooth start (its speed ramp is Python's) keeps every tick in the followers: no steady
    tick starts, and the episode is the fused cell's, bit for bit; the same configuration
    without it runs the steady tick from tick 1."""
    from dataclasses import replace

    from compliant_cell.control.gains import CELL_GAINS
    from compliant_cell.services import steady

    started = []
    plain = steady.SteadyTick.start.__func__
    monkeypatch.setattr(steady.SteadyTick, "start", classmethod(
        lambda cls, core, followers: started.append(plain(cls, core, followers)) or started[-1]))
    smooth = replace(CELL_GAINS, smooth_start=True)
    direct = DirectCell(SimConfig())
    fused = FusedCell(SimConfig(wait_for_controllers_s=5.0), controller="impedance")
    fused.serve_in_thread()
    try:
        for gains, steady_ticks in ((smooth, False), (CELL_GAINS, True)):
            params = {arm: arm_params(CONFIGS["E"], arm, gains=gains) for arm in ARMS}
            swept = direct.run(params, 8.0, seed=3, ticks=1500, until_outcome=False)
            assert (started[-1] is not None) is steady_ticks
            ref = fused.client("run").run_episode(1500, 8.0, seed=3, params=params, timeout=600)
            assert (swept.qpos, swept.qvel, swept.metrics) == (ref.qpos, ref.qvel, ref.metrics)
    finally:
        fused.close()


def test_the_sweep_paths_compiled_runs_of_ticks_decide_and_sample_as_the_fused_cell(
        monkeypatch):
    """Most ticks go several at a time through ``steady_ticks`` (all but the net force's
    samples), and what they decide is the fused cell's: the same outcome and reason on the same
    tick, a jam among them (a 0.3 s window at 0.2 N, so that one comes within seconds; its
    reason reads the window's oldest step), the same final state; and their ground-truth
    samples are those of the same episode a tick at a time."""
    from compliant_cell.services import steady
    from compliant_cell.sim_cell.outcome import OutcomeCriteria

    stepped = []
    plain = steady.steady_ticks
    monkeypatch.setattr(steady, "steady_ticks",
                        lambda *a: stepped.append(plain(*a)) or stepped[-1])
    quick_jam = OutcomeCriteria(jam_window_s=0.3, jam_force=0.2, jam_progress=0.002,
                                jam_alignment_deg=2.0)
    config = SimConfig(wait_for_controllers_s=5.0, joint_noise_rad=SENSING_NOISE[0],
                       ft_noise_n=SENSING_NOISE[1], criteria=quick_jam)
    fused = FusedCell(config, controller="impedance")
    fused.serve_in_thread()
    outcomes = set()
    try:
        for name, angle, seed in (("A", -12.0, 0), ("E", 8.0, 1)):
            params = {arm: arm_params(CONFIGS[name], arm) for arm in ARMS}
            stepped.clear()
            truth = []
            swept = DirectCell(config).run(params, angle, seed=seed, truth=truth)
            ref = fused.client("run").run_episode(None, angle, seed=seed, params=params,
                                                  until_outcome=True, timeout=600)
            assert _key(swept) == _key(ref), f"{name} at {angle} deg differs"
            assert swept.ticks == ref.ticks
            outcomes.add(swept.outcome.outcome)
            assert sum(n for n, _ in stepped) > 0.85 * swept.ticks
            with monkeypatch.context() as one_at_a_time:
                one_at_a_time.setattr(steady.SteadyTick, "_several", lambda self, fixed: None)
                single = []
                again = DirectCell(config).run(params, angle, seed=seed, truth=single)
            assert _key(again) == _key(swept) and single == truth
            assert truth[-1].tick == swept.final_tick  # the deciding tick's sample
    finally:
        fused.close()
    assert "jam" in outcomes, outcomes
