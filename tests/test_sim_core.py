"""The sim's tick core alone: no bus, no threads, its outbox read directly."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest

from compliant_cell.protocol.messages import ARMS, EventKind
from compliant_cell.sim_cell.config import SimConfig
from compliant_cell.sim_cell.core import PendingFault, SimCore, SimEvent, Truth
from compliant_cell.sim_cell.initial import InitialCondition
from compliant_cell.sim_cell.summary import Fault


@pytest.fixture(scope="module")
def core_cell():
    return SimCore(SimConfig()).cell


def _core(cell, **config) -> SimCore:
    core = SimCore(SimConfig(**config), cell)
    core.reset(InitialCondition())
    return core


def _kinds(core: SimCore) -> list[str]:
    return [e.kind for e in core.take_events() if isinstance(e, SimEvent)]


def _command(core: SimCore, arm: str, tau=None):
    """A command answering this tick's state: the torque the arm applies now (none: it
    holds still under gravity no better than that)."""
    tau = core.cell.tau_applied[arm].tolist() if tau is None else tau
    return SimpleNamespace(tau=tau, tick=core.tick, seq=core.tick)


def test_an_arm_without_a_command_is_held_and_counted(core_cell):
    core = _core(core_cell)
    core.begin({"master": True, "slave": True}, ticks=5)
    held_q = None
    for k in range(5):
        states = core.sense()
        assert [s.arm for s in states] == list(ARMS) and states[0].tick == k
        assert states[0].fields()["q"] == core.cell.sense_lists("master")["q"]
        going_on = core.end_tick({"master": None, "slave": _command(core, "slave")})
        held_q = held_q if held_q is not None else core.cell.hold_q["master"].copy()
        assert going_on == (k < 4)
    assert core.arms["master"].held == 5 and core.arms["master"].applied == 0
    assert core.arms["slave"].applied == 5 and core.arms["slave"].held == 0
    np.testing.assert_array_equal(core.cell.hold_q["master"], held_q)  # captured once
    summary = core.finish({}, {})
    assert summary.ticks == 5 and summary.final_tick == 5
    assert summary.arms["master"].held == 5
    assert _kinds(core)[-1] == EventKind.FINISHED


def test_an_arm_without_a_controller_is_held_from_the_start_and_said(core_cell):
    core = _core(core_cell)
    core.take_events()
    core.begin({"master": True}, ticks=3)
    events = core.take_events()
    assert [(e.kind, e.detail.get("arm")) for e in events] == [
        (EventKind.HELD, "slave"), (EventKind.STARTED, None)]
    assert core.arms["slave"].evicted == "no controller at start"


def test_a_fault_holds_both_arms_and_ends_the_episode_at_that_tick(core_cell):
    core = _core(core_cell)
    core.begin({a: True for a in ARMS}, ticks=None)
    core.sense()
    assert core.end_tick({a: _command(core, a) for a in ARMS})
    core.take_events()
    core.sense()
    fault = PendingFault("slave", "liveliness of 'slave' lost", detected_tick=1)
    assert not core.end_tick({a: _command(core, a) for a in ARMS}, fault)
    assert core.arms["master"].held == 1 and core.arms["slave"].held == 1  # both held
    events = [e for e in core.take_events() if isinstance(e, SimEvent)]
    assert [e.kind for e in events] == [EventKind.FAULT, EventKind.OUTCOME]
    assert events[1].detail["outcome"] == "fault"
    assert core.run.fault == Fault(arm="slave", reason="liveliness of 'slave' lost",
                                   detected_tick=1, held_tick=1,
                                   last_commands={"master": 0, "slave": 0})
    assert core.finish({}, {}).fault == core.run.fault


def test_the_truth_is_sampled_every_clock_period(core_cell):
    core = _core(core_cell, clock_every=4)
    core.begin({}, ticks=9)
    while core.end_tick(dict.fromkeys(ARMS)):
        pass
    truth = [e for e in core.take_events() if isinstance(e, Truth)]
    assert [t.tick for t in truth] == [4, 8]
    assert all(t.episode == core.episode for t in truth)


def test_a_realtime_tick_that_holds_or_applies_an_old_command_is_a_deadline_miss(core_cell):
    core = _core(core_cell, mode="realtime")
    core.begin({a: True for a in ARMS}, ticks=None)
    core.take_events()
    old = _command(core, "master")
    core.end_tick({"master": old, "slave": _command(core, "slave")})
    core.account_late("master", old)  # tick 1 applies tick 0's command: late by one
    core.account_late("slave", None)  # held
    core.account_late("slave", None)
    assert (core.arms["master"].late, core.arms["master"].max_age) == (1, 1)
    assert core.arms["slave"].deadline_misses == 2 and core.arms["slave"].late == 0
    missed = [e for e in core.take_events() if e.kind == EventKind.DEADLINE_MISSED]
    assert [e.detail["arm"] for e in missed] == ["master", "slave"]  # the first of each arm


def test_a_teleport_reset_is_refused_to_a_stand_in_driver(core_cell):
    core = SimCore(SimConfig(driver=True), core_cell)
    with pytest.raises(ValueError, match="cannot write joint positions"):
        core.reset(InitialCondition())


def test_the_referees_net_contact_force_is_the_peg_hole_contacts_summed_in_the_world():
    """The referee's net force on the peg, as the sum over MuJoCo's peg-hole contacts of each
    one's force turned into the world frame (contacts of other pairs left out), with the peg
    pressed into the hole's wall on the sweep path."""
    import mujoco

    from compliant_cell.control.presets import CONFIGS, arm_params
    from compliant_cell.services.direct import DirectCell

    direct = DirectCell(SimConfig())
    params = {arm: arm_params(CONFIGS["E"], arm) for arm in ARMS}
    direct.run(params, 8.0, ticks=1500, until_outcome=False)
    cell = direct.core.cell
    m, d = cell.model, cell.data
    mujoco.mj_forward(m, d)  # the contacts' forces solved for data.contact
    peg, hole = set(cell.arms["master"].tool_geoms), set(cell.arms["slave"].tool_geoms)
    net, f6, pairs = np.zeros(3), np.zeros(6), 0
    for i in range(d.ncon):
        g0, g1 = (int(g) for g in d.contact.geom[i])
        if (g0 in peg and g1 in hole) or (g1 in peg and g0 in hole):
            pairs += 1
            mujoco.mj_contactForce(m, d, i, f6)
            f = d.contact.frame[i].reshape(3, 3).T @ f6[:3]  # on geom 1 by geom 0
            net += f if g0 in hole else -f
    assert pairs >= 2, "the peg touches the hole in more than one place"
    referee = direct.core.run.referee
    assert referee._net_force() == pytest.approx(float(np.linalg.norm(net)), rel=1e-12)
    assert referee._net_force() > 1.0
