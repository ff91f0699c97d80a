"""``cell paper --quick`` (issue 5): every step of the main job with the fewest episodes, over
real processes and sweep workers, and what it leaves in ``results/``."""

from __future__ import annotations

import csv
import json
import subprocess

import pytest

from compliant_cell.control.gains import CELL_GAINS

from procs import CELL

pytestmark = pytest.mark.integration


def test_cell_paper_quick_writes_the_tables_plots_and_learned_parameters(tmp_path):
    out = tmp_path / "results"
    run = subprocess.run(CELL + ["paper", "--quick", "--out", str(out), "--jobs", "2"],
                         capture_output=True, text=True, timeout=1500)
    assert run.returncode == 0, run.stderr[-3000:]
    assert f"results in {out}/" in run.stdout and "Table I" in run.stdout
    for name in ("table1.md", "table1.csv", "table2.md", "table2.csv", "friction.md",
                 "learned.json", "demo.arrows", "paper.json", "convergence.png", "metrics.png",
                 "trajectories.png", "robustness.md", "robustness.csv", "analysis.md",
                 "analysis.csv"):
        assert (out / name).stat().st_size > 0, name
    for png in ("convergence.png", "metrics.png", "trajectories.png"):
        assert (out / png).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    learned = json.loads((out / "learned.json").read_text())
    assert {"direction", "compliant_translation", "compliant_rotation", "bic"} <= set(learned)
    rows = list(csv.reader(open(out / "table1.csv")))
    assert rows[0][0] == "config" and rows[1][0] == "E" and rows[1][-1] == "12"  # paper's
    t2 = list(csv.reader(open(out / "table2.csv")))
    assert [r[0] for r in t2[1:]] == ["B", "B", "D", "D", "E", "E", "F", "F"]
    # no contact-force peak above twice the push in Table II's episodes (all successes here)
    assert t2[0][-1] == "peak F/T (N)" and all(r[2] == "1/1" for r in t2[1:]), t2
    assert all(0 < float(r[-1]) <= 2 * CELL_GAINS.push for r in t2[1:]), t2
    summary = json.loads((out / "paper.json").read_text())
    assert [(f["angle_deg"], f["friction"]) for f in summary["friction"]] == [(4.0, True),
                                                                           (4.0, False)]
    assert summary["demo"]["outcome"] == "success"
    assert summary["settings"] == {"gains": "cell", "stiffness": [1500.0, 100.0],
                                   "push_n": CELL_GAINS.push,
                                   "described": "1500 N/m, 100 N m/rad, push 15 N",
                                   "joint_stiction": "0.1x"}
    assert "settings: --gains cell (1500 N/m, 100 N m/rad, push 15 N)" in run.stdout
    assert "Settings: --gains cell (1500 N/m, 100 N m/rad, push 15 N), joint stiction 0.1x." in (
        out / "table2.md").read_text()
    # the learner's robustness on its pool: one held-back seed, learned, pushed, E run
    assert summary["robustness"]["6"]["rows"] == 1 and "at 6 deg: the paper's" in run.stdout
    # Section III-A's analysis, reduced to two cases at +4 deg, on the same pool
    analysis = summary["analysis"]
    assert [(r["case"], r["prediction"], [c["angle_deg"] for c in r["cells"]])
            for r in analysis["rows"]] == [("M-rot-wrist", "jams", [4.0]),
                                           ("M-rot-tip", "aligns", [4.0])]
    assert analysis["learned_axes"] and "Section III-A's analysis" in run.stdout
    rob = json.loads((out / "robustness.json").read_text())
    assert [(r["seed"], r["angle_deg"]) for r in rob["rows"]] == [(100, 6.0)]
