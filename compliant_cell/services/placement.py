"""Which CPUs the cell's processes run on (``cell --cpus``, ``cell up --pin``).

A lockstep tick is a relay: the sim steps and publishes the master's state, then the slave's;
each controller answers its state; the sim waits for both answers. Left to the scheduler, the
three processes and their Zenoh threads wander over the cores, and each one woken once a tick
finds its caches cooled by the others (one arm's law: 17 us back to back, 50 us woken once a
millisecond, ``bench/speed.py``). Pinned, each keeps its core's caches:

- with three CPUs or more, the sim, the master's and the slave's controller get one each;
- with two, the sim and the slave's controller share one: the slave's state goes out last, and
  its controller runs while the sim waits; the master's controller, whose state goes out first,
  computes on the other core while the sim still publishes;
- with one, nothing is pinned.

Measured on a 2-core machine (``bench/speed.py``, E's parameters; docs/performance.md): 830-930
ticks/s unpinned, 1,150-1,290 pinned this way; the master's controller sharing the sim's core
instead, 830-930. Other services (learner, dashboard) are not pinned.

Pinning is opt-in: two cells pinned on one machine would share the same cores.
"""

from __future__ import annotations

import os
from pathlib import Path

from ..protocol.errors import UserError

__all__ = ["parse_cpus", "pin", "lockstep_placement", "CPUS_ENV"]

#: The environment variable ``cell`` reads when ``--cpus`` is not given.
CPUS_ENV = "CELL_CPUS"


def parse_cpus(text: str) -> frozenset[int]:
    """``"0"``, ``"0-1"``, ``"0,2-3"`` -> the set of CPU numbers; :class:`ValueError` for
    anything else or a CPU the machine does not have."""
    cpus: set[int] = set()
    try:
        for part in (p.strip() for p in text.split(",")):
            first, sep, last = part.partition("-")
            lo, hi = int(first), int(last) if sep else int(first)
            if lo < 0 or hi < lo:
                raise ValueError
            cpus.update(range(lo, hi + 1))
    except ValueError:
        raise UserError(f"invalid CPU list {text!r}: expected like 0, 0-1 or 0,2-3") from None
    count = os.cpu_count() or 1
    if max(cpus) >= count:
        raise UserError(f"invalid CPU list {text!r}: this machine has CPUs 0-{count - 1}")
    return frozenset(cpus)


def _format(cpus) -> str:
    return ",".join(str(c) for c in sorted(cpus))


def pin(cpus: frozenset[int]) -> None:
    """Run this process on ``cpus`` only: every thread it has (libraries start some at import,
    BLAS's among them) and, inheriting it, every thread it starts from now on (a Zenoh
    session's runtime)."""
    tasks = Path("/proc/self/task")
    tids = [int(t) for t in os.listdir(tasks)] if tasks.is_dir() else [0]
    try:
        for tid in tids:
            try:
                os.sched_setaffinity(tid, cpus)
            except ProcessLookupError:  # a thread that ended meanwhile
                pass
    except OSError as err:  # e.g. CPUs outside this container's cpuset
        raise UserError(f"cannot run on CPUs {_format(cpus)}: {err.strerror}") from None


def lockstep_placement(available: frozenset[int] | None = None) -> dict[str, str]:
    """A ``--cpus`` value for the sim and each arm's controller (see the module's account);
    empty with a single CPU."""
    cpus = sorted(available if available is not None else os.sched_getaffinity(0))
    if len(cpus) < 2:
        return {}
    slave = cpus[2] if len(cpus) > 2 else cpus[0]  # on two, the sim's
    return {"sim": str(cpus[0]), "master": str(cpus[1]), "slave": str(slave)}
