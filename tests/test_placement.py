"""CPU placement of the cell's processes: ``cell --cpus`` and ``cell up --pin``."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

from compliant_cell.protocol import BusConfig, free_loopback_endpoint
from compliant_cell.services.launcher import UpConfig, _command, service
from compliant_cell.services.placement import lockstep_placement, parse_cpus

from procs import CELL, processes

CPUS = os.cpu_count() or 1


def test_cpu_lists_parse_and_bad_ones_say_why():
    assert parse_cpus("0") == {0}
    if CPUS >= 2:
        assert parse_cpus("0-1") == {0, 1}
        assert parse_cpus("1,0") == {0, 1}
    for bad in ("", "x", "1-0", "-1", "0,,1"):
        with pytest.raises(ValueError, match="expected like"):
            parse_cpus(bad)
    with pytest.raises(ValueError, match=f"CPUs 0-{CPUS - 1}"):
        parse_cpus(str(CPUS))


def test_lockstep_placement_by_the_number_of_cpus():
    assert lockstep_placement(frozenset({3})) == {}
    # two: the slave's controller shares the sim's CPU (its state goes out last)
    assert lockstep_placement(frozenset({2, 5})) == {"sim": "2", "master": "5", "slave": "2"}
    assert lockstep_placement(frozenset(range(4))) == {"sim": "0", "master": "1", "slave": "2"}


def test_cell_up_pin_gives_the_lockstep_its_cpus_and_nothing_else():
    bus = BusConfig(cell_id="pin", connect=(free_loopback_endpoint(),), keys=None)
    where = lockstep_placement()
    for name in ("sim", "master", "slave", "learner"):
        pinned = _command(service(name), UpConfig(bus=bus, pin=True))
        plain = _command(service(name), UpConfig(bus=bus))
        assert "--cpus" not in plain
        if name in where:
            i = pinned.index("--cpus")
            assert pinned[i + 1] == where[name]
            assert pinned.index("compliant_cell.cli") < i < pinned.index(service(name).args[0])
        else:
            assert pinned == plain


def _allowed(pid: int, tid: str) -> set[int]:
    text = Path(f"/proc/{pid}/task/{tid}/status").read_text()
    line = next(x for x in text.splitlines() if x.startswith("Cpus_allowed_list:"))
    return parse_cpus(line.split(":", 1)[1].strip())


@pytest.mark.skipif(not Path("/proc/self/task").is_dir(), reason="needs Linux's /proc")
def test_a_pinned_sim_runs_every_thread_on_its_cpu():
    """The real sim with ``--cpus``: its Zenoh runtime's threads, started with its session,
    are on that CPU as its main thread is."""
    cpu = str(max(os.sched_getaffinity(0)))  # one this process may run on
    ep = free_loopback_endpoint()
    argv = CELL[:3] + ["--cpus", cpu, "sim", "--cell-id", "pinned", "--listen", ep,
                       "--connect", "", "--keys", "off"]
    with processes(("sim", argv)) as procs:
        sim = procs["sim"]
        sim.expect("listening", timeout=120)
        tids = os.listdir(f"/proc/{sim.p.pid}/task")
        assert len(tids) > 3, "the sim's Zenoh threads are running"
        assert {t: _allowed(sim.p.pid, t) for t in tids} == {t: {int(cpu)} for t in tids}


def test_cell_run_pins_only_what_it_starts():
    import subprocess

    out = subprocess.run(CELL + ["run", "--config", "E", "--angle", "4", "--pin", "--fused"],
                         capture_output=True, text=True, timeout=120)
    assert out.returncode == 2
    assert "--pin places the processes cell run starts" in out.stderr
