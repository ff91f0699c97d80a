"""``cell sweep`` in a reduced form (issue 5): episodes handed to ``cell worker`` processes over
Zenoh, the same table and episodes whatever the number of workers."""

from __future__ import annotations

import json
import subprocess

import pytest

from procs import CELL

pytestmark = pytest.mark.integration

REDUCED = ["--configs", "E", "--reps", "2", "--from", "4", "--to", "4", "--signs", "+,-",
           "--json"]


def _sweep(jobs: int) -> dict:
    out = subprocess.run(CELL + ["sweep", *REDUCED, "--jobs", str(jobs)], capture_output=True,
                         text=True, timeout=900)
    assert out.returncode == 0, out.stderr[-3000:]
    assert "[sweep]" in out.stderr  # progress as it goes
    return json.loads(out.stdout)


def test_a_reduced_sweep_gives_the_same_table_with_one_worker_or_two():
    one, two = _sweep(1), _sweep(2)
    assert one["configs"] == two["configs"]
    e = one["configs"]["E"]
    assert e["positive"] == 4 and e["negative"] == 4 and e["largest_deg"] == 4  # measured
    assert e["paper_deg"] == 12
    key = [(x["angle_deg"], x["seed"], x["outcome"], x["metrics"]) for x in one["episodes"]]
    assert key == [(x["angle_deg"], x["seed"], x["outcome"], x["metrics"])
                   for x in two["episodes"]]
    assert sorted((x["angle_deg"], x["seed"]) for x in one["episodes"]) == [
        (-4.0, 0), (-4.0, 1), (4.0, 0), (4.0, 1)]
    assert {x["worker"] for x in two["episodes"]} == {"worker-local-0", "worker-local-1"}


def test_bad_sweep_arguments_are_refused_with_a_reason():
    out = subprocess.run(CELL + ["sweep", "--configs", "Q"], capture_output=True, text=True,
                         timeout=60)
    assert out.returncode == 2 and "unknown configuration" in out.stderr
