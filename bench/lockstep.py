"""Lockstep ticks per second: sim and two controller processes over Zenoh (the sim as the
cell's router, as ``cell up`` runs it; with a dashboard; with a router of its own, as docker
compose runs it), and the same three services in one process on the in-memory bus.

    .venv/bin/python bench/lockstep.py [--ticks 5000] [--repeat 3] [--kind impedance|hold]

Prints one line per configuration: the median of ``--repeat`` episodes, and the spread.
"""

from __future__ import annotations

import argparse
import os
import signal
import statistics
import subprocess
import sys
import tempfile

from compliant_cell.protocol import BusConfig, free_loopback_endpoint, open_node
from compliant_cell.protocol.acl import DEFAULT_KEYS, ensure_keys
from compliant_cell.services.fused import FusedCell
from compliant_cell.sim_cell.client import CellClient
from compliant_cell.sim_cell.service import SimConfig

CELL = [sys.executable, "-m", "compliant_cell.cli"]


def over_processes(ticks: int, repeat: int, kind: str, dashboard: str | None = None,
                   router: bool = False) -> list[float]:
    ep, cid = free_loopback_endpoint(), "bench"
    ensure_keys(os.environ.get("CELL_KEYS", DEFAULT_KEYS))  # before the services look for them
    common = ["--cell-id", cid]
    client = [*common, "--connect", ep, "--listen", "", "--mode", "client"]
    argvs = ([CELL + ["router", *common, "--listen", ep], CELL + ["sim", *client]] if router
             else [CELL + ["sim", *common, "--listen", ep, "--connect", ""]])
    argvs += [CELL + ["controller", "--kind", kind, "--arm", arm, *client]
              for arm in ("master", "slave")]
    if dashboard:
        argvs.append(CELL + ["dashboard", *common, "--connect", ep, "--listen", "",
                             "--save", dashboard])
    procs = [subprocess.Popen(a, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
             for a in argvs]
    node = open_node(BusConfig(cell_id=cid, mode="client", connect=(ep,)), "bench")
    try:
        client = CellClient(node)
        client.wait_services({"sim", "master", "slave", *(["dashboard"] if dashboard else [])},
                             timeout=60)
        client.run_episode(200)  # warm-up
        return [client.run_episode(ticks).ticks_per_s for _ in range(repeat)]
    finally:
        node.close()
        for p in procs:
            p.send_signal(signal.SIGINT)
        for p in procs:
            p.wait(15)


def fused(ticks: int, repeat: int, kind: str) -> list[float]:
    cell = FusedCell(SimConfig(wait_for_controllers_s=1.0), controller=kind)
    cell.run(200)
    out = [cell.run(ticks).ticks_per_s for _ in range(repeat)]
    cell.close()
    return out


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--ticks", type=int, default=5000)
    p.add_argument("--repeat", type=int, default=3)
    p.add_argument("--kind", default="impedance", choices=("impedance", "hold"),
                   help="controller of both arms")
    args = p.parse_args()
    print(f"lockstep, {args.kind} controllers, {args.ticks} ticks x {args.repeat}, "
          f"{os.cpu_count()} CPUs")
    with tempfile.TemporaryDirectory() as tmp:
        rrd = os.path.join(tmp, "bench.rrd")
        runs = (("3 processes over Zenoh", lambda *a: over_processes(*a)),
                ("same + dashboard process", lambda *a: over_processes(*a, dashboard=rrd)),
                ("same, a router of its own", lambda *a: over_processes(*a, router=True)),
                ("fused, in-memory", fused))
        for name, fn in runs:
            rates = fn(args.ticks, args.repeat, args.kind)
            print(f"  {name:26s} {statistics.median(rates):8.0f} ticks/s "
                  f"(min {min(rates):.0f}, max {max(rates):.0f})", flush=True)
        size = os.path.getsize(rrd) / 1e6
        total = (args.repeat + 1) * args.ticks / 1000 + 0.2
        print(f"  dashboard recording: {size:.1f} MB for {total:.1f} s of simulated time")


if __name__ == "__main__":
    main()
