"""Fused and networked episodes are the same bit for bit, for every configuration: a sim and two
impedance-controller processes over real Zenoh sessions against the same services in one
process on the in-memory bus (which hands per-tick messages over as objects, sparing the codec),
in contact, with the seeded sensing noise off (it reaches only a fused sim)."""

from __future__ import annotations

import pytest

from compliant_cell.control.presets import CONFIGS, PAPER_CONFIGS, arm_params
from compliant_cell.services.fused import FusedCell
from compliant_cell.sim_cell.service import SimConfig
from compliant_cell.sim_cell.summary import EpisodeSummary

from procs import CELL, client, free_port, processes

pytestmark = pytest.mark.integration

TICKS = 2500  # 2.5 s: the peg is in the hole's mouth, in contact, from the first ticks
ANGLE = 8.0


def _key(summary: EpisodeSummary) -> tuple:
    return summary.qpos, summary.qvel, summary.metrics, summary.outcome, summary.arms


def test_every_configuration_runs_the_same_fused_and_over_processes():
    ep, cid = f"tcp/127.0.0.1:{free_port()}", "bits"
    bus = ["--cell-id", cid, "--connect", ep, "--listen", ""]
    over = {}
    with processes(
        ("sim", CELL + ["sim", "--cell-id", cid, "--listen", ep, "--connect", ""]),
        *((arm, CELL + ["controller", "--kind", "impedance", "--arm", arm, *bus])
          for arm in ("master", "slave")),
    ), client(ep, cid) as (cell, _):
        cell.wait_services({"sim", "master", "slave"}, timeout=60)
        for name, config in ((n, CONFIGS[n]) for n in PAPER_CONFIGS):
            params = {arm: arm_params(config, arm) for arm in ("master", "slave")}
            over[name] = cell.run_episode(TICKS, ANGLE, seed=1, params=params, timeout=600)
    fused = FusedCell(SimConfig(wait_for_controllers_s=5.0), controller="impedance")
    fused.serve_in_thread()
    try:
        local = fused.client()
        for name, config in ((n, CONFIGS[n]) for n in PAPER_CONFIGS):
            params = {arm: arm_params(config, arm) for arm in ("master", "slave")}
            ref = local.run_episode(TICKS, ANGLE, seed=1, params=params, timeout=600)
            assert ref.metrics.peak_net_contact_force > 1.0, name  # it was in contact
            assert _key(over[name]) == _key(ref), f"configuration {name} differs"
    finally:
        fused.close()
    assert set(over) == set("ABCDEF")
