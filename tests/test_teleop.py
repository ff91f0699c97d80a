"""Teleoperation: the follower's limits, the demonstration file, the sources (no network)."""

from __future__ import annotations

import io
import json
import shutil
import subprocess
import threading

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from compliant_cell.experiments.demo import demo_params
from compliant_cell.learner.demo_file import COLUMNS, DemoFileError, DemoWriter, read_demo
from compliant_cell.protocol import LEADER, STATUS, ArmState, ControllerStatus
from compliant_cell.services.fused import FusedCell
from compliant_cell.sim_cell.service import SimConfig
from compliant_cell.teleop.sources import HandModel, KeyboardSource, ScriptedTeacher

from procs import CELL


def _row(i: int) -> dict:
    return {k: (i if k == "tick" else i * 1e-3 if w == 0 else np.full(w, 0.5 + i))
            for k, (w, _) in COLUMNS.items()}


def test_demo_file_round_trips_and_a_killed_recorder_leaves_a_readable_file(tmp_path):
    path = tmp_path / "demo.arrows"
    w = DemoWriter(path, {"source": "test", "coc": "wrist"}, batch_rows=4)
    for i in range(10):
        w.append(_row(i))
    # what a killed process leaves: the batches written so far, no end marker
    shutil.copy(path, tmp_path / "killed.arrows")
    w.close()
    full = read_demo(path)
    assert full.complete and full.rows == 10 and full.meta["source"] == "test"
    assert full.columns["q"].shape == (10, 7) and full.columns["tick"].tolist() == list(range(10))
    assert full.meta["units"]["wrench_est"] == "N, N m"
    killed = read_demo(tmp_path / "killed.arrows")
    assert not killed.complete and killed.rows == 8  # two complete batches of four
    np.testing.assert_array_equal(killed.columns["pos"], full.columns["pos"][:8])


def test_truncated_or_corrupt_files_are_errors_naming_the_file(tmp_path):
    path = tmp_path / "demo.arrows"
    with DemoWriter(path, {"coc": "wrist"}, batch_rows=4) as w:
        for i in range(10):
            w.append(_row(i))
    raw = path.read_bytes()
    cut = tmp_path / "cut.arrows"
    cut.write_bytes(raw[: len(raw) - 300])
    with pytest.raises(DemoFileError, match=r"cut\.arrows: truncated or corrupt after 8 rows"):
        read_demo(cut)
    junk = tmp_path / "junk.arrows"
    junk.write_bytes(b"not arrow at all" * 20)
    with pytest.raises(DemoFileError, match=r"junk\.arrows: not a demonstration"):
        read_demo(junk)
    empty = tmp_path / "empty.arrows"
    empty.write_bytes(b"")
    with pytest.raises(DemoFileError, match="empty"):
        read_demo(empty)
    out = subprocess.run(CELL + ["learn", str(cut)], capture_output=True, text=True, timeout=60)
    assert out.returncode == 2
    assert f"{cut}: truncated or corrupt" in out.stderr and "Traceback" not in out.stderr


def test_keyboard_speeds_are_bounded_and_jerk_limited_and_q_ends():
    from compliant_cell.control.motion import RAMP_ACCEL, RAMP_JERK
    from compliant_cell.teleop.sources import KEY_MAX_SPEED

    screen = io.StringIO()
    kb = KeyboardSource(speed=0.002, out=screen, max_lead=0.01)
    st = ControllerStatus(sender="t", arm="master", episode=1, params_version=1, coc="wrist",
                          wrench_cmd=[0.0] * 6, pose_error=[0.0] * 6, tau_requested=[0.0] * 7)
    for _ in range(40):  # forty presses ask for no more than the bound
        kb.press("w")
    kb.press("l")
    assert kb.command[2] == KEY_MAX_SPEED
    dt = 0.01
    v = [kb.step(st, np.zeros(6), dt).delta[2] / dt for _ in range(60)]
    a = np.diff([0.0] + v) / dt
    assert kb.velocity[2] == pytest.approx(KEY_MAX_SPEED)  # reached, never passed
    assert max(v) <= KEY_MAX_SPEED * (1 + 1e-9)
    # the mean speed over a step changes by at most what the acceleration bound allows
    assert np.abs(a).max() <= RAMP_ACCEL * (1 + 1e-6)
    assert np.abs(np.diff(a)).max() / dt <= RAMP_JERK * 1.5
    assert kb.velocity[4] > 0
    kb.press(" ")
    for _ in range(30):
        kb.step(st, np.zeros(6), dt)
    assert not np.any(np.abs(kb.velocity) > 1e-12)  # at rest again, by the same ramp
    kb.press("q")
    assert kb.step(st, np.zeros(6), dt).done


def _arm_state(pos, rot: Rotation) -> ArmState:
    return ArmState(sender="t", arm="master", episode=1, q=[0.0] * 7, dq=[0.0] * 7,
                    tau_applied=[0.0] * 7, tau_commanded=[0.0] * 7, wrench_ext=[0.0] * 6,
                    flange_pos=list(pos), flange_quat=rot.as_quat(scalar_first=True).tolist())


@pytest.mark.parametrize("hand", [True, False])
def test_the_keyboard_status_line_tells_what_the_arm_did_and_blocked_needs_contact(hand):
    """The displacement is the arm's, measured (not the leader's applied motion, which runs on
    at the lead cap); the contact is low-passed; a target leading the arm in free space is not
    BLOCKED, an arm held back by contact at the push's bound is."""
    kb = KeyboardSource(out=io.StringIO(), hand=HandModel() if hand else None)
    dt, r0 = 0.01, Rotation.from_euler("xy", [170, 20], degrees=True)
    x0 = np.array([0.4, 0.1, 0.3])
    st = ControllerStatus(sender="t", arm="master", episode=1, params_version=1, coc="wrist",
                          wrench_cmd=[0.0] * 6, pose_error=[0.0, 0.0, 0.0099, 0.0, 0.0, 0.0],
                          tau_requested=[0.0] * 7, leader_total=[0.0, 0.0, 0.09, 0.0, 0.0, 0.0])
    kb.step(st, np.zeros(6), dt, _arm_state(x0, r0))
    kb.press("w")
    # 20 mm along the starting tool z and 2 deg about tool y, then still, the target 9.9 mm ahead
    # in free space: a lag, not a block
    there = _arm_state(x0 + r0.apply([0.0, 0.0, 0.02]), r0 * Rotation.from_rotvec([0, 0.035, 0]))
    for _ in range(200):
        kb.step(st, np.zeros(6), dt, there)
        assert not kb.blocked
    np.testing.assert_allclose(kb.moved, [0.0, 0.0, 0.02], atol=1e-12)
    assert kb.turned[1] == pytest.approx(0.035)
    assert "z  +20.0 mm" in kb.line and "turned x +0.0 y +2.0 deg" in kb.line
    assert "free" in kb.line and "BLOCKED" not in kb.line
    # a push of 0.8 of the bound comes: one step of it reads as a twentieth, not the spike
    bound = HandModel().push_limit if hand else 1500.0 * 0.01
    push = np.array([0.0, 0.0, -0.85 * bound, 0.0, 0.0, 0.0])
    kb.step(st, push, dt, there)
    assert -kb.contact[2] == pytest.approx(0.85 * bound * (1 - np.exp(-dt / 0.2)))
    for _ in range(30):  # in contact, the push not yet at the bound
        kb.step(st, push, dt, there)
        assert not kb.blocked
    assert "in contact" in kb.line
    for _ in range(100):  # at the bound and no progress: held back
        kb.step(st, push, dt, there)
    assert kb.blocked and "BLOCKED" in kb.line
    kb.press(" ")  # nothing asked: not blocked, however hard the contact
    kb.step(st, push, dt, there)
    assert not kb.blocked
    assert ("hand     gave" if hand else "hand     none") in kb.line


def test_scripted_teacher_is_seeded_and_yields_to_contact():
    st = ControllerStatus(sender="t", arm="master", episode=1, params_version=1, coc="wrist",
                          wrench_cmd=[0.0, 0.0, 2.0, 0.0, 0.0, 0.0], pose_error=[0.0] * 6,
                          tau_requested=[0.0] * 7)
    ft = np.array([3.0, 0.0, -2.0, 0.0, -0.2, 0.0])  # the contact pushes +x and turns -y
    a, b = ScriptedTeacher(seed=4), ScriptedTeacher(seed=4)
    steps_a = [a.step(st, ft, 0.01).delta for _ in range(50)]
    steps_b = [b.step(st, ft, 0.01).delta for _ in range(50)]
    np.testing.assert_array_equal(steps_a, steps_b)
    total = np.sum(steps_a, axis=0)
    assert total[0] > 0 and total[4] < 0  # it goes where the contact pushes
    assert total[2] > 0  # and keeps pushing in
    # about the peg's own axis only the tremor moves it, which never adds up
    assert abs(total[5]) <= 2 * a.m.tremor_rad + 1e-12


def test_follower_refuses_nan_and_jumps_and_holds():
    """On the in-memory bus: a NaN target (raw bytes) and a 10 mm jump are refused, counted
    and leave the target where it was; a 1 mm step moves it."""
    cell = FusedCell(SimConfig(wait_for_controllers_s=1.0), controller="impedance")
    node = cell.add_node("tester")
    statuses = []
    seen = threading.Condition()

    def on_status(st):
        with seen:
            statuses.append(st)
            seen.notify_all()

    node.subscribe(STATUS, on_status, arm="master")
    lead = node.publisher(LEADER, "master")
    raw = cell.hub.transport().declare_publisher(LEADER.key(cell.cell_id, "master"))
    cell.serve_in_thread()
    client = cell.client()
    try:
        episode = client.reset(0.0, standoff_m=0.02)
        client.start_with(episode, demo_params(), ticks=1500)
        with seen:
            seen.wait_for(lambda: statuses and statuses[-1].tick >= 100, timeout=60)
        start = np.array(statuses[-1].pose_error)
        good = dict(arm="master", episode=episode, tick=1, delta=[0.0] * 6)
        raw(json.dumps({**good, "sender": "tester", "schema": 1,
                        "delta": [0.0, 0.0, float("nan"), 0, 0, 0]}).encode())
        lead.put(**{**good, "delta": [0.0, 0.0, 0.01, 0.0, 0.0, 0.0]})
        lead.put(**{**good, "episode": episode + 5})
        with seen:
            seen.wait_for(lambda: statuses[-1].leader_refused >= 3, timeout=60)
            refused_at = statuses[-1].tick
            seen.wait_for(lambda: statuses[-1].tick >= refused_at + 100, timeout=60)
        held = statuses[-1]
        assert held.leader_targets == 0 and held.leader_refused == 3
        assert np.abs(np.array(held.pose_error[:3]) - start[:3]).max() < 5e-4  # it holds
        lead.put(**{**good, "delta": [0.0, 0.0, 0.001, 0.0, 0.0, 0.0]})
        with seen:
            seen.wait_for(lambda: statuses[-1].leader_targets == 1, timeout=60)
        moved = statuses[-1]
        np.testing.assert_allclose(moved.leader_total, [0, 0, 0.001, 0, 0, 0])
        assert moved.pose_error[2] > 5e-4  # the target is now ~1 mm ahead along tool z
    finally:
        client.control("stop")
        cell.close()


def test_the_demo_summary_says_what_late_steps_and_gaps_mean_and_why():
    from compliant_cell.experiments.demo import summary_lines

    fused = {"rows": 60071, "duration_s": 60.1, "file": "k.arrows", "ended": "ended at the "
             "keyboard", "outcome": "success", "leader_steps": 6007, "leader_late": 0,
             "leader_off_schedule": 0, "gaps": 0, "time_mode": "realtime", "cell": "fused",
             "ticks": 60071, "wall_s": 60.1, "deadline_misses": {"master": 0, "slave": 0}}
    text = "\n".join(summary_lines(fused))
    assert "0 late (0.0 %)" in text and "after the tick it was for" in text
    assert "gaps 0: ticks with no row in the file" in text
    assert "60.1 s simulated in 60.1 s" in text and "came late" not in text
    slow = {**fused, "leader_late": 3946, "gaps": 53636, "cell": "processes"}
    text = "\n".join(summary_lines(slow))
    assert "3946 late (65.7 %)" in text and "65.7 % of the leader's steps came late" in text
    assert "processes competing for this machine's cores" in text
    assert "lockstep" in "\n".join(summary_lines({**fused, "time_mode": "lockstep"}))
