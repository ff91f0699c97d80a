"""A demonstration recorded in the cell over processes, learned from, replayed, and the learned
parameters used: paper section III-B end to end (real Zenoh on loopback, real MuJoCo).

``make test`` records, replays and learns from seed 0 and checks what always holds. The
acceptance of issue 4 (axes of 4 of 5 seeds, E at 8 deg with the learned parameters) runs with
``CELL_FULL_SWEEP=1``; it is not met yet: a demonstration over processes is not deterministic
(the leader reacts to the follower's status as it arrives), and its learned axes vary from run
to run (README, "Learning")."""

from __future__ import annotations

import json
import os
import subprocess
import threading

import numpy as np
import pytest

from compliant_cell.protocol import DEMO_RECORDED, LEARNED
from compliant_cell.teleop.demo_file import read_demo

from procs import CELL, client, free_port, processes

pytestmark = pytest.mark.integration

FULL = bool(os.environ.get("CELL_FULL_SWEEP"))
acceptance = pytest.mark.skipif(not FULL, reason="the issue-4 acceptance sweep: CELL_FULL_SWEEP=1")


def _cell(*args: str, timeout: float = 900) -> subprocess.CompletedProcess:
    return subprocess.run(CELL + list(args), capture_output=True, text=True, timeout=timeout)


def _angle(v, axis: int) -> float:
    return float(np.degrees(np.arccos(min(1.0, abs(v[axis])))))


@pytest.fixture(scope="module")
def demo(tmp_path_factory):
    path = tmp_path_factory.mktemp("demo") / "demo0.arrows"
    out = _cell("demo", "--out", str(path), "--seed", "0", "--angle", "6", "--json")
    assert out.returncode == 0, out.stderr[-3000:]
    return path, json.loads(out.stdout)


def test_the_scripted_teacher_inserts_the_peg_and_every_tick_is_recorded(demo):
    path, summary = demo
    assert summary["outcome"] == "success" and "pushed" in summary["ended"]
    assert summary["gaps"] == 0
    d = read_demo(path)
    assert d.complete and d.rows == summary["rows"] > 5000
    assert np.all(np.diff(d.columns["tick"]) == 1)  # the control rate, no tick missing
    assert d.meta["angle_deg"] == 6.0 and d.meta["params"]["master"]["coc"] == "wrist"
    np.testing.assert_allclose(d.columns["wrench_est"], -d.columns["wrench_cmd"])
    np.testing.assert_allclose(np.cumsum(d.columns["leader_delta"], axis=0),
                               d.columns["leader_total"], atol=1e-12)


def test_the_cell_demonstration_gives_a_full_learner_result(demo):
    out = _cell("learn", str(demo[0]), "--json")
    assert out.returncode == 0, out.stderr
    r = json.loads(out.stdout)
    assert r["result"] == "ok" and r["complete"] and r["wrench"] == "ft"
    assert {"direction", "rotation_direction", "compliant_translation", "compliant_rotation",
            "speed_mps", "bic"} <= set(r)
    assert abs(np.linalg.norm(r["direction"]) - 1) < 1e-9 and r["direction"][2] > 0.9
    assert r["rotation"]["net_deg"] > 3  # the peg turned into line during the demonstration
    assert len(r["bic"]["translation"]) == 3 and len(r["bic"]["rotation"]) == 4
    assert 0.003 < r["speed_mps"] < 0.015
    human = _cell("learn", str(demo[0]))
    assert "BIC (translation)" in human.stdout and "<- chosen" in human.stdout


@acceptance
@pytest.mark.parametrize("seed", range(5))
def test_learned_from_the_cell_demonstration(seed, demo, tmp_path):
    path = demo[0]
    if seed != 0:
        path = tmp_path / f"demo{seed}.arrows"
        assert _cell("demo", "--out", str(path), "--seed", str(seed)).returncode == 0
    out = _cell("learn", str(path), "--json")
    assert out.returncode == 0, out.stderr
    r = json.loads(out.stdout)
    print(f"seed {seed}: direction {np.round(r['direction'], 3)} translation "
          f"{np.round(r['compliant_translation'], 2).tolist()} rotation "
          f"{np.round(r['compliant_rotation'], 2).tolist()}")
    assert {"direction", "rotation_direction", "compliant_translation", "compliant_rotation",
            "speed_mps", "bic"} <= set(r)
    # the acceptance of issue 4 (measured: seeds 0, 1, 4 meet it; 2 and 3 also learn a
    # spurious compliant y translation, see README "Learning")
    assert r["rotation_direction"] is None
    assert len(r["compliant_rotation"]) == 1 and _angle(r["compliant_rotation"][0], 1) < 10
    assert r["direction"][2] > 0 and _angle(r["direction"], 2) < 3
    assert len(r["compliant_translation"]) == 1 and _angle(r["compliant_translation"][0], 0) < 10
    assert 0.003 < r["speed_mps"] < 0.015


@acceptance
def test_learned_parameters_make_configuration_e_succeed_at_8_degrees(demo, tmp_path):
    learned = tmp_path / "learned.json"
    out = _cell("learn", str(demo[0]), "--json")
    learned.write_text(out.stdout)
    out = _cell("run", "--config", "E", "--angle", "8", "--learned", str(learned), "--json")
    result = json.loads(out.stdout)
    assert result["outcome"] == "success", result["reason"]
    assert out.returncode == 0


def test_replaying_a_demonstration_repeats_its_leader(demo, tmp_path):
    again = tmp_path / "again.arrows"
    out = _cell("demo", "--source", "replay", "--replay", str(demo[0]), "--out", str(again),
                "--json")
    assert out.returncode == 0, out.stderr[-3000:]
    first, second = read_demo(demo[0]), read_demo(again)
    assert "replayed" in json.loads(out.stdout)["ended"]
    # the same motions, tick for tick (the last step or two may land after the recording
    # stopped: the demonstration ends as soon as the leader says so)
    np.testing.assert_allclose(second.columns["leader_total"][-1],
                               first.columns["leader_total"][-1], atol=5e-4)
    assert abs(second.rows - first.rows) < 300


def test_the_learner_service_pushes_what_it_learned_to_both_controllers(demo, tmp_path):
    ep, cid = f"tcp/127.0.0.1:{free_port()}", "ltest"
    bus = ["--cell-id", cid]
    no_contact = tmp_path / "broken.arrows"
    no_contact.write_bytes(demo[0].read_bytes()[:5000])
    with processes(
        ("sim", CELL + ["sim", *bus, "--listen", ep, "--connect", ""]),
        ("master", CELL + ["controller", "--arm", "master", *bus, "--connect", ep, "--listen", ""]),
        ("slave", CELL + ["controller", "--arm", "slave", *bus, "--connect", ep, "--listen", ""]),
        ("learner", CELL + ["learner", *bus, "--connect", ep, "--listen", ""]),
    ), client(ep, cid) as (cell, node):
        cell.wait_services({"sim", "master", "slave", "learner"}, timeout=60)
        results, got = [], threading.Event()
        node.subscribe(LEARNED, lambda m: (results.append(m), got.set()))
        pub = node.publisher(DEMO_RECORDED)
        pub.put(path=str(no_contact), rows=1, ended="test")
        assert got.wait(60)
        assert not results[0].ok and str(no_contact) in results[0].error
        got.clear()
        pub.put(path=str(demo[0]), rows=demo[1]["rows"], ended="test")
        assert got.wait(120)
        r = results[1]
        assert r.ok, r.error
        assert set(r.pushed) == {"master", "slave"}
        assert all(p["accepted"] for p in r.pushed.values())
        assert set(r.learned) >= {"direction", "compliant_translation", "bic", "report"}
