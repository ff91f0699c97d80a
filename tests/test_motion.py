"""Resets by motion: ruckig's trajectories against the Panda's limits, the reset's plan, the
stand-in driver's checks, and whole episodes from the home pose over processes."""

from __future__ import annotations

import numpy as np
import pytest
import ruckig

from compliant_cell.control.motion import (
    DDDQ_MAX,
    DDQ_MAX,
    DQ_MAX,
    MOTION_LIMITS,
    RAMP_ACCEL,
    RAMP_JERK,
    JointTracker,
    MotionLimits,
    SpeedRamp,
    plan_path,
    plan_segment,
)
from compliant_cell.sim_cell.approach import HOME, plan_reset
from compliant_cell.sim_cell.driver import DriverCheck
from compliant_cell.sim_cell.initial import POSTURES, InitialCondition

DT = 0.001


def _sampled(traj: ruckig.Trajectory, dt: float = DT):
    t = np.arange(0.0, traj.duration + dt, dt)
    p, v, a = (np.array(x) for x in zip(*(traj.at_time(min(ti, traj.duration)) for ti in t),
                                        strict=True))
    return t, p, v, a


def test_trajectory_within_its_limits_and_ruckig_reference_duration():
    lim = MOTION_LIMITS
    traj = plan_segment(HOME, POSTURES["master"])
    _, p, v, a = _sampled(traj)
    # starts and ends at rest where asked
    np.testing.assert_allclose(p[0], HOME, atol=1e-12)
    np.testing.assert_allclose(p[-1], POSTURES["master"], atol=1e-9)
    np.testing.assert_allclose(v[[0, -1]], 0.0, atol=1e-9)
    # max |dq|, |ddq| of the samples, and the jerk by differences of the acceleration
    jerk = np.abs(np.diff(a, axis=0)) / DT
    print("peak fractions: velocity", (np.abs(v).max(0) / lim.velocity).round(3),
          "acceleration", (np.abs(a).max(0) / lim.acceleration).round(3),
          "jerk", (jerk.max(0) / lim.jerk).round(3))
    assert np.all(np.abs(v).max(0) <= lim.velocity * (1 + 1e-9))
    assert np.all(np.abs(a).max(0) <= lim.acceleration * (1 + 1e-9))
    assert np.all(jerk.max(0) <= lim.jerk * (1 + 1e-6))
    # the same differences from the positions (what a driver sampling the motion sees)
    assert np.all(np.abs(np.diff(p, axis=0) / DT).max(0) <= lim.velocity * 1.001)
    # and the limits are the Panda's, scaled down
    assert np.all(lim.velocity < DQ_MAX) and np.all(lim.acceleration < DDQ_MAX)
    assert np.all(lim.jerk < DDDQ_MAX)
    # time-optimal and synchronised: the slowest joint's own minimum duration, from ruckig
    assert traj.duration == pytest.approx(max(traj.independent_min_durations), abs=1e-9)
    # the reference of one joint moving alone, from ruckig itself (no synchronisation)
    j = int(np.argmax(traj.independent_min_durations))
    inp = ruckig.InputParameter(1)
    inp.current_position, inp.target_position = [HOME[j]], [POSTURES["master"][j]]
    inp.max_velocity = [lim.velocity[j]]
    inp.max_acceleration = [lim.acceleration[j]]
    inp.max_jerk = [lim.jerk[j]]
    one = ruckig.Trajectory(1)
    ruckig.Ruckig(1).calculate(inp, one)
    assert traj.duration == pytest.approx(one.duration, rel=1e-9)
    # a closed form for a profile that reaches both limits: d/v + v/a + a/j
    d = abs(POSTURES["master"][j] - HOME[j])
    vj, aj, jj = lim.velocity[j], lim.acceleration[j], lim.jerk[j]
    if d > vj * (vj / aj + aj / jj) and vj > aj * aj / jj:
        assert one.duration == pytest.approx(d / vj + vj / aj + aj / jj, rel=1e-6)


def test_plans_refuse_waypoints_outside_the_joint_limits():
    bad = HOME.copy()
    bad[3] = 0.5  # joint 4 must stay below -0.0698 rad
    with pytest.raises(ValueError, match="joint 4"):
        plan_segment(HOME, bad)
    with pytest.raises(ValueError, match="fraction"):
        MotionLimits.scaled(1.5, 0.5, 0.5)


def test_reset_plan_keeps_the_approach_on_the_hole_axis():
    import mujoco

    from compliant_cell.sim_cell.approach import _scene

    scene = _scene()
    ic = InitialCondition(angle_deg=8.0)
    plan = plan_reset({"master": HOME, "slave": HOME}, ic)
    names = [p[0] for p in plan.phases]
    assert names == ["transfer", "approach", "settle"]  # tools apart at home: no retract
    path = plan_path(HOME, plan.waypoints["master"], plan.starts["master"])
    _, t0, t1 = plan.phases[1]
    d, h = mujoco.MjData(scene.model), scene.arms["master"]
    tips = []
    for t in np.arange(t0, t1, 0.005):
        d.qpos[h.qpos] = path.sample(t)[0]
        mujoco.mj_kinematics(scene.model, d)
        tips.append(d.site_xpos[h.tooltip_site].copy())
    tips = np.array(tips)
    axis = (tips[-1] - tips[0]) / np.linalg.norm(tips[-1] - tips[0])
    off = tips - tips[0]
    stray = np.linalg.norm(off - np.outer(off @ axis, axis), axis=1).max()
    print(f"approach: {np.linalg.norm(tips[-1] - tips[0]) * 1e3:.1f} mm, off the line by at "
          f"most {stray * 1e3:.3f} mm")
    assert stray < 1e-4
    # the slave's hole axis is the line of approach
    slave_axis = np.array([0.0, 1.0, 0.0])  # out of the hole, world +y (initial.R_SLAVE)
    assert abs(axis @ slave_axis) > 0.9999
    # from the end of an episode (peg in the hole) the plan backs both tools out first
    at_ic = {a: plan.waypoints[a][-1] for a in plan.waypoints}
    again = plan_reset(at_ic, InitialCondition(angle_deg=-4.0))
    assert [p[0] for p in again.phases][0] == "retract"


def test_tracker_respects_the_torque_rate_limit():
    path = plan_path(HOME, [POSTURES["master"]])
    tr = JointTracker(path)
    prev = np.zeros(7)
    q = HOME + 0.05  # far from the path: the law would ask for a jump
    tau = tr.torque(0.0, q, np.zeros(7)).copy()
    assert np.abs(tau - prev).max() <= 1.0 + 1e-12  # 1000 N m/s over 1 ms


def test_speed_ramp_bounds_acceleration_and_jerk():
    ramp = SpeedRamp(0.01)
    t = np.arange(0.0, ramp.duration + 0.05, DT)
    v = np.array([ramp.speed(x) for x in t])
    a = np.diff(v) / DT
    jerk = np.diff(a) / DT
    assert v[0] == 0.0 and v[-1] == pytest.approx(0.01)
    assert np.abs(a).max() <= RAMP_ACCEL * (1 + 1e-6)
    assert np.abs(jerk).max() <= RAMP_JERK * (1 + 1e-3)


def test_driver_refuses_a_bad_command_with_a_reason():
    check = DriverCheck("master", DT)
    assert check.check_command(np.zeros(7), 0) is None
    assert check.check_command(np.full(7, 0.9), 1) is None  # 900 N m/s: within 1000
    why = check.check_command(np.array([0.9, 5.0, 0.9, 0.9, 0.9, 0.9, 0.9]), 2)
    assert why is not None and "joint 2" in why and "torque rate" in why
    why = check.check_command(np.array([0, 0, 0, 0, 0, 0, 13.0]), 10)
    assert why is not None and "joint 7" in why and "12 N m" in why
    assert check.refused == 2
    assert check.observe(HOME, np.zeros(7), np.zeros(7)) == []
    fast = np.zeros(7)
    fast[4] = 3.0  # joint 5 limit 2.61 rad/s
    assert check.observe(HOME, fast, np.zeros(7)) == ["velocity"]


@pytest.mark.parametrize("mode", ["lockstep", "realtime"])
def test_a_bad_command_is_refused_by_the_driver_in_memory(mode):
    """On the in-memory bus: a controller whose command jumps 50 N m in a tick."""
    from compliant_cell.controllers.registry import make_controller
    from compliant_cell.protocol import COMMAND, EVENTS, STATE, MemoryHub, Node
    from compliant_cell.sim_cell.service import SimConfig, SimService

    hub = MemoryHub(messages=True)
    bad = Node(hub.transport(), "drv", "bad")
    pub = bad.publisher(COMMAND, "master")
    bad.subscribe(STATE, lambda m: pub.put(arm="master", tick=m.tick, stamp_ns=m.stamp_ns,
                                           tau=[50.0 if m.tick == 5 else 0.0] + [0.0] * 6),
                  arm="master")
    bad.announce()
    make_controller("hold", Node(hub.transport(), "drv", "slave"), "slave")
    sim = SimService(Node(hub.transport(), "drv", "sim"),
                     SimConfig(mode=mode, driver=True,
                               controllers={"master": "bad", "slave": "slave"}))
    events = []
    Node(hub.transport(), "drv", "watch").subscribe(EVENTS, events.append)
    with pytest.raises(ValueError, match="motion"):
        sim.reset_noisy(0.0, 0)  # a driver cannot teleport
    sim.reset_noisy(0.0, 0, mode="motion")
    summary = sim.run_episode(10)
    assert summary.joint_writes == 0
    assert summary.rejections == {"limits": 1}
    assert summary.driver["master"].refused == 1
    assert summary.arms["master"].held == 1  # that tick the arm was held
    rejected = next(e for e in events if e.kind == "rejected")
    print(rejected.detail["detail"])
    assert "torque rate 50000 N m/s" in rejected.detail["detail"]
    assert "joint 1" in rejected.detail["detail"]


@pytest.mark.integration
def test_reset_by_motion_over_processes_matches_teleport():
    """The acceptance run: over processes, from the home pose, the sim never writing joints;
    the same outcome and metrics within noise as the teleported reset (fused, which equals
    processes bit for bit)."""
    import json
    import subprocess

    from compliant_cell.control.gains import CELL_GAINS
    from compliant_cell.experiments.episode import EpisodeRequest, run_request

    from procs import CELL

    out = subprocess.run(CELL + ["run", "--config", "E", "--angle", "8", "--reset", "motion",
                                 "--json"], capture_output=True, text=True, timeout=600)
    assert out.returncode == 0, out.stderr[-2000:]
    moved = json.loads(out.stdout)
    tele = run_request(EpisodeRequest("E", 8.0, 0), fused=True).to_json()  # as cell run prints it
    reset = moved["reset"]
    print("reset:", reset["phases"], "contact", reset["peak_net_contact_force"], "N")
    for key in ("duration_s",):
        print(key, moved["metrics"][key], tele["metrics"][key])
    assert moved["outcome"] == tele["outcome"] == "success"
    assert reset["joint_writes"] == 0
    # apart until the tip meets the mouth at the end of the approach: a touch, lighter than
    # the episode's push (8 N measured with the contact's restitution, 0.6; 0.9 N when the
    # contact was critically damped)
    assert reset["peak_net_contact_force"] < CELL_GAINS.push
    for part in ("reset", "episode"):
        for arm, counts in reset["driver"][part].items():
            assert sum(counts["violations"].values()) == 0, (part, arm, counts)
            assert counts["refused"] == 0
    assert moved["metrics"]["duration_s"] == pytest.approx(tele["metrics"]["duration_s"],
                                                           rel=0.05)
    for arm in ("master", "slave"):
        for key in ("joint_distance", "weighted_joint_distance"):
            print(arm, key, moved["metrics"][arm][key], tele["metrics"][arm][key])
            assert moved["metrics"][arm][key] == pytest.approx(tele["metrics"][arm][key],
                                                               rel=0.05)
    assert abs(moved["metrics"]["initial_angle_deg"] - tele["metrics"]["initial_angle_deg"]) \
        < 0.05


def test_drivers_eye_realtime_configurations_a_to_f():
    """Realtime, the sim as a stand-in driver with both controllers in its process: every
    configuration's episode after a reset by motion (the first from the home pose, the others
    backing the peg out of the hole first) without one limit violation or refused command."""
    from compliant_cell.control.presets import PAPER_CONFIGS
    from compliant_cell.experiments.episode import EpisodeRequest, run_with_client
    from compliant_cell.services.fused import FusedCell
    from compliant_cell.sim_cell.service import SimConfig

    cell = FusedCell(SimConfig(mode="realtime", driver=True, wait_for_controllers_s=30),
                     controller="impedance")
    cell.serve_in_thread()
    try:
        client = cell.client()
        for config in PAPER_CONFIGS:
            r = run_with_client(client, EpisodeRequest(config, 2.0, 0, reset="motion"),
                                timeout=300)
            rr = r.reset
            print(config, r.outcome, r.metrics.duration_s, "s; reset",
                  [p[0] for p in rr["phases"]], "held", rr["held_ticks"])
            assert rr["joint_writes"] == 0
            for part in ("reset", "episode"):
                for arm, c in rr["driver"][part].items():
                    print("  ", part, arm, c["peak_fraction"])
                    assert sum(c["violations"].values()) == 0, (config, part, arm, c)
                    assert c["refused"] == 0, (config, part, arm, c)
    finally:
        cell.close()


def test_the_reset_is_its_own_phase_in_the_recording(tmp_path):
    from test_dashboard import _rrd

    from compliant_cell.experiments.episode import EpisodeRequest, run_request

    path = tmp_path / "motion.rrd"
    r = run_request(EpisodeRequest("E", 2.0, 0, reset="motion"), fused=True, record=str(path))
    assert r.outcome == "success"
    text = _rrd(tmp_path, "print", "-vvv", str(path))
    assert "/phase" in text and "/plots/phase" in text
    first, second = text.find("[episode 1] reset by motion"), text.find("[episode 2] episode")
    assert 0 <= first and 0 <= second, text[-3000:]


def test_the_controller_refuses_waypoints_outside_the_limits_with_a_reason():
    from compliant_cell.controllers.impedance import ImpedanceController
    from compliant_cell.protocol import MOTION, PARAMS_ACK, MemoryHub, Node

    hub = MemoryHub(messages=True)
    ImpedanceController(Node(hub.transport(), "m", "master"), "master")
    node = Node(hub.transport(), "m", "orchestrator")
    acks = []
    node.subscribe(PARAMS_ACK, acks.append, arm="master")
    pub = node.publisher(MOTION, "master")
    bad = HOME.copy()
    bad[3] = 0.5
    pub.put(arm="master", version=1, episode=1, waypoints=[HOME.tolist(), bad.tolist()],
            starts_s=[0.0, 1.0])
    pub.put(arm="master", version=2, episode=1, waypoints=[POSTURES["master"].tolist()],
            starts_s=[0.0])
    assert not acks[0].accepted and "joint 4" in acks[0].reason
    assert acks[1].accepted and acks[1].scheduled
