"""The sensitivity study: its bookkeeping (orderings, files) and one physics fact it rests on,
measured on real episodes (MuJoCo, each fused in a Dask worker)."""

import csv
from dataclasses import replace

import pytest

from compliant_cell.experiments.pool import EpisodePool
from compliant_cell.experiments.study import (
    ORDERINGS,
    PARAMETERS,
    Parameter,
    StudyConfig,
    orderings,
    run_study,
    write_study,
)


def test_orderings_are_the_papers_on_a_table_of_regions():
    paper = {"A": 4, "B": 12, "C": None, "D": 8, "E": 12}
    assert orderings(paper) == {name: True for name in ORDERINGS}
    flat = {"A": 8, "B": 8, "C": 8, "D": 8, "E": 8}  # what the cell reported before the layout
    assert orderings(flat) == {"A < D": False, "D < B": False, "B <= E": True,
                               "C fails at 4": False}
    assert orderings({**paper, "E": None})["B <= E"] is False  # failing is below every angle


def test_unknown_parameters_and_missing_configurations_are_refused():
    with pytest.raises(ValueError, match="unknown parameter"):
        StudyConfig(parameters=("elbow_friction",))
    with pytest.raises(ValueError, match="missing"):
        StudyConfig(configs=("A", "B"))


@pytest.mark.integration
def test_joints_that_stick_align_nothing(tmp_path):
    """Two values of the joint stiction, one angle: with ten times the identified stiction
    (1.5-3.6 N m per joint, far beyond a real Panda's) the contact turns fewer configurations
    into line at 8 deg than with a tenth of it (the cell's default), and none where one arm
    alone must turn (A, B, C); D, both arms turning, still inserts, slowly (26 s, measured).
    (At 4 deg every configuration inserts even at 10x: the clearance takes most of the
    error.)"""
    base = PARAMETERS["joint_stiction"]
    two = replace(base, values=(0.1, 10.0, 0.1), labels=("0.1x", "10x", "0.1x again"))
    assert isinstance(two, Parameter)
    submitted = []
    with EpisodePool(2) as pool:
        run = pool.run

        def counted(jobs, on_result=None, progress=None):
            jobs = list(jobs)
            submitted.extend(jobs)
            return run(jobs, on_result, progress)

        pool.run = counted
        study = run_study(StudyConfig(parameters=(two,), start=8.0, step=4.0, stop=8.0),
                          log=lambda m: None, pool=pool)
    low, high, again = study["points"]
    # a point met twice (every parameter's row holds the base point) runs once: two points'
    # episodes (one angle, five configurations), both reported under the point met twice
    assert len(submitted) == 2 * 5, [j.request for j in submitted]
    assert again["episodes"] == low["episodes"] and again["regions"] == low["regions"]
    study["points"] = [low, high]
    assert all(high["regions"][c] is None for c in "ABC"), high["regions"]
    aligned = {p["value"]: sum(v is not None for v in p["regions"].values()) for p in (low, high)}
    assert aligned["10x"] < aligned["0.1x"], (low["regions"], high["regions"])
    write_study(tmp_path, study)
    rows = list(csv.DictReader(open(tmp_path / "study.csv")))
    assert len(rows) == 2 * 5  # two values, five configurations, one sign
    assert {r["value"] for r in rows} == {"0.1x", "10x"}
    assert (tmp_path / "study_joint_stiction.png").stat().st_size > 1000
    md = (tmp_path / "study.md").read_text()
    assert "C fails at 4" in md and ("around the base point (settings: --gains cell (1500 N/m, "
                                     "100 N m/rad, push 15 N), joint stiction 0.1x)") in md
