"""Trust the wire, over real processes: who may drive an arm (access control), what hostile
input does (nothing), a second cell of the same id (refused), and what the cell does when a
controller dies (a fault: both arms held, the episode ended) or a launcher does (no process
left behind). Each test prints the figures the README quotes."""

from __future__ import annotations

import os
import random
import signal
import subprocess
import threading
import time
from dataclasses import replace

import numpy as np
import pytest
from fuzz import FUZZED, mutations

from compliant_cell.control.presets import CONFIGS, arm_params
from compliant_cell.protocol import (
    COMMAND,
    DEMO_RECORDED,
    EPISODE_CONTROL,
    PARAMS,
    TELEMETRY,
    TRUTH,
    BusConfig,
    open_node,
)
from compliant_cell.protocol.messages import ARMS

from procs import CELL, Proc, client, free_port, process_cell

pytestmark = pytest.mark.integration

TICKS = 2500
ANGLE, SEED = 8.0, 3
PARAMS_E = {arm: arm_params(CONFIGS["E"], arm) for arm in ARMS}
SPOOFS = 1000  # of each kind, per attacker


def _rss_mb(pid: int) -> float:
    with open(f"/proc/{pid}/status") as f:
        return next(int(ln.split()[1]) for ln in f if ln.startswith("VmRSS")) / 1024


def _children(pid: int) -> list[int]:
    out = []
    for entry in os.listdir("/proc"):
        if entry.isdigit():
            try:
                with open(f"/proc/{entry}/stat") as f:
                    if int(f.read().rsplit(")", 1)[1].split()[1]) == pid:
                        out.append(int(entry))
            except (OSError, IndexError, ValueError):
                pass
    return out


def _gone(pids, timeout: float = 15.0) -> list[int]:
    """The pids still there after ``timeout`` (zombies count as gone)."""
    deadline = time.monotonic() + timeout
    while True:
        left = []
        for pid in pids:
            try:
                with open(f"/proc/{pid}/stat") as f:
                    if f.read().rsplit(")", 1)[1].split()[0] != "Z":
                        left.append(pid)
            except OSError:
                pass
        if not left or time.monotonic() > deadline:
            return left
        time.sleep(0.05)


@pytest.fixture(scope="module")
def cell(tmp_path_factory):
    """A cell of processes (sim, impedance controllers, learner) and its baseline episode:
    configuration E at 8 deg, nothing hostile around."""
    data = tmp_path_factory.mktemp("trust")
    with (process_cell("trust", sim=["--tick-log", str(data / "ep{episode}.npz")],
                       learner=["--data-dir", str(data)]) as c,
          c.client() as (operator, _)):
        operator.wait_services({"sim", "master", "slave", "learner"}, timeout=90)
        operator.needs = {"sim", "master", "slave"}
        baseline = operator.run_episode(TICKS, ANGLE, SEED, params=PARAMS_E, timeout=300).to_json()
        yield {"ep": c.endpoint, "cid": c.cell_id, "procs": c.procs, "operator": operator,
               "baseline": baseline, "data": data}


def _session(c, user: str | None, keys: str | None = "env", timeout: float | None = None,
             **extra):
    bus = BusConfig(cell_id=c["cid"], mode="client", connect=(c["ep"],), user=user)
    if keys != "env":
        bus = replace(bus, keys=keys)
    if timeout is not None:
        extra.update({"connect/timeout_ms": int(timeout * 1000), "connect/exit_on_failure": True})
    return open_node(replace(bus, extra=extra), user or "intruder")


def _same_episode(summary: dict, baseline: dict) -> None:
    assert summary["qpos"] == baseline["qpos"] and summary["qvel"] == baseline["qvel"]
    assert summary["outcome"] == baseline["outcome"]
    for arm in ARMS:
        assert summary["arms"][arm]["applied"] == TICKS, summary["arms"]


def _episode_in_thread(operator) -> tuple[threading.Thread, dict, int]:
    result: dict = {}
    mark = operator.mark()
    worker = threading.Thread(target=lambda: result.update(operator.run_episode(
        TICKS, ANGLE, SEED, params=PARAMS_E, timeout=300).to_json()), daemon=True)
    worker.start()
    operator.wait_event("started", timeout=120, after=mark)
    return worker, result, mark


def test_without_credentials_or_with_another_services_nothing_spoofed_is_applied(cell):
    operator = cell["operator"]
    # no credentials, or a wrong password: no session at all
    with pytest.raises(Exception):  # noqa: B017 (zenoh's own error type)
        _session(cell, None, keys=None, timeout=3)
    with pytest.raises(Exception):  # noqa: B017
        _session(cell, "master", timeout=3, **{"transport/auth/usrpwd/password": "guessed"})
    # the dashboard's (read-only) and the slave's credentials: every spoof dropped by the router
    seen: dict[str, list] = {"demo": [], "truth_slave": [], "truth_dashboard": []}
    learner_eye = _session(cell, "learner")
    learner_eye.subscribe(DEMO_RECORDED, seen["demo"].append)
    attackers = {u: _session(cell, u) for u in ("dashboard", "slave")}
    attackers["slave"].subscribe(TRUTH, seen["truth_slave"].append)
    attackers["dashboard"].subscribe(TRUTH, seen["truth_dashboard"].append)
    ticks = []
    operator.node.subscribe(TELEMETRY, lambda m: ticks.append(m.tick), arm="master")
    acks_before = len(operator.acks)
    worker, result, _ = _episode_in_thread(operator)
    sent = 0
    for node in attackers.values():
        raw = node.transport
        put = {k: raw.declare_publisher(k) for k in (
            COMMAND.key(cell["cid"], "master"), PARAMS.key(cell["cid"], "master"),
            EPISODE_CONTROL.key(cell["cid"]), DEMO_RECORDED.key(cell["cid"]))}
        cmd, par, ctl, demo = put.values()
        for i in range(SPOOFS):
            tick = ticks[-1] + i % 20 if ticks else i
            cmd(f'{{"schema":1,"seq":{i},"tick":{tick},"stamp_ns":0,"sender":"master",'
                f'"arm":"master","tau":[1e6,1e6,1e6,1e6,1e6,1e6,1e6]}}'.encode())
            par(f'{{"schema":1,"sender":"operator","arm":"master","version":{9000 + i},'
                f'"k_f":[[0,0,0],[0,0,0],[0,0,0]],"k_theta":[[0,0,0],[0,0,0],[0,0,0]],'
                f'"direction":[1,0,0],"speed":0.1}}'.encode())
            ctl(b'{"schema":1,"sender":"operator","action":"shutdown"}')
            demo(b'{"schema":1,"sender":"operator","path":"/etc/shadow","rows":1}')
            sent += 4
    worker.join(300)
    summary = result
    for node in (*attackers.values(), learner_eye):
        node.close()
    spoofed_acks = [a for a in operator.acks[acks_before:] if a.version >= 9000]
    print(f"\n[trust] spoofing with the dashboard's and the slave's credentials: {sent} samples "
          f"({SPOOFS} commands, params, controls, demo/recorded each per attacker); applied: "
          f"commands {sum(summary['rejections'].values())} reached the sim, params "
          f"{len(spoofed_acks)} acknowledged, demo/recorded {len(seen['demo'])} reached the "
          f"learner, truth {len(seen['truth_slave'])} samples to the slave's credentials "
          f"({len(seen['truth_dashboard'])} to the dashboard's)")
    assert summary["rejections"] == {}  # not one spoofed command even reached the sim
    assert spoofed_acks == [] and seen["demo"] == [] and seen["truth_slave"] == []
    assert len(seen["truth_dashboard"]) > 0  # truth was there, for the dashboard only
    _same_episode(summary, cell["baseline"])  # the control episode's, bit for bit
    assert cell["procs"]["sim"].p.poll() is None  # the shutdowns never arrived


def test_a_second_sim_or_cell_with_a_live_cell_id_is_refused(cell):
    operator = cell["operator"]
    worker, result, _ = _episode_in_thread(operator)
    # a second sim on the same router, with the sim's credentials: refused before touching it
    second = subprocess.run(CELL + ["sim", "--cell-id", cell["cid"], "--connect", cell["ep"],
                                    "--listen", "", "--mode", "client"],
                            capture_output=True, text=True, timeout=120)
    # a second cell up on the first one's endpoint: refused before starting anything
    up = subprocess.run(CELL + ["up", "--cell-id", cell["cid"], "--connect", cell["ep"],
                                "--ticks", "10"], capture_output=True, text=True, timeout=120)
    worker.join(300)
    print(f"\n[trust] second sim: exit {second.returncode}: {second.stderr.strip()[-200:]}\n"
          f"[trust] second cell up: exit {up.returncode}: {up.stdout.strip()[-200:]}")
    assert second.returncode == 2 and "already live" in second.stderr
    assert up.returncode == 1 and "in use" in up.stdout and "[up] started" not in up.stdout
    _same_episode(result, cell["baseline"])
    assert result["rejections"] == {}


def test_fuzzed_samples_on_every_subscribed_key_change_nothing(cell):
    operator, procs = cell["operator"], cell["procs"]
    rng = random.Random(15)
    nodes = {u: _session(cell, u) for u in {user for _, _, user in FUZZED}}
    pubs = [(topic, arm, nodes[user].transport.declare_publisher(topic.key(cell["cid"], arm)))
            for topic, arm, user in FUZZED]
    pids = {n: procs[n].p.pid for n in ("sim", "master", "slave", "learner")}
    # A first burst, of every kind and 10 MB payloads too (refused unread), then a flood of at
    # least 20,000 during an episode. Memory is measured from before the first sample: the
    # whole fuzz may grow no process by 50 MB (Zenoh's shared-memory pool, which grew every
    # process by 16-32 MB at its first sample over 3 KiB, is off: protocol.session).
    rss_start = {n: _rss_mb(pid) for n, pid in pids.items()}
    for _ in range(5):
        for _topic, _arm, put in pubs[:3]:
            put(b"[" + b" " * 10_000_000 + b"]")
    for i in range(3000):
        topic, arm, put = pubs[i % len(pubs)]
        put(mutations(topic, arm, i % TICKS, rng))
    operator.wait_event("rejected", timeout=60)  # the sim has seen them
    rss0 = {n: _rss_mb(pid) for n, pid in pids.items()}
    worker, result, mark = _episode_in_thread(operator)
    sent = during = 0
    while sent < 20_000 or (worker.is_alive() and sent < 40_000):
        topic, arm, put = pubs[sent % len(pubs)]
        put(mutations(topic, arm, sent % TICKS, rng))
        sent += 1
        if worker.is_alive():
            during = sent
    worker.join(300)
    summary = result
    rss1 = {n: _rss_mb(pid) for n, pid in pids.items()}
    for node in nodes.values():
        node.close()
    first = {n: round(rss0[n] - rss_start[n], 1) for n in pids}
    growth = {n: round(rss1[n] - rss_start[n], 1) for n in pids}
    print(f"\n[trust] fuzz: {sent} samples on {len(FUZZED)} keys ({during} during the episode) "
          f"after a first burst of 3,015; sim rejections {summary['rejections']}; RSS growth MB: "
          f"after the first burst {first}, in all {growth}")
    assert during >= 10_000
    _same_episode(summary, cell["baseline"])
    assert all(g < 50 for g in growth.values()), growth
    for name in pids:
        assert procs[name].p.poll() is None, f"{name} died"
        assert "Traceback" not in procs[name].text(), procs[name].text()[-3000:]
        assert "callback_error" not in procs[name].text()


def test_a_controller_killed_mid_episode_is_a_fault_and_no_process_is_left(tmp_path):
    port, cid = free_port(), "fault"
    ep = f"tcp/127.0.0.1:{port}"
    up = Proc(CELL + ["up", "--ticks", "60000", "--cell-id", cid, "--connect", ep], "up")
    try:
        pids = {n: int(up.expect(f"[up] started {n}").split("pid ")[1].split(")")[0])
                for n in ("sim", "master", "slave", "learner")}
        with client(ep, cid) as (operator, node):
            running = threading.Event()
            node.subscribe(TELEMETRY, lambda m: m.tick >= 500 and running.set(), arm="slave")
            assert running.wait(180)
            os.kill(pids["slave"], signal.SIGKILL)
            t0 = time.monotonic()
            fault = operator.wait_event("fault", timeout=30)
            finished = operator.wait_event("finished", timeout=30)
            wall = time.monotonic() - t0
        assert up.p.wait(60) == 1
    finally:
        up.stop()
    f = fault.detail
    held_after = f["held_tick"] - f["last_commands"]["slave"]
    print(f"\n[trust] slave killed at tick >= 500: held {held_after} tick(s) after its last "
          f"command (tick {f['last_commands']['slave']}); outcome "
          f"{finished.detail['outcome']['outcome']} {wall:.3f} s of wall time after the kill")
    assert f["arm"] == "slave" and "liveliness" in f["reason"]
    assert 1 <= held_after <= 2  # within 2 ms of simulated time
    assert finished.detail["outcome"]["outcome"] == "fault"
    assert finished.detail["arms"]["master"]["held"] >= 1  # the other arm's motion held too
    assert wall < 1.0
    assert "FAULT of the slave arm" in up.text()
    assert _gone(pids.values()) == []


@pytest.mark.parametrize("launcher", [
    ["up", "--ticks", "60000"],
    ["run", "--config", "E", "--angle", "8"],
    ["demo", "--out", "{tmp}/demo.arrows"],
    ["paper", "--quick", "--out", "{tmp}/results"],  # killed in its demonstration
])
def test_a_killed_launcher_leaves_no_process_behind(launcher, tmp_path):
    argv = [a.replace("{tmp}", str(tmp_path)) for a in launcher]
    if argv[0] == "up":
        argv += ["--connect", f"tcp/127.0.0.1:{free_port()}"]
    # kill -9 leaves its temporary credentials behind (nothing runs to remove them): in here
    p = Proc(CELL + argv, argv[0], env={"TMPDIR": str(tmp_path)})
    try:
        deadline = time.monotonic() + 120
        while len(kids := _children(p.p.pid)) < 3:  # sim, master, slave at least
            assert p.p.poll() is None and time.monotonic() < deadline, p.text()[-2000:]
            time.sleep(0.05)
        p.expect("[up] cell", timeout=120) if argv[0] == "up" else None
        os.kill(p.p.pid, signal.SIGKILL)
        p.p.wait(30)
        left = _gone(kids)
    finally:
        for pid in _children(p.p.pid):
            os.kill(pid, signal.SIGKILL)
    print(f"\n[trust] cell {argv[0]} killed with {len(kids)} children: {len(left)} left")
    assert left == []


def test_realtime_under_a_busy_core_counts_misses_and_applies_nothing_too_old(tmp_path):
    busy = [subprocess.Popen(["python3", "-c", "while True: pass"]) for _ in range(2)]
    try:
        with (process_cell("rtbusy", sim=["--time-mode", "realtime", "--tick-log",
                                          str(tmp_path / "rt.npz")]) as c,
              c.client() as (operator, _)):
            procs = c.procs
            operator.wait_services({"sim", "master", "slave"}, timeout=90)
            mark = operator.mark()
            summary = operator.run_episode(2000, 0.0, params=PARAMS_E, timeout=300).to_json()
            missed = [e for e in operator.events[mark:] if e.kind == "deadline_missed"]
            operator.control("shutdown")
            assert procs["sim"].p.wait(30) == 0
    finally:
        for b in busy:
            b.kill()
            b.wait()
    log = np.load(tmp_path / "rt.npz")
    exit_line = [ln for ln in procs["sim"].output if ln.startswith('{"sim": "exit"')][-1]
    print(f"\n[trust] realtime, two busy loops: {summary['arms']}; exit: {exit_line.strip()}")
    for arm in ARMS:
        s = summary["arms"][arm]
        assert s["deadline_misses"] == s["held"] + s["late"]
        applied = log[f"{arm}/cmd_tick"] >= 0
        age = log[f"{arm}/tick"][applied] - log[f"{arm}/cmd_tick"][applied]
        assert age.min() >= 0 and age.max() <= 5 and age.max() == s["max_age_ticks"]
        assert int((age > 0).sum()) == s["late"]
        assert (s["deadline_misses"] > 0) == any(e.detail["arm"] == arm for e in missed)
    total = sum(s["deadline_misses"] for s in summary["arms"].values())
    assert f'"deadline_misses": {total}' in exit_line
