"""The dashboard: an episode recorded over processes, read back with Rerun's own CLI."""

from __future__ import annotations

import os
import re
import subprocess
import sys
from collections import Counter
from pathlib import Path

import pytest

from compliant_cell.dashboard.bridge import DashboardConfig

from procs import CELL

pytestmark = pytest.mark.integration

RERUN = str(Path(sys.executable).parent / "rerun")
CHUNK = re.compile(r"^Chunk\(\S+\) with (\d+) rows \([^)]*\) - (\S+) -")
EVENT = re.compile(r"\[episode (\d+)\] (\w+):")


def _rrd(tmp: Path, *args: str) -> str:
    env = {**os.environ, "HOME": str(tmp)}  # the CLI keeps its analytics state under HOME
    out = subprocess.run([RERUN, "rrd", *args], capture_output=True, text=True, env=env,
                         timeout=300)
    assert out.returncode == 0, out.stderr[-2000:]
    return out.stdout


@pytest.fixture(scope="module")
def recording(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("rrd")
    path = tmp / "episode.rrd"
    out = subprocess.run(CELL + ["run", "--config", "B", "--angle", "4", "--json",
                                 "--record", str(path)], capture_output=True, text=True,
                         timeout=900)
    assert out.returncode == 0, out.stderr[-3000:]
    return tmp, path, out.stdout


def test_recording_verifies_and_holds_the_scene_and_signals(recording):
    tmp, path, result = recording
    _rrd(tmp, "verify", str(path))
    rows: Counter[str] = Counter()
    for line in _rrd(tmp, "print", "-v", str(path)).splitlines():
        m = CHUNK.match(line)
        if m:
            rows[m.group(2)] += int(m.group(1))
    ticks = int(re.search(r'"ticks": (\d+)', result).group(1))
    for arm in ("master", "slave"):
        for link in range(8):
            assert rows[f"/world/{arm}/panda_link{link}/mesh"] == 1
            assert rows[f"/world/{arm}/panda_link{link}"] > 100  # moved by FK, ~30 Hz
        for series in ("q", "tau/applied", "tau/commanded", "wrench", "pose_error"):
            assert f"/plots/{arm}/{series}" in rows, series
        # the CoC's frame once per scene period, from the statuses and the arm's joints; the
        # joints come from telemetry, sent without blocking the loop (an observer may lose
        # some), so on a loaded machine the first periods can pass without a frame
        periods = -(-ticks // DashboardConfig().every_3d)
        assert 0.9 * periods <= rows[f"/world/{arm}/coc"] <= periods
        assert rows[f"/world/{arm}/coc/axes"] == 1  # the parameters of the episode
    assert "/world/master/panda_link8/peg" in rows and "/world/slave/panda_link8/hole" in rows
    # Size: static meshes (~1.5 MB) plus ~0.2 MB per simulated second; a 30 s episode stays
    # under 10 MB (README). This episode is about 10 s.
    assert path.stat().st_size < 1.5e6 + 0.3e6 * ticks / 1000, path.stat().st_size
    expected = (ticks - 1) // 10 + 1  # states of ticks 0, 10, 20, ... (100 Hz at 1 kHz)
    assert rows["/plots/master/q"] - 1 == expected  # one static row: the series names
    assert rows["/plots/slave/q"] - 1 == expected
    for name in ("depth_mm", "misalignment_deg", "contact_force_n"):
        assert rows[f"/plots/truth/{name}"] > expected // 2


def test_recording_holds_the_events_of_the_episode(recording):
    tmp, path, _ = recording
    text = _rrd(tmp, "print", "-vvv", str(path))
    kinds = [k for _, k in EVENT.findall(text)]
    for kind in ("reset", "started", "outcome", "finished"):
        assert kind in kinds, kinds
    assert kinds.index("reset") < kinds.index("started") < kinds.index("outcome")
    assert "'outcome': 'success'" in text
    assert text.count("applied at tick 0") == 2  # both arms acknowledged their parameters


def test_cell_run_json_names_the_parameter_sets_each_arm_ran(recording):
    """Over processes: each arm ran one set, the run's own, from tick 0, and nothing changed."""
    import json

    result = json.loads(recording[2])
    assert result["params_changed"] is False
    for arm in ("master", "slave"):
        (p,) = result["params"][arm]
        assert p == {"version": p["version"], "requested_by": "run", "tick": 0, "own": True}
