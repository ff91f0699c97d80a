"""Impedance parameters over real Zenoh sessions: applied at the tick they name and acknowledged,
or refused with a reason while nothing changes."""

from __future__ import annotations

import json

import numpy as np
import pytest

from compliant_cell.control import CELL_GAINS
from compliant_cell.protocol import PARAMS, STATUS

from procs import process_cell

pytestmark = pytest.mark.integration


K = CELL_GAINS.stiff_k_f  # N/m: the cell's stiff setting
K_F = np.eye(3) * K


def _fields(**over):
    fields = dict(coc="tooltip", k_f=K_F.tolist(),
                  k_theta=(np.eye(3) * CELL_GAINS.stiff_k_theta).tolist(),
                  direction=[0.0, 0.0, 1.0], speed=0.0)
    fields.update(over)
    return fields


def test_parameter_updates_over_the_wire():
    cid = "ptest"
    with (process_cell(cid, arms={"slave": ["--status-every", "1"]}) as c,
          c.client() as (cell, node)):
        cell.wait_services({"sim", "master", "slave"}, timeout=60)
        statuses = []
        node.subscribe(STATUS, statuses.append, arm="slave")
        mark = cell.mark()
        cell.control("reset", angle_deg=0.0)
        episode = cell.wait_event("reset", after=mark).episode
        valid = cell.send_params("slave", apply_episode=episode, apply_tick=300,
                                 **_fields(coc="wrist", k_f=(K_F - np.diag([K, 0, 0])).tolist()))
        refused = {
            "not symmetric": cell.send_params("slave", **_fields(k_f=[[1, 2, 0], [0, 1, 0],
                                                                      [0, 0, 1]])),
            "positive semi-definite": cell.send_params(
                "slave", **_fields(k_theta=np.diag([1.0, -1.0, 1.0]).tolist())),
            "unit 3-vector": cell.send_params("slave", **_fields(direction=[0.0, 0.6, 0.6])),
        }
        # beyond a field's bounds (NaN too) no message can be built: send the bytes a careless
        # client would; decoding refuses them, answered by the version they carry
        send_raw = node.transport.declare_publisher(PARAMS.key(cid, "slave"))

        def raw(version: int, **over) -> int:
            send_raw(json.dumps({"schema": 1, "seq": 0, "tick": 0, "stamp_ns": 0, "sender": "x",
                                 "arm": "slave", "version": version, **_fields(**over)}).encode())
            return version

        refused["invalid: coc: Input should be 'wrist'"] = raw(97, coc="elbow")
        refused["invalid: speed: Input should be greater than or equal to 0"] = raw(98, speed=-1.0)
        refused["non_finite: k_f.0.0"] = raw(99, k_f=[[float("nan"), 0, 0], [0, K, 0], [0, 0, K]])
        for words, version in refused.items():
            ack = cell.wait_ack("slave", version, timeout=30)
            assert not ack.accepted and words in ack.reason, (words, ack)
        queued = cell.wait_ack("slave", valid, timeout=30, scheduled=True)
        assert queued.accepted and queued.scheduled and queued.applied_tick is None
        cell.control("start", ticks=600)
        ack = cell.wait_ack("slave", valid, timeout=60)
        assert not ack.scheduled
        assert ack.accepted and ack.applied_episode == episode and ack.applied_tick == 300
        cell.wait_event("finished", timeout=120, after=mark)
        past = cell.send_params("slave", apply_episode=episode, apply_tick=10, **_fields())
        assert "past" in cell.wait_ack("slave", past, timeout=30).reason
    by_tick = {s.tick: s for s in statuses if s.episode == episode}
    assert len(by_tick) == 600
    # before tick 300 the defaults (version 0) ran, from tick 300 on the update: nothing else
    assert {by_tick[t].params_version for t in range(300)} == {0}
    assert {by_tick[t].params_version for t in range(300, 600)} == {valid}
    assert by_tick[299].coc == "tooltip" and by_tick[300].coc == "wrist"
