"""Paper episodes end to end: `cell run` over processes and fused."""

from __future__ import annotations

import json
import subprocess

import pytest

from procs import CELL

pytestmark = pytest.mark.integration


def _run(*args: str) -> tuple[int, dict]:
    out = subprocess.run(CELL + ["run", *args, "--json"], capture_output=True, text=True,
                         timeout=900)
    assert out.stdout.strip(), out.stderr[-3000:]
    return out.returncode, json.loads(out.stdout)


def test_configuration_e_at_8_degrees_succeeds_over_processes_and_fused_equals_it():
    code, over_zenoh = _run("--config", "E", "--angle", "8", "--seed", "1")
    assert over_zenoh["outcome"] == "success", over_zenoh["reason"]
    assert code == 0
    assert {"outcome", "reason", "config", "angle_deg", "seed", "metrics"} <= set(over_zenoh)
    m = over_zenoh["metrics"]
    assert {"master", "slave", "duration_s"} <= set(m)
    for arm in ("master", "slave"):
        assert set(m[arm]) == {"joint_distance", "weighted_joint_distance",
                               "max_joint_distance", "peak_contact_force"}
        assert m[arm]["joint_distance"] >= m[arm]["max_joint_distance"] > 0
    _, fused = _run("--config", "E", "--angle", "8", "--seed", "1", "--fused")
    assert fused == over_zenoh


def test_a_stiff_pair_jams_and_exits_non_zero():
    code, result = _run("--config", "C", "--angle", "12", "--fused")
    assert result["outcome"] in ("jam", "rotation_failure", "timeout")
    assert code == 1 and result["reason"]
