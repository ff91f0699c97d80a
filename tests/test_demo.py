"""A demonstration recorded in the cell over processes, learned from, replayed, and the learned
parameters used: paper section III-B end to end (real Zenoh on loopback, real MuJoCo).

``make test`` records, replays and learns from seed 0, runs configuration E at 8 deg over
processes with what it learned, and checks what always holds. A lockstep demonstration is
reproducible tick for tick (leader targets name the tick they apply at and the follower holds
that tick until its target is there), which the replay test checks. Issue 4's 4-of-5-seeds
criterion and issue 13's robustness table run with ``CELL_FULL_SWEEP=1``; ``make test`` runs
the table on two held-back seeds, and checks that a demonstration that never touches, or stops
at the first touch, is warned about and not pushed."""

from __future__ import annotations

import json
import os
import subprocess
import threading

import numpy as np
import pytest

from compliant_cell.learner.demo_file import read_demo
from compliant_cell.protocol import DEMO_RECORDED, LEARNED

from procs import CELL, process_cell

pytestmark = pytest.mark.integration

FULL = bool(os.environ.get("CELL_FULL_SWEEP"))
acceptance = pytest.mark.skipif(not FULL, reason="the issue-4 seed sweep: CELL_FULL_SWEEP=1")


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
    assert summary["gaps"] == 0 and summary["leader_late"] == 0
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


def test_the_controller_wrench_estimate_learns_the_papers_result_once_friction_is_out(demo):
    """The paper's estimate as recorded carries the follower's joint friction, which does
    positive work on the rotation (on the earlier layout enough to teach a desired rotation on
    seeds 0 and 5-14); with the modelled friction taken out (``--wrench est``) the result is
    the F/T's."""
    raw = json.loads(_cell("learn", str(demo[0]), "--wrench", "est-raw", "--json").stdout)
    out = _cell("learn", str(demo[0]), "--wrench", "est", "--json")
    assert out.returncode == 0, out.stderr
    r = json.loads(out.stdout)
    assert r["wrench"] == "est" and r["warnings"] == [] and _meets_the_paper(r)
    assert r["rotation"]["work_j"] < r["rotation"]["doubt_j"]
    assert raw["rotation"]["work_j"] > r["rotation"]["work_j"]  # the friction's work, removed


def _meets_the_paper(r: dict) -> bool:
    """Issue 4's criterion: v_d within 3 deg of tool z, exactly one compliant translation
    within 10 deg of x and one rotation within 10 deg of y, no desired rotation."""
    return (r["rotation_direction"] is None and r["direction"][2] > 0
            and _angle(r["direction"], 2) < 3
            and len(r["compliant_translation"]) == 1
            and _angle(r["compliant_translation"][0], 0) < 10
            and len(r["compliant_rotation"]) == 1 and _angle(r["compliant_rotation"][0], 1) < 10)


@acceptance
def test_four_of_five_seeds_learn_the_papers_axes(demo, tmp_path):
    met = []
    for seed in range(5):
        path = demo[0]
        if seed != 0:
            path = tmp_path / f"demo{seed}.arrows"
            assert _cell("demo", "--out", str(path), "--seed", str(seed)).returncode == 0
        out = _cell("learn", str(path), "--json")
        assert out.returncode == 0, out.stderr
        r = json.loads(out.stdout)
        print(f"seed {seed}: v_d {_angle(r['direction'], 2):.2f} deg from z, translation "
              f"{[round(_angle(a, 0), 1) for a in r['compliant_translation']]} deg from x, "
              f"rotation {[round(_angle(a, 1), 1) for a in r['compliant_rotation']]} deg "
              f"from y, desired rotation {r['rotation_direction']}")
        met.append(_meets_the_paper(r))
    assert sum(met) >= 4, f"seeds meeting the paper's result: {met}"


def test_learned_parameters_make_configuration_e_succeed_at_8_degrees(demo, tmp_path):
    learned = tmp_path / "learned.json"
    out = _cell("learn", str(demo[0]), "--json")
    learned.write_text(out.stdout)
    out = _cell("run", "--config", "E", "--angle", "8", "--learned", str(learned), "--json")
    result = json.loads(out.stdout)
    assert result["outcome"] == "success", result["reason"]
    assert out.returncode == 0


def test_the_same_demonstration_twice_gives_the_same_file(demo, tmp_path):
    """A recording ends at the tick its lockstep leader's final target applies at, not at the
    tick the stop happened to reach: the same teacher and seed, in another set of processes,
    give the same rows, bit for bit (what the learner and so ``make run``'s tables read)."""
    again = tmp_path / "again.arrows"
    out = _cell("demo", "--out", str(again), "--seed", "0", "--angle", "6", "--json")
    assert out.returncode == 0, out.stderr[-3000:]
    first, second = read_demo(demo[0]), read_demo(again)
    assert second.rows == first.rows
    for column in ("tick", "q", "dq", "wrench_cmd", "leader_total"):
        np.testing.assert_array_equal(second.columns[column], first.columns[column])


def test_a_fused_demonstration_runs_on_the_sweep_path_and_is_the_one_over_processes(
        demo, tmp_path, monkeypatch):
    """``--fused`` with the scripted teacher in lockstep runs on the sweep path (the sim's and
    both controllers' cores in one thread; the leader and the recorder on an in-memory bus):
    the file is the one over processes, every column of every row bit for bit, and it ends at
    the leader's last target."""
    from compliant_cell.experiments.demo import DemoConfig, record_demo
    from compliant_cell.services import direct

    runs = []
    plain = direct.DirectCell.run
    monkeypatch.setattr(direct.DirectCell, "run",
                        lambda self, *a, **k: runs.append(1) or plain(self, *a, **k))
    path = tmp_path / "direct.arrows"
    summary = record_demo(DemoConfig(out=str(path), seed=0, angle_deg=6.0, fused=True),
                          progress=lambda _: None)
    assert runs == [1]
    first, second = read_demo(demo[0]), read_demo(path)
    assert second.rows == first.rows == summary["rows"] and second.complete
    assert summary["gaps"] == 0 and summary["leader_late"] == 0
    assert summary["ticks"] == first.columns["tick"][-1] + 1  # stopped at the last target
    assert set(second.columns) == set(first.columns)
    for column, values in first.columns.items():
        np.testing.assert_array_equal(second.columns[column], values, err_msg=column)


def test_replaying_a_demonstration_repeats_its_leader(demo, tmp_path):
    again = tmp_path / "again.arrows"
    out = _cell("demo", "--source", "replay", "--replay", str(demo[0]), "--out", str(again),
                "--json")
    assert out.returncode == 0, out.stderr[-3000:]
    first, second = read_demo(demo[0]), read_demo(again)
    summary = json.loads(out.stdout)
    assert "replayed" in summary["ended"] and summary["leader_late"] == 0
    # the same leader and so the same follower, tick for tick, in another set of processes
    n = min(first.rows, second.rows)
    assert n > first.rows - 50
    np.testing.assert_array_equal(second.columns["leader_total"][:n],
                                  first.columns["leader_total"][:n])
    # (the replayed steps are differences of the recorded sums: equal to rounding)
    np.testing.assert_allclose(second.columns["pos"][:n], first.columns["pos"][:n], atol=1e-9)


@pytest.fixture(scope="module")
def untouched(tmp_path_factory):
    """A demonstration pushed straight in at 0 deg: with 0.25 mm of clearance the peg never
    touches (fused: the same demonstration as over processes, tick for tick)."""
    path = tmp_path_factory.mktemp("demo") / "demo_0deg.arrows"
    out = _cell("demo", "--out", str(path), "--seed", "0", "--angle", "0", "--fused", "--json")
    assert out.returncode == 0, out.stderr[-3000:]
    return path


@pytest.fixture(scope="module")
def first_touch(tmp_path_factory):
    """Seed 6's demonstration stopped as soon as the learner sees contact in it (as if the
    person let go at the first touch): the shortest cut after the first touch from which the
    learner does not answer "no contact" (a bisection over the rows). In contact, but nothing
    slid aside in contact yet: the touch comes before the slide (seed 6's slide down the
    chamfer is below the contact force; seed 0's first touch slides at once)."""
    from compliant_cell.learner.demo_file import COLUMNS, DemoWriter
    from compliant_cell.learner.method import NoContact
    from compliant_cell.learner.report import learn_file

    full = tmp_path_factory.mktemp("demo") / "demo6.arrows"
    out = _cell("demo", "--out", str(full), "--seed", "6", "--fused", "--json")
    assert out.returncode == 0, out.stderr[-3000:]
    d = read_demo(full)
    path = full.parent / "first_touch.arrows"
    touched = int(np.argmax(np.linalg.norm(d.columns["wrench_ft"][:, :3], axis=1) >= 2.5))
    assert touched > 0  # it touches, after a stretch of free space

    def cut(rows: int) -> bool:
        """Write the first ``rows`` rows to ``path``; whether the learner sees contact."""
        with DemoWriter(path, d.meta) as w:
            for i in range(rows):
                w.append({k: d.columns[k][i] for k in COLUMNS})
        try:
            learn_file(str(path))
        except NoContact:
            return False
        return True

    lo, hi = touched, len(d.columns["wrench_ft"])  # no contact at lo, contact at hi
    assert not cut(lo) and cut(hi)
    while hi - lo > 10:  # 10 ms at the 1 kHz control rate
        mid = (lo + hi) // 2
        lo, hi = (lo, mid) if cut(mid) else (mid, hi)
    assert cut(hi)
    return path


def test_a_demonstration_that_never_touches_gets_a_warning_and_no_parameters(untouched):
    out = _cell("learn", str(untouched), "--json")
    assert out.returncode == 3
    assert "warning" in out.stderr and "no contact" in out.stderr
    r = json.loads(out.stdout)
    assert r["result"] == "no_contact" and r["warnings"]


def test_a_demonstration_stopped_at_the_first_touch_is_learned_with_a_warning(first_touch):
    out = _cell("learn", str(first_touch), "--json")
    assert out.returncode == 0, out.stderr
    r = json.loads(out.stdout)
    assert r["result"] == "undetermined" and r["warnings"]
    assert "warning" in out.stderr and r["warnings"][0] in out.stderr
    assert r["compliant_translation"] == []  # nothing slid aside: no axis learned


def test_the_learner_service_pushes_what_it_learned_to_both_controllers(
        demo, untouched, first_touch, tmp_path, tmp_path_factory):
    broken = tmp_path / "broken.arrows"
    broken.write_bytes(demo[0].read_bytes()[:5000])
    data = tmp_path_factory.getbasetemp()
    with (process_cell("ltest", learner=["--data-dir", str(data)]) as c,
          c.client() as (cell, node)):
        cell.wait_services({"sim", "master", "slave", "learner"}, timeout=60)
        results, got = [], threading.Event()
        node.subscribe(LEARNED, lambda m: (results.append(m), got.set()))
        pub = node.publisher(DEMO_RECORDED)

        def send(path, rows=1, timeout=120):
            got.clear()
            pub.put(path=str(path), rows=rows, ended="test")
            assert got.wait(timeout)
            return results[-1]

        r = send("/etc/passwd")  # a path from the wire: only inside the data directory
        assert not r.ok and "not inside the cell's data directory" in r.error
        r = send(f"{data}/../../../etc/passwd")
        assert not r.ok and "not inside" in r.error and "bytes" not in r.error
        r = send(broken)
        assert not r.ok and str(broken) in r.error and not r.pushed
        r = send(untouched)  # never touched: nothing learned, nothing pushed
        assert not r.ok and "no contact" in r.error and not r.pushed
        r = send(first_touch)  # learned, but not determined: not pushed
        assert not r.ok and "not pushed" in r.error and not r.pushed
        assert r.learned.warnings and r.learned.warnings[0] in r.error
        r = send(demo[0], demo[1]["rows"])
        assert r.ok, r.error
        assert set(r.pushed) == {"master", "slave"}
        assert all(p.accepted for p in r.pushed.values())
        assert abs(sum(v * v for v in r.learned.direction) - 1) < 1e-9  # a unit v_d
        assert r.learned.compliant_translation and r.learned.bic and r.learned.report
        assert r.learned.warnings == []


def test_the_learner_service_pushes_an_undetermined_result_when_told_to(first_touch,
                                                                        tmp_path_factory):
    data = tmp_path_factory.getbasetemp()
    with (process_cell("lpush", learner=["--data-dir", str(data), "--push-uncertain"]) as c,
          c.client() as (cell, node)):
        cell.wait_services({"sim", "master", "slave", "learner"}, timeout=60)
        results, got = [], threading.Event()
        node.subscribe(LEARNED, lambda m: (results.append(m), got.set()))
        node.publisher(DEMO_RECORDED).put(path=str(first_touch), rows=1, ended="test")
        assert got.wait(120)
        r = results[0]
        assert r.ok, r.error
        assert r.learned.warnings and all(p.accepted for p in r.pushed.values())


def test_robustness_on_two_held_back_seeds(tmp_path):
    """``cell robustness`` reduced (seeds 100 and 101 at 6 deg, two processes): each learns the
    paper's parameters, is pushed, and E succeeds at 8 deg with them. The full table (20 seeds x
    4, 6, 8 deg) runs with CELL_FULL_SWEEP=1."""
    out = _cell("robustness", "--seeds", "100-101", "--angles", "6", "--out", str(tmp_path),
                "--json", timeout=1800)
    assert out.returncode == 0, out.stderr[-3000:]
    assert "[robustness] 2/2" in out.stderr  # progress, row by row
    s = json.loads(out.stdout)
    assert s["complete"] and [r["seed"] for r in s["rows"]] == [100, 101]
    for r in s["rows"]:
        assert r["meets_paper"] and r["pushed"], r
        assert r["e"]["outcome"] == "success", r["e"]
    assert (tmp_path / "robustness.md").read_text().count("\n| 10") == 2


@acceptance
def test_robustness_acceptance_on_the_held_back_seeds(tmp_path):
    """Issue 13: at 6 deg at least 18 of 20 held-back seeds give the paper's parameters, at 4
    and 8 deg at least 16; E succeeds at 8 deg with every set the learner pushes."""
    out = _cell("robustness", "--out", str(tmp_path), "--json", timeout=6 * 3600)
    assert out.returncode == 0, out.stderr[-3000:]
    s = json.loads(out.stdout)
    by = s["by_angle"]
    assert by["6"]["meets_paper"] >= 18 and by["4"]["meets_paper"] >= 16
    assert by["8"]["meets_paper"] >= 16
    assert all(a["e_success"] == a["pushed"] for a in by.values()), by
