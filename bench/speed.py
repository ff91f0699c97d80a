"""The speed figures of the cell, each beside its limit, measured in one run on this machine.

    .venv/bin/python bench/speed.py [--runs 3] [--ticks 4000] [--parts]

1. The sweep path's and the fused tick / bare ``mj_step``, in contact: configuration E at 8 deg
   runs on the sweep path (``services.direct``: the sim's and both controllers' cores in one
   thread, no bus; what sweeps run) and fused (sim and both impedance controllers in one
   process on the in-memory bus, all on the sim's thread) until it succeeds; over its ticks in
   contact (a peg-hole contact in the scene) the mean CPU time of a tick is divided by the median
   CPU time of a bare ``mj_step`` of the same scene, timed from states of that episode in
   contact (limits 2x and 6x). CPU time of the thread, not wall time: on a shared machine the
   wall time of either is mostly the wait for a core. Beside each, the episodes per second of a
   fixed reduced sweep (A-F at 4 and 10 deg, seed 0, one after another in the bench's
   process).
2. Networked lockstep: a sim and two impedance-controller processes over Zenoh (the sim as the
   cell's router, as ``cell up`` runs them), E's parameters, ``--ticks`` ticks: the rate (limit
   1,500 ticks/s) beside a bare three-process Zenoh lockstep (no physics, no law, no codec: raw
   payloads of the same sizes, the same session settings and callbacks; the cell's share of it
   is printed, its former limit of 50 % retired: on 2 CPUs the cell's plumbing alone reaches
   34-37 %), and the p50/p99 of the cell's tick wall time (limit p99 <= 2 ms), the rates and
   p99 beside those measured before the sweep path (:data:`BEFORE`). Both unpinned and
   pinned as ``cell up --pin`` places the three processes (``services/placement.py``), the bare
   lockstep's three placed the same way (its router a process of its own, as the sim is).
   Where the time goes: the CPU each process spends per tick (all its threads), and one arm's
   law timed back to back against once a millisecond (a process woken once a tick finds its
   caches cold).

``--parts`` measures instead where the pinned networked rate goes: the same lockstep with the
physics step, the two laws, or both taken out of the processes (replaced by no-ops; the cell
itself has no such switch), beside the whole cell and the bare lockstep.

Each figure is the median of ``--runs`` runs (min and max beside it). The machine may be shared:
the figures move with its load, which is printed too.
"""

from __future__ import annotations

import argparse
import collections
import os
import signal
import statistics
import subprocess
import sys
import threading
import time

import mujoco
import numpy as np

CELL = [sys.executable, "-m", "compliant_cell.cli"]


# --- 1. the sweep path's and the fused tick / bare mj_step, in contact -------------------------
def in_contact(path: str) -> tuple[float, float, float, int]:
    """(mean tick in contact (us), median bare mj_step in contact (us), their ratio, ticks in
    contact) of configuration E at 8 deg run to its outcome on ``path``: ``sweep`` (the sim's
    and both controllers' cores in one thread, ``services.direct``) or ``fused`` (the services
    on the in-memory bus, all on the sim's thread).

    The bare step is timed within the episode: after every :data:`WINDOW` ticks in contact,
    the state then is stepped alone (3 x 50 ``mj_step`` from a copy of it) before the episode
    goes on, and the ratio is the median over those windows of the window's mean tick over
    its bare step. This machine's speed drifts by 30-50 % within a minute (its host), so a tick
    is compared with a bare step measured seconds, not a whole episode, apart."""
    from compliant_cell.control.presets import CONFIGS, arm_params
    from compliant_cell.services.direct import DirectCell
    from compliant_cell.services.fused import FusedCell
    from compliant_cell.sim_cell.service import SimConfig

    params = {arm: arm_params(CONFIGS["E"], arm) for arm in ("master", "slave")}
    if path == "sweep":
        direct = DirectCell(SimConfig())
        core = direct.core
    else:
        fused = FusedCell(SimConfig(wait_for_controllers_s=5.0), controller="impedance")
        core = fused.sim.core
    cell = core.cell
    m, d = cell.model, cell.data

    def contact() -> bool:
        return len(cell.peg_hole_contacts()[0]) > 0

    ticks: list[int] = []  # the ticks in contact of the window going on
    windows: list[tuple[float, float]] = []  # (mean tick, median bare step) per window
    work = mujoco.MjData(m)
    state = {"last": None, "contact": False}
    plain_stepped = type(core).stepped

    def bare_step() -> float:
        times = []
        for _ in range(3):
            mujoco.mj_copyData(work, m, d)
            t0 = time.thread_time_ns()
            for _ in range(50):
                mujoco.mj_step(m, work)
            times.append((time.thread_time_ns() - t0) / 50)
        return float(np.median(times))

    def timed_stepped(self, n: int, *args) -> bool:
        # n ticks (the sweep path steps up to nine at once): from the end of the bench's own
        # work after the last ones to the end of these (the states, both controllers, the
        # commands, the steps, the referee, the events), shared out evenly
        going_on = plain_stepped(self, n, *args)
        end = time.thread_time_ns()
        if state["last"] is not None and state["contact"]:
            ticks.extend([(end - state["last"]) / n] * n)
        state["contact"] = contact()
        if len(ticks) >= WINDOW:
            windows.append((float(np.mean(ticks)), bare_step()))
            ticks.clear()
        state["last"] = time.thread_time_ns()
        return going_on

    core.stepped = timed_stepped.__get__(core)
    if path == "sweep":
        direct.run(params, 8.0)
    else:
        fused.serve_in_thread()
        try:
            fused.client().run_episode(None, 8.0, params=params, until_outcome=True,
                                       timeout=900)
        finally:
            fused.close()
    if not windows:
        raise RuntimeError(f"E at 8 deg had fewer than {WINDOW} ticks in contact")
    tick, bare = (np.array(x) for x in zip(*windows, strict=True))
    return (float(tick.mean()) / 1e3, float(np.median(bare)) / 1e3,
            float(np.median(tick / bare)), WINDOW * len(windows))


#: Ticks in contact per window of :func:`in_contact` (its bare step timed after each).
WINDOW = 250


#: The fixed reduced sweep: A-F at 4 and 10 deg, seed 0 (12 episodes to their outcomes).
REDUCED_SWEEP = [(config, angle) for config in "ABCDEF" for angle in (4.0, 10.0)]


def reduced_sweep(path: str) -> tuple[float, float]:
    """(episodes per second, simulated seconds per second) of :data:`REDUCED_SWEEP` run one
    after another in this process on ``path`` (``sweep`` or ``fused``), per second of the
    process's CPU time (a fused cell steps on a thread of its own)."""
    from compliant_cell.experiments.episode import EpisodeRequest, run_direct, run_with_client
    from compliant_cell.services.fused import FusedCell
    from compliant_cell.sim_cell.service import SimConfig

    simulated = 0.0
    t0 = time.process_time()
    for config, angle in REDUCED_SWEEP:
        req = EpisodeRequest(config, angle, 0)
        if path == "sweep":
            r = run_direct(req)
        else:  # every service on the in-memory bus, on the sim's thread (run_request's fused)
            fused = FusedCell(SimConfig(wait_for_controllers_s=30.0), controller="impedance")
            fused.serve_in_thread()
            try:
                r = run_with_client(fused.client("run"), req)
            finally:
                fused.close()
        simulated += r.ticks / 1000
    cpu = time.process_time() - t0
    return len(REDUCED_SWEEP) / cpu, simulated / cpu


# --- 2. networked lockstep and the bare Zenoh lockstep -----------------------------------------
def _session(mode: str, listen: str | None = None, connect: str | None = None):
    from compliant_cell.protocol import BusConfig, ZenohTransport

    # bare Zenoh, outside any cell's keys: no credentials, no access control
    bus = BusConfig(cell_id="bare", mode=mode, listen=(listen,) if listen else (),
                    connect=(connect,) if connect else (), keys=None)
    return ZenohTransport(bus)


def _pin(cpus: str) -> None:
    """Pin this process as ``cell --cpus`` does (``-``: not at all)."""
    from compliant_cell.services.placement import parse_cpus, pin

    if cpus != "-":
        pin(parse_cpus(cpus))


def _placement(pinned: bool) -> dict[str, str]:
    """Per process of a lockstep (sim, master, slave), its ``--cpus`` as ``cell up --pin``
    gives it, or ``-``."""
    from compliant_cell.services.placement import lockstep_placement

    where = lockstep_placement() if pinned else {}
    return {name: where.get(name, "-") for name in ("sim", "master", "slave")}


def _replier(endpoint: str, arm: str, size: int, cpus: str) -> None:
    """A bare controller: answers every state of its arm with a payload of ``size`` bytes."""
    _pin(cpus)
    stop = {signal.SIGINT, signal.SIGTERM}
    signal.pthread_sigmask(signal.SIG_BLOCK, stop)  # for sigwait, in every thread
    t = _session("client", connect=endpoint)
    pub = t.declare_publisher(f"bare/cmd/{arm}")
    payload = b"x" * size
    t.subscribe(f"bare/state/{arm}", lambda key, data: pub(payload))
    t.declare_token(f"bare/alive/{arm}")
    signal.sigwait(stop)
    t.close()


def bare_lockstep(ticks: int, state_size: int, cmd_size: int,
                  pinned: bool) -> tuple[float, float, float]:
    """(ticks/s, p50 us, p99 us) of a bare three-process lockstep over Zenoh, its processes
    placed as the cell's (``pinned``: as ``cell up --pin`` places them)."""
    out = subprocess.run([sys.executable, __file__, "--bare-router", str(ticks), str(state_size),
                          str(cmd_size), str(int(pinned))],
                         check=True, capture_output=True, text=True, timeout=600)
    rate, p50, p99 = (float(v) for v in out.stdout.split())
    return rate, p50, p99


def _bare_router(ticks: int, state_size: int, cmd_size: int, pinned: bool) -> None:
    """The sim's place in the bare lockstep (a process of its own, as the sim is): prints its
    ticks/s, p50 and p99 (us)."""
    from compliant_cell.protocol import free_loopback_endpoint

    where = _placement(pinned)
    _pin(where["sim"])
    ep = free_loopback_endpoint()
    t = _session("router", listen=ep)
    cond = threading.Condition()
    got = {"master": 0, "slave": 0}
    alive: set[str] = set()

    def on_cmd(key: str, data: bytes) -> None:
        with cond:
            got[key.rsplit("/", 1)[1]] += 1
            cond.notify_all()

    def on_alive(key: str, up: bool) -> None:
        with cond:
            (alive.add if up else alive.discard)(key)
            cond.notify_all()

    t.subscribe("bare/cmd/*", on_cmd)
    t.watch_liveliness("bare/alive/*", on_alive)
    pubs = {arm: t.declare_publisher(f"bare/state/{arm}") for arm in got}
    procs = [subprocess.Popen([sys.executable, __file__, "--replier", ep, arm, str(cmd_size),
                               where[arm]]) for arm in got]
    payload = b"s" * state_size
    try:
        with cond:
            if not cond.wait_for(lambda: len(alive) == 2, timeout=60):
                raise RuntimeError("the bare repliers did not come up")
        durations = []
        for k in range(ticks + 200):
            t0 = time.perf_counter_ns()
            for pub in pubs.values():
                pub(payload)
            with cond:
                cond.wait_for(lambda k=k: min(got.values()) > k, timeout=10)
            if k >= 200:  # after a warm-up
                durations.append(time.perf_counter_ns() - t0)
    finally:
        _stop(procs)
        t.close()
    us = np.asarray(durations) / 1e3
    print(1e6 / us.mean(), float(np.percentile(us, 50)), float(np.percentile(us, 99)))


def _cpu_s(pid: int) -> float:
    """CPU time (user + system, s) of process ``pid`` so far, all its threads (Linux)."""
    with open(f"/proc/{pid}/stat") as f:
        fields = f.read().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


#: What ``--parts`` takes out of the cell's processes (each replaced by a no-op), to show what the
#: rest costs: the physics step (the arms stand still, out of contact), the two laws (zero
#: torques), or both (what is left: messages, codec, sensing, the referee, the services' loops).
PARTS = {"without the physics step": ("physics",), "without the laws": ("laws",),
         "without physics or laws": ("physics", "laws")}


def _without(parts: list[str]) -> None:
    """Replace ``parts`` of this process's cell with no-ops (``--parts`` only; never the cell's)."""
    if "physics" in parts:
        from compliant_cell.sim_cell.physics import Cell

        Cell.step = lambda self, after_solve=None: None
    if "laws" in parts:
        from compliant_cell.control.core import LawState
        from compliant_cell.controllers import follower

        law = LawState(follower.ArmKinematics(follower.TOOLTIP_OFFSETS["master"]))
        zero = np.zeros(7)

        def no_law(state, dq, dt, params, leader=()):
            return zero, law.status

        follower.step = no_law


def networked(ticks: int, pinned: bool,
              without: tuple[str, ...] = ()) -> tuple[float, float, float, float, float]:
    """(ticks/s, p50 us, p99 us, the sim's and a controller's CPU per tick in us) of the
    cell's lockstep: sim and two impedance controllers, each a process (all its threads);
    ``pinned``: on the CPUs ``cell up --pin`` gives them; ``without``: parts of :data:`PARTS`
    taken out of every process."""
    from compliant_cell.control.presets import CONFIGS, arm_params
    from compliant_cell.protocol import BusConfig, free_loopback_endpoint, open_node
    from compliant_cell.protocol.acl import DEFAULT_KEYS, ensure_keys
    from compliant_cell.sim_cell.client import CellClient

    ep, cid = free_loopback_endpoint(), "speed"
    ensure_keys(os.environ.get("CELL_KEYS", DEFAULT_KEYS))  # before the services look for them
    client_args = ["--cell-id", cid, "--connect", ep, "--listen", "", "--mode", "client"]
    where = _placement(pinned)

    prefix = [sys.executable, __file__, "--without", ",".join(without), "--"] if without else CELL

    def cell(name: str) -> list[str]:
        return prefix + (["--cpus", where[name]] if where[name] != "-" else [])

    argvs = [cell("sim") + ["sim", "--cell-id", cid, "--listen", ep, "--connect", ""]]
    argvs += [cell(arm) + ["controller", "--kind", "impedance", "--arm", arm, *client_args]
              for arm in ("master", "slave")]
    procs = [subprocess.Popen(a, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
             for a in argvs]
    node = open_node(BusConfig(cell_id=cid, mode="client", connect=(ep,)), "bench")
    try:
        client = CellClient(node)
        client.wait_services({"sim", "master", "slave"}, timeout=60)
        params = {arm: arm_params(CONFIGS["E"], arm) for arm in ("master", "slave")}
        client.run_episode(200, 8.0, params=params)  # warm-up
        cpu0 = [_cpu_s(p.pid) for p in procs]
        s = client.run_episode(ticks, 8.0, params=params, timeout=600)
        cpu = [(_cpu_s(p.pid) - c) / s.ticks * 1e6 for p, c in zip(procs, cpu0, strict=True)]
    finally:
        node.close()
        _stop(procs)
    return s.ticks_per_s, s.tick_us.p50, s.tick_us.p99, cpu[0], (cpu[1] + cpu[2]) / 2


def law_hot_and_cold(n: int = 2000) -> tuple[float, float]:
    """Median CPU time (us) of one arm's law (``control.core.step``) run back to back, and run
    once a millisecond (a sleep between): the second is what a controller process pays, woken
    once a tick with its caches cooled by the other processes."""
    from compliant_cell.control import ArmKinematics
    from compliant_cell.control.core import LawState, step
    from compliant_cell.control.workpieces import TOOLTIP_OFFSETS
    from compliant_cell.controllers.follower import default_params
    from compliant_cell.sim_cell.physics import Cell

    law = LawState(ArmKinematics(TOOLTIP_OFFSETS["master"]))
    q = np.array(Cell().initial["master"]["q"])  # the master's initial pose in the cell
    dq = np.full(7, 0.01)
    law.observe(q)
    law.anchor(np.array([0.0, 0.0, TOOLTIP_OFFSETS["master"]]))
    params = default_params("master")  # stiff, still: the law's work does not depend on it
    out = []
    for gap in (0.0, 0.001):
        times = []
        for _ in range(n):
            if gap:
                time.sleep(gap)
            t0 = time.thread_time_ns()
            step(law, dq, 0.001, params)
            times.append(time.thread_time_ns() - t0)
        out.append(float(np.median(times)) / 1e3)
    return out[0], out[1]


def _stop(procs: list[subprocess.Popen]) -> None:
    """SIGINT, then SIGKILL what has not exited within 60 s (a loaded machine is slow)."""
    for p in procs:
        p.send_signal(signal.SIGINT)
    for p in procs:
        try:
            p.wait(60)
        except subprocess.TimeoutExpired:
            p.kill()
            p.wait()


def payload_sizes() -> tuple[int, int]:
    """Bytes of an ``ArmState`` and a ``JointTorqueCommand`` on the wire, as the cell sends."""
    from compliant_cell.protocol import encode
    from compliant_cell.protocol.messages import ArmState, JointTorqueCommand
    from compliant_cell.sim_cell.physics import Cell

    cell = Cell()
    rng = np.random.default_rng(0)
    f = cell.sense_lists("master")
    f["dq"] = rng.normal(0, 0.1, 7).tolist()  # full-length floats, as in motion
    f["tau_applied"] = f["tau_commanded"] = rng.normal(0, 5, 7).tolist()
    state = ArmState(sender="sim", arm="master", episode=12, tick=12345, seq=24690,
                     stamp_ns=12345000000, **f)
    cmd = JointTorqueCommand(sender="master", arm="master", episode=12, tick=12345, seq=12345,
                             stamp_ns=12345000000, tau=rng.normal(0, 5, 7).tolist())
    return len(encode(state)), len(encode(cmd))


#: The networked figures on this machine before the sweep path and the compiled law (the speed
#: issue's, measured idle): printed beside today's, to show the networked path does not regress.
#: Days on this virtual machine differ by 20-30 %: compare with the bare lockstep beside them.
BEFORE = {"net unpinned": 1554.0, "net pinned as cell up --pin": 1872.0,
          "p99 unpinned": 1040.0, "p99 pinned as cell up --pin": 840.0}


def _line(name: str, values: list[float], unit: str, limit: str, ok: bool,
          before: float | None = None) -> None:
    med = statistics.median(values)
    was = "" if before is None else f"   (before: {before:.0f} {unit})"
    print(f"  {name:44s} {med:9.1f} {unit:8s} (min {min(values):.1f}, max {max(values):.1f})"
          f"   limit {limit:14s} {'met' if ok else 'NOT MET'}{was}", flush=True)


def parts(runs: int, ticks: int, state_size: int, cmd_size: int) -> None:
    """``--parts``: the pinned networked rate with parts of the cell taken out (:data:`PARTS`),
    each run alternating with the whole cell and the bare lockstep."""
    fig: dict[str, list[float]] = collections.defaultdict(list)
    for _ in range(runs):
        fig["bare"].append(bare_lockstep(ticks, state_size, cmd_size, True)[0])
        for name, without in (("the cell", ()), *PARTS.items()):
            rate, _, _, sim_us, ctl_us = networked(ticks, True, without)
            fig[name].append(rate)
            fig[f"{name} cpu"].append(sim_us + ctl_us)
    bare = statistics.median(fig["bare"])
    print("  lockstep over Zenoh, pinned as cell up --pin, impedance controllers:")
    for name in ("bare", "the cell", *PARTS):
        v = fig[name]
        rate = statistics.median(v)
        cpu = (f"; CPU per tick, sim + one controller {statistics.median(fig[name + ' cpu']):.0f}"
               " us" if name != "bare" else "")
        print(f"  {name if name != 'bare' else 'bare three-process Zenoh lockstep':32s} "
              f"{rate:7.0f} ticks/s (min {min(v):.0f}, max {max(v):.0f}) "
              f"{100 * rate / bare:4.0f} % of bare{cpu}", flush=True)


def main() -> None:
    if sys.argv[1:2] == ["--without"]:  # a cell process of --parts: speed.py --without P -- ARGS
        from compliant_cell.cli import main as cell_main

        _without(sys.argv[2].split(","))
        sys.exit(cell_main(sys.argv[4:]))
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--runs", type=int, default=3, help="runs per figure (default: 3)")
    p.add_argument("--ticks", type=int, default=4000, help="lockstep ticks (default: 4000)")
    p.add_argument("--parts", action="store_true",
                   help="only where the pinned networked rate goes: the cell, then without its "
                        "physics step, its laws, or both, beside the bare lockstep")
    p.add_argument("--replier", nargs=4, help=argparse.SUPPRESS)
    p.add_argument("--bare-router", nargs=4, type=int, help=argparse.SUPPRESS)
    args = p.parse_args()
    if args.replier:
        _replier(args.replier[0], args.replier[1], int(args.replier[2]), args.replier[3])
        return
    if args.bare_router:
        ticks, state, cmd, pinned = args.bare_router
        _bare_router(ticks, state, cmd, bool(pinned))
        return
    state_size, cmd_size = payload_sizes()
    print(f"speed of the cell: {os.cpu_count()} CPUs, load average "
          f"{' '.join(f'{x:.1f}' for x in os.getloadavg())}; median of {args.runs} runs; "
          f"payloads {state_size} B (state), {cmd_size} B (command)", flush=True)
    if args.parts:
        parts(args.runs, args.ticks, state_size, cmd_size)
        return
    fig: dict[str, list[float]] = collections.defaultdict(list)
    placements = (("unpinned", False), ("pinned as cell up --pin", True))
    for _ in range(args.runs):
        for path in ("sweep", "fused"):
            tick_us, step_us, ratio, n = in_contact(path)
            fig[path].append(tick_us)
            fig[f"bare {path}"].append(step_us)
            fig[f"ratio {path}"].append(ratio)
            rate, sim_rate = reduced_sweep(path)
            fig[f"episodes {path}"].append(rate)
            fig[f"simulated {path}"].append(sim_rate)
        for name, pinned in placements:
            rate, p50, p99, sim_us, ctl_us = networked(args.ticks, pinned)
            brate, bp50, bp99 = bare_lockstep(args.ticks, state_size, cmd_size, pinned)
            for key, value in (("net", rate), ("p50", p50), ("p99", p99), ("sim", sim_us),
                               ("ctl", ctl_us), ("bare", brate), ("bp50", bp50),
                               ("bp99", bp99), ("share", 100.0 * rate / brate)):
                fig[f"{key} {name}"].append(value)
        law_hot, law_cold = law_hot_and_cold()
        fig["hot"].append(law_hot)
        fig["cold"].append(law_cold)

    def med(key: str) -> float:
        return statistics.median(fig[key])

    for path, limit in (("sweep", 2), ("fused", 6)):
        name = {"sweep": "the sweep path's", "fused": "the fused"}[path]
        _line(f"{name} tick in contact (CPU)", fig[path], "us", "-", True)
        _line("  bare mj_step of the same scene in contact (CPU)", fig[f"bare {path}"], "us",
              "-", True)
        _line(f"  {name} tick / bare mj_step", fig[f"ratio {path}"], "x", f"<= {limit}x",
              med(f"ratio {path}") <= limit)
        _line(f"  reduced sweep ({len(REDUCED_SWEEP)} episodes of A-F at 4 and 10 deg)",
              fig[f"episodes {path}"], "episodes/s (CPU)", "-", True)
        _line("  reduced sweep, simulated time", fig[f"simulated {path}"], "s/s (CPU)", "-",
              True)
    for name, _ in placements:
        print(f"  lockstep over Zenoh, its three processes {name}:")
        _line("networked lockstep, impedance controllers", fig[f"net {name}"], "ticks/s",
              ">= 1500 ticks/s", med(f"net {name}") >= 1500, BEFORE[f"net {name}"])
        _line("bare three-process Zenoh lockstep", fig[f"bare {name}"], "ticks/s", "-", True)
        _line("networked / bare", fig[f"share {name}"], "%", "- (the 50 % limit is retired)",
              True)
        _line("networked tick p50", fig[f"p50 {name}"], "us", "-", True)
        _line("networked tick p99", fig[f"p99 {name}"], "us", "<= 2000 us",
              med(f"p99 {name}") <= 2000, BEFORE[f"p99 {name}"])
        _line("bare lockstep tick p50", fig[f"bp50 {name}"], "us", "-", True)
        _line("bare lockstep tick p99", fig[f"bp99 {name}"], "us", "-", True)
        _line("networked: the sim's CPU per tick", fig[f"sim {name}"], "us", "-", True)
        _line("networked: a controller's CPU per tick", fig[f"ctl {name}"], "us", "-", True)
    _line("one arm's law back to back (CPU)", fig["hot"], "us", "-", True)
    _line("one arm's law once a millisecond (CPU)", fig["cold"], "us", "-", True)
    print(f"  load average after: {' '.join(f'{x:.1f}' for x in os.getloadavg())}")


if __name__ == "__main__":
    main()
