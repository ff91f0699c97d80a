"""Parameter provenance: an episode's result names every parameter set each arm ran and who the
request named, marks an episode whose parameters changed under it, and no table counts one.

The change comes from a second operator session over real processes (sim and both
controllers on a real Zenoh router on loopback), as an outside tester's client did it."""

from __future__ import annotations

import threading

import pytest

from compliant_cell.control.gains import CELL_GAINS
from compliant_cell.control.presets import CONFIGS, PAPER_AXES, arm_params
from compliant_cell.experiments.episode import (
    EpisodeRequest,
    ParamsChanged,
    print_result,
    run_request,
    run_with_client,
)
from compliant_cell.protocol import EVENTS, PARAMS, Node
from compliant_cell.protocol.messages import EventKind
from compliant_cell.services.launcher import cell_processes

#: The ticks of E's episode at which the intruder's master parameter sets apply.
TICKS = [300 + 100 * i for i in range(10)]


@pytest.fixture(scope="module")
def plain():
    return run_request(EpisodeRequest("E", 4.0), fused=True, cell_id="prov-plain")


def test_a_plain_episode_ran_its_own_parameters_from_tick_0(plain):
    r = plain
    assert not r.params_changed
    assert r.counted() is r
    for arm in ("master", "slave"):
        (p,) = r.params[arm]
        assert p.own and p.tick == 0 and p.requested_by == "run"
    assert r.to_json()["params"]["master"] == [
        {"version": p.version, "requested_by": "run", "tick": 0, "own": True}
        for p in r.params["master"]]


def test_parameters_changed_mid_episode_over_processes_are_named_and_marked(capsys):
    with cell_processes(None, "prov") as (_, client):
        intruder = Node(client.node.transport, client.node.cell_id, "tester")
        pub = intruder.publisher(PARAMS, "master")
        # E's own master parameters, sent again: what matters is who sent them, and when
        same = arm_params(CONFIGS["E"], "master", PAPER_AXES, CELL_GAINS)
        sent = threading.Event()

        def on_event(e):
            if e.kind == EventKind.RESET and not sent.is_set():
                sent.set()
                for i, tick in enumerate(TICKS):
                    pub.put(arm="master", version=1000 + i, apply_episode=e.episode,
                            apply_tick=tick, **same)

        intruder.subscribe(EVENTS, on_event)
        r = run_with_client(client, EpisodeRequest("E", 8.0), timeout=300)
    assert sent.is_set()
    assert r.params_changed
    own, *theirs = r.params["master"]
    assert own.own and own.tick == 0 and own.requested_by == "prov"
    assert [(p.version, p.requested_by, p.tick, p.own) for p in theirs] == [
        (1000 + i, "tester", t, False) for i, t in enumerate(TICKS)]
    (slave,) = r.params["slave"]
    assert slave.own and slave.tick == 0
    print_result(r)
    out = capsys.readouterr().out
    assert "PARAMETERS CHANGED DURING THE EPISODE" in out
    assert "master v1 from prov at tick 0, v1000 from tester at tick 300" in out
    with pytest.raises(ParamsChanged, match="ran parameters it was not given"):
        r.counted()


def test_the_pool_refuses_an_episode_whose_parameters_changed(plain, monkeypatch):
    """Every table (sweep, Table II, the study) takes its episodes from ``EpisodePool.run``."""
    from distributed import Client, LocalCluster

    from compliant_cell.experiments import pool as pool_mod

    changed = plain.model_copy(update={"params_changed": True})
    monkeypatch.setattr(pool_mod, "run_job", lambda job: (changed, "w0"))
    with LocalCluster(n_workers=1, threads_per_worker=1, processes=False,
                      dashboard_address=None) as cluster, Client(cluster) as dask:
        pool = pool_mod.EpisodePool.on(dask)
        job = pool_mod.Job(EpisodeRequest("E", 4.0))
        with pytest.raises(ParamsChanged, match="E at 4 deg"):
            pool.run([job])
        monkeypatch.setattr(pool_mod, "run_job", lambda job: (plain, "w0"))
        assert pool.run([job]) == [(job, plain)]
