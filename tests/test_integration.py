"""Integration over real processes and real Zenoh sessions on loopback (multicast off)."""

from __future__ import annotations

import json
import os
import signal

import numpy as np
import pytest

from compliant_cell.protocol import STATE
from compliant_cell.services.fused import FusedCell
from compliant_cell.sim_cell.service import SimConfig
from compliant_cell.sim_cell.summary import ArmCounts

from procs import CELL, free_port, process_cell, processes
from test_sim_service import EXPECTED, _bad_inputs

pytestmark = pytest.mark.integration

TICKS = 2000


def test_lockstep_over_processes_equals_fused_bit_for_bit(tmp_path):
    cid = "itest"
    rec = tmp_path / "sim.npz"
    logs = {arm: tmp_path / f"{arm}.npz" for arm in ("master", "slave")}
    with (process_cell(cid, kind="hold", sim=["--tick-log", str(rec)],
                       arms={arm: ["--log", str(log)] for arm, log in logs.items()}) as c,
          c.client() as (cell, _), c.client("saboteur", "master") as (_, node)):
        procs = c.procs
        cell.wait_services({"sim", "master", "slave"}, timeout=60)
        # A saboteur with the master's credentials (the only one the router lets put on its
        # command key): at ticks 100 and 101 it sends every kind of bad command.
        raw = node.transport
        pubs = {}

        def sabotage(key: str, data: bytes) -> None:
            tick = json.loads(data)["tick"]
            if tick in (100, 101):
                for k, payload in _bad_inputs(cid, tick):
                    pubs.setdefault(k, raw.declare_publisher(k))(payload)

        raw.subscribe(STATE.key(cid, "master"), sabotage)
        summary = cell.run_episode(TICKS, angle_deg=0.0, timeout=300)
        mark = cell.mark()
        cell.control("shutdown")
        shutdown = cell.wait_event("shutdown", timeout=30, after=mark)
        assert procs["sim"].p.wait(30) == 0
        for arm in ("master", "slave"):
            assert procs[arm].stop() == 0
    # every tick applied both controllers' commands of that tick
    for arm in ("master", "slave"):
        assert summary.arms[arm] == ArmCounts(applied=TICKS, held=0, deadline_misses=0,
                                              evicted=None), summary.arms
    sim_log = np.load(rec)
    for arm in ("master", "slave"):
        ctl = np.load(logs[arm])
        np.testing.assert_array_equal(sim_log[f"{arm}/cmd_tick"], np.arange(TICKS))
        np.testing.assert_array_equal(ctl["tick"], np.arange(TICKS))
        assert np.array_equal(sim_log[f"{arm}/tau_cmd"], ctl["tau"]), "commanded != sent"
        xyz = sim_log[f"{arm}/flange_xyz"]
        drift = np.linalg.norm(xyz - xyz[0], axis=1).max()
        assert drift < 0.001, f"{arm} drifted {drift * 1e3:.3f} mm"
    # bad input: counted by reason, none applied, reported in an event and at exit
    expected = {k: 2 * n for k, n in EXPECTED.items()}
    assert summary.rejections == expected
    assert shutdown.detail["rejections"] == expected
    exit_line = [ln for ln in procs["sim"].output if ln.startswith('{"sim": "exit"')]
    assert json.loads(exit_line[-1])["rejections"] == expected
    # the same episode in one process on the in-memory bus
    fused = FusedCell(SimConfig(wait_for_controllers_s=1.0))
    ref = fused.run(TICKS)
    fused.close()
    assert summary.qpos == ref.qpos and summary.qvel == ref.qvel


def test_cell_up_runs_an_episode_and_stops_everything():
    port = free_port()
    with processes(("up", CELL + ["up", "--ticks", "500", "--cell-id", "upt",
                                  "--connect", f"tcp/127.0.0.1:{port}"])) as procs:
        up = procs["up"]
        assert up.p.wait(180) == 0, up.text()
    out = up.text()
    for name in ("sim", "master", "slave"):
        assert f"[up] {name}: alive" in out
    assert out.count("commands applied    500, held      0") == 2, out
    assert "[up] all services stopped" in out


def _pid(line: str) -> int:
    return int(line.split("pid ")[1].split(")")[0])


def _exists(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    return True


def test_cell_up_stops_all_when_one_dies_and_on_ctrl_c():
    port = free_port()
    argv = CELL + ["up", "--cell-id", "upd", "--connect", f"tcp/127.0.0.1:{port}"]
    with processes(("up", argv)) as procs:
        up = procs["up"]
        pids = {name: _pid(up.expect(f"[up] started {name}")) for name in ("sim", "master",
                                                                            "slave")}
        up.expect("stepping until Ctrl-C")
        os.kill(pids["slave"], signal.SIGKILL)
        up.expect("slave exited with code -9")
        assert up.p.wait(60) == 1
    assert "[up] all services stopped" in up.text()
    for name, pid in pids.items():
        assert not _exists(pid), f"{name} (pid {pid}) outlived the launcher"
    with processes(("up", argv)) as procs:
        up = procs["up"]
        up.expect("stepping until Ctrl-C")
        assert up.stop() == 0
    assert "interrupted" in up.text() and "[up] all services stopped" in up.text()


def test_a_tick_log_the_sim_cannot_write_ends_its_episode_on_a_fault(tmp_path):
    """The tick log's directory, there at start-up, removed before the episode ends: the
    episode ends on a ``fault`` that says why (the client is not left waiting), the next
    episode runs (and writes its log once the directory is back), and the sim still stops on
    SIGTERM."""
    logs = tmp_path / "logs"
    logs.mkdir()
    with (process_cell("nolog", kind="hold", sim=["--tick-log", str(logs / "ep{episode}.npz")])
          as c, c.client() as (cell, _)):
        procs = c.procs
        cell.wait_services({"sim", "master", "slave"}, timeout=60)
        logs.rmdir()
        failed = cell.run_episode(50, timeout=30)
        logs.mkdir()
        again = cell.run_episode(50, timeout=30)
        procs["sim"].p.send_signal(signal.SIGTERM)
        assert procs["sim"].p.wait(15) == 0
    assert failed.outcome.outcome == "fault" and failed.ticks == 50
    assert "tick log" in failed.outcome.reason and "ep1.npz" in failed.outcome.reason
    assert again.outcome is None and again.fault is None
    assert np.load(logs / "ep2.npz")["master/tick"].tolist() == list(range(50))
    assert "callback_error" not in procs["sim"].text()
