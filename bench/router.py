"""Lockstep ticks per second with the sim as the cell's router (``cell up``) against a router of
its own (``cell router``, as in docker compose): one hop more per message each way.

    .venv/bin/python bench/router.py [--ticks 3000] [--repeat 3]

Prints the median ticks/s of each layout over ``--repeat`` episodes (impedance controllers).
"""

from __future__ import annotations

import argparse
import signal
import statistics
import subprocess
import sys
import time

from compliant_cell.protocol import BusConfig, free_loopback_endpoint, open_node
from compliant_cell.services.client import CellClient

CELL = [sys.executable, "-m", "compliant_cell.cli"]


def rate(separate_router: bool, ticks: int, repeat: int) -> float:
    ep, cid = free_loopback_endpoint(), "benchrouter"
    c = ["--cell-id", cid]
    client = [*c, "--connect", ep, "--listen", "", "--mode", "client"]
    argvs = ([CELL + ["router", *c, "--listen", ep], CELL + ["sim", *client]]
             if separate_router else [CELL + ["sim", *c, "--listen", ep, "--connect", ""]])
    argvs += [CELL + ["controller", "--arm", arm, *client] for arm in ("master", "slave")]
    procs = [subprocess.Popen(a, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
             for a in argvs]
    node = open_node(BusConfig(cell_id=cid, mode="client", connect=(ep,)), "bench")
    try:
        cell = CellClient(node)
        cell.wait_services({"sim", "master", "slave"}, timeout=60)
        rates = []
        for _ in range(repeat):
            t0 = time.monotonic()
            cell.run_episode(ticks, 0.0)
            rates.append(ticks / (time.monotonic() - t0))
        return statistics.median(rates)
    finally:
        node.close()
        for p in procs:
            p.send_signal(signal.SIGINT)
        for p in procs:
            p.wait(20)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--ticks", type=int, default=3000)
    ap.add_argument("--repeat", type=int, default=3)
    args = ap.parse_args()
    print(f"sim is the router:   {rate(False, args.ticks, args.repeat):6.0f} ticks/s")
    print(f"a router of its own: {rate(True, args.ticks, args.repeat):6.0f} ticks/s")


if __name__ == "__main__":
    main()
