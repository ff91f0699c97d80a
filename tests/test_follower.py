"""The impedance controller's decisions without a bus: the follower core gets messages as
objects and answers into its outbox, in the order they must be sent."""

from __future__ import annotations

import numpy as np
import pytest

from compliant_cell.control import ArmKinematics
from compliant_cell.control.core import LawState, step
from compliant_cell.control.presets import CONFIGS, arm_params
from compliant_cell.control.workpieces import TOOLTIP_OFFSETS
from compliant_cell.controllers.follower import (
    ACK,
    COMMAND,
    DT,
    STATUS,
    TOOLTIP,
    Follower,
    default_params,
)
from compliant_cell.protocol import ArmState, ImpedanceParams, LeaderTarget
from compliant_cell.sim_cell.initial import POSTURES

Q = POSTURES["master"].tolist()


def _state(tick: int, episode: int = 1, arm: str = "master") -> ArmState:
    return ArmState(sender="sim", arm=arm, episode=episode, tick=tick, stamp_ns=tick * 1_000_000,
                    q=Q, dq=[0.0] * 7, tau_applied=[0.0] * 7, tau_commanded=[0.0] * 7,
                    wrench_ext=[0.0] * 6, flange_pos=[0.0] * 3, flange_quat=[1.0, 0, 0, 0])


def _leader(seq: int, apply_tick: int, next_tick: int | None, step_m: float = 1e-4):
    return LeaderTarget(sender="teleop", seq=seq, arm="master", episode=1,
                        delta=[0.0, 0.0, step_m, 0.0, 0.0, 0.0], apply_tick=apply_tick,
                        next_tick=next_tick)


def _topics(out) -> list[str]:
    return [topic for topic, _ in out]


def test_parameters_are_scheduled_then_applied_at_their_tick_before_its_command():
    f = Follower("master", status_every=5)
    fields = arm_params(CONFIGS["F"], "master")
    f.on_params(ImpedanceParams(sender="op", arm="master", version=7, apply_episode=1,
                                apply_tick=3, **fields))
    (topic, ack), = f.take()
    assert topic == ACK and ack["scheduled"] and ack["version"] == 7
    for tick in range(3):
        f.control(_state(tick))
        out = f.take()
        assert COMMAND in _topics(out) and ACK not in _topics(out)
    assert f.params.version == 0  # still the default set
    f.control(_state(3))
    out = f.take()
    # applied at its tick, acknowledged before the command; F's master publishes its tooltip
    # for the slave before the command too
    assert _topics(out) == [ACK, TOOLTIP, COMMAND]
    assert out[0][1]["applied_tick"] == 3 and f.params.version == 7
    f.control(_state(5))
    assert _topics(f.take())[-1] == STATUS  # every status_every ticks


def test_a_parameter_set_for_a_past_tick_is_refused_with_the_reason():
    f = Follower("slave")
    f.control(_state(0, arm="slave"))
    f.control(_state(1, arm="slave"))
    f.take()
    f.on_params(ImpedanceParams(sender="op", arm="slave", version=2, apply_episode=1,
                                apply_tick=1, **arm_params(CONFIGS["E"], "slave")))
    (topic, ack), = f.take()
    assert topic == ACK and not ack["accepted"] and "is past" in ack["reason"]


def test_a_sim_that_went_away_leaves_no_timeline_behind():
    """A restarted sim numbers its episodes and ticks afresh: parameters for tick 0 of its
    episode 1 are taken, however far the old sim's episode 1 had run; what waited for a tick of
    the old sim is refused."""
    f = Follower("slave")
    fields = arm_params(CONFIGS["E"], "slave")
    for tick in range(3260, 3263):
        f.control(_state(tick, arm="slave"))
    f.on_params(ImpedanceParams(sender="op", arm="slave", version=2, apply_episode=2,
                                apply_tick=0, **fields))
    f.take()
    f.sim_gone()
    (topic, ack), = f.take()  # the set queued for the old sim's episode 2
    assert topic == ACK and ack["version"] == 2 and not ack["accepted"]
    assert "went away" in ack["reason"]
    f.on_params(ImpedanceParams(sender="op", arm="slave", version=3, apply_episode=1,
                                apply_tick=0, **fields))
    (topic, ack), = f.take()
    assert ack["accepted"] and ack["scheduled"]
    f.control(_state(0, arm="slave"))
    assert f.params.version == 3 and f.episode == 1 and f.tick == 0


def test_a_lockstep_leaders_announced_tick_waits_for_its_target():
    f = Follower("master")
    f.control(_state(0))
    f.on_leader(_leader(0, apply_tick=1, next_tick=2))
    assert not f.must_wait(_state(1))
    f.control(_state(1))  # applies target 0, which announces the next for tick 2
    assert f.must_wait(_state(2))
    f.on_leader(_leader(1, apply_tick=2, next_tick=3))
    assert not f.must_wait(_state(2))
    f.control(_state(2))
    assert f.law.leader_targets == 2
    assert f.law.leader_total[2] == pytest.approx(2e-4)
    # the next one never comes: giving up counts it late and stops waiting
    assert f.must_wait(_state(3))
    assert "leader's target for tick 3" in f.give_up_waiting(_state(3))
    assert not f.must_wait(_state(3)) and f.leader_late == 1


def test_a_leader_jump_is_refused_but_keeps_the_leaders_time():
    f = Follower("master", max_jump=0.005)
    f.control(_state(0))
    f.on_leader(_leader(0, apply_tick=1, next_tick=2, step_m=0.01))  # 10 mm in one step
    assert f.leader_refused == 1
    f.control(_state(1))
    assert f.law.leader_targets == 0 and np.all(f.law.leader_total == 0)
    assert f.must_wait(_state(2))  # its announcement still holds the next tick


def test_each_command_is_the_laws_torque_of_that_tick():
    """The follower adds decisions, not arithmetic: its commands are ``control.core.step``'s
    torques on the same states, with the default parameters, anchored at the first tick."""
    f = Follower("master", keep_log=True)
    law = LawState(ArmKinematics(TOOLTIP_OFFSETS["master"]), dt_limit=DT)
    p = default_params("master")
    expected = []
    for tick in range(20):
        msg = _state(tick)
        f.control(msg)
        law.observe(msg.q)
        if tick == 0:
            law.anchor(np.array([0.0, 0.0, TOOLTIP_OFFSETS["master"]]))
            law.tau[:] = msg.tau_applied
        tau, _ = step(law, np.asarray(msg.dq), DT, p, ())
        expected.append((tick, tau.tolist()))
    assert f.sent == expected


def test_an_arm_starts_with_the_messages_defaults_or_the_gains_it_is_given():
    """Before any set (version 0) an arm is stiff at its tooltip and still: with the cell's
    gains exactly the message's defaults; with others, theirs."""
    from compliant_cell.control import check_params
    from compliant_cell.control.gains import FRANKA_ROS_2018

    default = check_params("master", ImpedanceParams(sender="m", arm="master", version=1))
    own = Follower("master").params
    assert own.version == 0 and own.coc == "tooltip" and own.speed == 0.0
    for name in ("k_f", "k_theta", "damping_ratio", "compliant_damping_f",
                 "compliant_damping_theta", "nullspace_stiffness", "max_lead", "smooth_start"):
        assert getattr(own, name) == getattr(default, name), name
    for g in ("k_f", "d_f", "k_theta", "d_theta"):
        assert np.array_equal(getattr(own.gains, g), getattr(default.gains, g))
    franka = Follower("slave", gains=FRANKA_ROS_2018).params
    assert np.allclose(franka.gains.k_f, np.eye(3) * FRANKA_ROS_2018.stiff_k_f)
    assert franka.max_lead is None and franka.nullspace_stiffness == 0.0
